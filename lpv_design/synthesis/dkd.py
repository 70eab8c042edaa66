"""D-K-D iteration: μ-synthesis mixed with gain-scheduled H∞ (docs/method.md §3, paper 1 §2).

The uncertainty (Δ) channels get frequency-dependent D-scales ``L_Δ(s)``;
the scheduling block Θ gets the constant LPV scaling that the synthesis LMIs
of :mod:`lpv_design.synthesis.lpv_hinf` compute themselves (``L3``, ``J3``).

Algorithm (one "iteration" = steps 2-6)::

    1. L_Δ(s) := I
    2. scaled plant  P_s = diag(L_Δ, I) P diag(L_Δ^-1, I)   (Δ channels only)  ->  scale_plant()
    3.+4. LPV H∞ synthesis on P_s: outer constant scaling on Θ and the
          scheduled controller K (the LMI controller of docs/method.md §2)      ->  lpv_hinf()
    5. μ of the *unscaled* closed loop Fl(P, K) with the structure
          {Δ blocks, fictitious full complex performance block}
          at frozen Θ on a grid (default 3 x 3: vertices, edge midpoints and
          the centre); the reported μ is the max over the grid   ->  mu_on_grid()
    6. per frequency take the D of the grid point attaining the max, normalise
       by the performance block (D_perf = 1), fit a stable minimum-phase
       L_Δ(s) (dfit) -> step 2
    7. stop when the μ peak no longer decreases (relative ``stop_rtol``) or after
       ``iterations``; return the controller with the lowest μ peak.

Why the frozen grid: μ with real-time-varying Θ is not a μ problem; the LPV
certificate (γ of the scaled plant, covering arbitrarily fast Θ) upper-bounds
the frozen μ at every grid point (μ ≤ σ̄(D T D^-1) ≤ γ), which is checked.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from lpv_design.errors import LPVError, SynthesisError
from lpv_design.lft import LFTSystem, append, from_matrix, from_statespace, series
from lpv_design.progress import progress_bar
from lpv_design.synthesis.dfit import fit_scaling
from lpv_design.synthesis.lpv_hinf import lpv_hinf
from lpv_design.synthesis.mu import MuResult, frequency_response, mu_bounds, mu_sweep
from lpv_design.synthesis.mu_repeated import (has_repeated_real, sampled_lower_bound,
                                              split_repeated_real)
from lpv_design.synthesis.plant import (GeneralizedPlant, closed_loop, controller_lft,
                                        open_uncertainty)
from lpv_design.synthesis.rate_design import rate_bounded_design

__all__ = ["DKDIteration", "DKDResult", "GridMu", "dkd", "scale_plant", "mu_on_grid",
           "theta_grid", "default_omegas", "performance_block", "analysis_blocks"]


def default_omegas(n=73, lo=-2.0, hi=4.0):
    """Log-spaced frequency grid, rad/s (``10**lo`` .. ``10**hi``, ``n`` points)."""
    return np.logspace(lo, hi, int(n))


# --------------------------------------------------------------------------- scaled plant
def _fit_lft(fit, inverse, name, inp, out):
    sys_ = fit.inverse_ss() if inverse else fit.ss()
    n = sys_.nstates
    return from_statespace((np.asarray(sys_.A, float).reshape(n, n),
                            np.asarray(sys_.B, float).reshape(n, 1),
                            np.asarray(sys_.C, float).reshape(1, n),
                            np.asarray(sys_.D, float).reshape(1, 1)),
                           inputs=[inp], outputs=[out],
                           states=[f"{name}_{'inv' if inverse else 'dl'}{k}" for k in range(n)])


def _identity_lft(names_in, names_out):
    return from_matrix(np.eye(len(names_in)), inputs=list(names_in), outputs=list(names_out))


def scale_plant(plant: GeneralizedPlant, fits: Mapping[str, Any]) -> GeneralizedPlant:
    """Inner D-scaling of the Δ channels: ``P_s = diag(L_Δ, I) P diag(L_Δ^-1, I)``.

    For each uncertainty block ``b`` with a fit ``h_b(s)`` (a
    :class:`lpv_design.synthesis.dfit.DFit`, stable and minimum phase), the
    block's output channels ``z_b`` (read by Δ_b) become ``h_b(s) z_b`` and its
    input channels ``w_b`` (driven by Δ_b) are fed through ``h_b(s)^-1``.
    For scalar blocks (repeated ones get ``h_b(s) I``, which commutes with
    ``δ I``) and full blocks this leaves every ``Fu(P, Δ)`` unchanged; it adds ``(n_out_b + n_in_b) * order_b`` states.

    Parameters
    ----------
    plant : GeneralizedPlant
    fits : mapping uncertainty-block name -> DFit
        Blocks without a fit are not scaled (``L = I``).

    Returns
    -------
    GeneralizedPlant
        Same signals and partition; blocks: scheduling blocks first, then the
        uncertainty blocks (channels unchanged in number).
    """
    sys_ = plant.lft
    unc = list(plant.uncertainty_blocks)
    names = {b.name for b in unc}
    bad = sorted(set(fits) - names)
    if bad:
        raise SynthesisError(f"scale_plant: fits for {bad} but the plant's uncertainty blocks "
                             f"are {sorted(names)}")
    if not fits:
        return plant
    opened = open_uncertainty(sys_)
    nui = sum(b.n_in for b in unc)
    nuo = sum(b.n_out for b in unc)
    in_names = [s.name for s in opened.inputs]
    out_names = [s.name for s in opened.outputs]
    left, right = [], []
    oi = ii = 0
    for b in unc:
        f = fits.get(b.name)
        for k in range(b.n_out):
            nm_in, nm_out = f"_dl_in_{oi}", out_names[oi]
            left.append(_fit_lft(f, False, f"{b.name}_o{k}", nm_in, nm_out) if f is not None
                        else _identity_lft([nm_in], [nm_out]))
            oi += 1
        for k in range(b.n_in):
            nm_in, nm_out = in_names[ii], f"_dr_out_{ii}"
            right.append(_fit_lft(f, True, f"{b.name}_i{k}", nm_in, nm_out) if f is not None
                         else _identity_lft([nm_in], [nm_out]))
            ii += 1
    phys_in = in_names[nui:]
    phys_out = out_names[nuo:]
    if phys_out:
        left.append(_identity_lft([f"_dl_in_{nuo + k}" for k in range(len(phys_out))], phys_out))
    if phys_in:
        right.append(_identity_lft(phys_in, [f"_dr_out_{nui + k}" for k in range(len(phys_in))]))
    DL = append(*left)
    DR = append(*right)
    scaled = series(DR, series(opened, DL))
    sched = list(scaled.blocks)
    if any(not b.is_scheduling for b in sched):
        raise SynthesisError("scale_plant: internal error, opened plant kept uncertainty blocks")
    lft = LFTSystem(scaled.A, scaled.B, scaled.C, scaled.D, tuple(sched) + tuple(unc),
                    sys_.inputs, sys_.outputs, scaled.states, sys_.dt)
    return GeneralizedPlant(lft, plant.exogenous_inputs, plant.control_inputs,
                            plant.performance_outputs, plant.measured_outputs)


# --------------------------------------------------------------------------- μ on a grid
def theta_grid(n_params, n=3):
    """Normalised frozen-Θ grid: ``n`` points per parameter on [-1, 1] (vertices included).

    Returns
    -------
    ndarray, shape (n**n_params, n_params)
    """
    if n < 1:
        raise LPVError(f"grid points per parameter must be >= 1, got n={n}")
    pts = np.linspace(-1.0, 1.0, n) if n > 1 else np.zeros(1)
    if n_params == 0:
        return np.zeros((1, 0))
    mesh = np.meshgrid(*([pts] * n_params), indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def performance_block(plant: GeneralizedPlant):
    """The fictitious full complex performance block (``n_d x n_e``: e -> d)."""
    return ("complex_full", (len(plant.exogenous_inputs), len(plant.performance_outputs)))


@dataclass(frozen=True)
class GridMu:
    """μ over frozen scheduling points (see :func:`mu_on_grid`).

    Attributes
    ----------
    envelope : MuResult or None
        Per frequency the max over the grid of the upper and lower bounds; ``d``/``g``
        are those of the grid point attaining the max upper bound at that frequency.
        None when some frozen closed loop is unstable.
    points : ndarray, shape (N, k)
        Normalised θ of the grid points (block order of ``names``).
    names : tuple of str
    peaks_upper, peaks_lower : ndarray, shape (N,)
        Peak μ bounds per grid point over the frequency grid *and* ω = ∞ (the
        closed-loop feed-through D, see ``inf_upper``); inf when unstable.
    stable : ndarray of bool, shape (N,)
    centre : int or None
        Index of θ = 0 in ``points`` (if on the grid).
    worst : int
        Index of the point with the largest peak upper bound.
    times_s : float
    """

    envelope: Any
    points: np.ndarray
    names: tuple
    peaks_upper: np.ndarray
    peaks_lower: np.ndarray
    stable: np.ndarray
    centre: int | None
    worst: int
    times_s: float
    results: tuple = field(repr=False, default=())
    responses: tuple = field(repr=False, default=())
    inf_upper: np.ndarray = field(repr=False, default=None)

    @property
    def peak_upper(self):
        return float(np.max(self.peaks_upper))

    @property
    def peak_lower(self):
        return float(np.max(self.peaks_lower))

    @property
    def all_stable(self):
        return bool(np.all(self.stable))

    @property
    def centre_peak_upper(self):
        return float(self.peaks_upper[self.centre]) if self.centre is not None else float("nan")


def analysis_blocks(plant: GeneralizedPlant):
    """The μ structure of the robust-performance analysis and whether it was split.

    The plant's uncertainty blocks plus the full complex performance block. A
    repeated real scalar ``δ I_r`` is split into ``r`` independent real scalars
    (:func:`lpv_design.synthesis.mu_repeated.split_repeated_real`): the split set
    contains the repeated one, so the upper bound stays an upper bound (ab13md's
    mixed real/complex D-G bound instead of minutes-long LMIs per frequency);
    the lower bound is then computed on the true structure by
    :func:`lpv_design.synthesis.mu_repeated.sampled_lower_bound` at the worst
    grid point's peak only (the other points report the trivial lower bound 0).

    Returns
    -------
    blocks : list of block specs
    split : bool
        True when some repeated real scalar was split.
    """
    unc = list(plant.uncertainty_blocks) + [performance_block(plant)]
    if not has_repeated_real(unc):
        return unc, False
    return list(split_repeated_real(unc)[0]), True


def closed_loop_open(plant: GeneralizedPlant, controller: LFTSystem):
    """``Fl(P, K)`` with the Δ channels as leading physical channels (blocks = scheduling)."""
    return open_uncertainty(closed_loop(plant, controller))


def mu_on_grid(plant: GeneralizedPlant, controller: LFTSystem, omegas=None, n_grid=3,
               points=None, lower=True, bar=None) -> GridMu:
    """Robust-performance μ of ``Fl(P, K)`` at frozen scheduling points.

    Structure: the plant's uncertainty blocks (in block order) plus a full
    complex performance block ``n_d x n_e`` (repeated real scalars split for the
    upper bound, see :func:`analysis_blocks`). Every frozen closed loop must be
    stable for μ to mean anything; unstable points get ``inf``.

    Parameters
    ----------
    plant : GeneralizedPlant
        Unscaled plant.
    controller : LFTSystem
        Scheduled controller (blocks = the plant's scheduling blocks).
    omegas : array_like, optional
        rad/s; default :func:`default_omegas`.
    n_grid : int
        Points per scheduling parameter of :func:`theta_grid` (ignored if ``points``).
    points : array_like, shape (N, k), optional
        Normalised θ points (column order = scheduling-block order of the closed loop).
    lower : bool
        Also compute lower bounds.
    bar : tqdm, optional
        A progress bar (:func:`lpv_design.progress.progress_bar`) advanced by one per point.

    Returns
    -------
    GridMu
    """
    t0 = time.perf_counter()
    w = default_omegas() if omegas is None else np.asarray(omegas, float).reshape(-1)
    cl = closed_loop_open(plant, controller)
    names = tuple(b.name for b in cl.blocks)
    pts = theta_grid(len(names), n_grid) if points is None else np.atleast_2d(
        np.asarray(points, float))
    if pts.shape[1] != len(names):
        raise LPVError(f"points must have {len(names)} columns ({list(names)}), got shape "
                       f"{pts.shape}")
    unc_blocks = list(plant.uncertainty_blocks)
    blocks, repeated = analysis_blocks(plant)
    sweep_lower = lower and not repeated
    results, pu, pl, stab, resp, pinf_u, peak_matrix = [], [], [], [], [], [], []
    for th in pts:
        f = cl.close({nm: float(v) for nm, v in zip(names, th)}, normalised=True) if names else cl
        ev = np.linalg.eigvals(f.A) if f.nstates else np.zeros(0)
        if ev.size and ev.real.max() >= -1e-9:
            results.append(None)
            resp.append(None)
            pinf_u.append(np.inf)
            pu.append(np.inf)
            pl.append(np.inf)
            peak_matrix.append(None)
            stab.append(False)
            if bar is not None:
                bar.update(1)
            continue
        F = frequency_response((f.A, f.B, f.C, f.D), w)
        r = mu_sweep(F, w, blocks, lower=sweep_lower)
        # omega -> infinity: the closed loop's feed-through (not on any finite grid)
        pinf = mu_bounds(f.D, blocks, lower=sweep_lower)
        results.append(r)
        resp.append(F)
        pinf_u.append(pinf.upper)
        pu.append(max(r.peak_upper, pinf.upper))
        # with split repeated blocks the lower bound is computed below (worst point only)
        pl.append(0.0 if repeated else max(r.peak_lower, pinf.lower))
        peak_matrix.append(f.D if pinf.upper > r.peak_upper else F[int(np.argmax(r.upper))])
        stab.append(True)
        if bar is not None:
            bar.update(1)
    pu, pl, stab = np.array(pu), np.array(pl), np.array(stab)
    if lower and repeated and stab.any():
        # lower bound on the true (repeated) structure at the worst point's peak; the
        # other points keep the trivial lower bound 0
        j = int(np.argmax(pu))
        pl[j] = sampled_lower_bound(peak_matrix[j], unc_blocks + [performance_block(plant)],
                                    pu[j])[0]
    centre = None
    for i, th in enumerate(pts):
        if np.allclose(th, 0.0):
            centre = i
    env = None
    if stab.all():
        U = np.array([r.upper for r in results])
        L = np.array([r.lower for r in results])
        arg = np.argmax(U, axis=0)
        env = MuResult(omega=w, upper=U.max(axis=0), lower=L.max(axis=0),
                       d=tuple(results[a].d[k] for k, a in enumerate(arg)),
                       g=tuple(results[a].g[k] for k, a in enumerate(arg)),
                       times=np.sum([r.times for r in results], axis=0),
                       methods=tuple(results[a].methods[k] for k, a in enumerate(arg)),
                       blocks=results[0].blocks)
    return GridMu(envelope=env, points=pts, names=names, peaks_upper=pu, peaks_lower=pl,
                  stable=stab, centre=centre, worst=int(np.argmax(pu)),
                  times_s=time.perf_counter() - t0, results=tuple(results),
                  responses=tuple(resp), inf_upper=np.array(pinf_u))


# --------------------------------------------------------------------------- iteration
@dataclass(frozen=True)
class DKDIteration:
    """Record of one D-K-D iteration.

    Attributes
    ----------
    index : int
        1-based.
    gamma, gamma_opt : float
        LPV synthesis level of the scaled plant (reconstruction and LMI optimum).
    mu_upper, mu_lower : float
        Peak μ bounds over the frozen grid and the frequency grid.
    mu_upper_centre : float
        Peak upper bound at θ = 0 (nan if the centre is not on the grid).
    mu_peak_omega : float
        rad/s (``inf`` when the peak is the feed-through value at ω = ∞).
    worst_theta : dict
        Normalised θ of the grid point with the largest peak.
    controller_order : int
        States of the controller's LTI part.
    fit_orders : dict
        Uncertainty block -> order of the L_Δ fit used for this iteration's plant
        (empty for iteration 1: L_Δ = I).
    fit_errors_db : dict
        Block -> max log-magnitude error of that fit, dB.
    times_s : dict
        'synthesis', 'mu', 'fit', 'total' (s).
    """

    index: int
    gamma: float
    gamma_opt: float
    mu_upper: float
    mu_lower: float
    mu_upper_centre: float
    mu_peak_omega: float
    worst_theta: dict
    controller_order: int
    fit_orders: dict
    fit_errors_db: dict
    times_s: dict
    mu: Any = field(repr=False, default=None)
    controller: Any = field(repr=False, default=None)
    synthesis: Any = field(repr=False, default=None)
    fits: dict = field(repr=False, default_factory=dict)
    retries: tuple = ()

    def as_dict(self):
        return {"index": self.index, "gamma": self.gamma, "gamma_opt": self.gamma_opt,
                "mu_upper": self.mu_upper, "mu_lower": self.mu_lower,
                "mu_upper_centre": self.mu_upper_centre,
                # JSON has no infinity: a peak at omega = inf (feed-through) is reported as null
                "mu_peak_omega_rad_s": (None if np.isinf(self.mu_peak_omega)
                                        else self.mu_peak_omega),
                "mu_peak_at_infinity": bool(np.isinf(self.mu_peak_omega)),
                "worst_theta": self.worst_theta, "controller_order": self.controller_order,
                "fit_orders": dict(self.fit_orders), "fit_errors_db": dict(self.fit_errors_db),
                "times_s": dict(self.times_s), "retries": list(self.retries)}


@dataclass(frozen=True)
class DKDResult:
    """Outcome of :func:`dkd`.

    Attributes
    ----------
    controller : LFTSystem
        Best (lowest μ peak) scheduled controller.
    best : int
        Its 1-based iteration index.
    history : tuple of DKDIteration
    stop_reason : str
    grid_note : str
        Which frozen points μ is evaluated on.
    """

    controller: LFTSystem
    best: int
    history: tuple
    stop_reason: str
    grid_note: str

    @property
    def best_iteration(self):
        return self.history[self.best - 1]

    def summary(self):
        h = self.history
        return {"mu_history": [it.mu_upper for it in h],
                "mu_lower_history": [it.mu_lower for it in h],
                "gamma_history": [it.gamma for it in h],
                "order": self.best_iteration.controller_order,
                "times_s": [it.times_s["total"] for it in h],
                "best_iteration": self.best, "stop_reason": self.stop_reason,
                "mu_grid": self.grid_note,
                "iterations": [it.as_dict() for it in h]}


def common_dscales(gmu: GridMu, plant: GeneralizedPlant, span=8.0):
    """One D per frequency for *all* frozen grid points (the D the LPV synthesis will use).

    The synthesis scales the plant by a single ``L_Δ(s)`` for every Θ, so the
    data to fit are, per frequency, the scalings ``x = log d`` minimising
    ``β(x) = max_j σ̄(D_L(x) M_j(jω) D_R(x)^-1)`` over the grid points ``j``
    (performance block ``D = 1``). ``β`` is convex in ``x`` (log-convexity of
    the scaled singular value, Sezginer & Overton 1990) and a max of convex
    functions: one block -> bounded scalar minimisation, several -> Nelder-Mead,
    both started at the worst point's μ scalings. A repeated scalar block gets
    one scalar ``d`` (``D = d I``, which commutes with ``δ I``): conservative
    against a full ``D`` matrix, and real-ness (``G``) is not used in the D step. ``β >= max_j μ_j`` (it is the
    common-D, G = 0 bound), which is checked.

    Returns
    -------
    d : ndarray, shape (nw, n_unc)
        Common scalar D of each uncertainty block per frequency.
    beta : ndarray, shape (nw,)
    """
    from scipy.optimize import minimize, minimize_scalar

    env = gmu.envelope
    if env is None:
        raise SynthesisError("common_dscales: some frozen closed loop is unstable; no D-scales")
    unc = list(plant.uncertainty_blocks)
    # the μ structure's blocks of each uncertainty block (several when a repeated real
    # scalar was split for the analysis); a repeated block gets one scalar D (D = d I)
    owner = (split_repeated_real(unc + [performance_block(plant)])[1]
             if len(env.blocks) != len(unc) + 1 else tuple(range(len(unc) + 1)))
    for i, b in enumerate(unc):
        if b.kind != "real_scalar" and not env.blocks[owner.index(i)].scalar_d:
            raise SynthesisError(f"D-scale fit: block {b.name!r} ({b.kind}, size {b.size}) has a "
                                 "matrix D scaling; only scalar-D blocks (scalars, full "
                                 "blocks) are fitted")
    nb = len(unc)
    outs = [b.n_out for b in unc]
    ins = [b.n_in for b in unc]
    F = np.stack(gmu.responses)            # (N, nw, p, m)
    p, m = F.shape[2], F.shape[3]
    nw = F.shape[1]
    d_out = np.zeros((nb, p))
    d_in = np.zeros((nb, m))
    ro = ci = 0
    for i in range(nb):
        d_out[i, ro:ro + outs[i]] = 1.0
        d_in[i, ci:ci + ins[i]] = 1.0
        ro += outs[i]
        ci += ins[i]

    def beta(x, k):
        lo = np.exp(x @ d_out)
        li = np.exp(-(x @ d_in))
        S = F[:, k] * lo[None, :, None] * li[None, None, :]
        return float(np.max(np.linalg.norm(S, 2, axis=(1, 2))))

    D = np.zeros((nw, nb))
    B = np.zeros(nw)
    for k in range(nw):
        x0 = np.array([np.mean([np.log(abs(complex(env.d[k][j].reshape(-1)[0])))
                                for j in range(len(owner)) if owner[j] == i])
                       for i in range(nb)])
        x0 = np.where(np.isfinite(x0), x0, 0.0)
        if nb == 1:
            r = minimize_scalar(lambda t: beta(np.array([t]), k), bounds=(x0[0] - span, x0[0] + span),
                                method="bounded", options={"xatol": 1e-6})
            x, fx = np.array([r.x]), float(r.fun)
        else:
            r = minimize(lambda v: beta(v, k), x0, method="Nelder-Mead",
                         options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 400 * nb})
            x, fx = r.x, float(r.fun)
        f0 = beta(x0, k)
        if f0 < fx:
            x, fx = x0, f0
        D[k] = np.exp(x)
        B[k] = fx
    if np.any(B < env.upper * (1 - 1e-6) - 1e-12):
        k = int(np.argmax(env.upper - B))
        raise SynthesisError(f"common_dscales: common-D bound {B[k]:.6g} below the grid mu upper "
                             f"bound {env.upper[k]:.6g} at {env.omega[k]:.4g} rad/s (impossible)")
    return D, B


def fit_dscales(gmu: GridMu, plant: GeneralizedPlant, order=None, max_order=2, tol_db=1.0,
                weighted=True, damping=1.0, data=None):
    """Fit ``L_Δ(s)`` for each scalar-D uncertainty block (docs/method.md §3 step 6).

    Data: the common D of :func:`common_dscales` (normalised by the performance
    block, i.e. "M_Δ normalised by m_e"), raised to the power ``damping``
    (1: the D-step; 0.5: half the step in log d, a retry when the synthesis fails
    numerically on the full step). Fit weights: the common-D bound β(ω)
    relative to its peak (frequencies that matter most), if ``weighted``.
    ``data``: a previous ``(d, beta)`` of :func:`common_dscales` for the same ``gmu``.

    Returns
    -------
    (dict block name -> DFit, ndarray d (nw, n_unc), ndarray beta (nw,))
    """
    D, B = common_dscales(gmu, plant) if data is None else data
    w = gmu.envelope.omega
    out = {}
    for i, b in enumerate(plant.uncertainty_blocks):
        wts = B / B.max() if weighted else None
        out[b.name] = fit_scaling(w, D[:, i] ** damping, order=order, tol_db=tol_db, max_order=max_order,
                                  weights=wts, require_tol=False)
    return out, D, B


def dkd(plant: GeneralizedPlant, iterations=4, omegas=None, n_grid=3, fit_order=None,
        max_fit_order=2, fit_tol_db=1.0, delta=0.03, stop_rtol=1e-3, synth_kwargs=None,
        rates=None, rate_options=None, damped_retry=False,
        progress: bool | Callable | None = None) -> DKDResult:
    """D-K-D iteration (docs/method.md §3) on a generalised plant with uncertainty blocks.

    Parameters
    ----------
    plant : GeneralizedPlant
        Unscaled weighted plant: scheduling blocks Θ and at least one uncertainty block.
    iterations : int
        Maximum number of iterations N (>= 1).
    omegas : array_like, optional
        Frequency grid for μ and the fits, rad/s (default :func:`default_omegas`).
    n_grid : int
        Frozen-Θ grid points per scheduling parameter for μ (3: vertices, edge
        midpoints, centre).
    fit_order : int, optional
        Fixed order of every L_Δ fit; None: smallest order <= ``max_fit_order``
        meeting ``fit_tol_db`` (best one otherwise, recorded).
    delta : float
        Back-off of the LPV synthesis (``lpv_hinf(delta=...)``).
    stop_rtol : float
        Stop when μ_k > μ_{k-1} (1 - stop_rtol).
    synth_kwargs : dict, optional
        Extra arguments for :func:`lpv_design.synthesis.lpv_hinf.lpv_hinf`.
    rates : RateBounds, optional
        K-step by the rate-bounded synthesis
        (:func:`lpv_design.synthesis.rate_design.rate_bounded_design`, uncertified
        intermediate controllers; the caller certifies the result) instead of the
        arbitrarily fast one.
    rate_options : dict, optional
        ``grid``, ``basis_degree``, ``fit_degree`` for the rate-bounded K-step.
    damped_retry : bool
        When the synthesis fails numerically for every fit order, also try the
        half D-step (:func:`fit_dscales` with ``damping=0.5``; recorded in ``retries``).
    progress : bool or callable(str), optional
        True: progress bar on stderr; callable: receives status lines.

    Returns
    -------
    DKDResult

    Raises
    ------
    SynthesisError
        Synthesis failure, an unstable frozen closed loop, or a μ bound above the
        LPV certificate γ (which cannot happen if both are right).
    """
    if int(iterations) != iterations or iterations < 1:
        raise LPVError(f"iterations must be an integer >= 1, got {iterations!r}")
    if not plant.uncertainty_blocks:
        raise SynthesisError("dkd: the plant has no uncertainty blocks (nothing to D-scale); "
                             "use the plain LPV synthesis")
    w = default_omegas() if omegas is None else np.asarray(omegas, float).reshape(-1)
    bar = progress_bar(iterations * 3, "dkd") if progress is True else None
    say = progress if callable(progress) else (lambda m: None)

    def step(k, msg):
        if bar is not None:
            bar.update(k - bar.n)
            bar.set_postfix_str(msg[:70])
        say(msg)

    history = []
    fits, refits = {}, []
    stop = f"reached {iterations} iterations"
    for it in range(1, int(iterations) + 1):
        t0 = time.perf_counter()
        base = 3 * (it - 1)
        step(base, f"it {it}: LPV synthesis on the scaled plant")
        try:
            if rates is None:
                res, scaled, fits, retries = _synthesise(plant, fits, refits, delta,
                                                         synth_kwargs, it)
                K = controller_lft(res.controller, scaled)
            else:
                res, scaled, fits, retries = _synthesise_rate(plant, fits, refits, delta, rates,
                                                              rate_options or {}, it, say)
                K = res.controller
        except SynthesisError as exc:
            if not history:
                raise
            # later iterations: keep the controllers found so far and say why we stopped
            stop = f"synthesis failed at iteration {it}: {exc}"
            break
        t1 = time.perf_counter()
        step(base + 1, f"it {it}: gamma {res.gamma:.4g}; mu on the frozen grid")
        gmu = mu_on_grid(plant, K, w, n_grid=n_grid)
        t2 = time.perf_counter()
        if not gmu.all_stable:
            bad = gmu.points[~gmu.stable].tolist()
            raise SynthesisError(f"dkd iteration {it}: frozen closed loop unstable at normalised "
                                 f"{list(gmu.names)} = {bad} although gamma = {res.gamma:.4g}")
        if gmu.peak_upper > res.gamma * (1 + 1e-3) + 1e-9:
            raise SynthesisError(f"dkd iteration {it}: mu peak {gmu.peak_upper:.6g} exceeds the LPV "
                                 f"certificate gamma {res.gamma:.6g} (inconsistent scalings)")
        env = gmu.envelope
        it_rec = DKDIteration(
            index=it, gamma=float(res.gamma), gamma_opt=float(res.gamma_opt),
            mu_upper=gmu.peak_upper, mu_lower=gmu.peak_lower,
            mu_upper_centre=gmu.centre_peak_upper, mu_peak_omega=(float('inf') if gmu.inf_upper.max() > env.peak_upper
                           else env.peak_omega),
            worst_theta=dict(zip(gmu.names, gmu.points[gmu.worst].tolist())),
            controller_order=K.nstates, fit_orders={k: f.order for k, f in fits.items()},
            fit_errors_db={k: float(f.max_err_db) for k, f in fits.items()},
            times_s={"synthesis": t1 - t0, "mu": t2 - t1, "fit": 0.0, "total": 0.0},
            mu=gmu, controller=K, synthesis=res, fits=dict(fits), retries=tuple(retries))
        step(base + 2, f"it {it}: mu {gmu.peak_upper:.4g} (lower {gmu.peak_lower:.4g}); fitting")
        prev = history[-1].mu_upper if history else np.inf
        history.append(it_rec)
        if it_rec.mu_upper > prev * (1 - stop_rtol):
            _finish(it_rec, t0, t2)
            stop = (f"mu no longer decreases: {it_rec.mu_upper:.6g} after iteration {it} vs "
                    f"{prev:.6g} before")
            break
        if it < iterations:
            fits, D, B = fit_dscales(gmu, plant, order=fit_order, max_order=max_fit_order,
                                     tol_db=fit_tol_db)
            # lower-order alternatives, used only if the synthesis fails numerically (recorded)
            refits = [fit_dscales(gmu, plant, order=o, max_order=o, tol_db=fit_tol_db,
                                  data=(D, B))[0]
                      for o in range(max(f.order for f in fits.values()) - 1, -1, -1)]
            if damped_retry:
                refits.append(fit_dscales(gmu, plant, order=fit_order, max_order=max_fit_order,
                                          tol_db=fit_tol_db, damping=0.5, data=(D, B))[0])
        _finish(it_rec, t0, t2)
    best = int(np.argmin([h.mu_upper for h in history])) + 1
    if bar is not None:
        bar.update(bar.total - bar.n)
        bar.set_postfix_str(f"best mu {history[best - 1].mu_upper:.4g} (iteration {best})")
        bar.close()
    note = (f"frozen scheduling grid of {n_grid} points per parameter over the normalised "
            f"envelope [-1, 1] (max taken over {len(history[0].mu.points)} points), "
            f"{w.size} frequencies {w[0]:.3g}..{w[-1]:.3g} rad/s")
    return DKDResult(controller=history[best - 1].controller, best=best, history=tuple(history),
                     stop_reason=stop, grid_note=note)


def _synthesise(plant, fits, refits, delta, synth_kwargs, it):
    """LPV synthesis on the plant scaled by ``fits``; on a numerical failure, retry with the
    lower-order fits in ``refits`` (each failure is returned in ``retries``)."""
    retries = []
    for cand in [fits] + list(refits):
        scaled = scale_plant(plant, cand)
        pd = scaled.plant_data()
        for dl in (delta, 3.0 * delta, delta / 3.0):
            try:
                res = lpv_hinf(pd, delta=dl, **(synth_kwargs or {}))
                return res, scaled, cand, retries
            except (SynthesisError, ValueError) as exc:
                # ValueError: lpv_hinf's violation check on a solve without a solution;
                # recorded like a solver failure
                retries.append(f"{type(exc).__name__} at fit orders "
                               f"{ {k: f.order for k, f in cand.items()} }, delta {dl:g} "
                               f"({scaled.lft.nstates} plant states): {str(exc)[:300]}")
    raise SynthesisError(f"dkd iteration {it}: LPV synthesis failed on the scaled plant for every "
                         "fit order tried: " + " | ".join(retries))


@dataclass(frozen=True, eq=False)
class RateKStep:
    """A rate-bounded K-step: the fitted controller LFT and its synthesis levels."""

    controller: LFTSystem
    gamma: float
    gamma_opt: float
    design: object


def _synthesise_rate(plant, fits, refits, delta, rates, options, it, say):
    """Rate-bounded synthesis on the plant scaled by ``fits`` (lower-order fits on failure)."""
    retries = []
    for cand in [fits] + list(refits):
        scaled = scale_plant(plant, cand)
        try:
            d = rate_bounded_design(scaled, rates, delta=max(delta, 1e-3), verify=False,
                                    frozen_bound=False, progress=say, **options)
            return (RateKStep(d.controller, d.synthesis.gamma, d.synthesis.gamma_opt, d), scaled,
                    cand, retries)
        except SynthesisError as exc:
            retries.append(f"{type(exc).__name__} at fit orders "
                           f"{ {k: f.order for k, f in cand.items()} } ({scaled.lft.nstates} "
                           f"plant states): {str(exc)[:300]}")
    raise SynthesisError(f"dkd iteration {it}: rate-bounded synthesis failed on the scaled plant "
                         "for every fit order tried: " + " | ".join(retries))


def _finish(rec, t0, t2):
    t3 = time.perf_counter()
    rec.times_s["fit"] = t3 - t2
    rec.times_s["total"] = t3 - t0
