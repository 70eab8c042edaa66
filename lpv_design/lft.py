"""Linear fractional transformations: block structures, LFT systems, algebra.

Conventions (docs/method.md §1, docs/file_format.md):

* ``fu(M, N) = M22 + M21 N (I - M11 N)^-1 M12`` and
  ``fl(M, N) = M11 + M12 N (I - M22 N)^-1 M21``.
* An :class:`LFTSystem` is ``Fu(M, Delta)`` where ``M = [A B; C D]`` is an LTI
  system whose inputs are ``[block channels..., physical inputs...]`` and
  whose outputs are ``[block channels..., physical outputs...]`` (block
  channels first, in block order) and ``Delta = blockdiag(Delta_1, ...)``
  with one entry per :class:`Block`: ``theta_i I_r`` for scheduling and
  repeated scalar uncertainty blocks, a full ``p x q`` matrix for
  ``complex_full`` blocks. Block ``i`` reads ``n_out`` outputs of ``M`` and
  drives ``n_in`` inputs of ``M`` (``w = Delta z``).
* Scheduling blocks carry physical metadata: ``theta = (p - center) /
  half_range`` so the envelope is ``|theta| <= 1``.

Interconnections (:func:`series`, :func:`parallel`, :func:`feedback`,
:func:`append`, :func:`connect`, :func:`star`) merge block structures by
name: two scheduling blocks called ``"mach"`` become one block whose
repetitions add up, with the channels regrouped so every block is
contiguous. A parameter-dependent constant matrix is an :class:`LFTSystem`
with no states, so multiplying or adding such matrices is :func:`series` or
:func:`parallel`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from itertools import product

import numpy as np
import scipy.linalg as sla

from lpv_design.errors import WellPosednessError

BLOCK_KINDS = ("scheduling", "real_scalar", "complex_scalar", "complex_full")
_SCALAR_KINDS = ("scheduling", "real_scalar", "complex_scalar")
#: ``I - D_blk Delta`` with a condition number above this is not well posed.
ILL_POSED_COND = 1e12


@dataclass(frozen=True)
class Block:
    """One block of ``Delta``.

    Parameters
    ----------
    name : str
        Unique name; blocks with equal names are merged by interconnections.
    kind : {"scheduling", "real_scalar", "complex_scalar", "complex_full"}
        ``scheduling``: measured ``theta I_size``; ``real_scalar`` /
        ``complex_scalar``: uncertain ``delta I_size``; ``complex_full``: an
        uncertain full ``shape[0] x shape[1]`` matrix.
    size : int
        Repetitions of the scalar (ignored for ``complex_full``).
    shape : tuple of int, optional
        ``(p, q)`` of a ``complex_full`` block.
    center, half_range : float
        Physical value at ``theta = 0`` and the change for ``theta = 1``
        (scheduling blocks; uncertainty blocks are normalised: 0 and 1).
    units : str
        Units of the physical parameter (``"1"`` for dimensionless).
    """

    name: str
    kind: str
    size: int = 1
    shape: tuple | None = None
    center: float = 0.0
    half_range: float = 1.0
    units: str = "1"

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"block name must be a non-empty string, got {self.name!r}")
        if self.kind not in BLOCK_KINDS:
            raise ValueError(f"block {self.name!r}: kind must be one of {BLOCK_KINDS}, "
                             f"got {self.kind!r}")
        if self.kind == "complex_full":
            if self.shape is None or len(self.shape) != 2 or min(self.shape) < 1:
                raise ValueError(f"block {self.name!r}: complex_full needs shape=(p, q) "
                                 f"with p, q >= 1, got {self.shape!r}")
            object.__setattr__(self, "shape", (int(self.shape[0]), int(self.shape[1])))
        else:
            if int(self.size) != self.size or self.size < 0:
                raise ValueError(f"block {self.name!r}: size must be an integer >= 0, "
                                 f"got {self.size!r}")
            object.__setattr__(self, "size", int(self.size))
            object.__setattr__(self, "shape", None)
        if not (np.isfinite(self.center) and np.isfinite(self.half_range)) or self.half_range <= 0:
            raise ValueError(f"block {self.name!r}: need finite center and half_range > 0, "
                             f"got center={self.center!r}, half_range={self.half_range!r}")
        object.__setattr__(self, "center", float(self.center))
        object.__setattr__(self, "half_range", float(self.half_range))

    @classmethod
    def scheduling(cls, name, center, half_range, units="1", size=1):
        """Scheduling block ``theta I_size`` with its physical normalisation."""
        return cls(name, "scheduling", size=size, center=center, half_range=half_range,
                   units=units)

    @classmethod
    def uncertainty(cls, name, kind="real_scalar", size=1, shape=None):
        """Normalised uncertainty block (``||Delta|| <= 1``)."""
        return cls(name, kind, size=size, shape=shape)

    @property
    def is_scheduling(self):
        return self.kind == "scheduling"

    @property
    def is_scalar(self):
        """True for ``theta I`` / ``delta I`` blocks (reducible by n-D Kalman)."""
        return self.kind in _SCALAR_KINDS

    @property
    def n_in(self):
        """Number of ``M`` inputs the block drives (rows of ``Delta``)."""
        return self.shape[0] if self.kind == "complex_full" else self.size

    @property
    def n_out(self):
        """Number of ``M`` outputs the block reads (columns of ``Delta``)."""
        return self.shape[1] if self.kind == "complex_full" else self.size

    def normalize(self, value):
        """Physical value -> normalised ``theta`` (``(value - center) / half_range``)."""
        return (np.asarray(value, dtype=float) - self.center) / self.half_range

    def physical(self, theta):
        """Normalised ``theta`` -> physical value."""
        return self.center + self.half_range * np.asarray(theta, dtype=float)

    def with_size(self, size):
        """Same block with another number of repetitions."""
        return replace(self, size=size)

    def same_parameter(self, other):
        """True when ``other`` describes the same parameter (mergeable by name)."""
        return (self.name == other.name and self.kind == other.kind
                and self.kind != "complex_full" and self.center == other.center
                and self.half_range == other.half_range and self.units == other.units)

    def delta_matrix(self, value, normalised):
        """The ``n_in x n_out`` matrix this block contributes to ``Delta``.

        ``value`` is physical for scheduling blocks unless ``normalised``;
        uncertainty values are always normalised (scalar or matrix).
        """
        if self.kind == "complex_full":
            mat = np.asarray(value)
            if mat.ndim == 0:
                mat = np.full(self.shape, mat)
            if mat.shape != self.shape:
                raise ValueError(f"block {self.name!r}: value must have shape {self.shape}, "
                                 f"got {mat.shape}")
            return mat
        scalar = np.asarray(value)
        if scalar.ndim != 0:
            raise ValueError(f"block {self.name!r}: expects a scalar value, got shape "
                             f"{scalar.shape}")
        if self.kind == "scheduling" and not normalised:
            scalar = self.normalize(scalar)
        if not np.isfinite(scalar):
            raise ValueError(f"block {self.name!r}: value must be finite, got {value!r}")
        return scalar * np.eye(self.size)


@dataclass(frozen=True)
class Signal:
    """A named physical channel with units."""

    name: str
    units: str = ""


def _signals(items, prefix, count):
    if items is None or len(items) == 0:
        return tuple(Signal(f"{prefix}{k}") for k in range(count))
    out = tuple(s if isinstance(s, Signal) else Signal(*s) if isinstance(s, tuple)
                else Signal(str(s)) for s in items)
    if len(out) != count:
        raise ValueError(f"{prefix}: expected {count} names, got {len(out)}")
    return out


def _matrix(value, rows, cols, what):
    mat = np.asarray(value if value is not None else np.zeros((rows, cols)))
    if mat.size == 0:
        mat = np.zeros((rows, cols), dtype=mat.dtype if mat.dtype != object else float)
    mat = np.atleast_2d(mat)
    if mat.shape != (rows, cols):
        raise ValueError(f"{what} must be {rows}x{cols}, got {mat.shape[0]}x{mat.shape[1]}")
    if not np.issubdtype(mat.dtype, np.complexfloating):
        mat = mat.astype(float)
    return mat


@dataclass(frozen=True, eq=False)
class LFTSystem:
    """``Fu(M, Delta)``: an LTI system ``M = [A B; C D]`` closed by a block structure.

    Parameters
    ----------
    A : (n, n) array
    B : (n, n_block_in + ninputs) array
        Columns: block channels in block order, then physical inputs.
    C : (n_block_out + noutputs, n) array
        Rows: block channels in block order, then physical outputs.
    D : (n_block_out + noutputs, n_block_in + ninputs) array
    blocks : sequence of Block
    inputs, outputs : sequence of Signal or str
        Physical channels only.
    states : sequence of str
    dt : float or None
        ``None`` for continuous time, else the sample time in s.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    blocks: tuple = ()
    inputs: tuple = ()
    outputs: tuple = ()
    states: tuple = ()
    dt: float | None = None
    _shape: tuple = field(default=(), repr=False)

    def __post_init__(self):
        blocks = tuple(self.blocks)
        names = [b.name for b in blocks]
        if len(set(names)) != len(names):
            raise ValueError(f"block names must be unique, got {names}")
        nbi = sum(b.n_in for b in blocks)
        nbo = sum(b.n_out for b in blocks)
        A = np.atleast_2d(np.asarray(self.A, dtype=complex if np.iscomplexobj(self.A) else float))
        if A.size == 0:
            A = np.zeros((0, 0))
        n = A.shape[0]
        if A.shape != (n, n):
            raise ValueError(f"A must be square, got {A.shape}")
        D = np.asarray(self.D)
        D = D.reshape(-1, 0) if D.ndim == 2 and D.shape[1] == 0 else np.atleast_2d(D)
        nin = len(self.inputs) if self.inputs else D.shape[1] - nbi
        nout = len(self.outputs) if self.outputs else D.shape[0] - nbo
        if nin < 0 or nout < 0:
            raise ValueError(f"D is {D.shape} but the blocks need {nbo} outputs and {nbi} inputs")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", _matrix(np.asarray(self.B).reshape(n, -1) if n else None,
                                              n, nbi + nin, "B"))
        object.__setattr__(self, "C", _matrix(np.asarray(self.C).reshape(-1, n) if n else None,
                                              nbo + nout, n, "C"))
        object.__setattr__(self, "D", _matrix(self.D, nbo + nout, nbi + nin, "D"))
        object.__setattr__(self, "blocks", blocks)
        object.__setattr__(self, "inputs", _signals(self.inputs, "u", nin))
        object.__setattr__(self, "outputs", _signals(self.outputs, "y", nout))
        states = tuple(str(s) for s in self.states) or tuple(f"x{k}" for k in range(n))
        if len(states) != n:
            raise ValueError(f"states: expected {n} names, got {len(states)}")
        object.__setattr__(self, "states", states)
        if self.dt is not None and not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be None (continuous) or > 0, got {self.dt!r}")
        for nm in ("A", "B", "C", "D"):
            if not np.all(np.isfinite(getattr(self, nm))):
                raise ValueError(f"{nm} has non-finite entries")

    # ----------------------------------------------------------- sizes
    @property
    def nstates(self):
        return self.A.shape[0]

    @property
    def ninputs(self):
        return len(self.inputs)

    @property
    def noutputs(self):
        return len(self.outputs)

    @property
    def n_block_in(self):
        return sum(b.n_in for b in self.blocks)

    @property
    def n_block_out(self):
        return sum(b.n_out for b in self.blocks)

    @property
    def order(self):
        """LFT order: size of the block structure counting repetitions."""
        return sum(b.n_in for b in self.blocks)

    @property
    def scheduling_blocks(self):
        return tuple(b for b in self.blocks if b.is_scheduling)

    @property
    def uncertainty_blocks(self):
        return tuple(b for b in self.blocks if not b.is_scheduling)

    def block(self, name):
        """The block called ``name`` (KeyError naming the known blocks)."""
        for b in self.blocks:
            if b.name == name:
                return b
        raise KeyError(f"no block {name!r}; blocks are {[b.name for b in self.blocks]}")

    def block_slices(self):
        """``{name: (input_slice, output_slice)}`` of each block's channels in ``M``."""
        out, i, o = {}, 0, 0
        for b in self.blocks:
            out[b.name] = (slice(i, i + b.n_in), slice(o, o + b.n_out))
            i += b.n_in
            o += b.n_out
        return out

    def system_matrix(self):
        """The full ``[[A, B], [C, D]]`` matrix."""
        return np.block([[self.A, self.B], [self.C, self.D]])

    def with_matrices(self, A, B, C, D, states=None):
        """Same structure and names, new matrices (shapes re-checked)."""
        return LFTSystem(A, B, C, D, self.blocks, self.inputs, self.outputs,
                         self.states if states is None else states, self.dt)

    def input_index(self, key):
        return _index(key, [s.name for s in self.inputs], "input")

    def output_index(self, key):
        return _index(key, [s.name for s in self.outputs], "output")

    # ----------------------------------------------------------- closing
    def delta(self, values, normalised=False, blocks=None):
        """``blockdiag`` of the values of ``blocks`` (default: all blocks).

        Scheduling blocks need a value (physical unless ``normalised``);
        missing uncertainty blocks are nominal (zero).
        """
        blocks = self.blocks if blocks is None else blocks
        unknown = set(values) - {b.name for b in self.blocks}
        if unknown:
            raise KeyError(f"unknown block(s) {sorted(unknown)}; blocks are "
                           f"{[b.name for b in self.blocks]}")
        mats = []
        for b in blocks:
            if b.name in values:
                mats.append(b.delta_matrix(values[b.name], normalised))
            elif b.is_scheduling:
                raise KeyError(f"missing value for scheduling block {b.name!r}")
            else:
                mats.append(np.zeros((b.n_in, b.n_out)))
        return _blockdiag(mats, sum(b.n_in for b in blocks), sum(b.n_out for b in blocks))

    def close(self, values, normalised=False):
        """Close the named blocks at the given values; keep the other blocks.

        Parameters
        ----------
        values : mapping name -> value
            Scheduling values are physical (unless ``normalised``), uncertainty
            values normalised (scalar, or matrix for ``complex_full``).

        Returns
        -------
        LFTSystem
            With the remaining blocks only. Raises WellPosednessError when
            ``I - D Delta`` is singular at these values.
        """
        closed = [b for b in self.blocks if b.name in values]
        unknown = set(values) - {b.name for b in self.blocks}
        if unknown:
            raise KeyError(f"unknown block(s) {sorted(unknown)}; blocks are "
                           f"{[b.name for b in self.blocks]}")
        keep = [b for b in self.blocks if b.name not in values]
        sl = self.block_slices()
        cin = _concat_idx([sl[b.name][0] for b in closed])
        cout = _concat_idx([sl[b.name][1] for b in closed])
        kin = _concat_idx([sl[b.name][0] for b in keep])
        kout = _concat_idx([sl[b.name][1] for b in keep])
        nbi, nbo = self.n_block_in, self.n_block_out
        phys_in = list(range(nbi, nbi + self.ninputs))
        phys_out = list(range(nbo, nbo + self.noutputs))
        delta = self.delta(values, normalised, blocks=closed)
        nv, nz = nbi + self.ninputs, nbo + self.noutputs
        E = np.zeros((nv, nz), dtype=delta.dtype)
        E[np.ix_(cin, cout)] = delta
        ext_in = kin + phys_in
        ext_out = kout + phys_out
        F = np.zeros((nv, len(ext_in)))
        F[ext_in, range(len(ext_in))] = 1.0
        H = np.zeros((len(ext_out), nz))
        H[range(len(ext_out)), ext_out] = 1.0
        try:
            A, B, C, D = _interconnect(self.A, self.B, self.C, self.D, E, F, H)
        except WellPosednessError as exc:
            raise WellPosednessError(f"{exc} at {dict(values)}") from None
        return LFTSystem(A, B, C, D, keep, self.inputs, self.outputs, self.states, self.dt)

    def evaluate(self, values=None, normalised=False):
        """Frozen LTI model at the given parameter values.

        Parameters
        ----------
        values : mapping name -> value
            Every scheduling block needs a value (physical units, unless
            ``normalised``); uncertainty blocks default to zero.

        Returns
        -------
        control.StateSpace
            With named states, inputs and outputs.
        """
        import control

        values = dict(values or {})
        missing = [b.name for b in self.scheduling_blocks if b.name not in values]
        if missing:
            raise KeyError(f"missing value for scheduling block(s) {missing}")
        for b in self.uncertainty_blocks:
            values.setdefault(b.name, 0.0 if b.is_scalar else np.zeros(b.shape))
        sys = self.close(values, normalised)
        return control.ss(sys.A, sys.B, sys.C, sys.D, dt=0 if self.dt is None else self.dt,
                          inputs=[s.name for s in sys.inputs],
                          outputs=[s.name for s in sys.outputs],
                          states=list(_unique(sys.states)))

    def check_well_posed(self, points=5, max_points=4096):
        """Check ``I - D_blk Delta`` is invertible over the envelope.

        Scheduling parameters are gridded over ``[-1, 1]`` (``points`` values
        each, vertices included) and scalar uncertainties likewise; full
        complex blocks use ``0, +-I``. When the full grid has more than
        ``max_points`` points, the vertices plus seeded random grid points
        (up to ``max_points`` in all) are checked instead. Raises
        WellPosednessError naming the worst point; returns the largest
        condition number found.
        """
        grids = []
        for b in self.blocks:
            if b.kind == "complex_full":
                grids.append([np.zeros(b.shape), np.eye(*b.shape), -np.eye(*b.shape)])
            else:
                grids.append(list(np.linspace(-1.0, 1.0, points)))
        Dbb = self.D[: self.n_block_out, : self.n_block_in]
        worst = 1.0
        for combo in _envelope_points(grids, max_points):
            delta = self.delta({b.name: v for b, v in zip(self.blocks, combo)}, normalised=True)
            cond = np.linalg.cond(np.eye(Dbb.shape[0]) - Dbb @ delta)
            if not np.isfinite(cond) or cond > ILL_POSED_COND:
                where = {b.name: (np.asarray(v).tolist()) for b, v in zip(self.blocks, combo)}
                raise WellPosednessError(f"I - D_blk*Delta is singular (cond={cond:.3g}) at "
                                         f"normalised {where}")
            worst = max(worst, cond)
        return worst

    # ----------------------------------------------------------- selection
    def select(self, outputs=None, inputs=None):
        """Sub-system with the chosen physical outputs/inputs (names or indices)."""
        oi = [self.output_index(k) for k in outputs] if outputs is not None \
            else list(range(self.noutputs))
        ii = [self.input_index(k) for k in inputs] if inputs is not None \
            else list(range(self.ninputs))
        nbi, nbo = self.n_block_in, self.n_block_out
        cols = list(range(nbi)) + [nbi + k for k in ii]
        rows = list(range(nbo)) + [nbo + k for k in oi]
        return LFTSystem(self.A, self.B[:, cols], self.C[rows, :], self.D[np.ix_(rows, cols)],
                         self.blocks, [self.inputs[k] for k in ii],
                         [self.outputs[k] for k in oi], self.states, self.dt)

    def rename(self, inputs=None, outputs=None, states=None):
        """Same system with new physical channel or state names."""
        return LFTSystem(self.A, self.B, self.C, self.D, self.blocks,
                         inputs if inputs is not None else self.inputs,
                         outputs if outputs is not None else self.outputs,
                         states if states is not None else self.states, self.dt)

    def __repr__(self):
        blocks = ", ".join(f"{b.name}:{b.kind}x{b.n_in}" for b in self.blocks)
        return (f"LFTSystem(states={self.nstates}, inputs={[s.name for s in self.inputs]}, "
                f"outputs={[s.name for s in self.outputs]}, blocks=[{blocks}], "
                f"{'continuous' if self.dt is None else f'dt={self.dt}'})")


def _envelope_points(grids, max_points):
    """Grid points of the envelope, or vertices + a seeded random sample of them."""
    if not grids:
        return
    total = int(np.prod([len(g) for g in grids], dtype=float))
    if total <= max_points:
        yield from product(*grids)
        return
    ends = [[g[0], g[-1]] if len(g) > 1 else g for g in grids]
    count = 0
    for combo in product(*ends):
        if count >= max_points:
            return
        count += 1
        yield combo
    rng = np.random.default_rng(0)
    for _ in range(max_points - count):
        yield tuple(g[int(rng.integers(len(g)))] for g in grids)


def _unique(names):
    seen = {}
    for n in names:
        if n in seen:
            seen[n] += 1
            yield f"{n}_{seen[n]}"
        else:
            seen[n] = 0
            yield n


def _index(key, names, what):
    if isinstance(key, (int, np.integer)):
        if not 0 <= key < len(names):
            raise IndexError(f"{what} index {key} out of range 0..{len(names) - 1}")
        return int(key)
    try:
        return names.index(key)
    except ValueError:
        raise KeyError(f"no {what} {key!r}; {what}s are {names}") from None


def _concat_idx(slices):
    return [i for s in slices for i in range(s.start, s.stop)]


def _blockdiag(mats, rows, cols):
    dtype = complex if any(np.iscomplexobj(m) for m in mats) else float
    out = np.zeros((rows, cols), dtype=dtype)
    r = c = 0
    for m in mats:
        out[r:r + m.shape[0], c:c + m.shape[1]] = m
        r += m.shape[0]
        c += m.shape[1]
    return out


def _well_posed_inverse(W, what):
    """``W⁻¹``, or WellPosednessError when ``W`` is singular whatever the signal scaling.

    Well-posedness does not depend on the units of the loop signals, so ``W`` is first
    balanced by a diagonal similarity ``T⁻¹ W T`` (LAPACK gebal, powers of two: exact). A
    series connection, ``W`` unit triangular with large off-diagonal gains, is then well
    conditioned, while a truly singular loop stays singular. A ``W`` that is well
    conditioned as it is gets inverted directly (the arithmetic of the unbalanced solve).
    """
    nz = W.shape[0]
    if nz == 0:
        return np.zeros((0, 0))
    if not np.all(np.isfinite(W)):
        raise WellPosednessError(f"interconnection is not well posed: {what} has non-finite "
                                 f"entries")
    if np.linalg.cond(W) <= ILL_POSED_COND:
        return np.linalg.solve(W, np.eye(nz))
    Wb, (t, _) = sla.matrix_balance(W, permute=False, separate=True)
    cond = np.linalg.cond(Wb)
    if not np.isfinite(cond) or cond > ILL_POSED_COND:
        raise WellPosednessError(f"interconnection is not well posed: {what} = {cond:.3g} "
                                 f"(after diagonal balancing)")
    return (t[:, None] * np.linalg.solve(Wb, np.eye(nz))) / t[None, :]


def _interconnect(A, B, C, D, E, F, H, J=None):
    """Close ``v = E z + F r`` around ``z = C x + D v``; outputs ``y = H z + J r``.

    Returns the matrices of the system from ``r`` to ``y``. Raises
    WellPosednessError when ``I - D E`` is (numerically) singular.
    """
    nz = D.shape[0]
    W = np.eye(nz) - D @ E
    S = _well_posed_inverse(W, "cond(I - D E)")
    SC, SDF = S @ C, S @ D @ F
    A2 = A + B @ E @ SC
    B2 = B @ F + B @ E @ SDF
    C2 = H @ SC
    D2 = H @ SDF + (J if J is not None else 0.0)
    return A2, B2, C2, D2


# --------------------------------------------------------------------------
# constant-matrix LFTs
# --------------------------------------------------------------------------
def fu(M, N):
    """Upper LFT ``M22 + M21 N (I - M11 N)^-1 M12`` of constant matrices.

    ``N`` is ``p x q``: ``M11`` is its ``q x p`` top-left corner.
    """
    M, N = np.atleast_2d(M), np.atleast_2d(N)
    p, q = N.shape
    M11, M12, M21, M22 = M[:q, :p], M[:q, p:], M[q:, :p], M[q:, p:]
    W = np.eye(q) - M11 @ N
    _check_cond(W, "fu")
    return M22 + M21 @ N @ np.linalg.solve(W, M12)


def fl(M, N):
    """Lower LFT ``M11 + M12 N (I - M22 N)^-1 M21`` of constant matrices.

    ``N`` is ``p x q``: ``M22`` is the ``q x p`` bottom-right corner.
    """
    M, N = np.atleast_2d(M), np.atleast_2d(N)
    p, q = N.shape
    r, c = M.shape[0] - q, M.shape[1] - p
    M11, M12, M21, M22 = M[:r, :c], M[:r, c:], M[r:, :c], M[r:, c:]
    W = np.eye(q) - M22 @ N
    _check_cond(W, "fl")
    return M11 + M12 @ N @ np.linalg.solve(W, M21)


def _check_cond(W, what):
    cond = np.linalg.cond(W) if W.size else 1.0
    if not np.isfinite(cond) or cond > ILL_POSED_COND:
        raise WellPosednessError(f"{what}: I - M N is singular (cond={cond:.3g})")


def star_matrix(P, Q, nu, ny):
    """Redheffer star product of constant matrices.

    ``P`` maps ``[w1; u] -> [z1; y]`` with ``u`` its last ``nu`` inputs and
    ``y`` its last ``ny`` outputs; ``Q`` maps ``[y; w2] -> [u; z2]``. Returns
    the matrix ``[w1; w2] -> [z1; z2]``.
    """
    P, Q = np.atleast_2d(P), np.atleast_2d(Q)
    a = from_matrix(P, nin=P.shape[1], nout=P.shape[0])
    b = from_matrix(Q, nin=Q.shape[1], nout=Q.shape[0])
    return star(a, b, nu, ny).D


# --------------------------------------------------------------------------
# constructors
# --------------------------------------------------------------------------
def from_statespace(sys, inputs=None, outputs=None, states=None, dt=None):
    """LFT system without blocks from a ``control.StateSpace`` or ``(A, B, C, D)``."""
    if isinstance(sys, tuple):
        A, B, C, D = sys
    else:
        A, B, C, D = sys.A, sys.B, sys.C, sys.D
        if dt is None and getattr(sys, "dt", 0) not in (0, None, True):
            dt = float(sys.dt)
        inputs = inputs if inputs is not None else list(getattr(sys, "input_labels", []) or [])
        outputs = outputs if outputs is not None else list(getattr(sys, "output_labels", []) or [])
        states = states if states is not None else list(getattr(sys, "state_labels", []) or [])
    A = np.atleast_2d(np.asarray(A, dtype=float)) if np.size(A) else np.zeros((0, 0))
    D = np.atleast_2d(np.asarray(D, dtype=float))
    return LFTSystem(A, np.asarray(B, float).reshape(A.shape[0], D.shape[1]),
                     np.asarray(C, float).reshape(D.shape[0], A.shape[0]), D,
                     (), inputs or (), outputs or (), states or (), dt)


def from_matrix(D, inputs=None, outputs=None, nin=None, nout=None):
    """Constant gain ``y = D u`` as a state-less LFT system."""
    D = np.atleast_2d(np.asarray(D))
    return LFTSystem(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D,
                     (), inputs or (), outputs or ())


def scalar_block_system(block, inputs=None, outputs=None):
    """The parameter-dependent matrix ``theta I_size`` as an LFT (``block.size`` channels)."""
    r = block.size
    M = np.block([[np.zeros((r, r)), np.eye(r)], [np.eye(r), np.zeros((r, r))]])
    return LFTSystem(np.zeros((0, 0)), np.zeros((0, 2 * r)), np.zeros((2 * r, 0)), M,
                     (block,), inputs or (), outputs or ())


# --------------------------------------------------------------------------
# interconnection machinery
# --------------------------------------------------------------------------
def _check_dt(*systems):
    dts = {s.dt for s in systems}
    if len(dts) > 1:
        raise ValueError(f"cannot connect systems with different sample times {sorted(map(str, dts))}")
    return dts.pop()


def _merged_blocks(systems):
    """Merged block list plus, per system, the block-channel positions in it."""
    merged = {}
    order = []
    for s in systems:
        for b in s.blocks:
            if b.name in merged:
                m = merged[b.name]
                if not m.same_parameter(b):
                    raise ValueError(f"cannot merge blocks named {b.name!r}: {m} vs {b}")
                merged[b.name] = m.with_size(m.size + b.size)
            else:
                merged[b.name] = b
                order.append(b.name)
    blocks = [merged[n] for n in order]
    # channel positions: per merged block, each system's channels in turn
    in_start, out_start, pos = {}, {}, 0
    for b in blocks:
        in_start[b.name] = pos
        pos += b.n_in
    pos = 0
    for b in blocks:
        out_start[b.name] = pos
        pos += b.n_out
    used = {b.name: 0 for b in blocks}
    in_pos, out_pos = [], []
    for s in systems:
        ip, op = [], []
        for b in s.blocks:
            off = used[b.name]
            ip += [in_start[b.name] + off + k for k in range(b.n_in)]
            op += [out_start[b.name] + off + k for k in range(b.n_out)]
            used[b.name] += b.n_in
        in_pos.append(ip)
        out_pos.append(op)
    return blocks, in_pos, out_pos


def _route(systems, drive, ext_inputs, ext_outputs, sum_outputs=None):
    """Interconnect ``systems`` by physical-channel routing.

    Parameters
    ----------
    systems : list of LFTSystem
    drive : dict {(sys_index, input_index): [(sys_index, output_index, gain), ...]}
        Internal connections: an input driven by a weighted sum of outputs.
    ext_inputs : list of list of (sys_index, input_index)
        New physical input k drives every listed system input.
    ext_outputs : list of list of (sys_index, output_index, gain)
        New physical output k is the weighted sum of the listed outputs.

    Returns the matrices and block list of the interconnection (block channels
    merged by name and placed first).
    """
    dt = _check_dt(*systems)
    blocks, in_pos, out_pos = _merged_blocks(systems)
    nbi = sum(b.n_in for b in blocks)
    nbo = sum(b.n_out for b in blocks)
    A = _blockdiag([s.A for s in systems], sum(s.nstates for s in systems),
                   sum(s.nstates for s in systems))
    B = _blockdiag([s.B for s in systems], A.shape[0], sum(s.B.shape[1] for s in systems))
    C = _blockdiag([s.C for s in systems], sum(s.C.shape[0] for s in systems), A.shape[0])
    D = _blockdiag([s.D for s in systems], C.shape[0], B.shape[1])
    # offsets of each system's channels in the appended system
    vin, zout, vi, zo = [], [], 0, 0
    for s in systems:
        vin.append(vi)
        zout.append(zo)
        vi += s.B.shape[1]
        zo += s.C.shape[0]

    def v_phys(si, k):
        return vin[si] + systems[si].n_block_in + k

    def z_phys(si, k):
        return zout[si] + systems[si].n_block_out + k

    nr = nbi + len(ext_inputs)
    ny = nbo + len(ext_outputs)
    E = np.zeros((vi, zo))
    F = np.zeros((vi, nr))
    H = np.zeros((ny, zo))
    for si, s in enumerate(systems):
        for k in range(s.n_block_in):
            F[vin[si] + k, in_pos[si][k]] = 1.0
        for k in range(s.n_block_out):
            H[out_pos[si][k], zout[si] + k] = 1.0
    for (si, k), sources in drive.items():
        for sj, m, g in sources:
            E[v_phys(si, k), z_phys(sj, m)] += g
    for r, targets in enumerate(ext_inputs):
        for si, k in targets:
            F[v_phys(si, k), nbi + r] = 1.0
    for y, sources in enumerate(ext_outputs):
        for sj, m, g in sources:
            H[nbo + y, z_phys(sj, m)] += g
    A2, B2, C2, D2 = _interconnect(A, B, C, D, E, F, H)
    states = [st for s in systems for st in s.states]
    return A2, B2, C2, D2, blocks, states, dt


def append(*systems):
    """Block-diagonal (side-by-side) combination; physical channels concatenated."""
    ext_in = [[(i, k)] for i, s in enumerate(systems) for k in range(s.ninputs)]
    ext_out = [[(i, k, 1.0)] for i, s in enumerate(systems) for k in range(s.noutputs)]
    A, B, C, D, blocks, states, dt = _route(list(systems), {}, ext_in, ext_out)
    return LFTSystem(A, B, C, D, blocks, [x for s in systems for x in s.inputs],
                     [y for s in systems for y in s.outputs], states, dt)


def series(a, b):
    """``b`` after ``a``: ``a``'s physical outputs drive ``b``'s physical inputs."""
    if a.noutputs != b.ninputs:
        raise ValueError(f"series: first system has {a.noutputs} outputs, second has "
                         f"{b.ninputs} inputs")
    drive = {(1, k): [(0, k, 1.0)] for k in range(b.ninputs)}
    A, B, C, D, blocks, states, dt = _route(
        [a, b], drive, [[(0, k)] for k in range(a.ninputs)],
        [[(1, k, 1.0)] for k in range(b.noutputs)])
    return LFTSystem(A, B, C, D, blocks, a.inputs, b.outputs, states, dt)


def parallel(a, b, sign=1.0):
    """``a + sign * b`` on shared inputs and summed outputs."""
    if (a.ninputs, a.noutputs) != (b.ninputs, b.noutputs):
        raise ValueError(f"parallel: shapes differ: {a.noutputs}x{a.ninputs} vs "
                         f"{b.noutputs}x{b.ninputs}")
    A, B, C, D, blocks, states, dt = _route(
        [a, b], {}, [[(0, k), (1, k)] for k in range(a.ninputs)],
        [[(0, k, 1.0), (1, k, sign)] for k in range(a.noutputs)])
    return LFTSystem(A, B, C, D, blocks, a.inputs, a.outputs, states, dt)


def feedback(a, b=None, sign=-1.0):
    """Closed loop ``u_a = r + sign * b(y_a)`` with outputs ``y_a`` (unit feedback if b is None)."""
    if b is None:
        b = from_matrix(np.eye(a.noutputs))
    if (b.ninputs, b.noutputs) != (a.noutputs, a.ninputs):
        raise ValueError(f"feedback: loop system must be {a.ninputs}x{a.noutputs}, got "
                         f"{b.noutputs}x{b.ninputs}")
    drive = {(0, k): [(1, k, sign)] for k in range(a.ninputs)}
    drive.update({(1, k): [(0, k, 1.0)] for k in range(b.ninputs)})
    A, B, C, D, blocks, states, dt = _route(
        [a, b], drive, [[(0, k)] for k in range(a.ninputs)],
        [[(0, k, 1.0)] for k in range(a.noutputs)])
    return LFTSystem(A, B, C, D, blocks, a.inputs, a.outputs, states, dt)


def star(P, Q, nu, ny):
    """Redheffer star product of LFT systems (physical channels).

    ``P``'s last ``nu`` inputs are driven by ``Q``'s first ``nu`` outputs and
    ``Q``'s first ``ny`` inputs by ``P``'s last ``ny`` outputs. The result's
    inputs are ``P``'s first inputs then ``Q``'s remaining ones; likewise for
    outputs. ``Fl(P, K) = star(P, K, K.noutputs, K.ninputs)``.
    """
    if nu > P.ninputs or nu > Q.noutputs or ny > P.noutputs or ny > Q.ninputs:
        raise ValueError(f"star: nu={nu}, ny={ny} do not fit P ({P.noutputs}x{P.ninputs}) and "
                         f"Q ({Q.noutputs}x{Q.ninputs})")
    pu0, py0 = P.ninputs - nu, P.noutputs - ny
    drive = {(0, pu0 + k): [(1, k, 1.0)] for k in range(nu)}
    drive.update({(1, k): [(0, py0 + k, 1.0)] for k in range(ny)})
    ext_in = [[(0, k)] for k in range(pu0)] + [[(1, ny + k)] for k in range(Q.ninputs - ny)]
    ext_out = [[(0, k, 1.0)] for k in range(py0)] + \
        [[(1, nu + k, 1.0)] for k in range(Q.noutputs - nu)]
    A, B, C, D, blocks, states, dt = _route([P, Q], drive, ext_in, ext_out)
    return LFTSystem(A, B, C, D, blocks, P.inputs[:pu0] + Q.inputs[ny:],
                     P.outputs[:py0] + Q.outputs[nu:], states, dt)


def lower_lft(P, K):
    """``Fl(P, K)``: ``K`` closes ``P``'s last inputs/outputs (its own size)."""
    return star(P, K, K.noutputs, K.ninputs)


def connect(systems, connections, inputs, outputs):
    """Interconnect systems by signal names (like a block diagram).

    Parameters
    ----------
    systems : sequence of LFTSystem
        Physical output names must be unique across systems.
    connections : mapping input_name -> output_name or list of output names
        Drives every system input with that name by the (signed) sum of the
        outputs; prefix an output name with ``"-"`` to subtract it.
    inputs : sequence of str
        External inputs: each drives every system input with that name.
    outputs : sequence of str
        External outputs, by system output name.

    Returns
    -------
    LFTSystem
        Inputs/outputs named as given; blocks merged by name.
    """
    systems = list(systems)
    out_map = {}
    for si, s in enumerate(systems):
        for k, sig in enumerate(s.outputs):
            if sig.name in out_map:
                raise ValueError(f"connect: output name {sig.name!r} is not unique")
            out_map[sig.name] = (si, k, sig)
    in_map = {}
    for si, s in enumerate(systems):
        for k, sig in enumerate(s.inputs):
            in_map.setdefault(sig.name, []).append((si, k, sig))

    def source(name):
        gain = 1.0
        if name.startswith("-"):
            gain, name = -1.0, name[1:]
        elif name.startswith("+"):
            name = name[1:]
        if name not in out_map:
            raise KeyError(f"connect: no output called {name!r}; outputs are {sorted(out_map)}")
        si, k, _ = out_map[name]
        return si, k, gain

    drive = {}
    for dest, srcs in connections.items():
        if dest not in in_map:
            raise KeyError(f"connect: no input called {dest!r}; inputs are {sorted(in_map)}")
        srcs = [srcs] if isinstance(srcs, str) else list(srcs)
        for si, k, _ in in_map[dest]:
            drive[(si, k)] = [source(s) for s in srcs]
    ext_in, in_sigs = [], []
    for name in inputs:
        if name not in in_map:
            raise KeyError(f"connect: no input called {name!r}; inputs are {sorted(in_map)}")
        if name in connections:
            raise ValueError(f"connect: input {name!r} is both external and connected")
        ext_in.append([(si, k) for si, k, _ in in_map[name]])
        in_sigs.append(in_map[name][0][2])
    missing = sorted(set(in_map) - set(connections) - set(inputs))
    if missing:
        raise ValueError(f"connect: inputs neither connected nor external: {missing}")
    ext_out = [[source(name)] for name in outputs]
    out_sigs = [out_map[name.lstrip("+-")][2] for name in outputs]
    A, B, C, D, blocks, states, dt = _route(systems, drive, ext_in, ext_out)
    return LFTSystem(A, B, C, D, blocks, in_sigs, out_sigs, list(_unique(states)), dt)

