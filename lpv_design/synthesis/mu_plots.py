"""Figures for μ analysis (computation lives in :mod:`lpv_design.synthesis.mu`).

``plot_mu_iterations``: μ upper (solid) and lower (dashed) bounds versus
frequency for a list of D-K-D iterations (paper 1, Fig. 5).
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["plot_mu_iterations"]


def plot_mu_iterations(results: Sequence[Any] | Mapping[str, Any], *, ax: Any = None, path: str | None = None,
                       title: str = "Structured singular value", show_lower: bool = True, dpi: int = 120):
    """μ bounds versus frequency, one colour per iteration.

    Parameters
    ----------
    results : sequence of MuResult, or mapping label -> MuResult
        Sequences are labelled "iteration 1", "iteration 2", ...
    ax : matplotlib Axes, optional
        Draw into it (else a new figure is created).
    path : str, optional
        Save the figure as PNG there.
    show_lower : bool
        Also draw the lower bounds (dashed).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    if ax is None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    items = list(results.items()) if isinstance(results, Mapping) else [
        (f"iteration {i + 1}", r) for i, r in enumerate(results)]
    if not items:
        raise ValueError("results is empty: nothing to plot")
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
    else:
        fig = ax.figure
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (label, r) in enumerate(items):
        c = colors[i % len(colors)]
        w = np.asarray(r.omega)
        pos = w > 0
        ax.semilogx(w[pos], np.asarray(r.upper)[pos], color=c, lw=1.6,
                    label=f"{label}: upper (peak {r.peak_upper:.3f})")
        if show_lower:
            ax.semilogx(w[pos], np.asarray(r.lower)[pos], color=c, lw=1.0, ls="--",
                        label=f"{label}: lower (peak {r.peak_lower:.3f})")
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("μ")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    if path is not None:
        fig.savefig(path, dpi=dpi, bbox_inches="tight")
    return fig
