"""Order reduction of LFT systems.

n-D Kalman reduction (paper 1, §1): each repeated-scalar block ``delta_j I``
(and the state part, with ``1/s`` or ``1/z`` in the role of ``delta``) is in
turn viewed as the "state" of a one-dimensional system whose inputs and
outputs are all the other channels. Closing that single block gives the
rational function ``D_j + C_j delta (I - A_j delta)^-1 B_j`` of ``delta``;
removing its uncontrollable and unobservable part leaves the function, and
hence the whole LFT, unchanged for every value of every parameter. Sweeps
repeat until no block shrinks. Full complex blocks are not reducible this
way and are left as they are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lpv_design.lft import LFTSystem

#: relative rank tolerance of the Krylov subspaces
DEFAULT_TOL = 1e-10


@dataclass(frozen=True)
class ReductionReport:
    """Sizes before and after reduction: ``{"states": n, block name: repetitions}``."""

    before: dict
    after: dict

    @property
    def order_before(self):
        return sum(v for k, v in self.before.items() if k != "states")

    @property
    def order_after(self):
        return sum(v for k, v in self.after.items() if k != "states")


def _sizes(lft):
    out = {"states": lft.nstates}
    out.update({b.name: b.n_in for b in lft.blocks})
    return out


def _sizes_of(original, reduced):
    sizes = _sizes(reduced)
    return {k: sizes.get(k, 0) for k in _sizes(original)}


def _orth(X, tol):
    if X.size == 0:
        return np.zeros((X.shape[0], 0))
    U, s, _ = np.linalg.svd(X, full_matrices=False)
    return U[:, s > tol]


def _structured_reachable(Aj, Bj, dims, tol):
    """Smallest ``A``-invariant subspace containing ``range(B)`` that splits along ``dims``.

    ``dims`` lists the coordinate index set of each dimension. Returns one
    orthonormal basis per dimension; their direct sum is the subspace.
    """
    bases = [_orth(Bj[idx], tol) for idx in dims]
    while True:
        grown = False
        for j, idx in enumerate(dims):
            images = [Aj[np.ix_(idx, dims[i])] @ bases[i] for i in range(len(dims))
                      if bases[i].shape[1]]
            if not images:
                continue
            W = np.hstack(images)
            V = bases[j]
            W = W - V @ (V.T @ W)
            W = W - V @ (V.T @ W)
            new = _orth(W, tol)
            if new.shape[1] and V.shape[1] < len(idx):
                bases[j] = np.linalg.qr(np.hstack([V, new]))[0][:, : min(len(idx),
                                                                          V.shape[1] + new.shape[1])]
                grown = True
        if not grown:
            return bases


def _dims(lft):
    """Coordinate index sets (into ``[x; block channels]``) of each reducible dimension.

    Returns ``(labels, dims, other_in, other_out)``: label ``"states"`` for the
    state part and the block name otherwise; full complex blocks are not
    reducible and their channels stay external (``other_*``: indices into
    the system matrix's columns/rows beyond the reducible coordinates).
    """
    n = lft.nstates
    labels, rows, cols = ["states"], [list(range(n))], [list(range(n))]
    sl = lft.block_slices()
    ext_in, ext_out = [], []
    for b in lft.blocks:
        si, so = sl[b.name]
        if b.is_scalar:
            labels.append(b.name)
            rows.append([n + k for k in range(so.start, so.stop)])
            cols.append([n + k for k in range(si.start, si.stop)])
        else:
            ext_in += [n + k for k in range(si.start, si.stop)]
            ext_out += [n + k for k in range(so.start, so.stop)]
    return labels, rows, cols, ext_in, ext_out


def nd_kalman_reduce(lft: LFTSystem, tol: float | None = None):
    """Structured (n-D) Kalman reduction of the states and every scalar block.

    The states (``1/s`` or ``1/z``) and each repeated-scalar block are the
    "dimensions" of an n-D system ``xi = A_j xi`` with ``A = M11``. The
    structured reachable subspace (the smallest ``M11``-invariant subspace
    containing the range of the input columns that is a direct sum of
    subspaces of each dimension) is computed by projected Krylov sweeps; the
    realisation is restricted to it, then the same on the dual system
    (observability). A similarity that is block diagonal per dimension
    commutes with ``Delta``, so ``Fu(M, Delta)`` is unchanged for every
    parameter value. This removes everything a per-block Kalman reduction
    removes, and also redundancy shared between blocks (e.g. ``a + a``).

    Parameters
    ----------
    lft : LFTSystem
    tol : float, optional
        Absolute rank tolerance; default ``1e-10 * max(1, ||M||)``.

    Returns
    -------
    reduced : LFTSystem
    report : ReductionReport
        Sizes (states and each block) before and after.
    """
    before = _sizes(lft)
    M = lft.system_matrix()
    tol = DEFAULT_TOL * max(1.0, np.linalg.norm(M, 2)) if tol is None else tol
    current = lft
    for transpose in (False, True):
        labels, rows, cols, ext_in, ext_out = _dims(current)
        M = current.system_matrix()
        core_r = [i for r in rows for i in r]
        core_c = [j for c in cols for j in c]
        out_r = [i for i in range(M.shape[0]) if i not in set(core_r)]
        out_c = [j for j in range(M.shape[1]) if j not in set(core_c)]
        A = M[np.ix_(core_r, core_c)]
        B = M[np.ix_(core_r, out_c)]
        C = M[np.ix_(out_r, core_c)]
        D = M[np.ix_(out_r, out_c)]
        offs = np.cumsum([0] + [len(r) for r in rows])
        dims = [list(range(offs[k], offs[k + 1])) for k in range(len(rows))]
        if transpose:
            bases = _structured_reachable(A.T, C.T, dims, tol)
        else:
            bases = _structured_reachable(A, B, dims, tol)
        if all(V.shape[1] == len(d) for V, d in zip(bases, dims)):
            continue
        # a dimension that does not shrink keeps its coordinates (and names)
        bases = [np.eye(len(d)) if V.shape[1] == len(d) else V for V, d in zip(bases, dims)]
        T = np.zeros((A.shape[0], sum(V.shape[1] for V in bases)))
        col = 0
        for V, d in zip(bases, dims):
            T[d, col:col + V.shape[1]] = V
            col += V.shape[1]
        A2, B2, C2 = T.T @ A @ T, T.T @ B, C @ T
        current = _rebuild(current, labels, [V.shape[1] for V in bases], A2, B2, C2, D,
                           out_r, out_c, ext_in, ext_out)
    return current, ReductionReport(before, _sizes_of(lft, current))


def _rebuild(lft, labels, sizes, A, B, C, D, out_r, out_c, ext_in, ext_out):
    """Reassemble an LFTSystem from the reduced core and the external channels."""
    size = dict(zip(labels, sizes))
    n = size["states"]
    blocks = [b.with_size(size[b.name]) if b.is_scalar else b for b in lft.blocks]
    # core layout: [states, scalar blocks in order]; external: [full blocks, physical]
    starts = np.cumsum([0] + sizes)
    core = {lab: list(range(starts[k], starts[k + 1])) for k, lab in enumerate(labels)}
    n_ext_blk_in, n_ext_blk_out = len(ext_in), len(ext_out)
    full_in = iter(range(n_ext_blk_in))
    full_out = iter(range(n_ext_blk_out))
    col_order, row_order = [("c", i) for i in core["states"]], [("c", i) for i in core["states"]]
    for b in blocks:
        if b.is_scalar:
            col_order += [("c", i) for i in core[b.name]]
            row_order += [("c", i) for i in core[b.name]]
        else:
            col_order += [("e", next(full_in)) for _ in range(b.n_in)]
            row_order += [("e", next(full_out)) for _ in range(b.n_out)]
    col_order += [("e", n_ext_blk_in + k) for k in range(lft.ninputs)]
    row_order += [("e", n_ext_blk_out + k) for k in range(lft.noutputs)]
    # external columns of B/D are ordered as out_c (ascending original index):
    # full-block channels come before physical ones, which matches the iterators above
    top = np.hstack([A, B])
    bottom = np.hstack([C, D])
    full = np.vstack([top, bottom])
    ncore = A.shape[0]

    def idx(tag, k):
        return k if tag == "c" else ncore + k

    M = full[np.ix_([idx(*r) for r in row_order], [idx(*c) for c in col_order])]
    blocks = [b for b in blocks if b.n_in > 0]
    states = list(lft.states) if n == lft.nstates else [f"x{k}" for k in range(n)]
    return LFTSystem(M[:n, :n], M[:n, n:], M[n:, :n], M[n:, n:], blocks, lft.inputs,
                     lft.outputs, states, lft.dt)
