"""Benchmark: nonlinear F-16 simulation speed (10 s of flight at 100 Hz, RK4, actuator).

Rows (measured in this run):

* CPU time of ``lpv_design.models.f16_sim.simulate`` for 10 s at 100 Hz vs the
  10 s of real time it represents (ratio = real-time factor);
* the same flight integrated by ``scipy.integrate.solve_ivp`` (RK45, max step
  0.01 s, rtol 1e-6) on the SI derivative function, elevator held at the step
  value (ratio = scipy time / ours);
* one longitudinal derivative evaluation: book-unit scalar path vs the SI
  numpy wrapper.
"""

from __future__ import annotations

import math
import time

from scipy.integrate import solve_ivp

from lpv_design.units import FT
from lpv_design.models.f16 import F16Model
from lpv_design.models.f16_sim import simulate
from lpv_design.models.f16_trim import trim_level


def rows():
    m = F16Model(0.30)
    tp = trim_level(m, mach=0.6, altitude_m=4572.0)
    de = tp.elevator_rad + math.radians(-1.0)
    res = simulate(m, tp.x, tp.throttle, lambda t: de if t >= 1.0 else tp.elevator_rad, 10.0)
    ours = res.cpu_time
    out = [{"what": "F-16 10 s @ 100 Hz RK4+actuator, CPU s vs real time", "ours": ours,
            "baseline": 10.0, "ratio": 10.0 / ours}]
    c0 = time.process_time()
    sol = solve_ivp(lambda t, x: m.derivatives(x, (tp.throttle, de)), (0.0, 10.0), tp.x,
                    method="RK45", max_step=0.01, rtol=1e-6)
    base = time.process_time() - c0
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    out.append({"what": "same flight, scipy solve_ivp RK45 (max_step 0.01) CPU s",
                "ours": ours, "baseline": base, "ratio": base / ours})
    n = 20000
    x = tp.x
    args = (x[0] / FT, x[1], x[2], x[3], x[4] / FT, x[6], tp.throttle,
            math.degrees(tp.elevator_rad))
    c0 = time.process_time()
    for _ in range(n):
        m.derivatives_book(*args)
    t_book = (time.process_time() - c0) / n
    c0 = time.process_time()
    for _ in range(n):
        m.derivatives(x, tp.u)
    t_si = (time.process_time() - c0) / n
    out.append({"what": "one longitudinal derivative, us (scalar book path vs SI numpy wrapper)",
                "ours": t_book * 1e6, "baseline": t_si * 1e6, "ratio": t_si / t_book})
    return out


if __name__ == "__main__":
    print("what | ours | baseline | ratio")
    for r in rows():
        print(f"{r['what']} | {r['ours']:.4g} | {r['baseline']:.4g} | {r['ratio']:.3g}")
