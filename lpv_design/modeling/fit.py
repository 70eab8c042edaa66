"""Grids of LTI (or LFT-LTI) models -> least-squares polynomial fits -> LFT-LPV model.

Every entry of the system matrix ``[[A, B], [C, D]]`` is fitted, coefficient
by coefficient, with the same monomials in the normalised scheduling
parameters; the fitted polynomial matrix becomes an LFT with
:func:`lpv_design.modeling.polynomial.lft_from_polynomial`. Entries that do
not vary over the grid are kept constant (they do not cost LFT order).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from lpv_design.lft import Block, LFTSystem
from lpv_design.modeling.polynomial import evaluate_polynomial, lft_from_polynomial

#: an entry is constant over the grid when its spread is below this (relative)
CONSTANT_TOL = 1e-12


@dataclass(frozen=True, eq=False)
class PolynomialFit:
    """Result of :func:`fit_polynomial_lpv`.

    Attributes
    ----------
    lft : LFTSystem
        Fitted, reduced LFT-LPV model.
    coefficients : dict exponent tuple -> array
        Fitted coefficients of the system matrix (normalised parameters).
    rms, max_abs : ndarray
        Per-entry RMS and largest absolute residual over the grid, shaped
        like the system matrix.
    monomials : tuple of tuple
    """

    lft: LFTSystem
    coefficients: dict
    rms: np.ndarray
    max_abs: np.ndarray
    monomials: tuple


def monomial_matrix(theta, monomials):
    """Least-squares design matrix: ``[i, j] = prod_l theta[i, l] ** monomials[j][l]``."""
    return np.stack([np.prod(theta ** np.asarray(e), axis=1) for e in monomials], axis=1)


def fit_polynomial_lpv(points, systems: Sequence[LFTSystem], parameters: Sequence[Block],
                       monomials: Sequence[tuple]) -> PolynomialFit:
    """Least-squares polynomial LPV model from a grid of models.

    Parameters
    ----------
    points : (N, k) array
        Physical parameter values of the grid (one column per parameter,
        in the units of ``parameters``).
    systems : sequence of N LFTSystem
        Same states, I/O and blocks (e.g. uncertainty channels) at each point.
    parameters : sequence of k Block
        Scheduling blocks giving the normalisation.
    monomials : sequence of exponent tuples
        Must include the constant ``(0, ..., 0)``.

    Returns
    -------
    PolynomialFit
    """
    points = np.atleast_2d(np.asarray(points, dtype=float))
    k = len(parameters)
    if points.shape != (len(systems), k):
        raise ValueError(f"points must be {len(systems)}x{k}, got {points.shape}")
    monomials = tuple(tuple(int(x) for x in e) for e in monomials)
    if (0,) * k not in monomials:
        raise ValueError("monomials must include the constant term")
    if len(systems) < len(monomials):
        raise ValueError(f"{len(systems)} grid points cannot determine {len(monomials)} "
                         f"coefficients")
    ref = systems[0]
    mats = np.stack([s.system_matrix() for s in systems])
    for i, s in enumerate(systems):
        if ([b.name for b in s.blocks] != [b.name for b in ref.blocks]
                or s.system_matrix().shape != mats.shape[1:]):
            raise ValueError(f"system {i} does not have the structure of system 0")
    theta = np.stack([b.normalize(points[:, i]) for i, b in enumerate(parameters)], axis=1)
    Phi = monomial_matrix(theta, monomials)
    if np.linalg.matrix_rank(Phi) < len(monomials):
        raise ValueError(f"the grid does not determine the monomials {monomials} "
                         f"(rank {np.linalg.matrix_rank(Phi)})")
    y = mats.reshape(len(systems), -1)
    coef = np.linalg.lstsq(Phi, y, rcond=None)[0]
    spread = np.ptp(y, axis=0)
    constant = spread <= CONSTANT_TOL * np.maximum(1.0, np.abs(y).max(axis=0))
    i0 = monomials.index((0,) * k)
    coef[:, constant] = 0.0
    coef[i0, constant] = y[0, constant]
    coefficients = {e: coef[j].reshape(mats.shape[1:]) for j, e in enumerate(monomials)}
    resid = np.stack([evaluate_polynomial(coefficients, th) for th in theta]) - mats
    lft = lft_from_polynomial(coefficients, parameters, ref.rename())
    return PolynomialFit(lft, coefficients, np.sqrt(np.mean(resid ** 2, axis=0)),
                         np.abs(resid).max(axis=0), monomials)
