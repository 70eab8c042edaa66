"""Design and analysis of controller banks (switched LPV over envelope patches).

* :func:`patch_boxes`: an ``n_mach x n_alt`` split of a model's scheduling ranges
  into overlapping boxes (physical units).
* :func:`design_patch`: D-K-D (:func:`lpv_design.synthesis.dkd.dkd`) on the weighted
  plant of the model re-normalised to one box
  (:func:`lpv_design.synthesis.dkd_io.box_envelope`), then balanced residualisation /
  truncation to ``order`` states and μ of the reduced controller on the same frozen grid.
* :func:`tune_patch`: ``--hq-tune``: a ladder of performance-weight gains ``g * Wp``,
  each design rated by the handling qualities at the full-grid points the bank assigns to
  the patch (:mod:`lpv_design.synthesis.bank_tuning`).
* :func:`design_bank`: every patch in turn, writing ``DIR/<patch>.yaml`` and
  ``DIR/bank.yaml`` (``lpv-bank/1``, :mod:`lpv_design.bank`).
* :func:`bank_grid_analysis`: frozen closed loops on a (Mach, altitude) grid, each
  point with the patch the switching rule selects there (no active patch), HQ and μ.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from lpv_design.bank import read_bank, write_bank
from lpv_design.errors import LPVError, SynthesisError
from lpv_design.io import write_lft
from lpv_design.synthesis.bank_tuning import (assigned_points, candidate_key, hq_score, rate_hq,
                                              rating_grid, scaled_weights, select_try)
from lpv_design.synthesis.closed_loop_hq import condition_key, hq_grid
from lpv_design.synthesis.controller_reduction import reduce_controller
from lpv_design.synthesis.dkd import default_omegas, dkd, mu_on_grid
from lpv_design.synthesis.dkd_io import box_envelope, controller_trim, match_envelope
from lpv_design.synthesis.pitch_rate_plant import design_plant
from lpv_design.sweep import run_tasks
from lpv_design.units import FT

__all__ = ["patch_boxes", "parse_patches", "PatchDesign", "design_patch", "tune_patch",
           "design_bank", "bank_grid_analysis"]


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


#: units of a bank's scheduling blocks (banks split Mach x altitude in m)
BOX_UNITS = {"mach": "1", "altitude": "m"}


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
    wp_gain : float
        Multiplier ``g`` of the performance weight the patch was designed with
        (``g * Wp``; 1 without ``--hq-tune``); μ values are for that weight.
    hq : list of dict or None
        HQ rating of the controller at the patch's assigned grid points (with rating).
    tries : list of dict or None
        ``--hq-tune``: every try of the Wp-gain ladder (:func:`tune_patch`).
    tune_reason : str or None
        Why the kept try was kept (:func:`bank_tuning.select_try`).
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
    wp_gain: float = 1.0
    hq: list | None = None
    tries: list | None = None
    tune_reason: str | None = None

    def as_dict(self):
        d = {"name": self.name,
             "box": {condition_key(k, BOX_UNITS[k]): list(v) for k, v in self.box.items()},
             "mu_history": list(self.mu_history), "mu_full": self.mu_full,
             "mu_reduced": self.mu_reduced, "gamma": self.gamma, "order": self.order,
             "order_full": self.order_full, "stop_reason": self.dkd_summary["stop_reason"],
             "error_bound": self.reduction.get("error_bound"), "times_s": dict(self.times_s),
             "wp_gain": self.wp_gain, "reduction_method": self.reduction["method"]}
        if self.tries is not None:
            d.update(tries=self.tries, tune_reason=self.tune_reason, hq=self.hq)
        return d


def design_patch(name, model, weights, box, iterations=3, order=7, n_grid=3, omegas=None,
                 method="best", progress=None, orders=None, rate=None):
    """D-K-D and reduction of one patch controller.

    Parameters
    ----------
    name : str
    model : LFTSystem
        LPV aircraft model over the full envelope (input elevator, output q).
    weights : lpv_design.synthesis.pitch_rate_plant.Weights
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
    orders : sequence of int, optional
        Reduced orders to try (default ``(order,)``); every order x method is a
        candidate (an order >= the D-K-D order means "no reduction").
    rate : callable(LFTSystem) -> list of dict, optional
        HQ rating of a candidate (:func:`lpv_design.synthesis.bank_tuning.rate_hq` on
        the patch's assigned grid points). Given: the candidate is chosen by HQ then μ
        (:func:`bank_tuning.candidate_key`) and every candidate's rating is recorded in
        ``reduction["candidates"]``; otherwise by μ alone (lowest stable μ).

    Returns
    -------
    PatchDesign

    Raises
    ------
    SynthesisError
        D-K-D failure, or a frozen closed loop with the reduced controller unstable
        for every candidate (names the patch and the order).
    """
    w = default_omegas() if omegas is None else np.asarray(omegas, float)
    orders = (order,) if orders is None else tuple(int(o) for o in orders)
    t0 = time.perf_counter()
    plant = design_plant(box_envelope(model, box), weights)
    res = dkd(plant, iterations=iterations, omegas=w, n_grid=n_grid, progress=progress)
    t1 = time.perf_counter()
    K = res.controller
    best = res.best_iteration
    methods = ("residualize", "truncate") if method == "best" else (method,)
    cands = []                      # (order, method, controller, rep or None, mu, stable)
    for o in orders:
        if K.nstates > o:
            for m in methods:
                rep = reduce_controller(K, o, m)
                g = mu_on_grid(plant, rep.controller, w, n_grid=n_grid)
                cands.append((o, m, rep.controller, rep, g.peak_upper, g.all_stable, g))
        elif not any(c[1] == "none" for c in cands):
            cands.append((K.nstates, "none", K, None, float(best.mu_upper), True, None))
    stable = [c for c in cands if c[5]]
    if not stable:
        o, m, _, _, _, _, g = cands[0]
        bad = [dict(zip(g.names, map(float, p))) for p, s in zip(g.points, g.stable) if not s]
        raise SynthesisError(f"patch {name!r}: the reduced controllers ({'/'.join(methods)}, "
                             f"orders {list(orders)}) destabilise frozen closed loops, e.g. "
                             f"at normalised {bad} (full order {K.nstates}, μ "
                             f"{best.mu_upper:.4g}); try a larger --order")
    records = []
    for c in cands:
        rec = {"order": int(c[2].nstates), "method": c[1],
               "mu": float(c[4]) if c[5] else None, "stable": bool(c[5])}
        if rate is not None and c[5]:
            hq = rate(c[2])
            n1, npts, miss = hq_score(hq)
            rec.update(n_level1=n1, n_points=npts, miss=miss, hq=hq)
        records.append(rec)
    ok = [k for k, c in enumerate(cands) if c[5]]
    if rate is None:
        kbest = min(ok, key=lambda k: (cands[k][4], k))
    else:
        kbest = min(ok, key=lambda k: (candidate_key(records[k]["mu"], records[k]["n_level1"],
                                                     records[k]["miss"]), k))
    o, m, Kr, rep, mu_r, _, _ = cands[kbest]
    if rep is None:
        red = {"method": "none", "hsv": [], "error_bound": 0.0, "n_unstable_kept": 0}
    else:
        red = {"method": m, "hsv": rep.hsv.tolist(), "error_bound": rep.error_bound,
               "n_unstable_kept": rep.n_unstable,
               "mu_by_method": {r["method"]: r["mu"] for r in records
                                if r["order"] == Kr.nstates}}
    if rate is not None:
        red["selected_by"] = "HQ then μ"
        red["candidates"] = records
    t2 = time.perf_counter()
    summ = res.summary()
    return PatchDesign(name=name, box={k: (float(v[0]), float(v[1])) for k, v in box.items()},
                       controller=Kr, full_controller=K, mu_history=summ["mu_history"],
                       mu_full=float(best.mu_upper), mu_reduced=float(mu_r),
                       gamma=float(best.gamma), order=Kr.nstates, order_full=K.nstates,
                       reduction=red, dkd_summary=summ,
                       times_s={"dkd": t1 - t0, "reduce": t2 - t1, "total": t2 - t0},
                       hq=records[kbest].get("hq"))


def _try_record(gain, d):
    """Compact record of one ladder try (JSON)."""
    hq = d.hq or []

    n1, npts, miss = hq_score(hq)
    return {"gain": float(gain), "mu_full": d.mu_full, "mu_reduced": d.mu_reduced,
            "gamma": d.gamma, "mu_history": list(d.mu_history), "order": d.order,
            "order_full": d.order_full, "reduction": d.reduction["method"],
            "n_level1": n1, "n_points": npts, "miss": miss,
            "levels": [r.get("level") for r in hq],
            "misses": [{"mach": r["mach"], "altitude_m": r["altitude_m"], "level": r["level"],
                        "failed": r["failed"], "error": r.get("error")}
                       for r in hq if r.get("level") != 1],
            "candidates": [{k: v for k, v in c.items() if k != "hq"}
                           for c in d.reduction.get("candidates", [])],
            "time_s": d.times_s["total"]}


def tune_patch(name, model, weights, box, points, gains=(1.0, 1.5, 2.0, 3.0), iterations=3,
               order=7, orders=None, n_grid=3, omegas=None, method="best", t_end=10.0,
               dt=0.002, progress=None):
    """HQ-driven Wp-gain ladder for one patch (``lpv-design bank --hq-tune``).

    For each ``g`` of ``gains`` in order: :func:`design_patch` with ``g * Wp``
    (:func:`bank_tuning.scaled_weights`), the reduction chosen by HQ then μ among
    ``orders`` x (residualise, truncate), rated at ``points`` (the full-grid points the
    bank assigns to this patch, :func:`bank_tuning.assigned_points`). Stops at the first
    ``g`` with μ < 1 and Level 1 at every point; otherwise keeps the try chosen by
    :func:`bank_tuning.select_try` (μ < 1, most Level 1, smallest summed normalised
    miss). A D-K-D / reduction failure at one ``g`` is recorded in the try (``error``) and
    the ladder goes on.

    Parameters
    ----------
    points : list of (mach, altitude_ft)
    gains : sequence of float
    other parameters
        As :func:`design_patch`; ``t_end``, ``dt`` (s) of the rated step responses.

    Returns
    -------
    PatchDesign
        The kept design with ``wp_gain``, ``tries`` (every try, :func:`_try_record` or
        ``{"gain", "error"}``) and ``tune_reason``.

    Raises
    ------
    SynthesisError
        No gain gives μ < 1 (names the patch and lists μ or the error per gain).
    """
    import dataclasses

    say = progress or (lambda m: None)
    tries, designs = [], []

    def rate(K):
        return rate_hq(model, weights.actuator, K, points, t_end=t_end, dt=dt)

    for g in gains:
        wg = scaled_weights(weights, g)
        try:
            d = design_patch(name, model, wg, box, iterations=iterations, order=order,
                             n_grid=n_grid, omegas=omegas, method=method, progress=progress,
                             orders=orders, rate=rate)
        except SynthesisError as exc:
            tries.append({"gain": float(g), "error": str(exc)})
            designs.append(None)
            say(f"Wp x {g:g}: design failed: {exc}")
            continue
        rec = _try_record(g, d)
        tries.append(rec)
        designs.append(d)
        worst = "; ".join(f"M {m['mach']:g}/{m['altitude_m']:.0f} m " + ", ".join(
            f"{c['criterion']} by {c['amount']:.3g}" for c in m["failed"]) for m in rec["misses"])
        say(f"Wp x {g:g}: μ {d.mu_full:.4g} -> {d.mu_reduced:.4g} ({d.order} states, "
            f"{d.reduction['method']}), Level 1 at {rec['n_level1']}/{rec['n_points']} assigned "
            f"points, miss {rec['miss']:.3g}{' (' + worst + ')' if worst else ''}, "
            f"{d.times_s['total']:.0f} s")
        if d.mu_reduced < 1.0 and rec["n_level1"] == rec["n_points"]:
            break
    try:
        k, reason = select_try(tries)
    except SynthesisError as exc:
        raise SynthesisError(f"patch {name!r}: {exc}") from None
    say(f"kept Wp x {tries[k]['gain']:g} ({reason})")
    return dataclasses.replace(designs[k], wp_gain=float(tries[k]["gain"]), tries=tries,
                               tune_reason=reason)


def design_bank(model, weights, out_dir, n_mach=2, n_alt=2, overlap=0.1, iterations=3, order=7,
                n_grid=3, omegas=None, method="best", trim=None, source=None, progress=None,
                created_by="", hq_tune=False, gains=(1.0, 1.5, 2.0, 3.0), orders=None,
                t_end=10.0, dt=0.002, hq_grid=5, workers=None, scheduler=None):
    """Design every patch and write the bank.

    The patches are independent: they run one after the other, or on ``workers`` local
    processes, or on the Dask cluster at ``scheduler`` (:func:`lpv_design.sweep.run_tasks`);
    the controllers are the same either way. With ``progress`` (a callable receiving status
    lines) a tqdm bar on stderr also counts the finished patches.

    Writes ``out_dir/<patch>.yaml`` (reduced controller, trim schedule from
    ``trim`` via :func:`lpv_design.synthesis.dkd_io.controller_trim`),
    ``out_dir/<patch>.full.yaml`` (the D-K-D controller) and ``out_dir/bank.yaml``.

    With ``hq_tune`` every patch is designed by :func:`tune_patch` (ladder ``gains``,
    reduced ``orders``, default ``(order,)``) judged at the points of the full grid
    ``closed_loop_hq.GRID_MACH x GRID_ALT_FT`` (``hq_grid = 5``, the grid of analyze; 9, 13,
    ... refine it, :func:`bank_tuning.rating_grid`) that the written bank selects for it
    (checked again on the written bank file: a mismatch is a SynthesisError).

    Returns
    -------
    (list of PatchDesign, Path of bank.yaml)
    """
    from pathlib import Path

    say = progress or (lambda m: None)
    out = Path(out_dir)
    boxes = patch_boxes(model, n_mach, n_alt, overlap)
    grid_m, grid_h = rating_grid(hq_grid) if hq_tune else (None, None)
    assigned = assigned_points(boxes, grid_m, grid_h) if hq_tune else None
    tasks = [dict(name=name, model=model, weights=weights, box=box, hq_tune=hq_tune,
                  points=assigned[name] if hq_tune else None, gains=gains,
                  iterations=iterations, order=order, orders=orders, n_grid=n_grid,
                  omegas=omegas, method=method, t_end=t_end, dt=dt) for name, box in boxes.items()]
    serial = not scheduler and (workers or 1) == 1
    for k, (name, box) in enumerate(boxes.items()):
        say(f"patch {k + 1}/{len(boxes)} {name}: mach {box['mach'][0]:.4g}..{box['mach'][1]:.4g}, "
            f"altitude {box['altitude'][0]:.1f}..{box['altitude'][1]:.1f} m"
            + (f"; rated at {len(assigned[name])} grid points" if hq_tune else "")
            + ("" if serial else " (queued)"))
        if serial:
            tasks[k]["progress"] = (lambda m, name=name: say(f"{name}: {m}"))
    results = run_tasks(design_bank_patch, tasks, workers=workers, scheduler=scheduler,
                        progress=progress is not None, label="bank patches")
    designs, entries = [], []
    for d in results:
        name = d.name
        wd = scaled_weights(weights, d.wp_gain)
        meta = {"created_by": created_by, **(source or {}), "method": "D-K-D (docs/method.md section 3) "
                "per bank patch, then balanced " + d.reduction["method"],
                "patch": name, "box": {k2: list(v) for k2, v in d.box.items()},
                "gamma": d.gamma, "mu_peak": d.mu_reduced, "mu_peak_full_order": d.mu_full,
                "mu_history": d.mu_history, "gamma_history": d.dkd_summary["gamma_history"],
                "stop_reason": d.dkd_summary["stop_reason"], "reduction": d.reduction,
                "order_full": d.order_full, "wp_gain": d.wp_gain,
                "performance_weight": {"num": list(wd.performance_weight[0]),
                                       "den": list(wd.performance_weight[1])},
                "mu_weights_note": "mu values are for the performance weight above "
                                   "(wp_gain x the weights file's)"}
        if d.tries is not None:
            meta["hq_tune"] = {"reason": d.tune_reason, "tries": d.tries,
                               "grid_points": [list(p) for p in assigned[name]]}
        write_lft(out / f"{name}.full.yaml", d.full_controller, kind="controller",
                  name=f"{name}_dkd", trim=controller_trim(trim, d.full_controller),
                  meta={**meta, "mu_peak": d.mu_full})
        write_lft(out / f"{name}.yaml", d.controller, kind="controller", name=name,
                  trim=controller_trim(trim, d.controller), meta=meta)
        designs.append(d)
        entries.append((name, out / f"{name}.yaml"))
    patches_meta = {}
    for d in designs:
        pm = {"mu_history": d.mu_history, "mu_reduced": d.mu_reduced, "gamma": d.gamma,
              "order": d.order, "wp_gain": d.wp_gain, "reduction": d.reduction["method"]}
        if d.tries is not None:
            n1, npts, miss = hq_score(d.hq or [])
            pm.update(tune_reason=d.tune_reason, n_level1=n1, n_points=npts, miss=miss,
                      tries=d.tries)
        patches_meta[d.name] = pm
    bank_meta = {"created_by": created_by, **(source or {}),
                 "patches_split": [n_mach, n_alt], "overlap": overlap, "iterations": iterations,
                 "order": order, "mu_grid_points_per_parameter": n_grid,
                 "mu_peak": max(d.mu_reduced for d in designs),
                 "patches": patches_meta}
    if hq_tune:
        bank_meta["hq_tune"] = {"wp_gains": [float(g) for g in gains],
                                "orders": list(orders) if orders else [order],
                                "grid_mach": list(grid_m), "grid_altitude_ft": list(grid_h),
                                "rule": "first gain with mu < 1 and Level 1 at every assigned "
                                        "grid point; else mu < 1 with most Level 1, then "
                                        "smallest summed normalised miss"}
    path = write_bank(out / "bank.yaml", entries,
                      description=f"{n_mach}x{n_alt} patches, overlap {overlap}", meta=bank_meta)
    if hq_tune:
        # the tuning must have judged exactly the points analyze will give each patch
        bank = read_bank(path)
        for name, pts in assigned.items():
            for M, h_ft in pts:
                i = bank.select({"mach": M, "altitude": h_ft * FT})
                if bank.patches[i].name != name:
                    raise SynthesisError(f"bank {path}: grid point M {M}, h {h_ft} ft was rated "
                                         f"with patch {name!r} but the written bank selects "
                                         f"{bank.patches[i].name!r}")
    return designs, path


def design_bank_patch(task):
    """One patch of :func:`design_bank` from its task dict (a module-level function, so that
    a worker process or a Dask worker can run it); returns its PatchDesign."""
    t = dict(task)
    name, model, weights, box = t.pop("name"), t.pop("model"), t.pop("weights"), t.pop("box")
    points, hq_tune = t.pop("points"), t.pop("hq_tune")
    if hq_tune:
        return tune_patch(name, model, weights, box, points, **t)
    for key in ("gains", "orders", "t_end", "dt"):
        t.pop(key)
    return design_patch(name, model, weights, box, **t)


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
