"""Benchmark: what the controller fast path changes in the flown loop, against the exact ZOH.

Rows ("what | ours | baseline | ratio"), all computed in this run, per
controller and control rate: the frozen sampled-data loops (LPV aircraft +
actuator, the runtime's discrete controller, :mod:`lpv_ros.sampled_hq`) on
the 5 x 5 grid of the controller's envelope, unit pitch-rate command step,
handling-quality ``t1`` and ``Delta t`` (:mod:`lpv_design.handling`):

* fast path (``discretisation="auto"``) vs exact zero-order hold per theta:
  the grid point with the largest relative change of ``t1`` and of ``Delta
  t`` (ours = fast, baseline = exact);
* the load-time accuracy check (response error vs its tolerance);
* for comparison, two discretisations that are *not* used, in the same
  loops: Tustin of the frozen controller (the bilinear map of the whole
  system, also LFT-preserving) and the trapezoidal rule with held input
  (weights 1/2 instead of fitted ones).

Controllers: ``--controller FILE`` (repeatable; default the ros_loop
benchmark's ``build/f16_controller.yaml``, synthesised when missing, whose
frozen poles reach 2150 rad/s). Aircraft model: ``--model FILE``
(default the paper polynomials), actuator from params/f16_weights_dkd.yaml.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RATES_HZ = (100.0, 400.0)


class _Alternative:
    """A frozen-theta discretisation of an exact runtime's controller (comparison only)."""

    def __init__(self, exact, method):
        self.exact, self.method, self.dt = exact, method, exact.dt

    def schedule(self, sched):
        return self.exact.schedule(sched)

    def discretised(self, theta):
        from lpv_ros.runtime import frozen_matrices

        A, B, C, D = frozen_matrices(self.exact.ctrl, theta)
        n, h = A.shape[0], self.dt
        E = np.linalg.inv(np.eye(n) - 0.5 * h * A)
        Phi, Gam = E @ (np.eye(n) + 0.5 * h * A), h * E @ B
        if self.method == "tustin":
            C, D = C @ E, D + 0.5 * C @ Gam
        return (Phi, Gam, C, D), True


def _worst(rows, key):
    ok = [r for r in rows if "error" not in r]
    if not ok:
        return None
    return max(ok, key=lambda r: abs(r[f"{key}_rel"]))


def rows(controllers=None, model=None, rates=RATES_HZ):
    from lpv_design.synthesis.pitch_rate_plant import load_weights
    from lpv_design.io import read_lft
    from lpv_design.problems.f16_pitch import paper_lpv_model
    from lpv_ros.fast_path import RESPONSE_TOLERANCE
    from lpv_ros.ros_common import blas_threads
    from lpv_ros.runtime import ControllerRuntime
    from lpv_ros.sampled_hq import compare_discretisations, envelope_grid

    sys.path.insert(0, str(HERE))
    from ros_loop import controller_file

    blas_threads(1)
    aircraft = read_lft(model).lft if model else paper_lpv_model()
    actuator = load_weights(str(ROOT / "params" / "f16_weights_dkd.yaml")).actuator
    out = []
    for path in (controllers or [controller_file()]):
        for rate in rates:
            dt = 1.0 / rate
            fast = ControllerRuntime(path, dt)
            exact = ControllerRuntime(path, dt, discretisation="exact")
            grid = envelope_grid(exact.ctrl)
            tag = f"{Path(path).name} at {rate:g} Hz"
            chk = fast.fast_check
            out.append({"what": f"{tag}: fast-path check, response error vs exact ZOH "
                                f"({fast.discretisation})",
                        "ours": round(chk.response_error, 5), "baseline": RESPONSE_TOLERANCE,
                        "ratio": round(chk.response_error / RESPONSE_TOLERANCE, 3)})
            for label, rt in (("fast path", fast), ("Tustin (not used)",
                                                     _Alternative(exact, "tustin")),
                              ("trapezoid, held input (not used)",
                               _Alternative(exact, "trapezoid"))):
                cmp = compare_discretisations(aircraft, actuator, rt, exact, grid)
                unrated = sum("error" in r for r in cmp)
                for key, name in (("t1", "t1"), ("dt", "Delta t")):
                    w = _worst(cmp, key)
                    if w is None:
                        out.append({"what": f"{tag}: {label}: no loop rated ({cmp[0]['error']})",
                                    "ours": "", "baseline": "", "ratio": ""})
                        break
                    out.append({"what": f"{tag}: {label}: {name} [s], largest change of "
                                        f"{len(cmp) - unrated} rated loops (M {w['mach']:.3f}, "
                                        f"{w['altitude_m']:.0f} m; {unrated} unstable/unrated "
                                        f"with either)",
                                "ours": round(w[f"{key}_fast"], 5),
                                "baseline": round(w[f"{key}_exact"], 5),
                                "ratio": round(1.0 + w[f"{key}_rel"], 5)})
    for r in out:
        r["baseline_what"] = "exact zero-order hold per theta, same loops"
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", action="append", help="controller file (repeatable)")
    ap.add_argument("--model", help="aircraft model file (default: paper polynomials)")
    ap.add_argument("--rate", type=float, action="append", help="control rate, Hz (repeatable)")
    args = ap.parse_args(argv)
    print("what | ours | baseline | ratio")
    for r in rows(args.controller, args.model, tuple(args.rate or RATES_HZ)):
        print(f"{r['what']} | {r['ours']} | {r['baseline']} | {r['ratio']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
