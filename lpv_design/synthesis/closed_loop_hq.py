"""Frozen linear closed loops of a scheduled pitch-rate controller and their handling qualities.

At a flight condition (Mach, altitude) the LPV aircraft model, the actuator
and the scheduled controller are frozen and connected (the controller sees
``[pitch_rate_cmd, pitch_rate]`` and commands ``elevator_cmd``; the actuator
turns the command into the deflection ``elevator`` of the aircraft model;
``pitch_rate`` = the model's ``q``, no noise). A unit pitch-rate command step
is simulated exactly (zero-order-hold discretisation of the continuous loop,
which is exact for a step) and rated with :mod:`lpv_design.handling`, with the
steady state ``q_ss`` taken as the exact DC gain ``D - C A^-1 B`` of the loop (a slow
closed-loop mode, e.g. from a low-frequency weight pole copied into the controller,
need not have settled within the simulated time).

Closed loop, states ``[x_aircraft, x_actuator, x_controller]``::

    x_a' = A_a x_a + B_a de,            q  = C_a x_a + D_a de
    x_c' = A_c x_c + B_c u,             de = C_c x_c          (strictly proper actuator)
    x_k' = A_k x_k + B_k [r; q],        u  = C_k x_k + D_k [r; q]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from lpv_design.errors import LPVError
from lpv_design.errors import DataError
from lpv_design.handling import assess, step_metrics, true_airspeed_m_s

__all__ = ["frozen_closed_loop", "frozen_loop", "step_response", "GRID_MACH", "GRID_ALT_FT",
           "hq_grid", "hq_points", "condition_key", "FT"]

from lpv_design.units import FT
GRID_MACH = (0.4, 0.5, 0.6, 0.7, 0.8)
GRID_ALT_FT = (5000.0, 10000.0, 15000.0, 20000.0, 25000.0)


def _mats(sys_):
    return tuple(np.atleast_2d(np.asarray(m, float)) for m in (sys_.A, sys_.B, sys_.C, sys_.D))


def frozen_closed_loop(model, actuator, controller, mach, altitude_m):
    """:func:`frozen_loop` at ``{"mach": mach, "altitude": altitude_m}`` (F-16 block names).

    Parameters
    ----------
    model : LFTSystem
        LPV aircraft with input ``elevator`` [rad], output ``q`` [rad/s], scheduling
        blocks ``mach`` and ``altitude`` (physical units).
    actuator, controller : see :func:`frozen_loop`
    mach, altitude_m : float
    """
    return frozen_loop(model, actuator, controller, {"mach": float(mach),
                                                     "altitude": float(altitude_m)})


def frozen_loop(model, actuator, controller, point, control="elevator", measured="q"):
    """``(A, B, C, D)`` from the command ``r`` [rad/s] to ``q`` [rad/s] at a flight condition.

    Parameters
    ----------
    model : LFTSystem
        LPV aircraft with input ``control`` [rad] and output ``measured`` [rad/s].
    actuator : (num, den)
        Strictly proper actuator transfer function (e.g. the weights file's).
    controller : LFTSystem
        Inputs ``[pitch_rate_cmd, pitch_rate]``, output ``elevator_cmd``.
    point : dict
        Scheduling block name -> value (block units); entries a system does not
        schedule on are ignored, a missing one raises.
    control, measured : str

    Returns
    -------
    tuple of ndarray and the frozen controller's A (for its poles).
    """
    import control as ct

    vals = {k: float(v) for k, v in point.items()}
    ac = model.select(outputs=[measured], inputs=[control]).evaluate(
        {k: v for k, v in vals.items() if k in {b.name for b in model.scheduling_blocks}})
    kin = [s.name for s in controller.inputs]
    if kin != ["pitch_rate_cmd", "pitch_rate"] or [s.name for s in controller.outputs] != ["elevator_cmd"]:
        raise LPVError(f"controller must have inputs ['pitch_rate_cmd', 'pitch_rate'] and output "
                       f"['elevator_cmd'], got {kin} -> {[s.name for s in controller.outputs]}")
    K = controller.evaluate({k: v for k, v in vals.items()
                             if k in {b.name for b in controller.scheduling_blocks}})
    act = ct.tf2ss(*actuator)
    Aa, Ba, Ca, Da = _mats(ac)
    Ac, Bc, Cc, Dc = _mats(act)
    if np.abs(Dc).max() > 0:
        raise LPVError(f"actuator must be strictly proper, got D = {Dc.tolist()}")
    Ak, Bk, Ck, Dk = _mats(K)
    na, nc, nk = Aa.shape[0], Ac.shape[0], Ak.shape[0]
    Bk1, Bk2 = Bk[:, :1], Bk[:, 1:2]
    Dk1, Dk2 = Dk[:, :1], Dk[:, 1:2]
    Cq_a, Cq_c = Ca, Da @ Cc              # q = Cq_a x_a + Cq_c x_c
    A = np.zeros((na + nc + nk,) * 2)
    A[:na, :na] = Aa
    A[:na, na:na + nc] = Ba @ Cc
    A[na:na + nc, :na] = Bc @ Dk2 @ Cq_a
    A[na:na + nc, na:na + nc] = Ac + Bc @ Dk2 @ Cq_c
    A[na:na + nc, na + nc:] = Bc @ Ck
    A[na + nc:, :na] = Bk2 @ Cq_a
    A[na + nc:, na:na + nc] = Bk2 @ Cq_c
    A[na + nc:, na + nc:] = Ak
    B = np.vstack([np.zeros((na, 1)), Bc @ Dk1, Bk1])
    C = np.hstack([Cq_a, Cq_c, np.zeros((1, nk))])
    D = np.zeros((1, 1))
    return (A, B, C, D), Ak


def step_response(A, B, C, D, t_end=10.0, dt=0.002):
    """Unit-step response from rest (exact ZOH discretisation), ``t`` [s] and ``y``.

    Returns
    -------
    (t, y) : ndarray (N,), ndarray (N,)
    """
    n = A.shape[0]
    N = int(round(t_end / dt)) + 1
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A
    M[:n, n:] = B
    E = sla.expm(M * dt)
    Ad, Bd = E[:n, :n], E[:n, n:]
    x = np.zeros((n, 1))
    y = np.empty(N)
    for k in range(N):
        y[k] = (C @ x + D).item()
        x = Ad @ x + Bd
    return np.arange(N) * dt, y


def condition_key(name, units):
    """Result key of a scheduling parameter: ``mach`` (dimensionless), ``altitude_m``, ..."""
    u = str(units).strip()
    return name if u in ("", "1", "-") else f"{name}_{u.replace('/', '_')}"


@dataclass(frozen=True)
class HQPoint:
    """One grid point: flight condition, response, assessment (or an error).

    ``point`` is ``{block: value}`` in block units, ``units`` the blocks' units.
    """

    point: dict
    units: dict
    stable: bool
    t: np.ndarray
    q: np.ndarray
    assessment: object
    error: str | None = None

    @property
    def mach(self):
        """Mach of an F-16-style point (``point["mach"]``)."""
        return self.point["mach"]

    @property
    def altitude_m(self):
        """Altitude in metres of an F-16-style point (``point["altitude"]`` in m)."""
        if self.units.get("altitude") != "m":
            raise LPVError(f"altitude_m: the altitude block is in {self.units.get('altitude')!r}")
        return self.point["altitude"]

    def condition(self):
        """``{condition_key: value}`` of the point (unit in the key)."""
        return {condition_key(n, self.units.get(n, "")): float(v) for n, v in self.point.items()}

    def as_dict(self):
        """The ``hq[]`` entry of ``lpv-design analyze`` (docs/cli.md "JSON results")."""
        d = {**self.condition(), "stable": self.stable}
        if self.assessment is not None:
            m = self.assessment.metrics
            d.update(q_ss=m.q_ss, steady_error=1.0 - m.q_ss, t1_s=m.t1, dq2_dq1=m.dq2_dq1,
                     delta_t_s=m.dt, level=self.assessment.level,
                     vt_m_s=self.assessment.vt_fps * FT,
                     level1_margin=self.assessment.level1_margin())
        else:
            d.update(t1_s=None, dq2_dq1=None, delta_t_s=None, level=None, error=self.error)
        return d

    def miss(self):
        """The ``misses[]`` entry of a point that is not Level 1 (None when it is)."""
        if self.assessment is not None and self.assessment.level == 1:
            return None
        return {**self.condition(), "level": None if self.assessment is None else
                self.assessment.level,
                "failed": [] if self.assessment is None else self.assessment.level1_misses(),
                "error": self.error if self.assessment is None else None}


def hq_points(model, actuator, controller, points, airspeed, control="elevator", measured="q",
              t_end=10.0, dt=0.002):
    """Step responses and handling-quality levels of the frozen closed loops at ``points``.

    Parameters
    ----------
    model, actuator, controller, control, measured : see :func:`frozen_loop`
    points : list of dict
        ``{block: value}`` per flight condition (block units).
    airspeed : callable
        ``airspeed(point)`` -> true airspeed [m/s] for the Δt limits.
    t_end, dt : float
        s.

    Returns
    -------
    list of HQPoint
    """
    units = {b.name: b.units for b in model.scheduling_blocks}
    out = []
    for pt in points:
        pt = {k: float(v) for k, v in pt.items()}
        (A, B, C, D), _ = frozen_loop(model, actuator, controller, pt, control, measured)
        ev = np.linalg.eigvals(A)
        stable = bool(ev.real.max() < 0)
        if not stable:
            out.append(HQPoint(pt, units, False, np.zeros(0), np.zeros(0), None,
                               f"unstable closed loop (max Re eig {ev.real.max():.4g})"))
            continue
        t, q = step_response(A, B, C, D, t_end, dt)
        # exact steady state of the stable linear loop (slow modes need not settle in t_end)
        q_ss = float((D - C @ np.linalg.solve(A, B)).item())
        try:
            a = assess(step_metrics(t, q, t_step=0.0, q_ss=q_ss), airspeed(pt) / FT)
            out.append(HQPoint(pt, units, True, t, q, a))
        except DataError as exc:
            out.append(HQPoint(pt, units, True, t, q, None, str(exc)))
    return out


def hq_grid(model, actuator, controller, machs=GRID_MACH, alts_ft=GRID_ALT_FT, t_end=10.0,
            dt=0.002):
    """:func:`hq_points` on a Mach x altitude [ft] grid (F-16 block names, altitude outer).

    Returns
    -------
    list of HQPoint
    """
    pts = [{"mach": float(M), "altitude": float(h_ft) * FT} for h_ft in alts_ft for M in machs]
    return hq_points(model, actuator, controller, pts,
                     lambda p: true_airspeed_m_s(p["mach"], p["altitude"]), t_end=t_end, dt=dt)
