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
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

import numpy as np
import scipy.linalg as sla

from lpv_design.errors import LPVError, SynthesisError

__all__ = [
    "MuBlock",
    "MuPoint",
    "MuResult",
    "as_blocks",
    "mu_bounds",
    "mu_sweep",
    "frequency_response",
    "certified_upper",
]

_KINDS = ("real_scalar", "complex_scalar", "complex_full")
_TINY = 1e-300


# --------------------------------------------------------------------------- structure
@dataclass(frozen=True)
class MuBlock:
    """One uncertainty block of a μ structure.

    Parameters
    ----------
    kind : {"real_scalar", "complex_scalar", "complex_full"}
    size : int
        Repetitions ``r`` of a scalar block (``delta * I_r``); for a square
        complex full block the side length if ``shape`` is not given.
    shape : (int, int) or None
        ``(rows, cols)`` of a complex full block ``Delta_i``: it drives
        ``rows`` inputs of ``M`` and reads ``cols`` outputs of ``M``.
    """

    kind: str
    size: int = 1
    shape: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise LPVError(f"block kind must be one of {_KINDS}, got kind={self.kind!r}")
        if int(self.size) != self.size or self.size < 1:
            raise LPVError(f"block size must be a positive integer, got size={self.size!r}")
        object.__setattr__(self, "size", int(self.size))
        if self.kind == "complex_full":
            shape = self.shape if self.shape is not None else (self.size, self.size)
            if len(shape) != 2 or any(int(s) != s or s < 1 for s in shape):
                raise LPVError(f"complex_full block shape must be two positive integers, got shape={self.shape!r}")
            object.__setattr__(self, "shape", (int(shape[0]), int(shape[1])))
        elif self.shape is not None and tuple(self.shape) != (self.size, self.size):
            raise LPVError(f"{self.kind} block takes size only, got shape={self.shape!r}")
        else:
            object.__setattr__(self, "shape", None)

    @property
    def n_in(self) -> int:
        """Rows of ``Delta_i`` = number of ``M`` inputs (columns) it drives."""
        return self.shape[0] if self.kind == "complex_full" else self.size

    @property
    def n_out(self) -> int:
        """Columns of ``Delta_i`` = number of ``M`` outputs (rows) it reads."""
        return self.shape[1] if self.kind == "complex_full" else self.size

    @property
    def scalar_d(self) -> bool:
        """True when the D scaling of this block is a scalar times identity."""
        return self.kind == "complex_full" or self.size == 1


def _one_block(spec: Any) -> MuBlock:
    if isinstance(spec, MuBlock):
        return spec
    if isinstance(spec, dict):
        kind, size, shape = spec.get("kind"), spec.get("size", 1), spec.get("shape")
    elif isinstance(spec, (tuple, list)):
        if len(spec) != 2:
            raise LPVError(f"block spec tuple must be (kind, size_or_shape), got {spec!r}")
        kind, arg = spec
        if isinstance(arg, (tuple, list)):
            size, shape = 1, tuple(arg)
        else:
            size, shape = arg, None
    elif hasattr(spec, "kind"):
        kind, size, shape = spec.kind, getattr(spec, "size", 1), getattr(spec, "shape", None)
    else:
        raise LPVError(f"cannot interpret block spec {spec!r}")
    if kind == "scheduling":
        kind = "real_scalar"
    if kind == "complex_full" and shape is None:
        shape = (size, size)
    if shape is not None:
        shape = tuple(int(s) for s in shape)
    if kind != "complex_full" and shape is not None and shape == (size, size):
        shape = None
    return MuBlock(kind=kind, size=1 if kind == "complex_full" else size, shape=shape)


def as_blocks(blocks: Iterable[Any]) -> tuple[MuBlock, ...]:
    """Normalise block specifications.

    Parameters
    ----------
    blocks : iterable
        Each item is a :class:`MuBlock`, an object with ``kind``/``size``/``shape``
        attributes (e.g. :class:`lpv_design.lft.Block`), a dict with those keys,
        or a tuple ``(kind, size)`` / ``(kind, (rows, cols))``. Scalar
        :class:`lpv_design.lft.Block` objects with ``size == 0`` (no channels)
        are dropped; ``scheduling`` blocks become ``real_scalar``.

    Returns
    -------
    tuple of MuBlock
    """
    out = tuple(_one_block(b) for b in blocks
                if not (getattr(b, "kind", None) != "complex_full" and getattr(b, "size", 1) == 0))
    if not out:
        raise LPVError("blocks must contain at least one block, got an empty structure")
    return out


@dataclass(frozen=True, eq=False)
class _Structure:
    blocks: tuple[MuBlock, ...]
    p: int  # rows of M
    m: int  # cols of M
    n: int  # padded square size
    row_map: np.ndarray  # (p,) padded index of each M row
    col_map: np.ndarray  # (m,) padded index of each M column
    starts: tuple[int, ...]  # padded start of each block
    sizes: tuple[int, ...]  # padded size of each block
    ab13md_ok: bool
    nblock: np.ndarray
    itype: np.ndarray

    @staticmethod
    def build(blocks: tuple[MuBlock, ...]) -> "_Structure":
        row_map, col_map, starts, sizes = [], [], [], []
        pos = 0
        for b in blocks:
            k = max(b.n_in, b.n_out)
            starts.append(pos)
            sizes.append(k)
            row_map.extend(range(pos, pos + b.n_out))
            col_map.extend(range(pos, pos + b.n_in))
            pos += k
        ok = all(b.kind == "complex_full" or b.size == 1 for b in blocks)
        nblock = np.array(sizes, dtype=np.int64)
        itype = np.array([1 if b.kind == "real_scalar" else 2 for b in blocks], dtype=np.int64)
        return _Structure(blocks, len(row_map), len(col_map), pos, np.array(row_map, dtype=int),
                          np.array(col_map, dtype=int), tuple(starts), tuple(sizes), ok, nblock, itype)

    @functools.cached_property
    def pad_ix(self):
        return np.ix_(self.row_map, self.col_map)

    @functools.cached_property
    def delta_ix(self):
        return np.ix_(self.col_map, self.row_map)

    @functools.cached_property
    def identity_pad(self) -> bool:
        return self.p == self.n and self.m == self.n

    @functools.cached_property
    def info(self):
        """Per block (code, slice, start, stop); code 0 full, 1 real scalar, 2 complex scalar."""
        codes = {"complex_full": 0, "real_scalar": 1, "complex_scalar": 2}
        return tuple((codes[b.kind], sl, sl.start, sl.stop) for b, sl in zip(self.blocks, self.slices()))

    def pad(self, M: np.ndarray) -> np.ndarray:
        if self.identity_pad:
            return np.array(M, dtype=complex)
        Mp = np.zeros((self.n, self.n), dtype=complex)
        Mp[self.pad_ix] = M
        return Mp

    def slices(self) -> tuple[slice, ...]:
        return tuple(slice(s, s + k) for s, k in zip(self.starts, self.sizes))

    def assemble(self, parts: Sequence[np.ndarray]) -> np.ndarray:
        """Padded n x n block-diagonal matrix from per-block P_i (scalar for full blocks)."""
        out = np.zeros((self.n, self.n), dtype=complex)
        for sl, b, Pi in zip(self.slices(), self.blocks, parts):
            Pi = np.asarray(Pi, dtype=complex)
            if b.kind == "complex_full":
                out[sl, sl] = complex(Pi.reshape(-1)[0]) * np.eye(sl.stop - sl.start)
            else:
                out[sl, sl] = Pi
        return out


@functools.lru_cache(maxsize=64)
def _structure(blocks: tuple[MuBlock, ...]) -> _Structure:
    return _Structure.build(blocks)


def _check_matrix(M: Any, st: _Structure, name: str = "M") -> np.ndarray:
    M = np.asarray(M)
    if M.ndim != 2 or M.shape != (st.p, st.m):
        raise LPVError(f"{name} must have shape ({st.p}, {st.m}) for this block structure "
                       f"(rows = sum of n_out, cols = sum of n_in), got shape={M.shape}")
    if not np.all(np.isfinite(M)):
        raise LPVError(f"{name} contains non-finite entries")
    return M.astype(complex)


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


def scaling_matrices(blocks: Iterable[Any], d: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Expand per-block D scalings to output- and input-side matrices.

    Parameters
    ----------
    blocks : block specs (see :func:`as_blocks`)
    d : sequence of per-block D_i (``(1,1)`` or ``(r,r)``)

    Returns
    -------
    D_out : ndarray (p, p)   acts on the rows of M
    D_in : ndarray (m, m)    acts on the columns of M
    """
    bl = as_blocks(blocks)
    outs, ins = [], []
    for b, Di in zip(bl, d):
        Di = np.atleast_2d(np.asarray(Di, dtype=complex))
        if b.kind == "complex_full":
            outs.append(Di[0, 0] * np.eye(b.n_out))
            ins.append(Di[0, 0] * np.eye(b.n_in))
        else:
            outs.append(Di)
            ins.append(Di)
    return sla.block_diag(*outs), sla.block_diag(*ins)


# --------------------------------------------------------------------------- upper bound
def _cert_beta(Mp: np.ndarray, P: np.ndarray, G: np.ndarray) -> float:
    """Smallest beta with Mp^H P Mp + j(G Mp - Mp^H G) <= beta^2 P for fixed P > 0, G."""
    A = Mp.conj().T @ P @ Mp + 1j * (G @ Mp - Mp.conj().T @ G)
    A = 0.5 * (A + A.conj().T)
    Ps = 0.5 * (P + P.conj().T)
    try:
        lam = sla.eigh(A, Ps, eigvals_only=True, subset_by_index=[A.shape[0] - 1, A.shape[0] - 1])
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SynthesisError(f"mu certificate: scaling P is not positive definite "
                             f"(min eig {np.linalg.eigvalsh(Ps).min():.3e}): {exc}") from exc
    return float(np.sqrt(max(lam[-1], 0.0)))


def certified_upper(M: Any, blocks: Iterable[Any], d: Sequence[np.ndarray], g: Sequence[np.ndarray] | None = None) -> float:
    """Upper bound certified by given scalings: smallest beta for which the D-G LMI holds.

    Parameters
    ----------
    M : (p, m) complex
    blocks : block specs
    d : per-block D_i (P_i = D_i^H D_i, normally Hermitian so P_i = D_i^2)
    g : per-block G_i or None (zero)

    Returns
    -------
    float
    """
    bl = as_blocks(blocks)
    st = _structure(bl)
    Mp = st.pad(_check_matrix(M, st))
    P = st.assemble([np.atleast_2d(np.asarray(x)).conj().T @ np.atleast_2d(np.asarray(x)) for x in d])
    G = st.assemble(g) if g is not None else np.zeros_like(P)
    for b, sl in zip(bl, st.slices()):
        if b.kind != "real_scalar" and np.any(G[sl, sl] != 0):
            raise LPVError(f"G must be zero on {b.kind} blocks")
    return _cert_beta(Mp, P, G)


def _upper_ab13md(Mp: np.ndarray, st: _Structure, x: np.ndarray | None):
    import slycot

    if st.n == 1 and st.itype[0] == 1:
        # slycot returns 0 for a 1x1 real block regardless of Z (documented quirk): exact value here.
        z = Mp[0, 0]
        if abs(z.imag) <= 1e-13 * max(abs(z), _TINY):
            return abs(z.real), np.ones(1), np.zeros(1), None, abs(z.real)
        return 0.0, np.ones(1), np.array([abs(z) ** 2 / (2.0 * z.imag)]), None, 0.0
    try:
        if x is not None:
            mub, d, g, xo = slycot.ab13md(Mp, st.nblock, st.itype, x)
        else:
            mub, d, g, xo = slycot.ab13md(Mp, st.nblock, st.itype)
    except Exception as exc:  # slycot raises SlycotArithmeticError / ValueError
        raise SynthesisError(f"ab13md failed on a {st.n}x{st.n} matrix (nblock={st.nblock.tolist()}, "
                             f"itype={st.itype.tolist()}): {exc}") from exc
    return float(mub), np.asarray(d, float), np.asarray(g, float), xo, float(mub)


class _LMI:
    """Parametrised D-G feasibility SDP for one structure (DPP: M and beta^2 are parameters)."""

    def __init__(self, st: _Structure, eps: float = 1e-7, gmax: float = 1e3):
        import cvxpy as cp

        self.cp = cp
        n = st.n
        self.Mr = cp.Parameter((n, n))
        self.Mi = cp.Parameter((n, n))
        self.b2 = cp.Parameter(nonneg=True)
        self.t = cp.Variable()
        Pblk, Gblk, cons, trace_terms = [], [], [], []
        self.pvars, self.gvars = [], []
        for b, sl in zip(st.blocks, st.slices()):
            k = sl.stop - sl.start
            if b.kind == "complex_full":
                p = cp.Variable(nonneg=True)
                self.pvars.append(p)
                Pblk.append(p * np.eye(k))
                Gblk.append(np.zeros((k, k)))
                self.gvars.append(None)
                cons += [p >= eps]
                trace_terms.append(k * p)
            else:
                # Hermitian r x r as real symmetric X + antisymmetric Y (P = X + jY)
                X = cp.Variable((k, k), symmetric=True)
                Y = cp.Variable((k, k)) if k > 1 else None
                self.pvars.append((X, Y))
                re_im = _herm_embed(X, Y, k, cp)
                cons += [re_im >> eps * np.eye(2 * k)]
                trace_terms.append(cp.trace(X))
                if Y is not None:
                    cons.append(Y == -Y.T)
                Pblk.append((X, Y))
                if b.kind == "real_scalar":
                    GX = cp.Variable((k, k), symmetric=True)
                    GY = cp.Variable((k, k)) if k > 1 else None
                    if GY is not None:
                        cons.append(GY == -GY.T)
                    gem = _herm_embed(GX, GY, k, cp)
                    cons += [gem << gmax * np.eye(2 * k), gem >> -gmax * np.eye(2 * k)]
                    self.gvars.append((GX, GY))
                    Gblk.append((GX, GY))
                else:
                    self.gvars.append(None)
                    Gblk.append(np.zeros((k, k)))
        Pr, Pi = _blockdiag_reim(Pblk, cp)
        Gr, Gi = _blockdiag_reim(Gblk, cp)
        Mr, Mi = self.Mr, self.Mi
        # N = j(G M - M^H G) = j*G M + (j G M)^H ; Re/Im parts of G M:
        GMr = Gr @ Mr - Gi @ Mi
        GMi = Gr @ Mi + Gi @ Mr
        # j*(GM) = -GMi + j GMr ; N = jGM + (jGM)^H  -> Re N = -GMi - GMi^T, Im N = GMr - GMr^T
        Nr = -GMi - GMi.T
        Ni = GMr - GMr.T
        # Schur form: [[b2 P - N + t I, M^H P], [P M, P]] >= 0
        PMr = Pr @ Mr - Pi @ Mi
        PMi = Pr @ Mi + Pi @ Mr
        Tr = self.b2 * Pr - Nr + self.t * np.eye(n)
        Ti = self.b2 * Pi - Ni
        Hr = cp.bmat([[Tr, PMr.T], [PMr, Pr]])
        Hi = cp.bmat([[Ti, -PMi.T], [PMi, Pi]])
        big = cp.bmat([[Hr, -Hi], [Hi, Hr]])
        big = 0.5 * (big + big.T)
        cons.append(big >> 0)
        cons.append(sum(trace_terms) == n)
        self.prob = cp.Problem(cp.Minimize(self.t), cons)
        self.st = st

    def solve(self, Mp: np.ndarray, beta: float):
        # here, not at the top: cvxpy costs 0.7 s to import and most mu calls need no SDP
        from lpv_design.sdp import SOLVED, solve_clarabel

        self.Mr.value = Mp.real.copy()
        self.Mi.value = Mp.imag.copy()
        self.b2.value = beta * beta
        # "optimal_inaccurate" is acceptable: every solution is re-certified by _cert_beta;
        # any other status is an error (the min-t problem is always feasible)
        solve_clarabel(self.prob, f"mu LMI at beta={beta:.6g}", allowed=SOLVED)
        P_parts, G_parts = [], []
        for b, pv, gv in zip(self.st.blocks, self.pvars, self.gvars):
            if b.kind == "complex_full":
                P_parts.append(np.array([[float(pv.value)]]))
                G_parts.append(np.zeros((1, 1)))
            else:
                X, Y = pv
                Pm = X.value + (1j * Y.value if Y is not None else 0)
                P_parts.append(0.5 * (Pm + np.conj(Pm).T))
                if gv is None:
                    G_parts.append(np.zeros_like(Pm))
                else:
                    GX, GY = gv
                    Gm = GX.value + (1j * GY.value if GY is not None else 0)
                    G_parts.append(0.5 * (Gm + np.conj(Gm).T))
        return float(self.t.value), P_parts, G_parts


def _herm_embed(X, Y, k, cp):
    if Y is None:
        return cp.bmat([[X, np.zeros((k, k))], [np.zeros((k, k)), X]])
    return cp.bmat([[X, -Y], [Y, X]])


def _blockdiag_reim(parts, cp):
    re, im = [], []
    for q in parts:
        if isinstance(q, tuple):
            X, Y = q
            re.append(X)
            im.append(Y if Y is not None else np.zeros(X.shape))
        elif isinstance(q, np.ndarray):
            re.append(q)
            im.append(np.zeros_like(q))
        else:  # scalar-times-identity expression
            re.append(q)
            im.append(np.zeros(q.shape))
    return _bd(re, cp), _bd(im, cp)


def _bd(mats, cp):
    sizes = [m.shape[0] for m in mats]
    rows = []
    for i, mi in enumerate(mats):
        row = []
        for j, sj in enumerate(sizes):
            row.append(mi if i == j else np.zeros((sizes[i], sj)))
        rows.append(row)
    return cp.bmat(rows)


_LMI_CACHE: dict = {}


def _lmi_for(st: _Structure) -> _LMI:
    key = tuple((b.kind, b.size, b.shape) for b in st.blocks)
    if key not in _LMI_CACHE:
        _LMI_CACHE[key] = _LMI(st)
    return _LMI_CACHE[key]


def _split_structure(st: _Structure) -> tuple[_Structure, list]:
    """Structure with repeated scalars split into 1x1 blocks (a superset of perturbations)."""
    out = []
    for b in st.blocks:
        if b.kind == "complex_full" or b.size == 1:
            out.append(b)
        else:
            out.extend([MuBlock(b.kind, 1)] * b.size)
    return _Structure.build(tuple(out)), out


def _split_start(Mp: np.ndarray, st: _Structure):
    """Feasible (P, G) for ``st`` from ab13md on the split structure (repeated scalars -> 1x1 blocks).

    Splitting enlarges the perturbation set, and its diagonal scalings are admissible
    for the repeated structure, so this is a certified starting upper bound.
    """
    sst, _ = _split_structure(st)
    _, d, g, _, _ = _upper_ab13md(Mp, sst, None)
    P_parts, G_parts = [], []
    pos = 0
    for b, sl in zip(st.blocks, st.slices()):
        k = sl.stop - sl.start
        if b.kind == "complex_full":
            P_parts.append(np.array([[d[pos] ** 2]], dtype=complex))
            G_parts.append(np.zeros((1, 1), complex))
        else:
            P_parts.append(np.diag(d[pos:pos + k] ** 2).astype(complex))
            G_parts.append(np.diag(g[pos:pos + k]).astype(complex) if b.kind == "real_scalar"
                           else np.zeros((k, k), complex))
        pos += k
    hi = _cert_beta(Mp, st.assemble(P_parts), st.assemble(G_parts))
    return hi, P_parts, G_parts


def _upper_lmi(Mp: np.ndarray, st: _Structure, lo: float, tol: float, start=None, max_iter: int = 60):
    """Bisection on beta for the D-G LMI; returns (beta_cert, P_parts, G_parts, iterations).

    Each SDP (on ``M / ||M||``) minimises t with ``M^H P M + j(GM - M^H G) - beta^2 P <= t I``,
    ``trace P = n``, ``P >= 1e-7 I``, ``|G| <= 1e3``; t < 0 means beta is achievable. The returned bound is
    certified from the best (P, G) found (``_cert_beta``).
    """
    hi, P_parts, G_parts = start if start is not None else _split_start(Mp, st)
    best = (hi, P_parts, G_parts)
    lmi = _lmi_for(st)
    lo = max(0.0, min(lo, hi))
    hi_b = hi
    scale = max(float(np.linalg.norm(Mp, 2)), _TINY)
    it = 0
    while hi_b - lo > tol * max(hi_b, _TINY) and it < max_iter:
        it += 1
        mid = 0.5 * (lo + hi_b)
        t, Pp, Gp = lmi.solve(Mp / scale, mid / scale)
        Gp = [scale * x for x in Gp]
        if t < 0:
            try:
                c = _cert_beta(Mp, st.assemble(Pp), st.assemble(Gp))
            except SynthesisError:
                c = np.inf
            if c < best[0]:
                best = (c, Pp, Gp)
            hi_b = min(mid, c)
        else:
            lo = mid
    return best[0], best[1], best[2], it


def _upper(Mp, st, method, x, lo, tol, start=None):
    if method == "auto":
        method = "ab13md" if st.ab13md_ok else "lmi"
    if method == "ab13md":
        if not st.ab13md_ok:
            raise LPVError("method='ab13md' needs every real and complex scalar block of size 1; "
                           f"got {[(b.kind, b.size) for b in st.blocks]}")
        val, d, g, xo, eng = _upper_ab13md(Mp, st, x)
        starts = list(st.starts)
        P_parts = [np.array([[v]], dtype=complex) for v in d[starts] ** 2]
        G_parts = [np.array([[v]], dtype=complex) for v in g[starts]]
        svd = None
        if st.n == 1 and st.itype[0] == 1:
            cert = val
        elif not np.any(g):
            # G = 0: certificate is sigma_max(D M D^-1); keep the SVD for the lower bound
            svd = np.linalg.svd((d[:, None] * Mp) / d[None, :])
            cert = float(svd[1][0])
        else:
            A = Mp.conj().T @ (d[:, None] ** 2 * Mp) + 1j * (g[:, None] * Mp - Mp.conj().T * g[None, :])
            A = A / (d[:, None] * d[None, :])
            cert = float(np.sqrt(max(np.linalg.eigvalsh(0.5 * (A + A.conj().T))[-1], 0.0)))
        return cert, P_parts, G_parts, xo, "ab13md", (eng, d, svd)
    if method == "lmi":
        c, P_parts, G_parts, _ = _upper_lmi(Mp, st, lo, tol, start=start)
        return c, P_parts, G_parts, None, "lmi", (c, None, None)
    raise LPVError(f"method must be 'auto', 'ab13md' or 'lmi', got method={method!r}")


# --------------------------------------------------------------------------- lower bound
def _align(a, w, st, real_sign: bool):
    """Structured Delta (padded, n x n) aligning a (M-output side) with w (M-input side)."""
    n = st.n
    Delta = np.zeros((n, n), dtype=complex)
    for code, sl, i0, i1 in st.info:
        ai, wi = a[sl], w[sl]
        if code == 0:  # complex full
            na2, nw2 = np.vdot(ai, ai).real, np.vdot(wi, wi).real
            if na2 > _TINY and nw2 > _TINY:
                Delta[sl, sl] = np.outer(wi, ai.conj()) / np.sqrt(na2 * nw2)
        else:
            s = np.vdot(ai, wi)  # a^H w
            if code == 1 and real_sign:
                q = 1.0 if s.real >= 0 else -1.0
            else:
                q = s / abs(s) if abs(s) > _TINY else 1.0
            idx = np.arange(i0, i1)
            Delta[idx, idx] = q
    return Delta


def _power(Mp, st, a, w, real_sign, maxit, target):
    best, bestD = 0.0, None
    prev = -1.0
    for it in range(maxit):
        Delta = _align(a, w, st, real_sign)
        if not real_sign:
            ev = np.linalg.eigvals(Mp @ Delta)
            aev = np.abs(ev)
            j = int(np.argmax(aev))
            r = float(aev[j])
            if r > best:
                best, bestD = r, Delta * (np.conj(ev[j]) / r)
            if best >= target * (1 - 1e-9):
                break
        b = Delta @ a
        z = Delta.conj().T @ w
        a_new = Mp @ b
        w_new = Mp.conj().T @ z
        na, nw = np.sqrt(np.vdot(a_new, a_new).real), np.sqrt(np.vdot(w_new, w_new).real)
        if na <= _TINY or nw <= _TINY:
            break
        a, w = a_new / na, w_new / nw
        if abs(na - prev) <= 1e-10 * na:
            if real_sign:
                bestD = _align(a, w, st, real_sign)
            break
        prev = na
    if real_sign and bestD is None:
        bestD = _align(a, w, st, real_sign)
    return best, bestD


def _scan_real_crossings(Mp, family, grid, floor):
    """Largest |lambda| over eigenvalues of Mp @ family(t) that cross the real axis for t in grid.

    ``family(t)`` returns a structured Delta with block norms <= 1; a real eigenvalue
    ``lambda`` of ``Mp Delta`` gives ``det(I - Mp Delta / lambda) = 0``, i.e. mu >= |lambda|.
    Crossings are bracketed on the grid and refined by bisection along the tracked branch.
    Returns (value, Delta / lambda) or (floor, None).
    """
    scale = max(float(np.linalg.norm(Mp, 2)), _TINY)
    best, bestD = floor, None
    E = np.linalg.eigvals(Mp[None, :, :] @ np.stack([family(t) for t in grid]))
    for k in range(len(grid)):
        for lam in E[k]:  # (nearly) exactly real at a grid point
            if abs(lam.imag) <= 1e-13 * scale and abs(lam.real) > best:
                best, bestD = abs(lam.real) * (1 - 1e-12), family(grid[k]) / lam.real
    for k in range(len(grid) - 1):
        e1 = E[k + 1]
        for lam in E[k]:
            if abs(lam) <= max(best, 1e-12 * scale):
                continue
            j = int(np.argmin(np.abs(e1 - lam)))
            other = e1[j]
            if (lam.imag > 0) == (other.imag > 0):
                continue
            ta, tb, la, lb = grid[k], grid[k + 1], lam, other
            side = 0
            for it in range(60):
                # Illinois regula falsi on Im(lambda) along the tracked branch (bisection every 4th step)
                fa, fb = la.imag, lb.imag
                if it % 4 == 3 or fa == fb:
                    tm = 0.5 * (ta + tb)
                else:
                    wa, wb = (0.5 if side == -1 else 1.0), (0.5 if side == 1 else 1.0)
                    tm = (ta * fb * wa - tb * fa * wb) / (fb * wa - fa * wb)
                    if not (min(ta, tb) < tm < max(ta, tb)):
                        tm = 0.5 * (ta + tb)
                em = np.linalg.eigvals(Mp @ family(tm))
                lm = em[int(np.argmin(np.abs(em - la)))]
                if (lm.imag > 0) == (la.imag > 0):
                    ta, la, side = tm, lm, -1
                else:
                    tb, lb, side = tm, lm, 1
                if min(abs(la.imag), abs(lb.imag)) <= 1e-14 * scale or abs(tb - ta) <= 1e-15:
                    break
            if abs(la.imag) <= abs(lb.imag):
                tr, lr = ta, la
            else:
                tr, lr = tb, lb
            if abs(lr.imag) > 1e-9 * abs(lr) or lr.real == 0:
                continue  # bracket did not close onto a real eigenvalue (branch mix-up)
            val = min(abs(la), abs(lb)) * (1 - 1e-10)
            if val > best:
                best, bestD = val, family(tr) / lr.real
    return best, bestD


def _real_eig_lower(Mp, Delta, st, nphi=48, nreal=24, target=np.inf):
    """Real-block heuristic: real eigenvalues of Mp Delta along 1-D families through Delta.

    Families: (i) the complex blocks rotated by a common phase e^{j phi}; (ii) for each
    real block, its value swept over [-1, 1] with the others fixed. Every Delta keeps
    block norms <= 1, so each real eigenvalue found is a valid lower bound.
    """
    cmask = np.zeros(st.n, dtype=bool)
    for b, sl in zip(st.blocks, st.slices()):
        if b.kind != "real_scalar":
            cmask[sl] = True
    best, bestD = 0.0, None
    if cmask.any():
        def fam_phase(phi):
            D = Delta.copy()
            D[cmask, :] *= np.exp(1j * phi)
            return D
        best, bestD = _scan_real_crossings(Mp, fam_phase, np.linspace(0.0, 2 * np.pi, nphi + 1), best)
    for b, sl in zip(st.blocks, st.slices()):
        if b.kind != "real_scalar":
            continue
        if best >= target * (1 - 1e-9):
            break

        def fam_real(t, sl=sl):
            D = Delta.copy()
            D[sl, sl] = t * np.eye(sl.stop - sl.start)
            return D
        v, D = _scan_real_crossings(Mp, fam_real, np.linspace(-1.0, 1.0, nreal + 1), best)
        if D is not None:
            best, bestD = v, D
    return best, bestD


def _closure_lower(Mp, st, directions, floor, upper, maxit, ngrid=41):
    """Mixed lower bound by closing the real blocks: delta_R = t v, then a complex lower bound.

    With ``F(t) = M_CC + M_CR D_R (I - M_RR D_R)^-1 M_RC`` (``D_R = t diag(v)``, ``max|v| = 1``) and
    a complex perturbation ``Delta_C`` destabilising ``F`` with ``sigma(Delta_C) = 1/beta(t)``,
    ``blockdiag(D_R, Delta_C)`` destabilises ``M``: ``mu >= min(1/|t|, beta(t))``. ``t`` is scanned
    over ``[-1/floor, 1/floor]`` (beyond it no improvement is possible) and refined locally.
    """
    rmask = np.zeros(st.n, dtype=bool)
    for b, sl in zip(st.blocks, st.slices()):
        if b.kind == "real_scalar":
            rmask[sl] = True
    R, C = np.nonzero(rmask)[0], np.nonzero(~rmask)[0]
    cblocks = tuple(b for b in st.blocks if b.kind != "real_scalar")
    cst = _structure(cblocks)
    MRR, MRC, MCR, MCC = Mp[np.ix_(R, R)], Mp[np.ix_(R, C)], Mp[np.ix_(C, R)], Mp[np.ix_(C, C)]
    I_R = np.eye(R.size)
    best, bestD = floor, None
    tmax = 1.0 / max(floor, 1e-12 * upper, _TINY)

    def value(t, v):
        DR = t * np.diag(v).astype(complex)
        try:
            X = np.linalg.solve(I_R - MRR @ DR, MRC)
        except np.linalg.LinAlgError:
            return 0.0, None
        F = MCC + MCR @ DR @ X
        Us, sv, Vh = np.linalg.svd(F)
        if sv[0] <= _TINY:
            return 0.0, None
        r, Dc = _power(F, cst, Us[:, 0], Vh[0].conj(), False, maxit, np.inf)
        if Dc is None or r <= _TINY:
            return 0.0, None
        val = min(1.0 / max(abs(t), _TINY), r)
        Dfull = np.zeros((st.n, st.n), complex)
        Dfull[np.ix_(R, R)] = DR
        Dfull[np.ix_(C, C)] = Dc / r
        return val, Dfull

    for v in directions:
        v = np.asarray(v, float)
        if not np.any(v):
            continue
        v = v / np.max(np.abs(v))
        ts = np.linspace(-tmax, tmax, ngrid)
        vals = [value(t, v) for t in ts]
        k = int(np.argmax([x[0] for x in vals]))
        if vals[k][0] > best:
            best, bestD = vals[k]
        # golden-section refinement around the best grid point
        a, b = ts[max(k - 1, 0)], ts[min(k + 1, ngrid - 1)]
        gr = 0.5 * (np.sqrt(5.0) - 1.0)
        c, d = b - gr * (b - a), a + gr * (b - a)
        vc, vd = value(c, v), value(d, v)
        for _ in range(40):
            if vc[0] >= vd[0]:
                b, d, vd = d, c, vc
                c = b - gr * (b - a)
                vc = value(c, v)
            else:
                a, c, vc = c, d, vd
                d = a + gr * (b - a)
                vd = value(d, v)
            if b - a <= 1e-10 * max(abs(a), abs(b), 1e-12):
                break
        for cand in (vc, vd):
            if cand[0] > best and cand[1] is not None:
                best, bestD = cand
        if best >= upper * (1 - 1e-9):
            break
    if bestD is not None:
        best *= (1 - 1e-12)
    return best, bestD


def _lower(Mp, st, P, upper, maxit, dvec=None, svd=None):
    """Valid lower bound and the destabilising padded Delta (scaled so I - Mp Delta is singular).

    Starts from the top singular vectors of the D-scaled matrix ``D M D^-1`` (``P = D^2``;
    ``dvec`` gives a diagonal D directly and ``svd`` its SVD when already computed), then
    from those of ``M``.
    """
    n = st.n
    if upper <= 0:
        return 0.0, np.zeros((n, n), complex)
    has_real = bool(np.any(st.itype == 1))
    if dvec is not None:
        if svd is None:
            svd = np.linalg.svd((dvec[:, None] * Mp) / dvec[None, :])
        Us, _, Vh = svd
        first = (Us[:, 0] / dvec, Vh[0].conj() * dvec)
    else:
        ev, U = np.linalg.eigh(0.5 * (P + P.conj().T))
        Dh = (U * np.sqrt(np.maximum(ev, _TINY))) @ U.conj().T
        Dhi = (U / np.sqrt(np.maximum(ev, _TINY))) @ U.conj().T
        Us, _, Vh = np.linalg.svd(Dh @ Mp @ Dhi)
        first = (Dhi @ Us[:, 0], Dh @ Vh[0].conj())

    def starts():
        yield first
        if n > 1:
            Us2, _, Vh2 = np.linalg.svd(Mp)
            yield Us2[:, 0], Vh2[0].conj()

    best, bestD = 0.0, np.zeros((n, n), complex)
    scanned = []
    for a0, w0 in starts():
        a0 = a0 / max(np.sqrt(np.vdot(a0, a0).real), _TINY)
        w0 = w0 / max(np.sqrt(np.vdot(w0, w0).real), _TINY)
        if not has_real:
            r, D = _power(Mp, st, a0, w0, False, maxit, upper)
            if r > best and D is not None:
                best, bestD = r, D / r
        else:
            for real_sign in (False, True):
                _, D = _power(Mp, st, a0, w0, real_sign, maxit, upper)
                if D is None:
                    continue
                # project real blocks of a complex-iteration Delta to +/-1
                for b, sl in zip(st.blocks, st.slices()):
                    if b.kind == "real_scalar":
                        q = D[sl.start, sl.start]
                        D[sl, sl] = (1.0 if q.real >= 0 else -1.0) * np.eye(sl.stop - sl.start)
                # the scans are invariant to a common phase of the complex blocks: skip repeats
                if any(np.allclose(D, E, atol=1e-9) for E in scanned):
                    continue
                scanned.append(D)
                r, Dr = _real_eig_lower(Mp, D, st, target=upper)
                if r > best:
                    best, bestD = r, Dr
        if best >= upper * (1 - 1e-9):
            break
    if has_real and not np.all(st.itype == 1) and best < upper * (1 - 1e-6):
        # real-block heuristic 2: close the real blocks along directions (each real block alone,
        # then the sign patterns of the scanned candidates) and bound the complex remainder
        nreal = int(np.sum(st.itype == 1))
        dirs = list(np.eye(nreal))
        ridx = [sl.start for b, sl in zip(st.blocks, st.slices()) if b.kind == "real_scalar"]
        for D in scanned:
            dirs.append(np.real(np.diag(D)[ridx]))
        # expand per-block directions to per-channel (repeated scalars)
        sizes = [sl.stop - sl.start for b, sl in zip(st.blocks, st.slices()) if b.kind == "real_scalar"]
        dirs = [np.repeat(v, sizes) for v in dirs]
        r, Dr = _closure_lower(Mp, st, dirs, best, upper, maxit)
        if Dr is not None and r > best:
            best, bestD = r, Dr
    return best, bestD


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
    st = _structure(bl)
    M = M if _trusted else _check_matrix(M, st)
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
            start = (_cert_beta(Mp, st.assemble(P0), st.assemble(G0)), P0, G0)
        else:
            start = _split_start(Mp, st)
        if lower:
            lo, Dp = _lower(Mp, st, st.assemble(start[1]), start[0], maxit)
        up, P_parts, G_parts, xo, meth, eng = _upper(Mp, st, "lmi", None, lo, tol, start=start)
        if method == "ab13md+lmi":
            meth = method
        if lower and lo < up * (1 - 1e-6):
            lo2, Dp2 = _lower(Mp, st, st.assemble(P_parts), up, maxit)
            if lo2 > lo:
                lo, Dp = lo2, Dp2
    else:
        up, P_parts, G_parts, xo, meth, eng = _upper(Mp, st, method, _x, 0.0, tol)
        if lower:
            lo, Dp = _lower(Mp, st, None, up, maxit, dvec=eng[1], svd=eng[2])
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
    st = _structure(bl)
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
                    den = np.where((na > _TINY) & (nn > _TINY), na * nn, np.inf)
                    Delta[:, sl, sl] = wi[:, :, None] * np.conj(ai)[:, None, :] / den[:, None, None]
                else:
                    sc = np.sum(np.conj(ai) * wi, axis=1)
                    q = np.where(np.abs(sc) > _TINY, sc / np.where(np.abs(sc) > _TINY, np.abs(sc), 1.0), 1.0)
                    idx = np.arange(i0, i1)
                    Delta[:, idx, idx] = q[:, None]
            ev = np.linalg.eigvals(Fp @ Delta)
            j = np.argmax(np.abs(ev), axis=1)
            lam = ev[np.arange(nw), j]
            r = np.abs(lam)
            ok = r > _TINY
            lo[ok] = r[ok]
            Dl[ok] = Delta[ok] * (np.conj(lam[ok]) / r[ok] ** 2)[:, None, None]
            todo = np.nonzero(r < upper * (1 - 1e-9))[0]
        for k in todo:
            P = np.diag(Dv[k] ** 2).astype(complex)
            svdk = None if has_real else (U[k], sv[k], Vh[k])
            lk, Dk = _lower(Fp[k], st, P, upper[k], maxit, dvec=Dv[k], svd=svdk)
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
