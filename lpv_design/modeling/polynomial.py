"""LFT realisations of matrix-valued multivariate polynomials.

``P(theta) = sum_e C_e theta_1^e_1 ... theta_k^e_k`` (normalised parameters)
is realised as a constant-matrix LFT ``Fu(N, blockdiag(theta_i I_{r_i}))`` by
recursive factoring: the terms containing a chosen parameter ``theta_j`` are
written ``U_j theta_j H_j(theta)`` (left factoring, ``U_j`` an orthonormal
basis of their column space) or ``H_j(theta) theta_j V_j`` (right factoring,
row space), and ``H_j`` is realised the same way. Every parameter order and
both factoring sides are tried and the smallest result after n-D Kalman
reduction (:func:`lpv_design.reduce.nd_kalman_reduce`) is kept.
"""

from __future__ import annotations

from itertools import permutations
from typing import Mapping, Sequence

import numpy as np

from lpv_design.lft import (Block, LFTSystem, from_matrix, parallel, scalar_block_system,
                            series)
from lpv_design.reduce import nd_kalman_reduce

_RANK_TOL = 1e-12


def _clean(coefficients, nvars):
    terms = {}
    shape = None
    for exps, mat in coefficients.items():
        exps = tuple(int(e) for e in exps)
        if len(exps) != nvars or min(exps, default=0) < 0:
            raise ValueError(f"monomial exponents {exps} must be {nvars} integers >= 0")
        mat = np.atleast_2d(np.asarray(mat, dtype=float))
        if shape is None:
            shape = mat.shape
        elif mat.shape != shape:
            raise ValueError(f"coefficient of {exps} has shape {mat.shape}, expected {shape}")
        if not np.all(np.isfinite(mat)):
            raise ValueError(f"coefficient of {exps} has non-finite entries")
        terms[exps] = terms.get(exps, 0) + mat
    if shape is None:
        raise ValueError("polynomial has no terms")
    return terms, shape


def _basis(stack, tol):
    U, s, _ = np.linalg.svd(stack, full_matrices=False)
    return U[:, s > tol * max(1.0, s[0] if s.size else 0.0)]


def _realise(terms, shape, blocks, order, side):
    """Constant-matrix LFT of the polynomial (recursive factoring)."""
    p, m = shape
    zero = tuple(0 for _ in blocks)
    const = terms.get(zero, np.zeros(shape))
    result = from_matrix(const)
    remaining = {e: c for e, c in terms.items() if e != zero and np.any(c)}
    for j in order:
        group = {e: c for e, c in remaining.items() if e[j] > 0}
        if not group:
            continue
        for e in group:
            del remaining[e]
        reduced = {tuple(x - (1 if i == j else 0) for i, x in enumerate(e)): c
                   for e, c in group.items()}
        if side == "left":
            U = _basis(np.hstack(list(reduced.values())), _RANK_TOL)
            inner = {e: U.T @ c for e, c in reduced.items()}
            h = _realise(inner, (U.shape[1], m), blocks, order, side)
            term = series(series(h, scalar_block_system(blocks[j].with_size(U.shape[1]))),
                          from_matrix(U))
        else:
            V = _basis(np.vstack(list(reduced.values())).T, _RANK_TOL).T
            inner = {e: c @ V.T for e, c in reduced.items()}
            h = _realise(inner, (p, V.shape[0]), blocks, order, side)
            term = series(series(from_matrix(V), scalar_block_system(blocks[j].with_size(
                V.shape[0]))), h)
        result = parallel(result, term)
    return result


def naive_order(coefficients):
    """LFT order of the monomial-by-monomial realisation (for comparison).

    Each monomial ``C theta^e`` costs ``|e| * rank(C)`` repetitions.
    """
    return int(sum(sum(e) * np.linalg.matrix_rank(np.atleast_2d(c))
                   for e, c in coefficients.items() if np.any(c)))


def polynomial_matrix_lft(coefficients: Mapping[tuple, np.ndarray],
                          parameters: Sequence[Block]) -> LFTSystem:
    """Smallest LFT found for a matrix polynomial in normalised parameters.

    Parameters
    ----------
    coefficients : mapping exponent tuple -> (p, m) array
        One exponent per parameter (in the order of ``parameters``).
    parameters : sequence of Block
        Scheduling (or real uncertainty) blocks; their ``size`` is ignored.

    Returns
    -------
    LFTSystem
        State-less, ``Fu(N, Theta) = P(theta)``, blocks in the order of
        ``parameters`` (blocks of parameters that do not appear are dropped).
    """
    blocks = [b.with_size(1) for b in parameters]
    terms, shape = _clean(coefficients, len(blocks))
    best = None
    for order in permutations(range(len(blocks))):
        for side in ("left", "right"):
            cand, _ = nd_kalman_reduce(_realise(terms, shape, blocks, order, side))
            if best is None or cand.order < best.order:
                best = cand
    by_name = {b.name: b for b in best.blocks}
    ordered = [by_name[b.name] for b in blocks if b.name in by_name]
    return _reorder_blocks(best, ordered)


def _reorder_blocks(lft, blocks):
    sl = lft.block_slices()
    n = lft.nstates
    cols = list(range(n)) + [n + k for b in blocks for k in range(sl[b.name][0].start,
                                                                    sl[b.name][0].stop)]
    rows = list(range(n)) + [n + k for b in blocks for k in range(sl[b.name][1].start,
                                                                    sl[b.name][1].stop)]
    M = lft.system_matrix()
    nbi, nbo = lft.n_block_in, lft.n_block_out
    cols += list(range(n + nbi, M.shape[1]))
    rows += list(range(n + nbo, M.shape[0]))
    M = M[np.ix_(rows, cols)]
    return LFTSystem(M[:n, :n], M[:n, n:], M[n:, :n], M[n:, n:], blocks, lft.inputs,
                     lft.outputs, lft.states, lft.dt)


def lft_from_polynomial(coefficients: Mapping[tuple, np.ndarray], parameters: Sequence[Block],
                        like: LFTSystem) -> LFTSystem:
    """LFT-LPV system whose full system matrix is a polynomial in the parameters.

    Parameters
    ----------
    coefficients : mapping exponent tuple -> array
        Coefficients of ``[[A, B], [C, D]]`` of ``like`` (block channels of
        ``like`` included), shape ``(n + n_block_out + ny, n + n_block_in + nu)``.
    parameters : sequence of Block
        Scheduling blocks (physical metadata used, size ignored).
    like : LFTSystem
        Gives the state count, names, sample time and existing blocks
        (e.g. uncertainty channels kept as they are).

    Returns
    -------
    LFTSystem
        Blocks: the parameter blocks first, then ``like``'s blocks; reduced by
        n-D Kalman reduction.
    """
    names = {b.name for b in like.blocks}
    clash = [b.name for b in parameters if b.name in names]
    if clash:
        raise ValueError(f"parameters {clash} already are blocks of the template system")
    n = like.nstates
    full_shape = like.system_matrix().shape
    for e, c in coefficients.items():
        if np.shape(np.atleast_2d(c)) != full_shape:
            raise ValueError(f"coefficient of {tuple(e)} has shape {np.shape(c)}, the template's "
                             f"system matrix is {full_shape}")
    mat = polynomial_matrix_lft(coefficients, parameters)
    # mat: [theta channels; x; like-blocks; u] -> [theta; xdot; like-blocks; y]
    nth_in, nth_out = mat.n_block_in, mat.n_block_out
    Mfull = mat.D
    # reorder into LFT layout: states first, then theta channels, then like's channels
    rows = list(range(nth_out, nth_out + n)) + list(range(nth_out)) + \
        list(range(nth_out + n, Mfull.shape[0]))
    cols = list(range(nth_in, nth_in + n)) + list(range(nth_in)) + \
        list(range(nth_in + n, Mfull.shape[1]))
    M = Mfull[np.ix_(rows, cols)]
    blocks = list(mat.blocks) + list(like.blocks)
    out = LFTSystem(M[:n, :n], M[:n, n:], M[n:, :n], M[n:, n:], blocks, like.inputs,
                    like.outputs, like.states, like.dt)
    return nd_kalman_reduce(out)[0]


def evaluate_polynomial(coefficients: Mapping[tuple, np.ndarray], theta) -> np.ndarray:
    """Direct evaluation ``sum_e C_e prod theta_i^e_i`` (the independent reference)."""
    theta = np.asarray(theta, dtype=float)
    total = None
    for e, c in coefficients.items():
        term = np.prod(theta ** np.asarray(e)) * np.asarray(c, dtype=float)
        total = term if total is None else total + term
    return total


def normalise_polynomial(coefficients: Mapping[tuple, np.ndarray], centers, half_ranges):
    """Re-express a polynomial in physical ``p`` as one in ``theta = (p - c) / h``.

    Substitutes ``p_i = c_i + h_i theta_i`` and expands binomially.

    Returns
    -------
    dict exponent tuple -> array
    """
    from math import comb

    centers = np.asarray(centers, dtype=float)
    half_ranges = np.asarray(half_ranges, dtype=float)
    out = {}
    for e, c in coefficients.items():
        c = np.asarray(c, dtype=float)
        for sub in np.ndindex(*[k + 1 for k in e]):
            factor = 1.0
            for i, (k, j) in enumerate(zip(e, sub)):
                factor *= comb(k, j) * centers[i] ** (k - j) * half_ranges[i] ** j
            out[sub] = out.get(sub, 0.0) + factor * c
    return out
