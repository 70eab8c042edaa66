"""The validation problem's data at frozen scheduling: uncertainty structure, frozen model
and the per-frequency quadratic forms (docs/method.md §5, :mod:`lpv_design.validation.frequency`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from lpv_design.errors import DataError

__all__ = ["BlockSpec", "full_block", "FrozenModel", "frozen_model", "Forms", "build_forms",
           "gram"]


# ---------------------------------------------------------------------------
# structure of the uncertainty
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class BlockSpec:
    """One uncertainty block of the validation problem.

    Attributes
    ----------
    name : str
    kind : {"real_scalar", "complex_scalar", "complex_full"}
    n_xi : int
        Rows of ``Delta_k`` (model inputs it drives).
    n_eta : int
        Columns of ``Delta_k`` (model outputs it reads).
    """

    name: str
    kind: str
    n_xi: int
    n_eta: int

    def __post_init__(self):
        if self.kind not in ("real_scalar", "complex_scalar", "complex_full"):
            raise ValueError(f"block {self.name!r}: kind {self.kind!r} is not an uncertainty kind")
        if self.kind != "complex_full" and self.n_xi != self.n_eta:
            raise ValueError(f"block {self.name!r}: scalar block needs n_xi == n_eta, "
                             f"got {self.n_xi}, {self.n_eta}")


def full_block(structure):
    """The single complex full block covering all channels of ``structure``."""
    return (BlockSpec("full", "complex_full", sum(b.n_xi for b in structure),
                      sum(b.n_eta for b in structure)),)


# ---------------------------------------------------------------------------
# frozen model
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class FrozenModel:
    """LTI model with open uncertainty channels, ``M = [A B; C D]``.

    Attributes
    ----------
    A, B, C, D : ndarray
        Block channels first (lpv-lft/1 convention): ``B`` columns
        ``[xi (n_xi); u (nu)]``, ``C`` rows ``[eta (n_eta); y (ny)]``.
    structure : tuple of BlockSpec
        Uncertainty blocks in channel order.
    dt : float or None
        Sample time [s]; ``None`` for continuous time.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    structure: tuple
    dt: float | None = None
    inputs: tuple = ()
    outputs: tuple = ()

    @property
    def n_xi(self):
        return sum(b.n_xi for b in self.structure)

    @property
    def n_eta(self):
        return sum(b.n_eta for b in self.structure)

    @property
    def nu(self):
        return self.B.shape[1] - self.n_xi

    @property
    def ny(self):
        return self.C.shape[0] - self.n_eta

    def discretize(self, dt):
        """Zero-order-hold equivalent at sample time ``dt`` [s] (all inputs held)."""
        if self.dt is not None:
            if abs(self.dt - dt) > 1e-9 * dt:
                raise DataError(f"model sample time {self.dt} s differs from data sample time {dt} s")
            return self
        n, m = self.B.shape
        big = np.zeros((n + m, n + m))
        big[:n, :n] = self.A
        big[:n, n:] = self.B
        ex = scipy.linalg.expm(big * dt)
        return FrozenModel(ex[:n, :n], ex[:n, n:], self.C, self.D, self.structure, dt,
                           self.inputs, self.outputs)

    def response(self, omega):
        """``M(e^{j omega dt})`` (or ``M(j omega)``), shape (nf, n_eta + ny, n_xi + nu)."""
        omega = np.asarray(omega, dtype=float)
        z = np.exp(1j * omega * self.dt) if self.dt is not None else 1j * omega
        n = self.A.shape[0]
        out = np.broadcast_to(self.D, (omega.size,) + self.D.shape).astype(complex)
        if n:
            lhs = z[:, None, None] * np.eye(n) - self.A
            X = np.linalg.solve(lhs, np.broadcast_to(self.B, (omega.size,) + self.B.shape))
            out = out + self.C @ X
        return out


def frozen_model(lft, schedule=None, blocks=None):
    """Frozen model from an :class:`~lpv_design.lft.LFTSystem`.

    Parameters
    ----------
    lft : LFTSystem
        Plant with scheduling and uncertainty blocks.
    schedule : dict name -> physical value
        Values for every scheduling block (e.g. the data's mean Mach and
        altitude [m]).
    blocks : sequence of str, optional
        Uncertainty blocks kept open (default: all); others closed at 0.

    Returns
    -------
    FrozenModel
    """
    schedule = dict(schedule or {})
    missing = [b.name for b in lft.scheduling_blocks if b.name not in schedule]
    if missing:
        raise DataError(f"no frozen value for scheduling block(s) {missing}")
    values = dict(schedule)
    keep = [b for b in lft.uncertainty_blocks if blocks is None or b.name in blocks]
    for b in lft.uncertainty_blocks:
        if b not in keep:
            values[b.name] = 0.0 if b.is_scalar else np.zeros(b.shape)
    sys = lft.close(values) if values else lft
    structure = tuple(BlockSpec(b.name, b.kind, b.n_in, b.n_out) for b in sys.blocks)
    return FrozenModel(np.asarray(sys.A, float), np.asarray(sys.B, float),
                       np.asarray(sys.C, float), np.asarray(sys.D, float), structure, sys.dt,
                       tuple(s.name for s in sys.inputs), tuple(s.name for s in sys.outputs))



# ---------------------------------------------------------------------------
# per-frequency quadratic forms
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Forms:
    """The affine maps of ``x = [xi; 1]`` at every frequency (:func:`build_forms`).

    ``xi = Lxi x``, ``eta = Leta x`` (uncertainty channels, weighted) and the normalised
    noise ``w = Lw x``; the constraints are Hermitian forms built from them.

    Attributes
    ----------
    Lxi : ndarray, shape (nf, n_xi, m)
    Leta : ndarray, shape (nf, n_eta, m)
    Lw : ndarray, shape (nf, ny, m)
    structure : tuple of BlockSpec
        The model's uncertainty blocks in channel order.
    """

    Lxi: np.ndarray
    Leta: np.ndarray
    Lw: np.ndarray
    structure: tuple

    @property
    def m(self):
        """Length of ``x`` (``n_xi + 1``)."""
        return self.Lxi.shape[2]

    def subset(self, idx):
        """The forms at the frequency indices ``idx`` only."""
        return Forms(self.Lxi[idx], self.Leta[idx], self.Lw[idx], self.structure)


def _as_weights(value, nf, ncol, what):
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full((nf, ncol), float(arr))
    elif arr.ndim == 1:
        if arr.size != nf:
            raise ValueError(f"{what}: expected {nf} values (one per frequency), got {arr.size}")
        arr = np.repeat(arr[:, None], ncol, axis=1)
    if arr.shape != (nf, ncol):
        raise ValueError(f"{what}: expected shape ({nf}, {ncol}), got {arr.shape}")
    if not np.isfinite(arr).all() or (arr < 0).any():
        raise ValueError(f"{what}: weights must be finite and >= 0")
    return arr


def _block_weights(structure, wdelta, nf):
    """Per-channel xi weights (nf, n_xi) from a scalar/array or a dict name -> weight."""
    if isinstance(wdelta, dict):
        cols = []
        for b in structure:
            if b.name not in wdelta:
                raise ValueError(f"W_delta: no weight for block {b.name!r}; given {sorted(wdelta)}")
            cols.append(_as_weights(wdelta[b.name], nf, b.n_xi, f"W_delta[{b.name}]"))
        return np.concatenate(cols, axis=1) if cols else np.zeros((nf, 0))
    return _as_weights(wdelta, nf, sum(b.n_xi for b in structure), "W_delta")


def build_forms(model, data, wdelta=1.0, wnoise=1.0):
    """Quadratic-form data of the validation problem at every frequency.

    Parameters
    ----------
    model : FrozenModel
        Discretised at ``data.dt`` (done here if continuous).
    data : FrequencyData
    wdelta : float, array (nf,) or (nf, n_xi), or dict block -> weight
        Uncertainty weight ``|W_Delta(omega)|`` (0 removes the block).
    wnoise : float, array (nf,) or (nf, ny)
        Noise weight ``|W_w(omega)|`` (> 0), in the units of ``data.Y``.

    Returns
    -------
    Forms
    """
    md = model.discretize(data.dt)
    nf = data.omega.size
    if data.U.shape[1] != md.nu or data.Y.shape[1] != md.ny:
        raise DataError(f"data have {data.U.shape[1]} inputs/{data.Y.shape[1]} outputs, model "
                        f"has {md.nu}/{md.ny}")
    M = md.response(data.omega)
    nxi, neta = md.n_xi, md.n_eta
    M11, M12 = M[:, :neta, :nxi], M[:, :neta, nxi:]
    M21, M22 = M[:, neta:, :nxi], M[:, neta:, nxi:]
    wd = _block_weights(md.structure, wdelta, nf)
    ww = _as_weights(wnoise, nf, md.ny, "W_noise")
    if (ww <= 0).any():
        raise ValueError("W_noise must be > 0 at every frequency (a zero noise bound makes "
                         "almost all data inconsistent); got min "
                         f"{ww.min():.3g}")
    e = data.Y - np.einsum("fij,fj->fi", M22, data.U)            # (nf, ny)
    b = np.einsum("fij,fj->fi", M12, data.U)                     # (nf, neta)
    M11w = M11 * wd[:, None, :]
    M21w = M21 * wd[:, None, :]
    m = nxi + 1
    Lxi = np.zeros((nf, nxi, m), complex)
    Lxi[:, :, :nxi] = np.eye(nxi)
    Leta = np.concatenate([M11w, b[:, :, None]], axis=2)
    Lw = np.concatenate([-M21w, e[:, :, None]], axis=2) / ww[:, :, None]
    return Forms(Lxi, Leta, Lw, md.structure)


def gram(L):
    """``L^H L`` for a stack of matrices ``L`` (..., r, m): the Hermitian form of ``|L x|^2``."""
    return np.conj(np.swapaxes(L, 1, 2)) @ L
