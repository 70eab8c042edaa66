"""Frozen sampled-data closed loops of a controller runtime and their handling qualities.

At a flight condition the LPV aircraft model and the actuator are frozen
(continuous time) and the runtime's *discrete* controller at that theta
(:meth:`lpv_ros.runtime.ControllerRuntime.discretised`) closes the loop the
way the nodes and :func:`sim_nodes.offline.simulate_closed_loop` do: at
``t_k`` the controller reads ``q(t_k)`` and the command, and the actuator
input holds its output over ``[t_k, t_k+1)``. The plant is advanced by its
exact zero-order hold and ``q`` is also evaluated at ``substeps`` points
inside every sample (exact, for the max-slope tangent of
:mod:`lpv_design.handling`). No limits, no trim: the linear loop of a unit
pitch-rate command step from rest, rated with
:func:`lpv_design.handling.handling_qualities` (``q_ss`` = the discrete
loop's exact DC gain).

Used to measure what the fast path changes against the exact zero-order
hold (:func:`compare_discretisations`; bench/fast_path.py, tests).
"""

from __future__ import annotations

import numpy as np

from lpv_design.discretize import zoh
from lpv_design.errors import DataError, LPVError
from lpv_design.handling import handling_qualities
from lpv_design.lft import from_statespace, series

__all__ = ["sampled_step", "compare_discretisations", "envelope_grid"]


def _plant(model, actuator, mach, altitude_m):
    """``(A, B, C)`` of actuator + aircraft from the elevator command to ``q`` (D = 0)."""
    import control

    act = from_statespace(control.tf2ss(*actuator), inputs=["elevator_cmd"],
                          outputs=["elevator"])
    air = model.select(outputs=["q"], inputs=["elevator"])
    names = {b.name for b in air.scheduling_blocks}
    frozen = series(act, air).evaluate({k: v for k, v in (("mach", mach),
                                                          ("altitude", altitude_m))
                                        if k in names})
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in
                  (frozen.A, frozen.B, frozen.C, frozen.D))
    if np.abs(D).max() > 0:
        raise LPVError(f"plant from elevator_cmd to q must be strictly proper, D = {D.tolist()}")
    return A, B[:, 0], C[0]


def sampled_step(model, actuator, runtime, mach, altitude_m, t_end=6.0, substeps=20):
    """Unit pitch-rate command step of the frozen sampled-data loop.

    Parameters
    ----------
    model : LFTSystem
        LPV aircraft, input ``elevator`` [rad], output ``q`` [rad/s].
    actuator : (num, den)
        Strictly proper actuator transfer function.
    runtime : lpv_ros.runtime.ControllerRuntime
        Its discretisation at the (clamped) theta of the condition is used.
    mach, altitude_m : float
    t_end : float
        Record length, s.
    substeps : int
        Points per sample at which ``q`` is evaluated.

    Returns
    -------
    t : ndarray
        s.
    q : ndarray
        rad/s.
    q_ss : float
        Exact steady state of the discrete loop.

    Raises
    ------
    LPVError
        The sampled-data loop is unstable (spectral radius named).
    """
    theta, _, _ = runtime.schedule({"mach": mach, "altitude": altitude_m})
    (Phi, Gam, Ck, Dk), _ = runtime.discretised(theta)
    Ap, Bp, Cp = _plant(model, actuator, mach, altitude_m)
    dt = runtime.dt
    Pd, Gd = zoh(Ap, Bp[:, None], dt)
    npl, nk = Ap.shape[0], Phi.shape[0]
    # closed loop z = [x_plant; x_ctrl], command r = 1: de = K z + D_r
    K = np.concatenate([Dk[0, 1] * Cp, Ck[0]])
    Acl = np.block([[Pd + Gd @ K[None, :npl], Gd @ K[None, npl:]],
                    [Gam[:, 1:2] @ Cp[None, :], Phi]])
    Bcl = np.concatenate([Gd[:, 0] * Dk[0, 0], Gam[:, 0]])
    rho = float(np.max(np.abs(np.linalg.eigvals(Acl))))
    if not rho < 1.0:
        raise LPVError(f"sampled-data loop unstable at Mach {mach:.3f} / {altitude_m:.0f} m "
                       f"(spectral radius {rho:.6f})")
    q_ss = float(Cp @ np.linalg.solve(np.eye(npl + nk) - Acl, Bcl)[:npl])
    # q inside a sample: Cp (e^{A s} x_k + int_0^s e^{A r} dr B de_k), s = j dt / substeps
    sub = [zoh(Ap, Bp[:, None], j * dt / substeps) for j in range(substeps)]
    Hx = np.array([Cp @ P for P, _ in sub])
    Hd = np.array([float(Cp @ G[:, 0]) for _, G in sub])
    N = int(round(t_end / dt))
    z = np.zeros(npl + nk)
    q = np.empty((N, substeps))
    for k in range(N):
        de = float(K @ z) + Dk[0, 0]
        q[k] = Hx @ z[:npl] + Hd * de
        z = Acl @ z + Bcl
    t = np.arange(N * substeps) * (dt / substeps)
    return t, q.ravel(), q_ss


def envelope_grid(ctrl, points=5):
    """``(mach, altitude_m)`` pairs on a ``points x points`` grid of a controller's envelope."""
    env = ctrl.envelope
    lo_m, hi_m = env.get("mach", (0.6, 0.6))
    lo_h, hi_h = env.get("altitude", (4572.0, 4572.0))
    return [(m, h) for h in np.linspace(lo_h, hi_h, points)
            for m in np.linspace(lo_m, hi_m, points)]


def compare_discretisations(model, actuator, fast, exact, conditions, **kwargs):
    """Handling qualities of two runtimes of one controller on the same frozen loops.

    Parameters
    ----------
    model, actuator
        As for :func:`sampled_step`.
    fast, exact : ControllerRuntime
        The runtimes to compare (e.g. ``discretisation="auto"`` and ``"exact"``).
    conditions : iterable of (mach, altitude_m)
    **kwargs
        Passed to :func:`sampled_step`.

    Returns
    -------
    list of dict
        Per condition: ``mach, altitude_m``, ``t1``/``dt`` of both (``*_exact``,
        ``*_fast``, s) and their relative differences ``t1_rel``, ``dt_rel``
        (fast / exact - 1); ``error`` instead when a loop is unstable or the
        response cannot be rated.
    """
    rows = []
    for mach, alt in conditions:
        row = {"mach": float(mach), "altitude_m": float(alt)}
        try:
            m = {}
            for name, rt in (("exact", exact), ("fast", fast)):
                t, q, q_ss = sampled_step(model, actuator, rt, mach, alt, **kwargs)
                m[name] = handling_qualities(t, q, mach, alt, t_step=0.0, q_ss=q_ss).metrics
        except (LPVError, DataError) as exc:
            row["error"] = str(exc)
            rows.append(row)
            continue
        for key in ("t1", "dt"):
            row[f"{key}_exact"] = getattr(m["exact"], key)
            row[f"{key}_fast"] = getattr(m["fast"], key)
            row[f"{key}_rel"] = row[f"{key}_fast"] / row[f"{key}_exact"] - 1.0
        rows.append(row)
    return rows
