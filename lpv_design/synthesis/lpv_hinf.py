"""Gain-scheduled H∞ synthesis for LFT-LPV plants (Apkarian & Gahinet 1995).

Matrix-level core (no LFT objects needed). The plant is partitioned as in
docs/method.md §2::

    inputs  (columns of B, D) = [dθ (Σ r_i) | d (n_d) | u (n_u)]
    outputs (rows of C, D)    = [eθ (Σ r_i) | e (n_e) | y (n_y)]

with ``dθ = Θ eθ``, ``Θ = blockdiag(θ_i I_{r_i})``, ``|θ_i| <= 1``. Uncertainty
(Δ) channels, if any, are part of ``d``/``e`` (treated as unscaled performance
channels, docs/file_format.md, "Channel order and signal roles"); a D-K-D caller scales them on the plant before calling.

Normalisation (see docs/synthesis.md and docs/decisions.md)
------------------------------------------------------------
The default ``normalization="envelope"`` certifies: for every θ(t) with
|θ_i(t)| <= 1 (arbitrarily fast), the closed loop is exponentially stable and
the L2 gain d -> e is below γ. It uses the scaled bounded-real lemma with the
input weight ``diag(L, γ I)`` and output weight ``diag(L, γ^-1 I)`` (L commuting
with Θ). γ then enters the LMIs *linearly* so "minimise γ" is one SDP (no
generalised-eigenvalue problem). ``normalization="spec"`` is docs/method.md §2's
single-γ form (‖Θ‖ <= 1/γ, scaled gain of *all* channels < γ); there γ
multiplies the scalings, so it is minimised by bisection on feasibility SDPs.

Algorithm
---------
1. minimise γ subject to the two projected LMIs (null-space bases N_R, N_S by
   SVD, any rank of D12 / D21) and the couplings [R I; I S] >= 0,
   [L3 I; I J3] >= 0 (one full symmetric block per parameter);
2. re-solve at γ_rec = (1 + δ) γ_opt for a well-conditioned (R, S, L3, J3):
   first the smallest bound t on ‖R‖, ‖S‖, ‖L3‖, ‖J3‖, then, with those bounds
   relaxed to ``bound_relax·t``, the largest ε with S - R^-1 >= ε I and
   J3 - L3^-1 >= ε I (this keeps I - RS far from singular);
3. form the augmented plant P_a (controller scheduling loop as extra I/O),
   X_cl and L_cl from (R, S) and (L3, J3) per parameter;
4. solve the (affine) scaled bounded-real LMI of Fl(P_a, K_a) for
   Ω = [A_K B_K; C_K D_K] with the smallest ‖Ω‖₂ (so the controller poles are
   bounded by ‖A_K‖₂ <= ‖Ω‖₂); optionally ‖Ω‖₂ <= ``omega_bound``.

Modules: :mod:`~lpv_design.synthesis.hinf_types` (plant data, results, helpers),
:mod:`~lpv_design.synthesis.hinf_lmi` (the LMIs), :mod:`~lpv_design.synthesis.hinf_conditioning`
(balancing), :mod:`~lpv_design.synthesis.hinf_gamma` (γ search),
:mod:`~lpv_design.synthesis.hinf_reconstruction` (controller); this module runs the whole
synthesis (:func:`lpv_hinf`) and exports the public API.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg as sla

from lpv_design.errors import SynthesisError
from lpv_design.synthesis.hinf_conditioning import (balance_matrices, balance_states,
                                                    balance_theta_channels)
from lpv_design.synthesis.hinf_gamma import minimize_gamma
from lpv_design.synthesis.hinf_lmi import sym
from lpv_design.synthesis.hinf_reconstruction import (augmented_plant, closed_loop_matrices,
                                                      conditioned_solution, reconstruct_controller)
from lpv_design.synthesis.hinf_types import (ControllerData, GammaResult, PlantData,
                                             SynthesisResult, close_upper, null_space,
                                             theta_matrix)


__all__ = [
    "PlantData",
    "GammaResult",
    "ControllerData",
    "SynthesisResult",
    "minimize_gamma",
    "reconstruct_controller",
    "lpv_hinf",
    "augmented_plant",
    "closed_loop_matrices",
    "null_space",
    "balance_matrices",
    "balance_states",
    "balance_theta_channels",
    "close_upper",
    "theta_matrix",
]
def lpv_hinf(pd: PlantData, delta=0.03, normalization="envelope", method="sdp", margin=None,
             omega_bound=None, gamma_max=1e6, progress=None):
    """Gain-scheduled H∞ controller for an LFT-LPV plant (docs/method.md §2).

    Parameters
    ----------
    pd : PlantData
        Partitioned plant (block channels first, see :class:`PlantData`).
    delta : float
        Back-off: the controller is reconstructed at γ = (1 + delta) γ_opt (>= 0).
    normalization : {'envelope', 'spec'}
        See the module docstring; 'envelope' certifies |θ_i| <= 1 with gain < γ.
    method : {'sdp', 'bisection'}
        How γ is minimised.
    margin : float, optional
        LMI strictness margin.
    omega_bound : float, optional
        Hard bound on ‖[A_K B_K; C_K D_K]‖₂ (so controller LTI-part poles are
        within |p| <= omega_bound rad/s); None: minimised but unbounded.
    gamma_max : float
    progress : callable(str), optional

    Returns
    -------
    SynthesisResult

    Raises
    ------
    InfeasibleError, SynthesisError
    """
    if not (delta >= 0 and np.isfinite(delta)):
        raise SynthesisError(f"delta must be >= 0, got {delta!r}")
    say = progress or (lambda m: None)
    t0 = time.perf_counter()
    pd_orig = pd
    pd, tscale = balance_states(pd)
    pd, _ = balance_theta_channels(pd)
    gr = minimize_gamma(pd, method=method, normalization=normalization, margin=margin,
                        gamma_max=gamma_max, progress=progress)
    t1 = time.perf_counter()
    grec = (1.0 + delta) * gr.gamma
    T_total = np.diag(1.0 / tscale)          # x_work = T_total x
    R0, S0 = gr.R, gr.S
    if delta > 0:
        say(f"conditioning at gamma = (1+{delta:g}) gamma_opt = {grec:.6g}")
        ref = ([gr.R, gr.S] if pd.n else []) + list(gr.L3) + list(gr.J3)
        (R, S, L3, J3), cinfo = conditioned_solution(pd, grec, gr.gamma, normalization, margin,
                                                      ref_mats=ref, progress=progress)
    else:
        R, S, L3, J3 = R0, S0, gr.L3, gr.J3
        cinfo = {}
    t2 = time.perf_counter()
    say("solving the controller LMI")
    ctrl, info = reconstruct_controller(pd, R, S, L3, J3, grec, normalization=normalization,
                                        margin=None, omega_bound=omega_bound)
    t3 = time.perf_counter()
    poles = np.linalg.eigvals(ctrl.A) if ctrl.A.size else np.zeros(0)
    fastest = float(np.abs(poles).max(initial=0.0))
    say(f"controller: order {ctrl.A.shape[0]}, |Omega| = {info['omega_norm']:.4g}, "
        f"fastest LTI-part pole {fastest:.4g} rad/s, cond X_cl = {info['cond_xcl']:.3g}")
    Tfull = sla.block_diag(T_total, np.eye(ctrl.A.shape[0]))
    X_orig = sym(Tfull.T @ info["X_cl"] @ Tfull)
    del pd_orig
    return SynthesisResult(
        controller=ctrl, gamma=grec, gamma_opt=gr.gamma, delta=float(delta),
        normalization=normalization, cond_xcl=info["cond_xcl"], cond_lcl=info["cond_lcl"],
        omega_norm=info["omega_norm"], fastest_pole=fastest,
        times={"gamma": t1 - t0, "conditioning": t2 - t1, "controller": t3 - t2,
               "total": t3 - t0},
        X_cl=X_orig, L_cl=info["L_cl"], gamma_result=gr,
        extra={**cinfo, "cond_M": info["cond_M"], "omega_minimised": info["omega_minimised"],
               "controller_lmi_margin": info["controller_lmi_margin"]})
