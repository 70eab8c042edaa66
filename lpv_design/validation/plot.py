"""Figures for validation results (plotting only; the numbers come from frequency.py)."""

from __future__ import annotations

import numpy as np


def plot_gamma(result, path, title="Uncertainty validation", label=None):
    """Save gamma(omega) with the unit line (paper 2 Figs. V-3, V-4).

    Parameters
    ----------
    result : FrequencyValidation or sequence of them
    path : str or Path
        Image file (format from the suffix).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results = result if isinstance(result, (list, tuple)) else [result]
    labels = label if isinstance(label, (list, tuple)) else [label] * len(results)
    fig, ax = plt.subplots(figsize=(7, 4))
    for res, lab in zip(results, labels):
        line, = ax.semilogx(res.omega, res.gamma, "o-", ms=3,
                            label=(lab or res.method) + f" (max {res.gamma_max:.3g})")
        gap = np.isfinite(res.gamma_upper) & (res.gamma_upper > res.gamma * (1 + 1e-3))
        if gap.any():
            ax.semilogx(res.omega, np.where(np.isfinite(res.gamma_upper), res.gamma_upper, np.nan),
                        "--", color=line.get_color(), lw=1, label="witness (upper bound)")
    ax.axhline(1.0, color="k", lw=1.2, label="invalidation level 1")
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel(r"$\gamma(\omega)$")
    return _finish(plt, fig, ax, title, path)


def plot_weights(minimal, weight, path, title="Weight estimation"):
    """Save the per-frequency minimal W_Delta and the fitted over-bound (paper 2 Fig. V-5)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.loglog(minimal.omega, np.maximum(minimal.w_delta, 1e-12), "o", ms=3,
              label="required |W_Delta| (max over runs)")
    om = np.geomspace(minimal.omega.min() / 2, minimal.omega.max() * 2, 400)
    ax.loglog(om, weight.magnitude(om), "-", label=f"fitted order {weight.order} (over-bound)")
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("|W_Delta|")
    return _finish(plt, fig, ax, title, path)


def _finish(plt, fig, ax, title, path):
    """Title, grid, legend; save the figure to ``path`` and close it."""
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
