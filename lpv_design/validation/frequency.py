"""Frequency-domain (in)validation of an uncertain LFT model at frozen scheduling.

Setting (docs/method.md §5 at one frequency ``omega``; paper 2 §V)::

    xi = Delta eta,      eta = M11 xi + M12 u,      y = M21 xi + M22 u + w

with ``M(z)`` the frozen model (scheduling blocks closed, uncertainty block
channels kept open), discretised with a zero-order hold at the data sample
time and evaluated at ``z = exp(j omega dt)``. Additive output noise ``w``.
Weights: ``Delta = W_Delta(omega) Delta_n``, ``w = W_w(omega) w_n``.

Per frequency the *validation level* is

    gamma(omega) = min { g : exists Delta_n, w_n with ||Delta_n|| <= g,
                         ||w_n|| <= g, reproducing (U, Y) },

the smallest common scaling of the weights that explains the data. The
model (with its weights) is invalidated iff ``gamma(omega) > 1`` at some
frequency.

Unknowns: ``x = [xi; 1]`` (``w`` is eliminated, ``w = W_w^-1 (e - M21 W_Delta
xi)``, ``e = Y - M22 U``). Each constraint is a Hermitian form in ``x``:
``q_k(x) = |xi_k|^2 - g |eta_k|^2 <= 0`` per block, ``q_w(x) = |w|^2 - g <= 0``.
The S-procedure certificate of *infeasibility* at level ``g`` is
``sum_i tau_i Q_i(g) >= E`` with ``tau_i >= 0`` (``E`` picks the constant
coordinate).

* Full block (one complex ``Delta`` over all channels): two constraints, so
  the complex S-procedure is lossless and the certificate is exact. With
  ``tau = (s, 1-s)`` the best level is ``gamma^2 = max_s lambda_min(A_s, B_s)``
  (generalised eigenvalue of the pencil ``A_s - g B_s``, quasi-concave in
  ``s``): computed for all frequencies at once with batched eigenvalue
  problems (:func:`gamma_full_block`). The minimising eigenvector is an
  explicit ``(Delta, w)`` witness, so every frequency carries a lower bound
  (certificate) and an upper bound (witness); their gap is reported.
* Structured ``Delta`` (real / complex scalar blocks, full blocks): one
  multiplier per block (D-scales, plus G-scales for real blocks). The
  certificate is only *sufficient* for invalidation: it gives a lower bound
  ``gamma_S <= gamma``; an upper bound comes from an explicit structured
  witness found by local optimisation. The gap is reported per frequency.
  Solved with a CVXPY problem built once with parameters and re-solved for
  every frequency and bisection step (:func:`gamma_sdp`).

Frequency data come from periodic (multisine) excitation with the transient
periods discarded (:func:`frequency_data`), see docs/validation.md.

The pieces live in modules by job: :mod:`~lpv_design.validation.spectra` (frequency data),
:mod:`~lpv_design.validation.forms` (structure, frozen model, quadratic forms),
:mod:`~lpv_design.validation.exact_levels` (full block, real scalar),
:mod:`~lpv_design.validation.certificate` (SDP certificates) and
:mod:`~lpv_design.validation.witnesses` (structured witnesses); this module is the test
(:func:`validate`) and the public API of all of them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from lpv_design.errors import DataError, LPVError
from lpv_design.validation.certificate import ValidationSolverError, gamma_sdp
from lpv_design.validation.exact_levels import (GammaResult, gamma_full_block,
                                                gamma_real_scalar, pencil_level,
                                                real_scalar_closed_form)
from lpv_design.validation.forms import (BlockSpec, Forms, FrozenModel, build_forms, frozen_model,
                                         full_block, gram)
from lpv_design.validation.spectra import (FrequencyData, excited_bins, frequency_data,
                                           multisine, noise_coverage, noise_sigma, smooth_sigma)
from lpv_design.validation.witnesses import structured_witness


# ---------------------------------------------------------------------------
# the public test
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class FrequencyValidation:
    """Outcome of the frequency-domain test.

    Attributes
    ----------
    omega : ndarray (nf,)
        [rad/s].
    gamma : ndarray (nf,)
        Certified level per frequency (lower bound on the true level).
    gamma_upper : ndarray (nf,)
        Witness level per frequency (upper bound).
    invalidated : bool
        ``max(gamma) > 1 + tol``: some frequency is *certified* inconsistent.
    inconclusive : ndarray of bool
        Frequencies with ``gamma <= 1 + tol < gamma_upper`` (structured gap).
    gamma_max : float
    method : str
    tol : float
    solve_time_s : float
    notes : tuple of str
    """

    omega: np.ndarray
    gamma: np.ndarray
    gamma_upper: np.ndarray
    invalidated: bool
    inconclusive: np.ndarray
    gamma_max: float
    method: str
    tol: float
    solve_time_s: float
    notes: tuple = ()
    gamma_relaxed: np.ndarray | None = None
    structure: str = "full"

    def summary(self):
        """JSON-ready dict (CLI output)."""
        out = {"invalidated": bool(self.invalidated), "gamma_max": float(self.gamma_max),
               "frequencies": self.omega.tolist(), "gamma": self.gamma.tolist(),
               "gamma_upper": [float(x) if np.isfinite(x) else None for x in self.gamma_upper],
               "method": self.method, "structure": self.structure,
               "solve_time_s": float(self.solve_time_s), "tolerance": self.tol,
               "inconclusive_frequencies": self.omega[self.inconclusive].tolist(),
               "notes": list(self.notes)}
        if self.gamma_relaxed is not None:
            out["gamma_complex_relaxation"] = self.gamma_relaxed.tolist()
            out["gamma_complex_relaxation_max"] = float(np.max(self.gamma_relaxed))
        return out


def resolve_structure(structure, blocks):
    """``"auto"`` -> ``"structured"`` when some block is a real scalar, else ``"full"``.

    Parameters
    ----------
    structure : {"auto", "full", "structured"}
    blocks : sequence of BlockSpec
    """
    if structure == "auto":
        return "structured" if any(b.kind == "real_scalar" for b in blocks) else "full"
    if structure not in ("full", "structured"):
        raise ValueError(f"structure must be 'auto', 'full' or 'structured', got {structure!r}")
    return structure


def validate(model, data, wdelta=1.0, wnoise=None, structure="full", tol=1e-3,
             coverage_alpha=1e-3, method="auto", rtol=1e-4, bar=None):
    """Frequency-domain (in)validation of ``model`` by ``data``.

    Parameters
    ----------
    model : FrozenModel
    data : FrequencyData
    wdelta : float, array or dict
        ``|W_Delta(omega)|`` (see :func:`build_forms`); 0 = no uncertainty.
    wnoise : float or array, optional
        ``|W_w(omega)|`` in the units of ``data.Y``. Default: the noise level
        estimated from the period-to-period scatter (smoothed over 5 bins)
        times the coverage factor :func:`noise_coverage` for
        ``coverage_alpha``.
    structure : {"auto", "full", "structured"}
        One full complex block over all channels (exact for that relaxation)
        or the model's own blocks: the exact closed form for one real scalar
        outside any loop (:func:`gamma_real_scalar`), otherwise the
        S-procedure (sufficient condition, gap reported). ``auto``: the
        model's blocks when one of them is real (:func:`resolve_structure`).
        With the model's blocks the full-block level is kept as
        ``gamma_relaxed`` (what the complex relaxation would admit).
    tol : float
        Invalidated iff ``max gamma > 1 + tol`` (covers the bisection and
        eigenvalue tolerances, which are below ``rtol``).
    method : {"auto", "eig", "sdp", "sdp-naive"}
        Full block: ``auto``/``eig`` = vectorised eigenvalue path, ``sdp`` =
        parameterised CVXPY certificate, ``sdp-naive`` = rebuilt per solve.
    bar : tqdm, optional
        A progress bar of ``data.omega.size`` steps: advanced per frequency by the SDP
        paths, at once by the vectorised ones.

    Returns
    -------
    FrequencyValidation
    """
    t0 = time.perf_counter()
    notes = list(data.notes)
    if wnoise is None:
        sig = noise_sigma(data)
        if not np.isfinite(sig).all():
            raise DataError("noise level cannot be estimated from fewer than 2 periods; "
                            "give the noise weight explicitly")
        c = noise_coverage(data.omega.size, coverage_alpha, data.Y.shape[1])
        wnoise = c * smooth_sigma(sig)
        notes.append(f"noise bound = {c:.3f} x estimated per-bin noise std (coverage "
                     f"alpha={coverage_alpha:g} over {data.omega.size} bins)")
    forms = build_forms(model, data, wdelta, wnoise)
    structure = resolve_structure(structure, forms.structure)
    relaxed = None
    if structure == "full":
        if method in ("auto", "eig"):
            res = gamma_full_block(forms)
        elif method in ("sdp", "sdp-naive"):
            res = gamma_sdp(forms, full_block(forms.structure), rtol=rtol,
                            reuse=method == "sdp", witness=False,
                            upper=gamma_full_block(forms).gamma_upper, bar=bar)
        else:
            raise ValueError(f"method must be auto, eig, sdp or sdp-naive, got {method!r}")
    else:
        full = gamma_full_block(forms)
        relaxed = full.gamma
        if real_scalar_closed_form(forms):
            res = gamma_real_scalar(forms)
            notes.append("real parameter outside any loop: exact real level (closed form)")
        else:
            res = gamma_sdp(forms, rtol=max(rtol, tol), reuse=method != "sdp-naive",
                            lower=full.gamma, bar=bar)
            notes.append(f"structured S-procedure: certified lower bound; witness gap max "
                         f"{float(np.max(res.gap)):.3g}")
        notes.append(f"complex relaxation (one full complex block) would give gamma_max "
                     f"{float(np.max(relaxed)):.4g}")
    if res.n_failed:
        notes.append(f"{res.n_failed} of {res.n_solves + res.n_failed} SDP solves stopped early "
                     f"(counted as 'no certificate': gamma stays a proven lower bound)")
    if bar is not None and res.method not in ("full-block-sdp", "structured-sdp"):
        bar.update(data.omega.size)
    gamma = res.gamma
    gmax = float(np.max(gamma)) if gamma.size else 0.0
    inconc = (gamma <= 1 + tol) & (res.gamma_upper > 1 + tol)
    return FrequencyValidation(data.omega, gamma, res.gamma_upper, bool(gmax > 1 + tol), inconc,
                               gmax, res.method, tol, time.perf_counter() - t0, tuple(notes),
                               relaxed, structure)


__all__ = ["BlockSpec", "Forms", "FrozenModel", "FrequencyData", "FrequencyValidation",
           "GammaResult", "ValidationSolverError", "build_forms", "excited_bins", "frequency_data",
           "frozen_model", "full_block", "gamma_full_block", "gamma_real_scalar", "gamma_sdp",
           "gram", "multisine", "noise_coverage", "noise_sigma", "pencil_level",
           "real_scalar_closed_form", "resolve_structure", "structured_witness", "validate",
           "LPVError"]
