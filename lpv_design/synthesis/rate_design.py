"""Rate-bounded design of a shippable controller: synthesis, exact LFT, certificate.

1. :func:`~lpv_design.synthesis.rate_bounded.rate_bounded_hinf` gives the controller as
   a rational function of θ (polynomial controller variables; no θ̇ needed);
2. :func:`controller_lft` realises it as an lpv-lft/1 controller LFT: its denominator
   ``I − Y X(θ)`` exactly, its polynomial numerator by a least-squares fit checked at
   points the fit never saw; ``scheduler_node`` runs the file unchanged;
3. :func:`~lpv_design.synthesis.rate_analysis.certify` certifies the closed loop of the
   *shipped* plant and controller LFTs, on a grid twice as dense, between its points and
   by time-varying simulation.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from lpv_design.errors import SynthesisError
from lpv_design.lft import LFTSystem, Signal, from_matrix, star
from lpv_design.modeling.fit import monomial_matrix
from lpv_design.modeling.polynomial import evaluate_polynomial, lft_from_polynomial
from lpv_design.synthesis.plant import GeneralizedPlant, closed_loop, open_uncertainty
from lpv_design.synthesis.rate_analysis import certify
from lpv_design.synthesis.rate_basis import RateBounds, midpoints, unit_grid
from lpv_design.synthesis.rate_bounded import (RateBoundedResult, frozen_gamma_max,
                                               rate_bounded_hinf)

__all__ = ["RateDesign", "controller_lft", "lyapunov_coordinates", "rate_bounded_design",
           "certify_controller",
           "FIT_TOLERANCE"]

#: relative error of the controller numerator's polynomial fit (at points the fit never saw)
#: below which the degree is not raised further
FIT_TOLERANCE = 1e-8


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
                "rate_synthesis": s.method, "controller_variables_fit": s.controller_fit,
                "design_grid_points": int(len(s.thetas)), "basis_degree": s.basis.degree,
                "gamma": float(s.gamma), "gamma_opt": float(s.gamma_opt),
                "frozen_gamma_max": self.frozen_gamma_max, "fit": self.fit,
                "certified": self.certificate}


def _monomials(k, degree, per_parameter):
    """Exponents with total degree <= ``degree`` and each exponent <= ``per_parameter``."""
    return [e for e in itertools.product(range(per_parameter + 1), repeat=k) if sum(e) <= degree]


def controller_lft(result: RateBoundedResult, plant: GeneralizedPlant, degree=8,
                   fit_grid=None, tolerance=FIT_TOLERANCE):
    """The synthesised controller as an lpv-lft/1 controller LFT.

    With ``W(θ) = Mᵀ = I − Y X(θ)`` the controller is ``[[A_K, B_K], [C_K, D_K]] =
    N(θ) diag(W(θ)⁻¹, I)`` with a numerator ``N = [[N_A, B_K], [N_C, D_K]]`` that is a
    polynomial when the plant is (the recovery formulas are products of the plant
    matrices, ``X(θ)`` and the controller variables). So the LFT realises::

        ẋ_K = N_A(θ) w / s + B_K(θ) y,   u = N_C(θ) w / s + D_K(θ) y,   w = s x_K + Y X(θ) w

    (``s`` balances the size of ``N_A, N_C`` against ``Y X``; in the coordinates of
    :func:`lyapunov_coordinates`) exactly in ``X(θ)`` (the denominator), and ``N(θ)`` from a least-squares polynomial
    fit on a ``fit_grid`` grid: the lowest total degree (up to ``degree``) whose error at
    the cell centres of that grid, which the fit never saw, is below ``tolerance``
    relative to the largest entry (exact for polynomial plants; otherwise the error is
    reported). The closed LFT is then compared with the synthesised controller at those
    centres.

    Parameters
    ----------
    result : RateBoundedResult
    plant : GeneralizedPlant
        Gives the scheduling blocks and the signal names (controller inputs = measured
        outputs, outputs = control inputs).
    degree : int
        Largest total degree of the numerator's monomials.
    fit_grid : int, optional
        Sample points per parameter (default twice the design grid's density,
        ``2 (n - 1) + 1``; each parameter's degree is at most ``fit_grid - 1``).
    tolerance : float

    Returns
    -------
    (LFTSystem, dict)
        The LFT and ``degree``, ``fit_grid``, ``max_rel_error`` (numerator fit residual on
        the fit grid), ``held_out_rel_error`` (the closed LFT against the synthesised
        controller at the cell centres), ``order`` (LFT order per block).
    """
    blocks = list(plant.scheduling_blocks)
    k = len(blocks)
    outs = {s.name: s for s in plant.lft.outputs}
    ins = {s.name: s for s in plant.lft.inputs}
    kin = [outs[n] for n in plant.measured_outputs]
    kout = [ins[n] for n in plant.control_inputs]
    Y = result.coefficients["Y"]
    n = Y.shape[0]
    ny, nu = len(kin), len(kout)

    T = lyapunov_coordinates(result)
    Ti = np.linalg.inv(T)
    YT = Ti @ Y                     # the denominator in the shipped coordinates: Ti Y X(θ) T

    def sampled(thetas):
        """Controllers [[A_K, B_K], [C_K, D_K]] (shipped coordinates) and numerators N."""
        frozen, numer = [], []
        for theta in thetas:
            AK, BK, CK, DK = result.controller_at(theta)
            AK, BK, CK = Ti @ AK @ T, Ti @ BK, CK @ T
            W = np.eye(n) - YT @ result.lyapunov_x(theta) @ T
            frozen.append(np.block([[AK, BK], [CK, DK]]))
            numer.append(np.block([[AK @ W, BK], [CK @ W, DK]]))
        return np.stack(frozen), np.stack(numer)

    states = [f"xk{i}" for i in range(n)]
    if k == 0:
        K0 = sampled([np.zeros(0)])[0][0]
        return (LFTSystem(K0[:n, :n], K0[:n, n:], K0[n:, :n], K0[n:, n:], [], kin, kout, states),
                {"degree": 0, "fit_grid": 1, "max_rel_error": 0.0, "held_out_rel_error": 0.0,
                 "order": {}})
    n_design = int(round(len(result.thetas) ** (1.0 / k)))
    n_fit = 2 * (n_design - 1) + 1 if fit_grid is None else int(fit_grid)
    if n_fit < 2:
        raise SynthesisError(f"fit grid must be >= 2 points per parameter, got {fit_grid!r}")
    thetas, centres = unit_grid(k, n_fit), midpoints(k, n_fit)
    frozen, values = sampled(thetas)
    frozen_held, held_values = sampled(centres)
    # w = s W⁻¹ x_K: s balances the numerator's w columns N_A, N_C against the denominator
    # Y X(θ) (both can be ~1e5-1e8 apart; the realisation's rank decisions are relative)
    den = max(float(np.abs(YT @ result.lyapunov_x(th) @ T).max()) for th in thetas)
    s_w = max(float(np.abs(values[:, :, :n]).max()), 1e-300) / max(den, 1e-300)
    values[:, :, :n] /= s_w
    held_values[:, :, :n] /= s_w
    scale = max(float(np.abs(values).max()), 1e-300)

    def worst(poly, points, reference):
        return max(float(np.abs(evaluate_polynomial(poly, th) - v).max())
                   for th, v in zip(points, reference)) / scale

    for deg in range(0, max(0, int(degree)) + 1):
        mons = _monomials(k, deg, n_fit - 1)
        coef = np.linalg.lstsq(monomial_matrix(thetas, mons),
                               values.reshape(len(values), -1), rcond=None)[0]
        poly = {tuple(e): c.reshape(values.shape[1:]) for e, c in zip(mons, coef)}
        if worst(poly, centres, held_values) <= tolerance:
            break
    resid = worst(poly, thetas, values)
    coef[np.abs(coef) < 1e-13 * scale] = 0.0        # exact zeros let the realisation shrink
    X = dict(zip(result.basis.exponents, result.coefficients["X"]))
    coefficients = {}
    for e, c in zip(mons, coef):
        Nm = c.reshape(n + nu, n + ny)
        S = np.zeros((2 * n + nu, 2 * n + ny))      # rows x_K', u, w_out; cols x_K, y, w_in
        S[:n, n:n + ny] = Nm[:n, n:]
        S[:n, n + ny:] = Nm[:n, :n]
        S[n:n + nu, n:n + ny] = Nm[n:, n:]
        S[n:n + nu, n + ny:] = Nm[n:, :n]
        coefficients[tuple(e)] = S
    for e, Xe in X.items():
        S = coefficients.setdefault(tuple(e), np.zeros((2 * n + nu, 2 * n + ny)))
        S[n + nu:, n + ny:] += YT @ Xe @ T
    zero = tuple([0] * k)
    coefficients.setdefault(zero, np.zeros((2 * n + nu, 2 * n + ny)))[n + nu:, :n] += \
        s_w * np.eye(n)
    w_in = [Signal(f"w{i}", "1") for i in range(n)]
    w_out = [Signal(f"w{i}_out", "1") for i in range(n)]
    like = LFTSystem(np.zeros((n, n)), np.zeros((n, ny + n)), np.zeros((nu + n, n)),
                     np.zeros((nu + n, ny + n)), [], kin + w_in, kout + w_out, states)
    open_w = lft_from_polynomial(coefficients, blocks, like)
    lft = star(open_w, from_matrix(np.eye(n)), n, n)
    lft = LFTSystem(lft.A, lft.B, lft.C, lft.D, lft.blocks, kin, kout, states)
    missing = [b for b in blocks if b.name not in {x.name for x in lft.blocks}]
    if missing:       # the controller does not depend on a parameter: keep an inert block
        lft = _with_inert_blocks(lft, missing)
    k_scale = max(float(np.abs(frozen).max()), 1e-300)
    realised = max(float(np.abs(lft.close({b.name: float(t) for b, t in zip(blocks, th)},
                                          normalised=True).system_matrix() - K).max())
                   for th, K in zip(centres, frozen_held)) / k_scale
    info = {"degree": deg, "fit_grid": n_fit, "max_rel_error": resid,
            "held_out_rel_error": realised,
            "order": {b.name: b.size for b in lft.blocks}}
    return lft, info


def lyapunov_coordinates(result: RateBoundedResult):
    """Controller state transformation ``x_K = T x̃`` of the shipped LFT.

    The recovery formulas put the controller in the coordinates where the closed-loop
    Lyapunov matrix is ``P = [[Y, I], [I, W]]``, ``W = X (Y X − I)⁻¹``. For the explicit
    method W is badly scaled (eigenvalues several decades apart on the F-16), which stalls
    the rate-bounded analysis of the shipped loop; ``T = W(0)^{-1/2}`` makes that block the
    identity at the envelope centre (the transfer function is unchanged). The joint method's
    ridge keeps its realisation moderate: ``T = I``.
    """
    Y = result.coefficients["Y"]
    n = Y.shape[0]
    if result.method != "explicit" or n == 0:
        return np.eye(n)
    X0 = result.lyapunov_x(np.zeros(result.thetas.shape[1]))
    W = X0 @ np.linalg.inv(Y @ X0 - np.eye(n))
    ev, V = np.linalg.eigh(0.5 * (W + W.T))
    if ev.min() <= 0:
        raise SynthesisError(f"explicit controller: the Lyapunov block W(0) is not positive "
                             f"definite (smallest eigenvalue {ev.min():.3g})")
    return V @ np.diag(ev ** -0.5) @ V.T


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
                        delta=0.05, fit_degree=8, controller_degree=None, fit_grid=None,
                        verify=True, frozen_bound=True, method="joint", certify_grid=None,
                        progress=None,
                        **certify_kwargs) -> RateDesign:
    """Synthesis + LFT fit + certificate of the shipped controller.

    ``method`` is :func:`~lpv_design.synthesis.rate_bounded.rate_bounded_hinf`'s;
    ``certify_grid`` (default ``grid``) is the certificate's grid size n (its SDP uses
    ``2 (n − 1) + 1`` points per parameter).

    Raises
    ------
    SynthesisError
        From the synthesis, or when the fitted controller's closed loop cannot be certified.
    """
    say = progress or (lambda m: None)
    pd = plant.plant_data()
    res = rate_bounded_hinf(pd, rates, grid=grid, basis_degree=basis_degree, delta=delta,
                            controller_degree=controller_degree, method=method, progress=say)
    K, fit = controller_lft(res, plant, degree=fit_degree, fit_grid=fit_grid)
    say(f"controller LFT: {K.nstates} states, blocks {fit['order']}, fit degree "
        f"{fit['degree']} on a {fit['fit_grid']}-point grid per parameter, relative fit "
        f"error {fit['max_rel_error']:.3g} (cell centres {fit['held_out_rel_error']:.3g})")
    fmax = None
    if frozen_bound:
        fmax = float(frozen_gamma_max(pd, res.thetas)[0])
        say(f"frozen_gamma_max (pointwise LTI gamma_opt over the design grid) = {fmax:.6g}")
    cert = None
    if verify:
        cert = certify_controller(plant, K, rates,
                                  design_grid=grid if certify_grid is None else certify_grid,
                                  basis_degree=basis_degree,
                                  progress=say, **certify_kwargs)
    if cert is not None and not np.isfinite(cert["gamma"]):
        raise SynthesisError(f"the fitted controller LFT is not certified (gamma "
                             f"{cert['gamma']}); raise --fit-degree or --design-grid")
    return RateDesign(K, res, fit, cert, fmax)
