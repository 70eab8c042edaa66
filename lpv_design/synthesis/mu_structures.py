"""Block structures for μ: the blocks, their channel partition and the D-scaling matrices.

Conventions (block kinds, which rows and columns of ``M`` each block reads and drives) are in
:mod:`lpv_design.synthesis.mu`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np
import scipy.linalg as sla

from lpv_design.errors import LPVError


KINDS = ("real_scalar", "complex_scalar", "complex_full")
TINY = 1e-300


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
        if self.kind not in KINDS:
            raise LPVError(f"block kind must be one of {KINDS}, got kind={self.kind!r}")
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
class Structure:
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
    def build(blocks: tuple[MuBlock, ...]) -> "Structure":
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
        return Structure(blocks, len(row_map), len(col_map), pos, np.array(row_map, dtype=int),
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
def structure_of(blocks: tuple[MuBlock, ...]) -> Structure:
    return Structure.build(blocks)


def check_matrix(M: Any, st: Structure, name: str = "M") -> np.ndarray:
    M = np.asarray(M)
    if M.ndim != 2 or M.shape != (st.p, st.m):
        raise LPVError(f"{name} must have shape ({st.p}, {st.m}) for this block structure "
                       f"(rows = sum of n_out, cols = sum of n_in), got shape={M.shape}")
    if not np.all(np.isfinite(M)):
        raise LPVError(f"{name} contains non-finite entries")
    return M.astype(complex)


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
