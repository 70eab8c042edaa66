"""Trim an aircraft model in level flight (F-16: alpha, throttle, elevator).

`lpv-design trim f16 --mach 0.6 --altitude-m 4572 [--xcg 0.30] --json` prints
{"alpha_rad", "throttle", "elevator_rad", "residual_norm"} plus the
condition (mach, altitude_m, vt_m_s, xcg, theta_rad, pow). Exactly one of
--mach and --vt-mps. No trim -> error naming the condition and residual.
"""

from __future__ import annotations

from lpv_design.errors import TrimError

NAME = "trim"


def configure(parser):
    """Add the ``trim`` arguments."""
    parser.add_argument("aircraft", choices=["f16"], help="aircraft model")
    parser.add_argument("--mach", type=float, default=None, help="Mach number (book atmosphere)")
    parser.add_argument("--vt-mps", type=float, default=None, help="true airspeed, m/s")
    parser.add_argument("--altitude-m", type=float, required=True, help="altitude, m")
    parser.add_argument("--xcg", type=float, default=0.30,
                        help="centre of gravity, fraction of MAC (default 0.30)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args):
    """Trim and return the trim values (SI)."""
    from lpv_design.models.f16 import F16Model
    from lpv_design.models.f16_trim import trim_level

    if (args.mach is None) == (args.vt_mps is None):
        raise TrimError(f"give exactly one of --mach ({args.mach}) and --vt-mps ({args.vt_mps})")
    try:
        model = F16Model(args.xcg)
    except ValueError as exc:
        raise TrimError(f"--xcg: {exc}") from None
    tp = trim_level(model, mach=args.mach, vt_mps=args.vt_mps, altitude_m=args.altitude_m)
    return {"alpha_rad": tp.alpha_rad, "throttle": tp.throttle, "elevator_rad": tp.elevator_rad,
            "residual_norm": tp.residual_norm, "mach": tp.mach, "altitude_m": tp.altitude_m,
            "vt_m_s": tp.vt_mps, "theta_rad": tp.theta_rad, "pow": tp.pow, "xcg": tp.xcg}
