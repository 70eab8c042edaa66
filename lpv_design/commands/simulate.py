"""Simulate the nonlinear aircraft open loop from trim (F-16 elevator step).

`lpv-design simulate f16 --duration 10 --elevator-step-deg -1 --json` trims at
--mach/--altitude-m (default M 0.6, 4572 m), applies an elevator step (deg,
positive trailing edge down, added to trim at --step-time s) through the
20.2/(s+20.2) actuator with rate/position limits, integrates with fixed-step
RK4 at --rate-hz (100), and reports the response and the real-time factor
(simulated s per CPU s of the integration loop).
"""

from __future__ import annotations

import math

from lpv_design.errors import LPVError

NAME = "simulate"


def configure(parser):
    """Add the ``simulate`` arguments."""
    parser.add_argument("aircraft", choices=["f16"], help="aircraft model")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time, s")
    parser.add_argument("--elevator-step-deg", type=float, default=-1.0,
                        help="elevator step added to trim, deg (negative = trailing edge up = nose up)")
    parser.add_argument("--step-time", type=float, default=1.0, help="time of the step, s")
    parser.add_argument("--mach", type=float, default=0.6, help="trim Mach number")
    parser.add_argument("--altitude-m", type=float, default=4572.0, help="trim altitude, m")
    parser.add_argument("--xcg", type=float, default=0.30, help="centre of gravity, fraction of MAC")
    parser.add_argument("--rate-hz", type=float, default=100.0, help="fixed integration rate, Hz")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args):
    """Trim, simulate, summarise."""
    from lpv_design.models.f16 import F16Model
    from lpv_design.models.f16_sim import simulate
    from lpv_design.models.f16_trim import trim_level

    if not (args.duration > 0 and math.isfinite(args.duration)):
        raise LPVError(f"--duration={args.duration} must be a positive number of seconds")
    if not args.rate_hz > 0:
        raise LPVError(f"--rate-hz={args.rate_hz} must be positive")
    model = F16Model(args.xcg)
    tp = trim_level(model, mach=args.mach, altitude_m=args.altitude_m)
    step = math.radians(args.elevator_step_deg)
    de0 = tp.elevator_rad

    def cmd(t):
        return de0 + (step if t >= args.step_time else 0.0)

    res = simulate(model, tp.x, tp.throttle, cmd, args.duration, dt=1.0 / args.rate_hz,
                   elevator0=de0)
    q = res.state("q")
    alpha = res.state("alpha")
    k_peak = int(abs(q).argmax())
    return {
        "aircraft": "f16", "xcg": args.xcg, "mach0": tp.mach, "altitude0_m": tp.altitude_m,
        "steps": len(res.t) - 1, "dt_s": 1.0 / args.rate_hz, "duration_s": float(res.t[-1]),
        "step_time_s": args.step_time,
        "elevator_trim_rad": de0, "elevator_step_rad": step,
        "q_peak_rad_s": float(q[k_peak]), "t_q_peak_s": float(res.t[k_peak]),
        "q_final_rad_s": float(q[-1]), "alpha_final_rad": float(alpha[-1]),
        "delta_alpha_final_rad": float(alpha[-1] - tp.alpha_rad),
        "mach_final": float(res.mach[-1]), "altitude_final_m": float(res.state("h")[-1]),
        "cpu_time_s": res.cpu_time, "real_time_factor": res.real_time_factor,
    }
