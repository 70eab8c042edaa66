"""Figures for the pitch-rate handling criteria (computation in :mod:`lpv_design.handling`).

``plot_step_grid``: pitch-rate step responses on a (Mach, altitude) grid with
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


def plot_step_grid(cases: Sequence[dict], *, path: str | None = None, t_step: float = 0.0, dpi: int = 120):
    """Grid of step responses, rows = altitudes (descending), columns = Mach numbers.

    Parameters
    ----------
    cases : sequence of dict
        Each with ``mach``, ``altitude_m``, ``t`` (s), ``q`` and ``assessment``
        (:class:`lpv_design.handling.Assessment`).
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
    machs = sorted({float(c["mach"]) for c in cases})
    alts = sorted({float(c["altitude_m"]) for c in cases}, reverse=True)
    fig, axes = plt.subplots(len(alts), len(machs), figsize=(2.2 * len(machs), 1.8 * len(alts)),
                             squeeze=False, sharex=True)
    used = np.zeros(axes.shape, dtype=bool)
    for c in cases:
        i, j = alts.index(float(c["altitude_m"])), machs.index(float(c["mach"]))
        a = c["assessment"]
        draw_step(axes[i, j], c["t"], c["q"], a, t_step=t_step,
                  title=f"M {c['mach']:.2f}, h {c['altitude_m']:.0f} m: L{a.level}")
        used[i, j] = True
    for ax in axes[~used]:
        ax.set_visible(False)
    fig.suptitle("Pitch-rate step responses with Level 1 limits (dashed: tangent; red: t1 max, dip max; "
                 "green: allowed Δt window)", fontsize=8)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=dpi, bbox_inches="tight")
    return fig
