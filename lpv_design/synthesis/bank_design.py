"""Design and analysis of controller banks (switched LPV over envelope patches).

* :func:`patch_boxes`: an ``n_mach x n_alt`` split of a model's scheduling ranges
  into overlapping boxes (physical units).
* :func:`design_patch`: D-K-D (:func:`lpv_design.synthesis.dkd.dkd`) on the weighted
  plant of the model re-normalised to one box
  (:func:`lpv_design.synthesis.dkd_io.box_envelope`), then balanced residualisation
  to ``order`` states and μ of the reduced controller on the same frozen grid.
* :func:`design_bank`: every patch in turn, writing ``DIR/<patch>.yaml`` and
  ``DIR/bank.yaml`` (``lpv-bank/1``, :mod:`lpv_design.bank`).
* :func:`bank_grid_analysis`: frozen closed loops on a (Mach, altitude) grid, each
  point with the patch the switching rule selects there (no active patch), HQ and μ.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from lpv_design.errors import LPVError, SynthesisError

__all__ = ["patch_boxes", "parse_patches", "PatchDesign", "design_patch", "design_bank",
           "bank_grid_analysis"]


def parse_patches(text):
    """``"2x2"`` -> ``(2, 2)`` (Mach splits x altitude splits); LPVError otherwise."""
    parts = str(text).lower().split("x")
    try:
        nm, nh = (int(p) for p in parts)
    except ValueError:
        raise LPVError(f"--patches: expected NxM (Mach x altitude splits, e.g. 2x2), got "
                       f"{text!r}") from None
    if not (1 <= nm <= 6 and 1 <= nh <= 6):
        raise LPVError(f"--patches: each count must be in 1..6, got {text!r}")
    return nm, nh


def patch_boxes(model, n_mach, n_alt, overlap=0.1):
    """Overlapping boxes covering the model's (mach, altitude) ranges.

    In the model's normalised coordinates each axis ``[-1, 1]`` is cut into ``n``
    equal cells (centres ``-1 + (2k+1)/n``, half width ``1/n``); each patch
    extends ``overlap`` beyond its cell on both sides, clipped to ``[-1, 1]``
    (2 splits, overlap 0.1: ``[-1, 0.1]`` and ``[-0.1, 1]``). Neighbouring patches
    overlap by ``2 * overlap`` (normalised), the hysteresis band of the switching.

    Parameters
    ----------
    model : LFTSystem
        With scheduling blocks ``mach`` and ``altitude``.
    n_mach, n_alt : int
    overlap : float
        Normalised, ``0 <= overlap < 1/n``.

    Returns
    -------
    dict
        Patch name ``m{i}_h{j}`` -> ``{"mach": (lo, hi), "altitude": (lo, hi)}`` physical.
    """
    if not 0 <= overlap < 1.0 / max(n_mach, n_alt):
        raise LPVError(f"--overlap must be in [0, 1/n) = [0, {1.0 / max(n_mach, n_alt):.3g}) "
                       f"for {n_mach}x{n_alt} patches, got {overlap!r}")
    names = [b.name for b in model.scheduling_blocks]
    if sorted(names) != ["altitude", "mach"]:
        raise LPVError(f"patch_boxes needs scheduling blocks mach and altitude, got {names}")

    def axis(block, n, k):
        lo = max(-1.0, -1.0 + 2.0 * k / n - overlap)
        hi = min(1.0, -1.0 + 2.0 * (k + 1) / n + overlap)
        return (float(block.physical(lo)), float(block.physical(hi)))

    bm, bh = model.block("mach"), model.block("altitude")
    out = {}
    for i in range(n_mach):
        for j in range(n_alt):
            out[f"m{i}_h{j}"] = {"mach": axis(bm, n_mach, i), "altitude": axis(bh, n_alt, j)}
    return out


@dataclass(frozen=True, eq=False)
class PatchDesign:
    """One designed patch.

    Attributes
    ----------
    name : str
    box : dict
        Block name -> (lo, hi), physical.
    controller : LFTSystem
        The reduced controller (``order`` states).
    full_controller : LFTSystem
        The D-K-D controller before reduction.
    mu_history : list of float
        D-K-D μ peak per iteration (frozen 3x3 grid of the patch box).
    mu_full : float
        μ peak of the best D-K-D controller.
    mu_reduced : float
        μ peak of the reduced controller on the same grid (inf if a frozen loop is unstable).
    gamma : float
        LPV γ of the best iteration (certificate of the full-order controller on the
        scaled plant; none for the reduced one).
    order, order_full : int
    reduction : dict
        ``method``, ``hsv``, ``error_bound``, ``n_unstable_kept``.
    dkd_summary : dict
    times_s : dict
        ``dkd``, ``reduce`` (incl. μ), ``total``.
    """

    name: str
    box: dict
    controller: object
    full_controller: object
    mu_history: list
    mu_full: float
    mu_reduced: float
    gamma: float
    order: int
    order_full: int
    reduction: dict
    dkd_summary: dict
    times_s: dict = field(default_factory=dict)

    def as_dict(self):
        return {"name": self.name, "box": {k: list(v) for k, v in self.box.items()},
                "mu_history": list(self.mu_history), "mu_full": self.mu_full,
                "mu_reduced": self.mu_reduced, "gamma": self.gamma, "order": self.order,
                "order_full": self.order_full, "stop_reason": self.dkd_summary["stop_reason"],
                "error_bound": self.reduction.get("error_bound"), "times_s": dict(self.times_s)}


def design_patch(name, model, weights, box, iterations=3, order=7, n_grid=3, omegas=None,
                 method="best", progress=None):
    """D-K-D and reduction of one patch controller.

    Parameters
    ----------
    name : str
    model : LFTSystem
        LPV aircraft model over the full envelope (input elevator, output q).
    weights : lpv_design.problems.f16_design.Weights
    box : dict
        ``{"mach": (lo, hi), "altitude": (lo, hi)}``, physical (Mach, m).
    iterations : int
        Maximum D-K-D iterations.
    order : int
        States of the reduced controller (no reduction if the D-K-D controller has
        at most ``order`` states).
    n_grid : int
        Frozen points per parameter for μ.
    omegas : array_like, optional
        rad/s (default :func:`lpv_design.synthesis.dkd.default_omegas`).
    method : {"best", "residualize", "truncate"}
        Balanced residualisation or truncation; ``best``: both, the one with the lower
        μ peak is kept (both μ values are recorded in ``reduction["mu_by_method"]``).
    progress : callable(str), optional

    Returns
    -------
    PatchDesign

    Raises
    ------
    SynthesisError
        D-K-D failure, or a frozen closed loop with the reduced controller unstable
        (names the patch and the order).
    """
    from lpv_design.problems.f16_design import design_plant
    from lpv_design.synthesis.controller_reduction import reduce_controller
    from lpv_design.synthesis.dkd import default_omegas, dkd, mu_on_grid
    from lpv_design.synthesis.dkd_io import box_envelope

    w = default_omegas() if omegas is None else np.asarray(omegas, float)
    t0 = time.perf_counter()
    plant = design_plant(box_envelope(model, box), weights)
    res = dkd(plant, iterations=iterations, omegas=w, n_grid=n_grid, progress=progress)
    t1 = time.perf_counter()
    K = res.controller
    best = res.best_iteration
    if K.nstates > order:
        methods = ("residualize", "truncate") if method == "best" else (method,)
        tried = {}
        for m in methods:
            rep = reduce_controller(K, order, m)
            g = mu_on_grid(plant, rep.controller, w, n_grid=n_grid)
            tried[m] = (rep, g)
        stable = {m: t for m, t in tried.items() if t[1].all_stable}
        if not stable:
            m, (rep, g) = next(iter(tried.items()))
            bad = [dict(zip(g.names, map(float, p))) for p, s in zip(g.points, g.stable) if not s]
            raise SynthesisError(f"patch {name!r}: the {order}-state reduced controller "
                                 f"({'/'.join(methods)}) destabilises frozen closed loops, e.g. "
                                 f"at normalised {bad} (full order {K.nstates}, μ "
                                 f"{best.mu_upper:.4g}); try a larger --order")
        m = min(stable, key=lambda k: stable[k][1].peak_upper)
        rep, g = stable[m]
        Kr = rep.controller
        red = {"method": m, "hsv": rep.hsv.tolist(), "error_bound": rep.error_bound,
               "n_unstable_kept": rep.n_unstable,
               "mu_by_method": {k: (t[1].peak_upper if t[1].all_stable else None)
                                for k, t in tried.items()}}
        mu_r = g.peak_upper
    else:
        Kr = K
        red = {"method": "none", "hsv": [], "error_bound": 0.0, "n_unstable_kept": 0}
        mu_r = best.mu_upper
    t2 = time.perf_counter()
    summ = res.summary()
    return PatchDesign(name=name, box={k: (float(v[0]), float(v[1])) for k, v in box.items()},
                       controller=Kr, full_controller=K, mu_history=summ["mu_history"],
                       mu_full=float(best.mu_upper), mu_reduced=float(mu_r),
                       gamma=float(best.gamma), order=Kr.nstates, order_full=K.nstates,
                       reduction=red, dkd_summary=summ,
                       times_s={"dkd": t1 - t0, "reduce": t2 - t1, "total": t2 - t0})


def design_bank(model, weights, out_dir, n_mach=2, n_alt=2, overlap=0.1, iterations=3, order=7,
                n_grid=3, omegas=None, method="best", trim=None, source=None, progress=None,
                created_by=""):
    """Design every patch (one after the other) and write the bank.

    Writes ``out_dir/<patch>.yaml`` (reduced controller, trim schedule from
    ``trim`` via :func:`lpv_design.synthesis.dkd_io.controller_trim`),
    ``out_dir/<patch>.full.yaml`` (the D-K-D controller) and ``out_dir/bank.yaml``.

    Returns
    -------
    (list of PatchDesign, Path of bank.yaml)
    """
    from pathlib import Path

    from lpv_design.bank import write_bank
    from lpv_design.io import write_lft
    from lpv_design.synthesis.dkd_io import controller_trim

    say = progress or (lambda m: None)
    out = Path(out_dir)
    boxes = patch_boxes(model, n_mach, n_alt, overlap)
    designs, entries = [], []
    for k, (name, box) in enumerate(boxes.items()):
        say(f"patch {k + 1}/{len(boxes)} {name}: mach {box['mach'][0]:.4g}..{box['mach'][1]:.4g}, "
            f"altitude {box['altitude'][0]:.1f}..{box['altitude'][1]:.1f} m")
        d = design_patch(name, model, weights, box, iterations=iterations, order=order,
                         n_grid=n_grid, omegas=omegas, method=method,
                         progress=lambda m, name=name: say(f"{name}: {m}"))
        say(f"{name}: μ history {[round(m, 4) for m in d.mu_history]}, reduced "
            f"({d.order_full} -> {d.order} states) μ {d.mu_reduced:.4g}, "
            f"{d.times_s['total']:.0f} s")
        meta = {"created_by": created_by, **(source or {}), "method": "D-K-D (SPEC.md section 3) "
                "per bank patch, then balanced " + d.reduction["method"],
                "patch": name, "box": {k2: list(v) for k2, v in d.box.items()},
                "gamma": d.gamma, "mu_peak": d.mu_reduced, "mu_peak_full_order": d.mu_full,
                "mu_history": d.mu_history, "gamma_history": d.dkd_summary["gamma_history"],
                "stop_reason": d.dkd_summary["stop_reason"], "reduction": d.reduction,
                "order_full": d.order_full}
        write_lft(out / f"{name}.full.yaml", d.full_controller, kind="controller",
                  name=f"{name}_dkd", trim=controller_trim(trim, d.full_controller),
                  meta={**meta, "mu_peak": d.mu_full})
        write_lft(out / f"{name}.yaml", d.controller, kind="controller", name=name,
                  trim=controller_trim(trim, d.controller), meta=meta)
        designs.append(d)
        entries.append((name, out / f"{name}.yaml"))
    bank_meta = {"created_by": created_by, **(source or {}),
                 "patches_split": [n_mach, n_alt], "overlap": overlap, "iterations": iterations,
                 "order": order, "mu_grid_points_per_parameter": n_grid,
                 "mu_peak": max(d.mu_reduced for d in designs),
                 "patches": {d.name: {"mu_history": d.mu_history, "mu_reduced": d.mu_reduced,
                                      "gamma": d.gamma, "order": d.order} for d in designs}}
    path = write_bank(out / "bank.yaml", entries,
                      description=f"{n_mach}x{n_alt} patches, overlap {overlap}", meta=bank_meta)
    return designs, path


def bank_grid_analysis(bank, model, weights, machs, alts_ft, t_end=10.0, dt=0.002, mu=True,
                       omegas=None):
    """Frozen closed loops with the selected patch at every grid point: HQ and μ.

    Parameters
    ----------
    bank : lpv_design.bank.ControllerBank
    model : LFTSystem
        Full-envelope LPV aircraft model (physical scheduling).
    weights : Weights
        Actuator (HQ) and μ weights.
    machs, alts_ft : sequence of float
        Grid (Mach, ft), every point rated with ``bank.select(point)`` (no active patch).
    mu : bool
        Also the robust-performance μ per point (plant re-normalised to the patch box).

    Returns
    -------
    dict
        ``points``: list of ``(HQPoint, patch index)`` in the order of
        :func:`lpv_design.synthesis.closed_loop_hq.hq_grid` (altitude outer);
        ``mu``: per patch ``{"points": [...phys], "peaks": [...], "peak", "peak_at"}``
        (empty without ``mu``).
    """
    from lpv_design.problems.f16_design import design_plant
    from lpv_design.synthesis.closed_loop_hq import FT, hq_grid
    from lpv_design.synthesis.dkd import default_omegas, mu_on_grid
    from lpv_design.synthesis.dkd_io import match_envelope

    points = []
    assign = {}
    for h_ft in alts_ft:
        for M in machs:
            phys = {"mach": float(M), "altitude": float(h_ft) * FT}
            i = bank.select(phys)
            p = bank.patches[i]
            if not bank.contains(i, phys):
                raise LPVError(f"grid point M {M}, h {h_ft} ft is outside every patch of "
                               f"{bank.source} (envelope {bank.envelope})")
            (hq,) = hq_grid(model, weights.actuator, p.lft, machs=(M,), alts_ft=(h_ft,),
                            t_end=t_end, dt=dt)
            points.append((hq, i))
            assign.setdefault(i, []).append(phys)
    mus = {}
    if mu:
        w = default_omegas() if omegas is None else np.asarray(omegas, float)
        for i, phys_list in sorted(assign.items()):
            p = bank.patches[i]
            plant = design_plant(match_envelope(model, p.lft), weights)
            blk = {b.name: b for b in plant.scheduling_blocks}
            names = [b.name for b in plant.scheduling_blocks]
            pts = np.array([[float(blk[n].normalize(ph[n])) for n in names] for ph in phys_list])
            g = mu_on_grid(plant, p.lft, w, points=pts)
            mus[p.name] = {"points": phys_list, "peaks": [float(v) for v in g.peaks_upper],
                           "peak": g.peak_upper, "peak_at": phys_list[g.worst],
                           "stable": g.all_stable}
    return {"points": points, "mu": mus}
