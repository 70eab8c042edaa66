"""Structured singular value (μ) bounds for mixed real / complex block structures.

Conventions
-----------
``M`` is a complex ``p x m`` matrix (e.g. a closed-loop frequency response at
one frequency) closed by ``Delta = blockdiag(Delta_1, ..., Delta_N)`` (``m x p``)
through ``w = Delta z``:  ``mu(M) = 1 / min{ sigma_max(Delta) : det(I - M Delta) = 0 }``.
Block kinds follow :class:`lpv_design.lft.Block`:

* ``real_scalar``     ``delta * I_r`` with real ``delta`` (``size = r`` repetitions);
* ``complex_scalar``  ``delta * I_r`` with complex ``delta``;
* ``complex_full``    a full complex ``shape = (rows, cols)`` block (``rows`` M
  *inputs* it drives, ``cols`` M *outputs* it reads);
* ``scheduling``      treated as ``real_scalar`` of the same size (frozen
  parameter analysis).

So the rows of ``M`` are partitioned by the blocks' ``n_out`` (= cols of
``Delta_i``) and the columns by their ``n_in`` (= rows of ``Delta_i``).

Upper bound (Fan–Tits–Doyle D-G bound)::

    M^H P M + j (G M - M^H G) - beta^2 P <= 0,   P = D^2 > 0,   G = G^H

with ``P`` commuting with the structure (``p_i I`` on full blocks, a full
Hermitian ``r x r`` block on repeated scalars) and ``G`` non-zero only on real
blocks (Hermitian ``r x r``). Non-square full blocks are padded with zero
rows/columns to square. The engine is SLICOT ``AB13MD`` (via slycot, warm
started across neighbouring frequencies) when every real block and every
complex scalar block has size 1; otherwise an LMI (cvxpy + Clarabel) with
bisection on ``beta``. In every case the reported upper bound is *recomputed
from the returned scalings* as ``sqrt(lambda_max(A, P))`` (generalised
Hermitian eigenvalue problem with ``A = M^H P M + j(GM - M^H G)``), so it is
certified by the (D, G) that come with it.

Lower bound: a Packard–Doyle style power iteration (started from the singular
vectors of the D-scaled matrix) builds a structured ``Delta`` with
``sigma_max(Delta_i) <= 1``; the lower bound is an eigenvalue of ``M Delta``
(any eigenvalue for complex-only structures; a *real* eigenvalue, found by a
phase scan over the complex blocks, when real blocks are present). The
perturbation ``Delta / lower`` that makes ``I - M Delta`` singular is returned,
so the lower bound is checkable too.

Modules: :mod:`~lpv_design.synthesis.mu_structures` (blocks, partition, D-scaling matrices),
:mod:`~lpv_design.synthesis.mu_upper` (upper bounds), :mod:`~lpv_design.synthesis.mu_lower`
(lower bounds); this module holds the results and the public API.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Iterable

import numpy as np

from lpv_design.errors import LPVError, SynthesisError
from lpv_design.synthesis.mu_lower import lower_bound
from lpv_design.synthesis.mu_structures import (TINY, MuBlock, as_blocks, check_matrix,
                                                scaling_matrices, structure_of)
from lpv_design.synthesis.mu_upper import cert_beta, certified_upper, split_start, upper_bound


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class MuPoint:
    """μ bounds of one matrix.

    Attributes
    ----------
    upper : float
        Certified upper bound (from ``d``/``g`` below).
    lower : float
        Lower bound: ``I - M @ delta`` is singular with ``delta`` structured,
        ``max_i sigma_max(delta_i) = 1 / lower``.
    d : tuple of ndarray
        Per block the scaling ``D_i`` (``P_i = D_i^2``): shape ``(1, 1)`` for
        full blocks and size-1 scalars, ``(r, r)`` Hermitian for repeated scalars.
        Normalised so that the reference block has ``D = 1`` (when requested).
    g : tuple of ndarray
        Per block ``G_i`` (Hermitian ``(r, r)`` for real blocks, zeros otherwise),
        in the same normalisation as ``P = D^2``.
    delta : ndarray, shape (m, p)
        Destabilising structured perturbation for the lower bound (zeros if lower == 0).
    method : str
        ``"ab13md"`` or ``"lmi"``.
    engine_value : float
        The value reported by the engine before certification (ab13md's mubound or
        the LMI bisection's best beta).
    """

    upper: float
    lower: float
    d: tuple[np.ndarray, ...]
    g: tuple[np.ndarray, ...]
    delta: np.ndarray
    method: str
    engine_value: float


@dataclass(frozen=True)
class MuResult:
    """μ bounds over a frequency grid (see :func:`mu_sweep`).

    Attributes
    ----------
    omega : ndarray, shape (nw,)   rad/s
    upper, lower : ndarray, shape (nw,)
    d : tuple (nw) of tuples (nblocks) of ndarray
        Per frequency and block the D scaling (see :class:`MuPoint`).
    g : tuple (nw) of tuples (nblocks) of ndarray
    times : ndarray, shape (nw,)  s, wall time per frequency (upper + lower)
    methods : tuple of str, per frequency
    blocks : tuple of MuBlock
    """

    omega: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    d: tuple
    g: tuple
    times: np.ndarray
    methods: tuple
    blocks: tuple
    points: tuple = field(repr=False, default=())

    @property
    def peak_upper(self) -> float:
        """Largest upper bound over the grid."""
        return float(np.max(self.upper))

    @property
    def peak_lower(self) -> float:
        """Largest lower bound over the grid."""
        return float(np.max(self.lower))

    @property
    def peak_omega(self) -> float:
        """Frequency (rad/s) of the largest upper bound."""
        return float(self.omega[int(np.argmax(self.upper))])

    @property
    def relative_gap(self) -> np.ndarray:
        """``(upper - lower) / upper`` per frequency (0 where upper == 0)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            r = np.where(self.upper > 0, (self.upper - self.lower) / np.where(self.upper > 0, self.upper, 1.0), 0.0)
        return r

    def d_magnitude(self, block: int) -> np.ndarray:
        """|D| of a scalar-D block over frequency, shape (nw,).

        Raises LPVError for a repeated scalar block (matrix D); use :attr:`d`.
        """
        b = self.blocks[block]
        if not b.scalar_d:
            raise LPVError(f"block {block} ({b.kind}, size={b.size}) has a matrix D scaling; use .d directly")
        return np.array([abs(complex(dk[block].reshape(-1)[0])) for dk in self.d])

    def scaling_matrices(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """D scalings at frequency index ``k`` as (D_out (p x p), D_in (m x m)).

        For complex-only structures ``sigma_max(D_out M D_in^-1) = upper[k]``.
        """
        return scaling_matrices(self.blocks, self.d[k])


# --------------------------------------------------------------------------- public API
def _resolve_reference(blocks, reference_block):
    if isinstance(reference_block, str):
        if reference_block != "last":
            raise LPVError(f"reference_block must be an int, None or 'last', got {reference_block!r}")
        idx = [i for i, b in enumerate(blocks) if b.scalar_d]
        return idx[-1] if idx else None
    if reference_block is not None and not -len(blocks) <= reference_block < len(blocks):
        raise LPVError(f"reference_block={reference_block} out of range for {len(blocks)} blocks")
    return reference_block


def _normalise(P_parts, G_parts, blocks, reference_block):
    reference_block = _resolve_reference(blocks, reference_block)
    if reference_block is None:
        c = 1.0
    else:
        b = blocks[reference_block]
        if not b.scalar_d:
            raise LPVError(f"reference_block={reference_block} is a repeated {b.kind} (matrix D); "
                           "choose a full block or a size-1 scalar, or None")
        c = float(np.real(P_parts[reference_block][0, 0]))
    if all(Pi.shape == (1, 1) for Pi in P_parts) and all(Gi.shape == (1, 1) for Gi in G_parts):
        return (tuple(np.sqrt(np.real(Pi) / c) for Pi in P_parts),
                tuple(np.real(Gi) / c for Gi in G_parts))
    d = []
    for Pi in P_parts:
        Pi = np.atleast_2d(Pi) / c
        if Pi.shape == (1, 1):
            d.append(np.sqrt(np.real(Pi)).astype(float))
        else:
            ev, U = np.linalg.eigh(0.5 * (Pi + Pi.conj().T))
            d.append((U * np.sqrt(np.maximum(ev, 0.0))) @ U.conj().T)
    g = tuple(np.atleast_2d(Gi) / c if np.iscomplexobj(Gi) and np.any(np.imag(Gi)) else np.real(np.atleast_2d(Gi)) / c
              for Gi in G_parts)
    return tuple(d), g


def mu_bounds(M: Any, blocks: Iterable[Any], *, method: str = "auto", tol: float = 1e-6,
              lower: bool = True, reference_block: int | str | None = "last", maxit: int = 100,
              _x: Any = None, _return_x: bool = False, _trusted: bool = False):
    """Upper and lower bounds of μ for one matrix.

    Parameters
    ----------
    M : array_like, shape (p, m), complex
    blocks : block specs (see :func:`as_blocks`); ``p = sum n_out``, ``m = sum n_in``.
    method : {"auto", "ab13md", "lmi", "ab13md+lmi"}
        ``auto`` uses ab13md when every real/complex scalar block has size 1, the
        LMI otherwise; ``lmi`` runs the LMI from ``D = I`` (independent of ab13md);
        ``ab13md+lmi`` polishes ab13md's scalings with the LMI bisection (ab13md's
        mixed-μ iteration can stop ~1e-3 above the D-G optimum).
    tol : float
        Relative bisection tolerance of the LMI engine.
    lower : bool
        Compute the lower bound (power iteration); else ``lower = 0``.
    reference_block : int, None or "last"
        Block whose D scaling is normalised to 1 (must be scalar-D); ``"last"``
        (default): the last scalar-D block (typically the performance block), or
        no normalisation if there is none; None: as solved.
    maxit : int
        Power-iteration limit per start.

    Returns
    -------
    MuPoint
    """
    bl = as_blocks(blocks)
    st = structure_of(bl)
    M = M if _trusted else check_matrix(M, st)
    Mp = st.pad(M)
    if method not in ("auto", "ab13md", "lmi", "ab13md+lmi"):
        raise LPVError(f"method must be 'auto', 'ab13md', 'lmi' or 'ab13md+lmi', got method={method!r}")
    use_lmi = method in ("lmi", "ab13md+lmi") or (method == "auto" and not st.ab13md_ok)
    lo, Dp = (0.0, np.zeros((st.n, st.n), complex))
    if use_lmi:
        # lower bound first (from the split-structure scalings) to bracket the bisection
        if method == "lmi":
            # independent of ab13md: start from P = I, G = 0 (beta = sigma_max(M))
            P0 = [np.eye(1 if b.kind == "complex_full" else b.size, dtype=complex) for b in bl]
            G0 = [np.zeros_like(x) for x in P0]
            start = (cert_beta(Mp, st.assemble(P0), st.assemble(G0)), P0, G0)
        else:
            start = split_start(Mp, st)
        if lower:
            lo, Dp = lower_bound(Mp, st, st.assemble(start[1]), start[0], maxit)
        up, P_parts, G_parts, xo, meth, eng = upper_bound(Mp, st, "lmi", None, lo, tol, start=start)
        if method == "ab13md+lmi":
            meth = method
        if lower and lo < up * (1 - 1e-6):
            lo2, Dp2 = lower_bound(Mp, st, st.assemble(P_parts), up, maxit)
            if lo2 > lo:
                lo, Dp = lo2, Dp2
    else:
        up, P_parts, G_parts, xo, meth, eng = upper_bound(Mp, st, method, _x, 0.0, tol)
        if lower:
            lo, Dp = lower_bound(Mp, st, None, up, maxit, dvec=eng[1], svd=eng[2])
    if lo > up:
        if lo > up * (1 + 1e-7) + 1e-12 * max(1.0, up):
            raise SynthesisError(f"mu bounds inconsistent: lower {lo:.10g} > upper {up:.10g} "
                                 f"(method {meth}); numerical trouble in M (norm {np.linalg.norm(M):.3e})")
        lo = up
    delta = Dp[st.delta_ix] if lower else np.zeros((st.m, st.p), complex)
    d, g = _normalise(P_parts, G_parts, bl, reference_block)
    pt = MuPoint(upper=float(up), lower=float(lo), d=d, g=g, delta=delta, method=meth, engine_value=float(eng[0]))
    return (pt, xo) if _return_x else pt


def mu_sweep(freq_response: Any, omegas: Any, blocks: Iterable[Any], *, method: str = "auto",
             warm_start: bool = True, lower: bool = True, reference_block: int | str | None = "last",
             tol: float = 1e-6, maxit: int = 100) -> MuResult:
    """μ bounds over a frequency grid.

    Parameters
    ----------
    freq_response : array_like, shape (nw, p, m), complex
        ``M(j omega_k)`` for each frequency (e.g. from :func:`frequency_response`).
    omegas : array_like, shape (nw,)   rad/s
    blocks : block specs (see :func:`as_blocks`)
    method, tol, lower, reference_block, maxit : see :func:`mu_bounds`
    warm_start : bool
        Pass ab13md's internal state from one frequency to the next.

    Returns
    -------
    MuResult
    """
    F = np.asarray(freq_response)
    w = np.asarray(omegas, dtype=float).reshape(-1)
    if F.ndim != 3:
        raise LPVError(f"freq_response must have shape (nw, p, m), got shape={F.shape}")
    if F.shape[0] != w.size:
        raise LPVError(f"freq_response has {F.shape[0]} frequencies but omegas has {w.size}")
    if not np.all(np.isfinite(w)):
        raise LPVError("omegas contains non-finite values")
    bl = as_blocks(blocks)
    st = structure_of(bl)
    if F.shape[1:] != (st.p, st.m):
        raise LPVError(f"freq_response must have shape (nw, {st.p}, {st.m}) for this block structure, "
                       f"got shape={F.shape}")
    if not np.all(np.isfinite(F)):
        bad = np.argwhere(~np.isfinite(F))[0]
        raise LPVError(f"freq_response has a non-finite entry at index {tuple(int(i) for i in bad)}")
    F = F.astype(complex, copy=False)
    if st.ab13md_ok and method in ("auto", "ab13md") and st.n > 1:
        return _sweep_ab13md(F, w, st, warm_start, lower, reference_block, maxit)
    x = None
    pts, times = [], []
    for k in range(w.size):
        t0 = time.perf_counter()
        pt, xo = mu_bounds(F[k], bl, method=method, tol=tol, lower=lower, reference_block=reference_block,
                           maxit=maxit, _x=x if warm_start else None, _return_x=True, _trusted=True)
        if warm_start and xo is not None and xo.size > 0 and np.all(np.isfinite(xo)):
            x = xo
        times.append(time.perf_counter() - t0)
        pts.append(pt)
    return MuResult(omega=w, upper=np.array([p.upper for p in pts]), lower=np.array([p.lower for p in pts]),
                    d=tuple(p.d for p in pts), g=tuple(p.g for p in pts), times=np.array(times),
                    methods=tuple(p.method for p in pts), blocks=bl, points=tuple(pts))


def _sweep_ab13md(F, w, st, warm_start, lower, reference_block, maxit) -> MuResult:
    """Vectorised sweep for ab13md structures.

    ab13md is called per frequency (warm started); certification (batched SVD or
    Hermitian eigenvalues) and the first lower-bound candidate (batched alignment
    from the scaled singular vectors + batched eigenvalues) are done for all
    frequencies at once; frequencies whose candidate does not reach the upper
    bound (or structures with real blocks) get the full per-point power iteration.
    """
    import slycot

    nw, n = F.shape[0], st.n
    bl = st.blocks
    t_start = time.perf_counter()
    Fp = np.zeros((nw, n, n), dtype=complex)
    if st.identity_pad:
        Fp[:] = F
    else:
        Fp[:, st.row_map[:, None], st.col_map[None, :]] = F
    Dv = np.empty((nw, n))
    Gv = np.empty((nw, n))
    eng = np.empty(nw)
    t_call = np.empty(nw)
    x = None
    for k in range(nw):
        t0 = time.perf_counter()
        try:
            if warm_start and x is not None:
                eng[k], Dv[k], Gv[k], xo = slycot.ab13md(Fp[k], st.nblock, st.itype, x)
            else:
                eng[k], Dv[k], Gv[k], xo = slycot.ab13md(Fp[k], st.nblock, st.itype)
        except Exception as exc:
            raise SynthesisError(f"ab13md failed at omega={w[k]:.6g} rad/s (nblock={st.nblock.tolist()}, "
                                 f"itype={st.itype.tolist()}): {exc}") from exc
        if xo.size and np.all(np.isfinite(xo)):
            x = xo
        t_call[k] = time.perf_counter() - t0
    t_post0 = time.perf_counter()
    if not np.all(np.isfinite(Dv)) or np.any(Dv <= 0):
        k = int(np.argmax(~np.isfinite(Dv).all(axis=1) | (Dv <= 0).any(axis=1)))
        raise SynthesisError(f"ab13md returned a non-positive D scaling at omega={w[k]:.6g} rad/s: {Dv[k]}")
    has_real = bool(np.any(st.itype == 1))
    if not has_real:
        Gv[:] = 0.0
        S = (Dv[:, :, None] * Fp) / Dv[:, None, :]
        U, sv, Vh = np.linalg.svd(S)
        upper = sv[:, 0].copy()
    else:
        FH = np.conj(np.swapaxes(Fp, 1, 2))
        A = FH @ (Dv[:, :, None] ** 2 * Fp) + 1j * (Gv[:, :, None] * Fp - FH * Gv[:, None, :])
        A = A / (Dv[:, :, None] * Dv[:, None, :])
        A = 0.5 * (A + np.conj(np.swapaxes(A, 1, 2)))
        upper = np.sqrt(np.maximum(np.linalg.eigvalsh(A)[:, -1], 0.0))
    lo = np.zeros(nw)
    Dl = np.zeros((nw, n, n), dtype=complex)
    if lower:
        todo = np.arange(nw)
        if not has_real:
            a = U[:, :, 0] / Dv
            ww = np.conj(Vh[:, 0, :]) * Dv
            Delta = np.zeros((nw, n, n), dtype=complex)
            for code, sl, i0, i1 in st.info:
                ai, wi = a[:, sl], ww[:, sl]
                if code == 0:
                    na = np.sqrt(np.sum(np.abs(ai) ** 2, axis=1))
                    nn = np.sqrt(np.sum(np.abs(wi) ** 2, axis=1))
                    den = np.where((na > TINY) & (nn > TINY), na * nn, np.inf)
                    Delta[:, sl, sl] = wi[:, :, None] * np.conj(ai)[:, None, :] / den[:, None, None]
                else:
                    sc = np.sum(np.conj(ai) * wi, axis=1)
                    q = np.where(np.abs(sc) > TINY, sc / np.where(np.abs(sc) > TINY, np.abs(sc), 1.0), 1.0)
                    idx = np.arange(i0, i1)
                    Delta[:, idx, idx] = q[:, None]
            ev = np.linalg.eigvals(Fp @ Delta)
            j = np.argmax(np.abs(ev), axis=1)
            lam = ev[np.arange(nw), j]
            r = np.abs(lam)
            ok = r > TINY
            lo[ok] = r[ok]
            Dl[ok] = Delta[ok] * (np.conj(lam[ok]) / r[ok] ** 2)[:, None, None]
            todo = np.nonzero(r < upper * (1 - 1e-9))[0]
        for k in todo:
            P = np.diag(Dv[k] ** 2).astype(complex)
            svdk = None if has_real else (U[k], sv[k], Vh[k])
            lk, Dk = lower_bound(Fp[k], st, P, upper[k], maxit, dvec=Dv[k], svd=svdk)
            if lk > lo[k]:
                lo[k], Dl[k] = lk, Dk
        bad = lo > upper * (1 + 1e-7) + 1e-12 * np.maximum(1.0, upper)
        if np.any(bad):
            k = int(np.argmax(bad))
            raise SynthesisError(f"mu bounds inconsistent at omega={w[k]:.6g} rad/s: lower {lo[k]:.10g} > "
                                 f"upper {upper[k]:.10g}")
        lo = np.minimum(lo, upper)
    starts = np.array(st.starts)
    Db = Dv[:, starts]
    Gb = Gv[:, starts]
    reference_block = _resolve_reference(bl, reference_block)
    if reference_block is not None:
        c = Db[:, reference_block] ** 2
        Db = Db / np.sqrt(c)[:, None]
        Gb = Gb / c[:, None]
    d_all = tuple(tuple(Db[k, i].reshape(1, 1) for i in range(len(bl))) for k in range(nw))
    g_all = tuple(tuple(Gb[k, i].reshape(1, 1) for i in range(len(bl))) for k in range(nw))
    dix = st.delta_ix
    pts = tuple(MuPoint(upper=float(upper[k]), lower=float(lo[k]), d=d_all[k], g=g_all[k], delta=Dl[k][dix],
                        method="ab13md", engine_value=float(eng[k])) for k in range(nw))
    t_post = time.perf_counter() - t_post0
    overhead = (t_post0 - t_start - t_call.sum() + t_post) / nw
    return MuResult(omega=w, upper=upper, lower=lo, d=d_all, g=g_all, times=t_call + overhead,
                    methods=("ab13md",) * nw, blocks=bl, points=pts)


def frequency_response(sys: Any, omegas: Any) -> np.ndarray:
    """Frequency response ``C (j w I - A)^-1 B + D`` of a continuous-time system.

    Parameters
    ----------
    sys : control.StateSpace, or tuple (A, B, C, D)
    omegas : array_like, shape (nw,)  rad/s

    Returns
    -------
    ndarray, shape (nw, p, m), complex
    """
    if isinstance(sys, tuple):
        A, B, C, D = (np.atleast_2d(np.asarray(v, dtype=float)) for v in sys)
    else:
        if getattr(sys, "dt", 0) not in (0, None):
            raise LPVError(f"frequency_response expects a continuous-time system, got dt={sys.dt}")
        A, B, C, D = (np.asarray(v, dtype=float) for v in (sys.A, sys.B, sys.C, sys.D))
    w = np.asarray(omegas, dtype=float).reshape(-1)
    nx = A.shape[0]
    out = np.empty((w.size, D.shape[0], D.shape[1]), dtype=complex)
    if nx == 0:
        out[:] = D
        return out
    # Hessenberg-free direct solve; eigen-decomposition would be faster but less robust
    I = np.eye(nx)
    for k, wk in enumerate(w):
        out[k] = C @ np.linalg.solve(1j * wk * I - A, B) + D
    return out


__all__ = [
    "MuBlock",
    "MuPoint",
    "MuResult",
    "as_blocks",
    "mu_bounds",
    "mu_sweep",
    "frequency_response",
    "certified_upper",
    "scaling_matrices",
]
