"""Figures of the HL-20 LFT/LPV modelling (like paper 2, Figs IV-3 to IV-7); plotting only.

All numbers come from :mod:`lpv_design.problems.hl20_longitudinal`; this
module only draws them (matplotlib, Agg backend, PNG files)::

    python -m lpv_design.problems.hl20_figures OUT_DIR

writes ``hl20_trim.png`` (IV-3), ``hl20_closure_poles.png`` (IV-4),
``hl20_fit_poles.png`` (IV-5), ``hl20_modes_vs_mach.png`` (IV-6) and
``hl20_freq_response.png`` (IV-7) into ``OUT_DIR``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from lpv_design.models.hl20 import INPUT_UNITS, OUTPUT_UNITS, OUTPUTS
from lpv_design.problems import hl20_longitudinal as P

#: Mach numbers of the pole comparisons (grid points for IV-4, off-grid for IV-5)
CLOSURE_MACHS = (0.35, 0.55)
FIT_MACHS = (0.325, 0.525)
FREQ_MACHS = (0.325, 0.45, 0.575)
_STYLE = {"LTI": dict(marker="x", color="k", ls="none", ms=8),
          "LPV-2": dict(marker="o", mfc="none", color="tab:blue", ls="none", ms=8),
          "LPV-3": dict(marker="+", color="tab:red", ls="none", ms=10)}
_LINE = {"LTI": dict(color="k", lw=2.0), "LPV-2": dict(color="tab:blue", ls="--"),
         "LPV-3": dict(color="tab:red", ls=":")}


#: report caption of each figure: what is plotted, with units
CAPTIONS = {
    "hl20_trim": "Trim along the subsonic approach trajectory (nominal): elevator trim [deg], "
                 "angle of attack α [deg], flight-path angle γ [deg] and altitude [km] versus "
                 "Mach (paper Fig. IV-3)",
    "hl20_closure_poles": "Poles in the complex plane [1/s] of the LFT closed at Δ = ±40 % versus "
                          "the direct linearisation at the same point and re-trimmed, Mach 0.35 "
                          "and 0.55 (paper Fig. IV-4)",
    "hl20_fit_poles": "Poles [1/s] of the direct linearisation versus the 2nd- and 3rd-order "
                      "LFT-LPV fits at off-grid Mach 0.325 and 0.525, Δ = ±20 % (paper Fig. "
                      "IV-5)",
    "hl20_modes_vs_mach": "Natural frequency ωn [rad/s], damping ζ [-] and real part of each "
                          "pole [1/s] versus Mach, Δ = 0: direct linearisation and the LFT-LPV "
                          "fits (paper Fig. IV-6)",
    "hl20_freq_response": "Gain |y / δe| from the elevator [rad] to q [(rad/s)/rad], n_z [g/rad] "
                          "and α [rad/rad] versus frequency [rad/s] at Mach 0.325, 0.45 and "
                          "0.575, Δ = 0: direct linearisation and the LFT-LPV fits (paper Fig. "
                          "IV-7)",
}


def _gain_units(output):
    """Units of |output / delta_ele|, e.g. ``(rad/s)/rad``."""
    u, uin = OUTPUT_UNITS[OUTPUTS.index(output)], INPUT_UNITS[0]
    return f"({u})/{uin}" if "/" in u else f"{u}/{uin}"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def compute_all(models=None):
    """All data behind the figures.

    Parameters
    ----------
    models : dict label -> HL20LPVModel, optional
        Default: the 2nd- and 3rd-order fits on :data:`~lpv_design.problems.hl20_longitudinal.MACH_GRID`.

    Returns
    -------
    dict with keys ``trims``, ``closure``, ``fit_poles``, ``modes``, ``freq``.
    """
    if models is None:
        fam = P.build_family()
        models = {"LPV-2": P.fit_lpv(2, family=fam), "LPV-3": P.fit_lpv(3, family=fam)}
    lfts = {k: m.lft for k, m in models.items()}
    dense = np.round(np.linspace(P.MACH_GRID[0], P.MACH_GRID[-1], 25), 6)
    closure = {}
    for m in CLOSURE_MACHS:
        rows = P.closure_check(m, values=(-0.4, 0.4))
        for r, v in zip(rows, (-0.4, 0.4)):
            retrim = P.direct_model(m, P.uniform_delta(v), retrim=True)[0]
            r = dict(r, eig_retrimmed=np.linalg.eigvals(retrim))
            closure[(m, v)] = r
    fit_poles = {}
    for m in FIT_MACHS:
        for v in (-0.2, 0.2):
            d = P.uniform_delta(v)
            entry = {"LTI": np.linalg.eigvals(P.direct_model(m, d)[0])}
            for k, lf in lfts.items():
                entry[k] = np.linalg.eigvals(P.evaluate_lpv(lf, m, d)[0])
            fit_poles[(m, v)] = entry
    return {"trims": [P.trim(m) for m in dense], "closure": closure, "fit_poles": fit_poles,
            "modes": P.modal_table(dense, lfts), "freq": P.frequency_responses(FREQ_MACHS, lfts),
            "grid": P.MACH_GRID}


def _fig_trim(plt, data, path):
    trims = data["trims"]
    M = [t.mach for t in trims]
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.5))
    ax[0].plot(M, [np.rad2deg(t.u[0]) for t in trims], "k-")
    ax[0].set_ylabel("elevator trim [deg]")
    ax[1].plot(M, [np.rad2deg(t.x[1]) for t in trims], "k-")
    ax[1].set_ylabel("alpha [deg]")
    ax[2].plot(M, [np.rad2deg(t.x[3]) for t in trims], "k-", label="gamma [deg]")
    ax2 = ax[2].twinx()
    ax2.plot(M, [t.altitude / 1000 for t in trims], "b--", label="h [km]")
    ax[2].set_ylabel("gamma [deg]")
    ax2.set_ylabel("altitude [km]", color="b")
    for a in ax:
        a.set_xlabel("Mach")
        a.grid(True, alpha=0.3)
    fig.suptitle("HL-20 trim along the subsonic approach trajectory (nominal)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig_closure(plt, data, path):
    fig, axes = plt.subplots(len(CLOSURE_MACHS), 2, figsize=(11, 8))
    for i, m in enumerate(CLOSURE_MACHS):
        for j, v in enumerate((-0.4, 0.4)):
            r = data["closure"][(m, v)]
            a = axes[i, j]
            for ev, sty, lab in ((r["eig_nominal"], dict(marker="x", color="k"), "LTI_NOM (Delta = 0)"),
                                 (r["eig_closed"], dict(marker="o", mfc="none", color="tab:blue", ms=10),
                                  "LTI_NOM(Delta): LFT closed"),
                                 (r["eig_direct"], dict(marker="+", color="tab:red", ms=12),
                                  "LTI_Delta: direct, same point"),
                                 (r["eig_retrimmed"], dict(marker="^", mfc="none", color="tab:green"),
                                  "LTI_Delta re-trimmed")):
                a.plot(ev.real, ev.imag, ls="none", label=lab, **sty)
            a.set_title(f"Mach {m}, Delta = {v:+.0%}  (max rel. err {r['max_rel_error']:.1e})", fontsize=9)
            a.set_xlabel("Re [1/s]")
            a.set_ylabel("Im [rad/s]")
            a.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Poles: LFT-LTI closed at Delta vs direct linearisation (paper Fig. IV-4)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig_fit_poles(plt, data, path):
    fig, axes = plt.subplots(len(FIT_MACHS), 2, figsize=(11, 8))
    for i, m in enumerate(FIT_MACHS):
        for j, v in enumerate((-0.2, 0.2)):
            a = axes[i, j]
            for lab, ev in data["fit_poles"][(m, v)].items():
                a.plot(ev.real, ev.imag, label=lab, **_STYLE.get(lab, {}))
            a.set_title(f"Mach {m} (off grid), Delta = {v:+.0%}", fontsize=9)
            a.set_xlabel("Re [1/s]")
            a.set_ylabel("Im [rad/s]")
            a.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Poles: direct LTI vs LFT-LPV 2nd / 3rd order fits (paper Fig. IV-5)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig_modes(plt, data, path):
    modes = data["modes"]
    M = modes["mach"]
    labels = [k for k in modes if k != "mach"]
    n = modes["LTI"]["poles"].shape[1]
    fig, axes = plt.subplots(n, 3, figsize=(12, 2.2 * n), sharex=True)
    for k in range(n):
        for lab in labels:
            d = modes[lab]
            axes[k, 0].plot(M, d["wn"][:, k], label=lab, **_LINE.get(lab, {}))
            axes[k, 1].plot(M, d["zeta"][:, k], **_LINE.get(lab, {}))
            axes[k, 2].plot(M, d["poles"][:, k].real, **_LINE.get(lab, {}))
        axes[k, 0].set_ylabel(f"eig {k + 1}: wn [rad/s]", fontsize=8)
        axes[k, 1].set_ylabel("damping", fontsize=8)
        axes[k, 2].set_ylabel("Re(pole) [1/s]", fontsize=8)
        for a in axes[k]:
            a.grid(True, alpha=0.3)
            for g in data["grid"]:
                a.axvline(g, color="0.85", lw=0.8, zorder=0)
    for a in axes[-1]:
        a.set_xlabel("Mach")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Natural frequency, damping and pole vs Mach, Delta = 0 (paper Fig. IV-6); "
                 "grey lines: fit grid", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _fig_freq(plt, data, path):
    fr = data["freq"]
    w, outs = fr["omega"], fr["outputs"]
    fig, axes = plt.subplots(len(FREQ_MACHS), len(outs), figsize=(12, 3 * len(FREQ_MACHS)), sharex=True)
    for i, m in enumerate(FREQ_MACHS):
        for j, o in enumerate(outs):
            a = axes[i, j]
            for lab, mag in fr[float(m)].items():
                a.loglog(w, mag[j], label=lab, **_LINE.get(lab, {}))
            a.set_title(f"Mach {m}: |{o} / delta_ele|", fontsize=9)
            a.set_ylabel(f"|{o} / delta_ele| [{_gain_units(o)}]", fontsize=8)
            a.grid(True, which="both", alpha=0.3)
    for a in axes[-1]:
        a.set_xlabel("frequency [rad/s]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Frequency responses: direct LTI vs LFT-LPV fits, Delta = 0 (paper Fig. IV-7)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_figures(out_dir, data=None):
    """Compute (unless ``data`` is given, see :func:`compute_all`) and write the PNG figures.

    Returns
    -------
    dict figure name -> Path
    """
    plt = _pyplot()
    data = compute_all() if data is None else data
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, fun in (("hl20_trim", _fig_trim), ("hl20_closure_poles", _fig_closure),
                      ("hl20_fit_poles", _fig_fit_poles), ("hl20_modes_vs_mach", _fig_modes),
                      ("hl20_freq_response", _fig_freq)):
        p = out / f"{name}.png"
        fun(plt, data, p)
        paths[name] = p
    return paths


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print("usage: python -m lpv_design.problems.hl20_figures OUT_DIR", file=sys.stderr)
        sys.exit(2)
    for k, v in write_figures(sys.argv[1]).items():
        print(f"{k}: {v}")
