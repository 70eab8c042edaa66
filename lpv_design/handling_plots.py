"""Figures for the pitch-rate handling criteria (computation in :mod:`lpv_design.handling`).

``plot_step_grid``: pitch-rate step responses on a grid of flight conditions with
the Level 1 limits drawn: the max-slope tangent, the ``t1`` limit (vertical
line at ``t_step + 0.12 s``), the window allowed for the tangent's crossing of
the steady state (``t1 + 9/VT ... t1 + 500/VT``, shaded on the ``q_ss`` line)
and the largest dip allowed after the first peak (``q_ss - 0.30 Δq1``).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from lpv_design.handling import Assessment, level_limits

__all__ = ["plot_step_grid", "draw_step"]


def draw_step(ax: Any, t: Any, q: Any, assessment: Assessment, *, t_step: float = 0.0, title: str | None = None):
    """One response with its Level 1 limits on ``ax`` (see module docstring)."""
    t = np.asarray(t, float)
    q = np.asarray(q, float)
    m = assessment.metrics
    lim = level_limits(assessment.vt_fps)
    color = {1: "tab:green", 2: "tab:orange", 3: "tab:red"}[assessment.level]
    ax.plot(t, q, color="tab:blue", lw=1.3)
    # tangent from q0 to q_ss
    tz, ts = t_step + m.t1, t_step + m.t2
    ax.plot([tz, ts], [m.q0, m.q_ss], color="k", lw=0.8, ls="--")
    ax.axhline(m.q_ss, color="0.5", lw=0.6)
    ax.axvline(t_step + lim["t1"][1], color="tab:red", lw=0.8, ls=":")
    ax.fill_between([tz + lim["dt_min"][1], tz + lim["dt_max"][1]], m.q_ss - 0.03 * abs(m.q_ss - m.q0),
                    m.q_ss + 0.03 * abs(m.q_ss - m.q0), color="tab:green", alpha=0.3, lw=0)
    if m.dq1 > 0:
        sgn = 1.0 if m.q_ss >= m.q0 else -1.0
        ax.axhline(m.q_ss - sgn * lim["dq2_dq1"][1] * m.dq1, color="tab:red", lw=0.6, ls=":")
    ax.set_title(title if title is not None else f"Level {assessment.level}", fontsize=7, color=color)
    ax.tick_params(labelsize=6)
    ax.grid(True, alpha=0.3)


def _label(key, value):
    """``mach 0.6`` / ``altitude 4572 m`` / ``h 15000 ft`` from a unit-suffixed condition key."""
    name, _, unit = key.partition("_")
    return f"{name} {value:.6g}" + (f" {unit}" if unit else "")


def plot_step_grid(cases: Sequence[dict], *, path: str | None = None, t_step: float = 0.0,
                   dpi: int = 120):
    """Grid of step responses: columns = the first condition parameter, rows = the second
    (descending); one row for a single parameter.

    Parameters
    ----------
    cases : sequence of dict
        Each with ``condition`` (ordered ``{key: value}``, keys with their unit as
        ``mach``, ``altitude_m``, ``h_ft``; or the F-16 keys ``mach`` and ``altitude_m``
        directly), ``t`` (s), ``q`` (response to a unit pitch-rate command) and
        ``assessment`` (:class:`lpv_design.handling.Assessment`); optional ``patch``.
    path : str, optional
        Save as PNG.
    t_step : float
        Step time, s.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    if not cases:
        raise ValueError("cases is empty: nothing to plot")
    conds = [c.get("condition") or {"mach": c["mach"], "altitude_m": c["altitude_m"]}
             for c in cases]
    keys = list(conds[0])
    cols = sorted({float(d[keys[0]]) for d in conds})
    rows = sorted({float(d[keys[1]]) for d in conds}, reverse=True) if len(keys) > 1 else [None]
    fig, axes = plt.subplots(len(rows), len(cols), figsize=(2.2 * len(cols), 1.9 * len(rows)),
                             squeeze=False, sharex=True)
    used = np.zeros(axes.shape, dtype=bool)
    for c, d in zip(cases, conds):
        i = rows.index(float(d[keys[1]])) if len(keys) > 1 else 0
        j = cols.index(float(d[keys[0]]))
        a = c["assessment"]
        where = ", ".join(_label(k, d[k]) for k in keys[:2])
        patch = f" [{c['patch']}]" if c.get("patch") else ""
        draw_step(axes[i, j], c["t"], c["q"], a, t_step=t_step,
                  title=f"{where}: L{a.level}{patch}")
        used[i, j] = True
    for ax in axes[~used]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("time after the step [s]", fontsize=7)
    for ax in axes[:, 0]:
        ax.set_ylabel("q per unit command [-]", fontsize=7)
    fig.suptitle("Pitch-rate responses to a unit pitch-rate command step, with the Level 1 limits "
                 "(dashed: max-slope tangent; red dotted: t1 max and dip max; green: allowed Δt "
                 "window on q_ss; grey: q_ss)", fontsize=8)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=dpi, bbox_inches="tight")
    return fig
