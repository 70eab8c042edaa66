"""Rate-bounded design of a shippable controller: synthesis, LFT fit, certificate.

1. :func:`~lpv_design.synthesis.rate_bounded.rate_bounded_hinf` gives exact frozen
   controllers at the design grid points (no θ̇ needed);
2. :func:`fit_controller_lft` fits them, entry by entry, with polynomials in θ and
   realises the result as an lpv-lft/1 controller LFT (the project's LFT fitting,
   :mod:`lpv_design.modeling.fit`), which ``scheduler_node`` runs unchanged;
3. :func:`~lpv_design.synthesis.rate_analysis.certify` certifies the closed loop of the
   *shipped* plant and controller LFTs, on a grid twice as dense, between its points and
   by time-varying simulation.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from lpv_design.errors import SynthesisError
from lpv_design.lft import LFTSystem
from lpv_design.modeling.fit import fit_polynomial_lpv
from lpv_design.synthesis.plant import GeneralizedPlant, closed_loop, open_uncertainty
from lpv_design.synthesis.rate_analysis import certify
from lpv_design.synthesis.rate_basis import RateBounds
from lpv_design.synthesis.rate_bounded import (RateBoundedResult, frozen_gamma_max,
                                               rate_bounded_hinf)

__all__ = ["RateDesign", "fit_controller_lft", "rate_bounded_design", "certify_controller"]


@dataclass(frozen=True, eq=False)
class RateDesign:
    """Outcome of :func:`rate_bounded_design`.

    Attributes
    ----------
    controller : LFTSystem
        The shipped controller LFT (scheduling blocks = the plant's parameters).
    synthesis : RateBoundedResult
    fit : dict
        ``degree``, ``monomials``, ``max_rel_error`` (largest residual over the grid relative
        to the largest entry), ``order`` (LFT order per block).
    certificate : dict or None
        :func:`~lpv_design.synthesis.rate_analysis.certify` of the shipped closed loop.
    frozen_gamma_max : float or None
    """

    controller: LFTSystem
    synthesis: RateBoundedResult
    fit: dict
    certificate: dict | None
    frozen_gamma_max: float | None

    def meta(self):
        """Controller-file meta: rate bounds, design grid, γ and the certificate."""
        s = self.synthesis
        return {"synthesis": "rate-bounded gridded LPV H-infinity (parameter-dependent X, "
                             "constant Y)",
                "rate_bounds": s.rates.as_dict(), "design_grid": int(round(len(s.thetas) ** (
                    1.0 / max(1, s.thetas.shape[1])))),
                "design_grid_points": int(len(s.thetas)), "basis_degree": s.basis.degree,
                "gamma": float(s.gamma), "gamma_opt": float(s.gamma_opt),
                "frozen_gamma_max": self.frozen_gamma_max, "fit": self.fit,
                "certified": self.certificate}


def _monomials(k, degree, per_parameter):
    """Exponents with total degree <= ``degree`` and each exponent <= ``per_parameter``."""
    return [e for e in itertools.product(range(per_parameter + 1), repeat=k) if sum(e) <= degree]


def fit_controller_lft(result: RateBoundedResult, plant: GeneralizedPlant, degree=4):
    """Fit the design-grid controllers with polynomials in θ: an lpv-lft/1 controller LFT.

    Parameters
    ----------
    result : RateBoundedResult
    plant : GeneralizedPlant
        Gives the scheduling blocks and the signal names (controller inputs = measured
        outputs, outputs = control inputs).
    degree : int
        Total degree of the monomials; each parameter's degree is at most the grid points
        per axis minus one, so ``degree >= k (n - 1)`` interpolates the grid exactly.

    Returns
    -------
    (LFTSystem, dict)
    """
    blocks = list(plant.scheduling_blocks)
    k = len(blocks)
    n_axis = int(round(len(result.thetas) ** (1.0 / k))) if k else 1
    per = max(0, n_axis - 1)
    deg = max(0, min(int(degree), k * per))
    mons = _monomials(k, deg, per)
    outs = {s.name: s for s in plant.lft.outputs}
    ins = {s.name: s for s in plant.lft.inputs}
    kin = [outs[n] for n in plant.measured_outputs]
    kout = [ins[n] for n in plant.control_inputs]
    ctrls = result.controllers()
    systems = [LFTSystem(A, B, C, D, [], kin, kout, [f"xk{i}" for i in range(A.shape[0])])
               for A, B, C, D in ctrls]
    if k == 0:
        return systems[0], {"degree": 0, "monomials": [[]], "max_rel_error": 0.0, "order": {}}
    points = np.stack([[b.physical(t) for b, t in zip(blocks, th)] for th in result.thetas])
    fit = fit_polynomial_lpv(points, systems, blocks, mons)
    lft = fit.lft
    missing = [b for b in blocks if b.name not in {x.name for x in lft.blocks}]
    if missing:       # the controller does not depend on a parameter: keep an inert block
        lft = _with_inert_blocks(lft, missing)
    scale = max(float(np.abs(np.stack([s.system_matrix() for s in systems])).max()), 1e-300)
    info = {"degree": deg, "monomials": [list(e) for e in mons],
            "max_rel_error": float(fit.max_abs.max() / scale),
            "order": {b.name: b.size for b in lft.blocks}}
    return lft, info


def _with_inert_blocks(lft: LFTSystem, blocks):
    """Add size-1 scheduling blocks that connect to nothing (the runtime still reads them)."""
    nb = len(blocks)
    n, nbi, nbo = lft.nstates, lft.n_block_in, lft.n_block_out
    B = np.hstack([np.zeros((n, nb)), lft.B])
    C = np.vstack([np.zeros((nb, n)), lft.C])
    D = np.zeros((nb + lft.D.shape[0], nb + lft.D.shape[1]))
    D[nb:, nb:] = lft.D
    del nbi, nbo
    return LFTSystem(lft.A, B, C, D, [b.with_size(1) for b in blocks] + list(lft.blocks),
                     lft.inputs, lft.outputs, lft.states, lft.dt)


def certify_controller(plant: GeneralizedPlant, controller: LFTSystem, rates: RateBounds,
                       design_grid=5, basis_degree=2, progress=None, **kwargs):
    """Rate-bounded certificate of ``Fl(plant, controller)`` (uncertainty as performance)."""
    cl = open_uncertainty(closed_loop(plant, controller))
    return certify(cl, rates, design_grid=design_grid, basis_degree=basis_degree,
                   progress=progress, **kwargs)


def rate_bounded_design(plant: GeneralizedPlant, rates: RateBounds, grid=5, basis_degree=2,
                        delta=0.05, fit_degree=4, verify=True, frozen_bound=True, progress=None,
                        **certify_kwargs) -> RateDesign:
    """Synthesis + LFT fit + certificate of the shipped controller.

    Raises
    ------
    SynthesisError
        From the synthesis, or when the fitted controller's closed loop cannot be certified.
    """
    say = progress or (lambda m: None)
    pd = plant.plant_data()
    res = rate_bounded_hinf(pd, rates, grid=grid, basis_degree=basis_degree, delta=delta,
                            progress=say)
    K, fit = fit_controller_lft(res, plant, degree=fit_degree)
    say(f"controller LFT: {K.nstates} states, blocks {fit['order']}, fit degree "
        f"{fit['degree']}, max relative fit error {fit['max_rel_error']:.3g}")
    fmax = None
    if frozen_bound:
        fmax = float(frozen_gamma_max(pd, res.thetas)[0])
        say(f"frozen_gamma_max (pointwise LTI gamma_opt over the design grid) = {fmax:.6g}")
    cert = None
    if verify:
        cert = certify_controller(plant, K, rates, design_grid=grid, basis_degree=basis_degree,
                                  progress=say, **certify_kwargs)
    if cert is not None and not np.isfinite(cert["gamma"]):
        raise SynthesisError(f"the fitted controller LFT is not certified (gamma "
                             f"{cert['gamma']}); raise --fit-degree or --design-grid")
    return RateDesign(K, res, fit, cert, fmax)
