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
  every frequency and bisection step (:func:`gamma_structured`).

Frequency data come from periodic (multisine) excitation with the transient
periods discarded (:func:`frequency_data`), see docs/validation.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from lpv_design.errors import DataError, LPVError, SynthesisError


class ValidationSolverError(SynthesisError):
    """An SDP of the validation test failed (status named in the message)."""


class _ClarabelStopped(ValidationSolverError):
    """Clarabel stopped without a status (the certificate restarts once, then counts it)."""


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
# frequency data from periodic excitation
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class FrequencyData:
    """Period-averaged spectra at the excited frequencies.

    Attributes
    ----------
    omega : ndarray, shape (nf,)
        Frequencies [rad/s].
    U : ndarray, shape (nf, nu), complex
        Input DFT coefficients ``(1/N) sum_n u_n e^{-j 2 pi k n / N}``
        averaged over the used periods (a sine of amplitude ``a`` gives
        ``a/2``).
    Y : ndarray, shape (nf, ny), complex
        Output coefficients, same scaling.
    sigma_Y : ndarray, shape (nf, ny)
        Standard deviation of each averaged coefficient from the
        period-to-period scatter (``nan`` with fewer than 2 periods).
    dt : float
        Sample time [s].
    period : int
        Period length [samples].
    n_periods : int
        Periods averaged.
    n_discarded : int
        Leading periods discarded as transient.
    bins : ndarray of int
        DFT bins used.
    notes : tuple of str
    """

    omega: np.ndarray
    U: np.ndarray
    Y: np.ndarray
    sigma_Y: np.ndarray
    dt: float
    period: int
    n_periods: int
    n_discarded: int
    bins: np.ndarray
    notes: tuple = field(default=())
    Up: np.ndarray | None = None
    Yp: np.ndarray | None = None


def noise_sigma(data):
    """Model-free per-bin noise std of the averaged output coefficients, shape (nf, ny).

    From the period-to-period scatter of the residual of the data's own
    nonparametric frequency response ``G_k = Ybar_k / Ubar_k`` (one input):
    ``E_p = Y_p - G_k U_p``. The tested model is not used, so every
    candidate model is judged against the same noise bound. In closed loop
    the input varies from period to period with the fed-back noise; the
    scatter of ``Y_p`` alone would count that plant response as noise,
    while ``E_p`` removes it (for a line whose excitation dominates its
    scatter, ``E_p - Ebar`` is the output noise to first order). Open loop
    (``U_p`` all equal) it equals ``data.sigma_Y``. Without per-period
    spectra, ``data.sigma_Y``.

    Raises
    ------
    DataError
        More than one input (a single periodic experiment does not identify
        a MIMO frequency response).
    """
    if data.Up is None or data.Yp is None or data.n_periods < 2:
        return data.sigma_Y
    if data.U.shape[1] != 1:
        raise DataError(f"model-free noise estimate needs one input, data have "
                        f"{data.U.shape[1]}; give the noise bound (sensor spec or weights file)")
    G = data.Y / data.U                                       # (nf, ny)
    E = data.Yp - G[None, :, :] * data.Up                     # (P, nf, ny), mean 0
    P = data.n_periods
    return np.sqrt(np.sum(np.abs(E) ** 2, axis=0) / (P - 1) / P)


def excited_bins(Fu, period, rel_threshold=1e-3, alpha=1e-3):
    """DFT bins carrying the periodic excitation, from per-period input spectra.

    A bin is excited when its period-averaged input coefficient exceeds
    ``rel_threshold`` times the largest one and, with two or more periods,
    when it is significantly non-zero against its own period-to-period
    scatter: ``|Ubar|^2 / s^2`` (``s^2`` the estimated variance of the mean)
    is ``F(2, 2(P-1))``-distributed for a bin holding only zero-mean
    circular noise, and the threshold is its ``1 - alpha/n`` quantile over
    the ``n`` candidate bins. In closed loop the fed-back noise fills every
    bin of the command; only the excited lines pass.

    Parameters
    ----------
    Fu : ndarray, shape (P, N//2+1, nu)
        Per-period input DFT coefficients (bin 0 = DC).
    period : int
        ``N`` [samples] (DC and Nyquist are never candidates).

    Returns
    -------
    ndarray of int
    """
    from scipy.stats import f as f_dist

    P = Fu.shape[0]
    Um = Fu.mean(axis=0)
    mag = np.abs(Um).max(axis=1)
    cand = np.arange(1, (int(period) - 1) // 2 + 1)
    if cand.size == 0 or not mag[cand].max() > 0:
        return cand[:0]
    keep = mag[cand] > rel_threshold * mag[cand].max()
    if P >= 2:
        var = np.sum(np.abs(Fu[:, cand] - Um[cand]) ** 2, axis=0) / (P - 1) / P   # (n, nu)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(var > 0, np.abs(Um[cand]) ** 2 / var, np.inf).max(axis=1)
        keep &= ratio > f_dist.isf(alpha / cand.size, 2, 2 * (P - 1))
    return cand[keep]


def multisine(period, dt, bins, amplitude=1.0, seed=0, n_periods=1):
    """Random-phase multisine, exactly periodic in ``period`` samples.

    Parameters
    ----------
    period : int
        Samples per period ``N``.
    dt : float
        Sample time [s].
    bins : sequence of int
        Excited DFT bins ``k`` (frequency ``2 pi k / (N dt)`` rad/s), ``0 < k < N/2``.
    amplitude : float
        Peak-ish amplitude: the signal is scaled to this RMS * sqrt(2).
    seed : int
    n_periods : int

    Returns
    -------
    ndarray, shape (n_periods * N,)
    """
    bins = np.asarray(bins, dtype=int)
    if bins.size == 0 or bins.min() <= 0 or bins.max() >= period / 2:
        raise ValueError(f"bins must lie in 1..{period // 2 - 1}, got {bins.min()}..{bins.max()}")
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0.0, 2 * np.pi, bins.size)
    n = np.arange(period)
    x = np.cos(2 * np.pi * np.outer(n, bins) / period + phases).sum(axis=1)
    x *= amplitude / (np.sqrt(2.0) * np.sqrt(np.mean(x ** 2)))
    return np.tile(x, n_periods)


def frequency_data(u, y, dt, period, n_transient=1, bins=None, rel_threshold=1e-3,
                   detrend=False, alpha=1e-3):
    """Period-averaged frequency data from periodic-excitation records.

    Parameters
    ----------
    u : ndarray, shape (n,) or (n, nu)
        Input samples (held over each sample interval).
    y : ndarray, shape (n,) or (n, ny)
        Output samples.
    dt : float
        Sample time [s].
    period : int
        Excitation period [samples].
    n_transient : int
        Leading periods discarded (transient of the plant).
    bins : sequence of int, optional
        Bins to use (e.g. the lines the excitation is known to carry);
        default: :func:`excited_bins` (``rel_threshold``, ``alpha``).
    detrend : bool
        Remove a linear drift from each signal before the transform. Its
        slope is fitted to the per-period means (the periodic part has the
        same mean in every period, so the fit sees only the drift); a
        drift left in would leak into every period alike, like a periodic
        component, and the period-to-period scatter would not see it.

    Returns
    -------
    FrequencyData
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    u = u[:, None] if u.ndim == 1 else u
    y = y[:, None] if y.ndim == 1 else y
    if u.shape[0] != y.shape[0]:
        raise DataError(f"u has {u.shape[0]} samples, y has {y.shape[0]}")
    if not (np.isfinite(u).all() and np.isfinite(y).all()):
        raise DataError("u or y contains non-finite samples")
    period = int(period)
    if period < 4:
        raise DataError(f"period must be >= 4 samples, got {period}")
    total = u.shape[0] // period
    used = total - int(n_transient)
    notes = []
    if used < 1:
        raise DataError(f"record of {u.shape[0]} samples holds {total} period(s) of {period}; "
                        f"need more than n_transient={n_transient}")
    rest = u.shape[0] - total * period
    if rest:
        notes.append(f"{rest} trailing samples (< one period) not used")
    notes.append(f"{n_transient} leading period(s) ({n_transient * period * dt:g} s) discarded as "
                 f"transient; {used} period(s) averaged")
    start = int(n_transient) * period
    seg_u = u[start:start + used * period].reshape(used, period, -1)
    seg_y = y[start:start + used * period].reshape(used, period, -1)
    if detrend and used >= 2:
        ramp = np.arange(used * period).reshape(used, period)[:, :, None]
        p = np.arange(used) - (used - 1) / 2

        def _slope(seg):                  # per sample, from the period means (P, nch)
            means = seg.mean(axis=1)
            return (p @ (means - means.mean(axis=0))) / (p @ p) / period

        slopes = [_slope(seg_u), _slope(seg_y)]
        seg_u = seg_u - slopes[0][None, None, :] * ramp
        seg_y = seg_y - slopes[1][None, None, :] * ramp
        notes.append("linear drift removed (slope fitted to the period means): input "
                     + ", ".join(f"{x / dt:.3g}" for x in slopes[0]) + " /s, output "
                     + ", ".join(f"{x / dt:.3g}" for x in slopes[1]) + " /s")
    Fu = np.fft.rfft(seg_u, axis=1) / period     # (P, N/2+1, nu)
    Fy = np.fft.rfft(seg_y, axis=1) / period
    Um = Fu.mean(axis=0)
    Ym = Fy.mean(axis=0)
    if bins is None:
        bins = excited_bins(Fu, period, rel_threshold, alpha)
        if bins.size == 0:
            raise DataError("no excited frequency found in the input")
    bins = np.asarray(bins, dtype=int)
    if bins.size == 0 or bins.min() < 1 or bins.max() > (period - 1) // 2:
        raise DataError(f"excited bins must lie in 1..{(period - 1) // 2} for a period of "
                        f"{period} samples, got {bins.tolist()[:5]}...")
    if used >= 2:
        sig = np.sqrt(np.sum(np.abs(Fy[:, bins] - Ym[bins]) ** 2, axis=0) / (used - 1) / used)
        # check periodicity of the input: excitation must repeat period to period
        du = np.abs(Fu[:, bins] - Um[bins]).max() / max(np.abs(Um[bins]).max(), 1e-300)
        if du > 0.05:
            notes.append(f"input not periodic: period-to-period change up to {du:.2g} of the "
                         f"largest coefficient (closed loop or wrong period)")
        # transient check: first vs last used period
        dy = np.abs(Fy[0, bins] - Fy[-1, bins]).max()
        notes.append(f"first-vs-last period output change {dy:.3g} (noise std per period "
                     f"{np.median(sig) * math.sqrt(used):.3g})")
    else:
        sig = np.full((bins.size, y.shape[1]), np.nan)
    omega = 2 * np.pi * bins / (period * dt)
    return FrequencyData(omega, Um[bins], Ym[bins], sig, float(dt), period, used,
                         int(n_transient), bins, tuple(notes), Fu[:, bins], Fy[:, bins])


def noise_coverage(n_freq, alpha=1e-3, ny=1):
    """Coverage factor ``c``: ``P(max_k ||n_k|| > c sigma) <= alpha`` over ``n_freq`` bins.

    For circular complex Gaussian coefficients with ``E||n_k||^2 = ny sigma^2``
    (per channel ``sigma^2``), ``||n_k||^2 / sigma^2`` is Gamma(ny, 1); the
    union bound over ``n_freq`` bins gives ``c^2 = Gamma^-1(1 - alpha/n_freq)``.
    """
    from scipy.stats import gamma as _gamma

    return float(np.sqrt(_gamma.isf(alpha / max(int(n_freq), 1), ny)))


def smooth_sigma(sigma, width=5):
    """Running RMS of ``sigma`` over ``width`` neighbouring bins (per output)."""
    sigma = np.asarray(sigma, float)
    if sigma.shape[0] < width:
        return np.sqrt(np.mean(sigma ** 2, axis=0, keepdims=True)).repeat(sigma.shape[0], axis=0)
    out = np.empty_like(sigma)
    h = width // 2
    for i in range(sigma.shape[0]):
        lo, hi = max(0, i - h), min(sigma.shape[0], i + h + 1)
        out[i] = np.sqrt(np.mean(sigma[lo:hi] ** 2, axis=0))
    return out


# ---------------------------------------------------------------------------
# per-frequency quadratic forms
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class _Forms:
    Lxi: np.ndarray      # (nf, n_xi, m)
    Leta: np.ndarray     # (nf, n_eta, m)
    Lw: np.ndarray       # (nf, ny, m)
    structure: tuple

    @property
    def m(self):
        return self.Lxi.shape[2]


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
    _Forms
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
    return _Forms(Lxi, Leta, Lw, md.structure)


def _gram(L):
    return np.conj(np.swapaxes(L, 1, 2)) @ L


# ---------------------------------------------------------------------------
# full block: exact, vectorised over frequencies
# ---------------------------------------------------------------------------
def pencil_level(A, B, rtol=1e-12):
    """sup{g >= 0 : A - g B > 0} for stacks of Hermitian A, B (B >= 0).

    Returns ``(level, x)``: ``x`` spans the direction where ``A - level B``
    becomes singular. Where ``A`` is not positive definite the level is
    replaced by ``lambda_min(A)/trace(A) - 1 < 0`` (no certificate; the
    continuation keeps the function quasi-concave in the multiplier, so the
    golden-section search is not misled by a flat region). Computed after a
    diagonal (Jacobi) congruence, which leaves the level unchanged.
    """
    d = np.sqrt(np.maximum(np.real(np.diagonal(A, axis1=1, axis2=2)), 1e-300))
    T = 1.0 / d
    As = A * T[:, :, None] * T[:, None, :]
    Bs = B * T[:, :, None] * T[:, None, :]
    lam, V = np.linalg.eigh(As)
    ok = lam[:, 0] > rtol * np.maximum(np.abs(lam[:, -1]), 1e-300)
    lamc = np.where(ok[:, None], lam, 1.0)
    isq = (V / np.sqrt(lamc)[:, None, :]) @ np.conj(np.swapaxes(V, 1, 2))
    C = isq @ Bs @ isq
    mu, W = np.linalg.eigh(C)
    top = mu[:, -1]
    g = np.where(top > 0, 1.0 / np.where(top > 0, top, 1.0), np.inf)
    trace = np.sum(lam, axis=1)
    g = np.where(ok, g, lam[:, 0] / np.where(trace > 0, trace, 1.0) - 1.0)
    x = (isq @ W[:, :, -1:])[:, :, 0] * T
    return g, x


@dataclass(frozen=True)
class GammaResult:
    """Validation levels per frequency.

    Attributes
    ----------
    omega : ndarray (nf,)
        Frequencies [rad/s].
    gamma : ndarray (nf,)
        Certified lower bound: for every ``g < gamma`` the S-procedure
        certificate proves no admissible ``(Delta, w)`` explains the data.
    gamma_upper : ndarray (nf,)
        Level of an explicit witness ``(Delta, w)`` that reproduces the data
        (``inf`` when none was found).
    method : str
    solve_time_s : float
    witness_delta : list of ndarray
        Per frequency the witness ``Delta_n`` (normalised by the weights).
    """

    omega: np.ndarray
    gamma: np.ndarray
    gamma_upper: np.ndarray
    method: str
    solve_time_s: float
    witness_delta: tuple = ()
    n_solves: int = 0
    n_failed: int = 0

    @property
    def gap(self):
        """``gamma_upper - gamma`` per frequency (0 means the bound is exact)."""
        return self.gamma_upper - self.gamma


def _witness_level(forms, x, structure=None, deltas=True):
    """Level of the explicit witness ``x = [xi; t]`` (rescaled to t = 1).

    Returns ``(level, deltas)``; ``deltas`` (the ``Delta_n`` matrices) is
    ``None`` when not requested.
    """
    nf = x.shape[0]
    t = x[:, -1]
    good = np.abs(t) > 1e-12 * np.linalg.norm(x, axis=1)
    x = x / np.where(good, t, 1.0)[:, None]
    xi = np.einsum("fij,fj->fi", forms.Lxi, x)
    eta = np.einsum("fij,fj->fi", forms.Leta, x)
    w = np.einsum("fij,fj->fi", forms.Lw, x)
    structure = forms.structure if structure is None else structure
    level = np.linalg.norm(w, axis=1)
    i0 = j0 = 0
    blocks = []
    for b in structure:
        sx, se = slice(i0, i0 + b.n_xi), slice(j0, j0 + b.n_eta)
        i0, j0 = i0 + b.n_xi, j0 + b.n_eta
        nx = np.linalg.norm(xi[:, sx], axis=1)
        ne = np.linalg.norm(eta[:, se], axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(nx <= 1e-300, 0.0, nx / ne)
        level = np.maximum(level, r)
        blocks.append((sx, se))
    level = np.where(good, level, np.inf)
    if not deltas:
        return level, None
    out = []
    for f in range(nf):
        d = np.zeros((xi.shape[1], eta.shape[1]), complex)
        for sx, se in blocks:
            ne2 = np.vdot(eta[f, se], eta[f, se]).real
            if ne2 > 0:
                d[sx, se] = np.outer(xi[f, sx], np.conj(eta[f, se])) / ne2
        out.append(d)
    return level, tuple(out)


def _best_witness(forms, x0, others, gamma):
    """Smallest explicit full-block witness level among ``x0`` and combinations.

    At an optimum where both constraints are active the singular direction
    of the pencil jumps (a kink of the level in the multiplier): the
    eigenvector on either side satisfies one constraint only, and the exact
    witness is a combination. Where the one-sided eigenvectors leave a gap
    above ``gamma``, the combinations ``xa + c xb`` are tried on a grid of
    complex ``c``; every candidate is an explicit ``(Delta, w)`` reproducing
    the data, so the smallest level is a valid upper bound.
    """
    structure = full_block(forms.structure)
    best, _ = _witness_level(forms, x0, structure, deltas=False)
    xbest = x0.copy()
    xa, xb = others

    def consider(x, idx):
        sub = _Forms(forms.Lxi[idx], forms.Leta[idx], forms.Lw[idx], forms.structure)
        lev, _ = _witness_level(sub, x, structure, deltas=False)
        upd = lev < best[idx]
        best[idx[upd]] = lev[upd]
        xbest[idx[upd]] = x[upd]

    every = np.arange(best.size)
    consider(xa, every)
    consider(xb, every)
    idx = np.where(best > gamma * (1 + 1e-6))[0]
    if idx.size:
        for rho in np.logspace(-3, 3, 13):
            for th in np.linspace(0, 2 * np.pi, 8, endpoint=False):
                consider(xa[idx] + rho * np.exp(1j * th) * xb[idx], idx)
    return best, xbest


def _polish_witness(forms, f, x, target):
    """Nelder-Mead on ``xi`` from the witness ``x`` (frequency ``f``), full block.

    Used where the eigenvector witness is inaccurate: with a tiny noise
    bound the noise constraint needs ``xi`` to a relative accuracy the
    eigenvector of the badly scaled pencil does not carry. The level is
    computed directly from the affine maps, so every candidate is exact.
    """
    from scipy.optimize import minimize

    x = x / x[-1]
    xi0 = x[:-1]
    n = xi0.size
    scale = max(np.linalg.norm(xi0), 1e-300)
    Lx, Le, Lw = forms.Lxi[f], forms.Leta[f], forms.Lw[f]

    def cand(p):
        return np.concatenate([xi0 + scale * (p[:n] + 1j * p[n:]), [1.0]])

    def level(p):
        v = cand(p)
        xi, eta, w = Lx @ v, Le @ v, Lw @ v
        ne = np.linalg.norm(eta)
        nx = np.linalg.norm(xi)
        r = 0.0 if nx == 0 else (nx / ne if ne > 0 else np.inf)
        return max(r, np.linalg.norm(w))

    p = np.zeros(2 * n)
    best = level(p)
    step = 1e-3
    for _ in range(6):
        res = minimize(level, p, method="Nelder-Mead",
                       options={"xatol": 1e-15, "fatol": 1e-16 * best, "maxiter": 400,
                                "initial_simplex": np.vstack([p] + [p + step * e for e in
                                                                    np.eye(2 * n)])})
        if res.fun < best:
            best, p = float(res.fun), res.x
        if best <= target * (1 + 1e-7):
            break
        step *= 1e-2
    return best, cand(p)


def gamma_full_block(forms, iters=80):
    """Exact full-block validation level at every frequency (vectorised).

    ``gamma^2 = max_{s in (0,1)} sup{g : s(Xi - g H) + (1-s)(W - g E) > 0}``
    by golden-section search on ``logit(s)`` (the inner level is a
    generalised eigenvalue, the outer function is quasi-concave); the
    eigenvector at the optimum is the explicit witness.

    Each constraint is first scaled by its own size (the uncertainty pair by
    ``sqrt(tr Xi tr H)``, the noise pair by ``sqrt(tr W tr E)``): a positive
    scaling of a constraint leaves the certificate set unchanged but centres
    the optimal multiplier. Where the optimum still lies at an end of the
    bracket (extreme noise / uncertainty ratios), the bracket is moved
    outward and the search repeated until the optimum is interior or the
    multiplier reaches ``logit(s) = +-700`` (one constraint alone).

    Parameters
    ----------
    forms : _Forms
        From :func:`build_forms`.
    iters : int
        Golden-section iterations per bracket (a bracket of width 60 shrinks
        by 0.618 each).

    Returns
    -------
    GammaResult
    """
    from scipy.special import expit

    t0 = time.perf_counter()
    Xi = _gram(forms.Lxi)
    H = _gram(forms.Leta)
    W = _gram(forms.Lw)
    nf, m = Xi.shape[0], forms.m
    tr = [np.real(np.trace(X, axis1=1, axis2=2)) for X in (Xi, H, W)]
    a = np.sqrt(np.maximum(tr[0], 1e-300) * np.maximum(tr[1], 1e-300))[:, None, None]
    b = np.sqrt(np.maximum(tr[2], 1e-300))[:, None, None]          # tr E = 1
    Xi, H = Xi / a, H / a
    W = W / b
    E = np.zeros((nf, m, m))
    E[:, -1, -1] = 1.0
    E = E / b

    def level(r, idx):
        s = expit(r)[:, None, None]
        return pencil_level(s * Xi[idx] + (1 - s) * W[idx], s * H[idx] + (1 - s) * E[idx])

    def search(lo, hi, idx):
        phi = (math.sqrt(5) - 1) / 2
        xa = hi - phi * (hi - lo)
        xb = lo + phi * (hi - lo)
        fa, _ = level(xa, idx)
        fb, _ = level(xb, idx)
        for _ in range(iters):
            left = fa >= fb           # maximum in [lo, xb]
            hi = np.where(left, xb, hi)
            lo = np.where(left, lo, xa)
            na = hi - phi * (hi - lo)
            nb = lo + phi * (hi - lo)
            fn, _ = level(np.where(left, na, nb), idx)
            xa, xb, fa, fb = (np.where(left, na, xb), np.where(left, xa, nb),
                              np.where(left, fn, fb), np.where(left, fa, fn))
        return np.where(fa >= fb, xa, xb)

    limit = 700.0
    every = np.arange(nf)
    r_best = search(np.full(nf, -30.0), np.full(nf, 30.0), every)
    # optimum at an end of the bracket: scan outward on a geometric grid (the level is
    # quasi-concave in the multiplier), then search again between the neighbours of the
    # best grid point
    edge = np.abs(r_best) > 29.0
    if edge.any():
        idx = every[edge]
        sign = np.sign(r_best[idx])
        offs = np.concatenate([[0.0], 2.0 ** np.arange(0, 10)])
        pts = np.clip(r_best[idx][:, None] + sign[:, None] * offs[None, :], -limit, limit)
        vals = np.stack([level(pts[:, j], idx)[0] for j in range(offs.size)], axis=1)
        k = np.argmax(vals, axis=1)
        rows = np.arange(idx.size)
        a = pts[rows, np.maximum(k - 1, 0)]
        b = np.where(k + 1 < offs.size, pts[rows, np.minimum(k + 1, offs.size - 1)],
                     sign * limit)
        r_best[idx] = search(np.minimum(a, b), np.maximum(a, b), idx)
    best_g = np.full(nf, -np.inf)
    best_x = np.zeros((nf, m), complex)
    # the end points (one multiplier only) as candidates too
    for r in (r_best, np.full(nf, -limit), np.full(nf, limit)):
        g, x = level(r, every)
        upd = g > best_g
        best_g = np.where(upd, g, best_g)
        best_x = np.where(upd[:, None], x, best_x)
    gamma = np.sqrt(np.maximum(best_g, 0.0))
    upper, xw = _best_witness(forms, best_x, [level(r_best + h, every)[1]
                                              for h in (-1e-3, 1e-3)], gamma)
    for f in np.where(upper > gamma * (1 + 1e-6))[0]:
        lev, x = _polish_witness(forms, f, xw[f], gamma[f])
        if lev < upper[f]:
            upper[f], xw[f] = lev, x
    upper, deltas = _witness_level(forms, xw, full_block(forms.structure))
    return GammaResult(np.asarray([]), gamma, np.maximum(upper, gamma), "full-block-eig",
                       time.perf_counter() - t0, deltas)


# ---------------------------------------------------------------------------
# one real scalar block outside any loop: exact closed form
# ---------------------------------------------------------------------------
def real_scalar_closed_form(forms):
    """True when the structure is one real scalar channel with ``M11 = 0``.

    That is a real parameter outside any feedback loop of the model (e.g.
    an input-multiplicative effectiveness ``G (1 + delta)``); the real
    level then has the closed form of :func:`gamma_real_scalar`.
    """
    st = forms.structure
    return (len(st) == 1 and st[0].kind == "real_scalar" and st[0].n_xi == 1
            and bool(np.all(forms.Leta[:, 0, 0] == 0)))


def gamma_real_scalar(forms):
    """Exact level for one real scalar block outside any loop (vectorised).

    With ``M11 = 0`` the block sees ``eta = b`` (data only), so ``xi = d b``
    with a *real* normalised ``d`` and the normalised noise is the affine
    ``w(d) = eps + c d``. The level is

        gamma = min_{d real} max(|d|, ||eps + c d||),

    a one-dimensional convex problem: its minimum lies at ``d = 0``, at the
    least-squares point ``d = -Re(c^H eps)/||c||^2`` or where the two terms
    cross (roots of ``(||c||^2 - 1) d^2 + 2 Re(c^H eps) d + ||eps||^2``);
    all candidates are evaluated. Certified and attained: ``gamma_upper ==
    gamma`` and ``d`` is the witness.

    Parameters
    ----------
    forms : _Forms
        With :func:`real_scalar_closed_form` true.

    Returns
    -------
    GammaResult
    """
    t0 = time.perf_counter()
    if not real_scalar_closed_form(forms):
        raise ValueError("gamma_real_scalar needs one real scalar block with M11 = 0")
    b = forms.Leta[:, 0, 1]                                 # eta (nf,)
    c = forms.Lw[:, :, 0] * b[:, None]                      # (nf, ny)
    eps = forms.Lw[:, :, 1]
    cc = np.sum(np.abs(c) ** 2, axis=1)
    ce = np.real(np.sum(np.conj(c) * eps, axis=1))
    ee = np.sum(np.abs(eps) ** 2, axis=1)
    cands = [np.zeros_like(cc), np.where(cc > 0, -ce / np.where(cc > 0, cc, 1.0), 0.0)]
    a2 = cc - 1.0
    disc = ce ** 2 - a2 * ee
    sq = np.sqrt(np.maximum(disc, 0.0))
    lin = np.abs(a2) < 1e-14
    for sgn in (1.0, -1.0):
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(lin, np.where(ce != 0, -ee / (2 * np.where(ce != 0, ce, 1.0)), 0.0),
                         (-ce + sgn * sq) / np.where(lin, 1.0, a2))
        cands.append(np.where(disc >= 0, r, 0.0))
    D = np.stack(cands, axis=1)                             # (nf, 6)
    wn = np.linalg.norm(eps[:, None, :] + c[:, None, :] * D[:, :, None], axis=2)
    val = np.maximum(np.abs(D), wn)
    k = np.argmin(val, axis=1)
    rows = np.arange(D.shape[0])
    gamma = val[rows, k]
    d = D[rows, k]
    deltas = tuple(np.array([[complex(x)]]) for x in d)
    return GammaResult(np.asarray([]), gamma, gamma.copy(), "real-scalar-exact",
                       time.perf_counter() - t0, deltas)


# ---------------------------------------------------------------------------
# SDP (CVXPY) certificates: full block reference and structured test
# ---------------------------------------------------------------------------
def _herm_basis(r):
    out = []
    for i in range(r):
        e = np.zeros((r, r), complex)
        e[i, i] = 1
        out.append(e)
    for i in range(r):
        for j in range(i + 1, r):
            e = np.zeros((r, r), complex)
            e[i, j] = e[j, i] = 1
            out.append(e)
            e = np.zeros((r, r), complex)
            e[i, j], e[j, i] = 1j, -1j
            out.append(e)
    return out


def _embed(P):
    """Real symmetric embedding of Hermitian P (..., m, m) -> (..., 2m, 2m)."""
    re, im = P.real, P.imag
    top = np.concatenate([re, -im], axis=-1)
    bot = np.concatenate([im, re], axis=-1)
    out = np.concatenate([top, bot], axis=-2)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def _terms(forms, structure):
    """Multiplier terms: list of (kind, block index, Pxi-part, Peta-part) per frequency.

    Returns a list of dicts with arrays ``P0`` (nf, m, m) and ``P1`` (nf, m, m):
    the term's form is ``P0 - g P1``; ``sign`` is ``"pos"`` (multiplier >= 0,
    possibly through a block LMI) or ``"free"``; ``group`` ties D-scale
    entries of one block (for the D >= 0 constraint).
    """
    terms = []
    i0 = j0 = 0
    for k, b in enumerate(structure):
        Lx = forms.Lxi[:, i0:i0 + b.n_xi, :]
        Le = forms.Leta[:, j0:j0 + b.n_eta, :]
        i0, j0 = i0 + b.n_xi, j0 + b.n_eta
        if b.kind == "complex_full" or b.n_xi == 1:
            terms.append(dict(P0=_gram(Lx), P1=_gram(Le), sign="pos", group=None, basis=None))
        else:
            for a, Bm in enumerate(_herm_basis(b.n_xi)):
                LxH = np.conj(np.swapaxes(Lx, 1, 2))
                LeH = np.conj(np.swapaxes(Le, 1, 2))
                terms.append(dict(P0=LxH @ Bm @ Lx, P1=LeH @ Bm @ Le, sign="D", group=k,
                                  basis=Bm))
        if b.kind == "real_scalar":
            basis = [np.ones((1, 1), complex)] if b.n_xi == 1 else _herm_basis(b.n_xi)
            for Bm in basis:
                LxH = np.conj(np.swapaxes(Lx, 1, 2))
                LeH = np.conj(np.swapaxes(Le, 1, 2))
                G = 1j * (LeH @ Bm @ Lx - LxH @ Bm @ Le)
                terms.append(dict(P0=G, P1=np.zeros_like(G), sign="free", group=None, basis=None))
    W = _gram(forms.Lw)
    m = forms.m
    E = np.zeros((m, m))
    E[-1, -1] = 1.0
    terms.append(dict(P0=W, P1=np.broadcast_to(E, W.shape).astype(complex), sign="pos",
                      group=None, basis=None))
    return terms


class _CertificateSDP:
    """CVXPY problem ``max t : sum_a x_a P_a(g) >= t I`` (normalised multipliers).

    Built once with parameters and re-solved per frequency / level (or
    rebuilt each time when ``reuse=False``, the naive baseline). The
    certificate exists iff ``t* > margin`` (strictly positive definite
    combination, as in the eigenvalue path). Multipliers of the inequality
    constraints (and the traces of the D-scales) sum to one; the free
    G-scale multipliers are boxed by ``G_BOX``.
    """

    G_BOX = 1e3
    MARGIN = 1e-9

    def __init__(self, terms, m, reuse=True):
        import cvxpy as cp

        self.cp = cp
        self.terms = terms
        self.m = m
        self.reuse = reuse
        self.n_solves = 0
        self.n_inaccurate = 0
        self.n_failed = 0
        self._scale = {}
        if reuse:
            self._build()

    def _build(self):
        cp = self.cp
        n2 = 2 * self.m
        T = len(self.terms)
        self.x = cp.Variable(T)
        self.t = cp.Variable()
        self.params = [cp.Parameter((n2, n2), symmetric=True) for _ in range(T)]
        S = sum(self.x[a] * self.params[a] for a in range(T)) - self.t * np.eye(n2)
        cons = [0.5 * (S + S.T) >> 0]
        groups = {}
        norm = []
        for a, t in enumerate(self.terms):
            if t["sign"] == "pos":
                cons.append(self.x[a] >= 0)
                norm.append(self.x[a])
            elif t["sign"] == "D":
                groups.setdefault(t["group"], []).append(a)
                if np.allclose(t["basis"], np.diag(np.diag(t["basis"]))):
                    norm.append(self.x[a])       # diagonal basis element: trace part
            else:
                cons.append(cp.abs(self.x[a]) <= self.G_BOX)
        for idx in groups.values():
            Dm = sum(self.x[a] * _embed(self.terms[a]["basis"]) for a in idx)
            cons.append(0.5 * (Dm + Dm.T) >> 0)
        cons.append(sum(norm) == 1)
        self.prob = cp.Problem(cp.Maximize(self.t), cons)

    def margin(self, f, g, passes=4):
        """Optimal ``t*`` at frequency index f and level g (= gamma^2).

        The certificate cone is invariant under a diagonal congruence of the
        coordinates and a positive rescaling of each multiplier, but the
        margin ``t`` is not: after each solve both scalings are updated from
        the solution's multipliers and the problem is re-solved (up to
        ``passes`` times) until the margin is clearly signed. A positive
        margin at any pass is a valid certificate.
        """
        # here, not at the top: cvxpy (0.7 s to import) loads only when an SDP is built
        from lpv_design.sdp import SOLVED, solve_clarabel

        cp = self.cp
        raw = [t["P0"][f] - g * t["P1"][f] for t in self.terms]
        w, d = self._scale.get(f, (None, None))
        if w is None:
            w = np.array([1.0 / max(np.linalg.norm(P), 1e-300) for P in raw])
        best = -np.inf
        retried = False
        for _ in range(passes + 1):
            if d is None:
                dsum = np.sum([wa * np.abs(np.diag(P)) for wa, P in zip(w, raw)], axis=0)
                d = 1.0 / np.sqrt(np.maximum(dsum, 1e-300 + 1e-12 * dsum.max()))
            mats = [_embed(wa * P * d[:, None] * d[None, :]) for wa, P in zip(w, raw)]
            if not self.reuse:
                self._build()
            for p, v in zip(self.params, mats):
                p.value = v
            what = f"certificate SDP at frequency index {f}, gamma^2={g:.6g}"
            try:
                # an "optimal_inaccurate" status is counted below
                st = solve_clarabel(self.prob, what, error=_ClarabelStopped)
            except _ClarabelStopped:
                # CLARABEL stops with "insufficient progress" on nearly degenerate
                # instances (close to the level): restart once from the norm
                # scaling; a second failure counts as "no certificate", which
                # keeps the bisection result a proven lower bound (counted in
                # n_failed and reported).
                self.n_failed += 1
                if retried:
                    break
                retried = True
                w = np.array([1.0 / max(np.linalg.norm(P), 1e-300) for P in raw])
                d = None
                continue
            self.n_solves += 1
            if st not in SOLVED:
                raise ValidationSolverError(f"{what}: solver CLARABEL returned status {st!r}")
            self.n_inaccurate += st == cp.OPTIMAL_INACCURATE
            t = float(self.t.value)
            best = max(best, t)
            if abs(t) > 1e-6 or best > self.MARGIN:
                break
            x = np.abs(np.asarray(self.x.value, float))
            x = np.maximum(x, 1e-9 * x.max())
            w = w * x
            w = w / w.max()
            d = None
        self._scale[f] = (w, None)
        return best

    def certified(self, f, g):
        """True iff the S-procedure certificate exists (margin > MARGIN)."""
        return self.margin(f, g) > self.MARGIN


def _bisect(cert, f, lo, hi, rtol):
    """Largest certified g in [lo, hi] (lo certified or 0, hi not certified)."""
    if hi <= lo:
        return lo
    if lo <= 0:
        lo = 0.0
        if not cert.certified(f, hi * 1e-12):
            return 0.0
        lo = hi * 1e-12
    while hi - lo > rtol * hi:
        mid = math.sqrt(lo * hi) if lo > 0 else 0.5 * hi
        if cert.certified(f, mid):
            lo = mid
        else:
            hi = mid
    return lo


def gamma_sdp(forms, structure=None, rtol=1e-4, reuse=True, lower=None, upper=None,
              witness=True):
    """Validation level by S-procedure SDPs (CVXPY + CLARABEL), frequency by frequency.

    Parameters
    ----------
    forms : _Forms
    structure : tuple of BlockSpec, optional
        Multiplier structure; default the model's blocks (structured test).
        Pass ``full_block(forms.structure)`` for the full-block SDP.
    rtol : float
        Relative bisection tolerance on ``gamma^2``.
    reuse : bool
        Build the CVXPY problem once (parameters) and re-solve; ``False``
        rebuilds it for every solve (the naive baseline).
    lower, upper : ndarray (nf,), optional
        Known bracket of ``gamma`` (e.g. the full-block level and a witness).
    witness : bool
        Search an explicit structured witness (upper bound).

    Returns
    -------
    GammaResult
        ``gamma`` is the certified level (lower bound; exact for a single
        full block), ``gamma_upper`` the witness level.
    """
    t0 = time.perf_counter()
    structure = forms.structure if structure is None else tuple(structure)
    if sum(b.n_xi for b in structure) != forms.Lxi.shape[1]:
        raise ValueError("structure does not match the number of uncertainty channels")
    nf = forms.Lxi.shape[0]
    deltas = ()
    if upper is not None:
        up = np.asarray(upper, float).copy()
    elif witness:
        # explicit witness from the projected full-block witness and zero (no random
        # starts): a tight upper bracket for the bisection
        up, deltas = structured_witness(forms, structure, n_starts=0)
    else:
        up = np.full(nf, np.inf)
    if lower is None:
        lower = np.zeros(nf)
    terms = _terms(forms, structure)
    cert = _CertificateSDP(terms, forms.m, reuse=reuse)
    gam = np.zeros(nf)
    for f in range(nf):
        hi = float(up[f]) ** 2 * (1 + 10 * rtol) if np.isfinite(up[f]) else None
        if hi is None:
            hi = max(float(lower[f]) ** 2, 1.0) * 4.0
            while cert.certified(f, hi):
                hi *= 4.0
                if hi > 1e12:
                    raise ValidationSolverError(f"frequency index {f}: certificate exists up to "
                                                f"gamma^2 = {hi:.3g}; data inconsistent with any level")
        lo = float(lower[f]) ** 2 * (1 - 10 * rtol)
        gam[f] = math.sqrt(_bisect(cert, f, lo, hi, rtol))
    if witness:
        # random restarts only where the witness is not yet at the certified level
        open_ = np.where(up > gam * (1 + 1e-3))[0]
        if open_.size:
            sub = _Forms(forms.Lxi[open_], forms.Leta[open_], forms.Lw[open_], forms.structure)
            wl, dl = structured_witness(sub, structure, n_starts=2, target=gam[open_], seed=1)
            deltas = list(deltas)
            for j, f in enumerate(open_):
                if wl[j] < up[f]:
                    up[f] = wl[j]
                    deltas[f] = dl[j]
            deltas = tuple(deltas)
    name = "full-block-sdp" if (len(structure) == 1 and structure[0].kind == "complex_full") \
        else "structured-sdp"
    return GammaResult(np.asarray([]), gam, np.maximum(up, gam), name,
                       time.perf_counter() - t0, deltas, cert.n_solves, cert.n_failed)


def _projected_full_witness(forms, structure):
    """Level of the full-block witness projected on the structure (a valid candidate)."""
    full = gamma_full_block(forms)
    slices = []
    i0 = j0 = 0
    for b in structure:
        slices.append((b, slice(i0, i0 + b.n_xi), slice(j0, j0 + b.n_eta)))
        i0, j0 = i0 + b.n_xi, j0 + b.n_eta
    out = np.empty(forms.Lxi.shape[0])
    for f in range(out.size):
        x = np.concatenate([_full_witness_xi(forms, f, full), [1.0]])
        x = _project_structure(forms, f, x, slices)
        lev = _level_at(forms, f, x, slices)
        out[f] = math.sqrt(lev) if np.isfinite(lev) else np.inf
    return out


def structured_witness(forms, structure, n_starts=1, seed=0, target=None):
    """Explicit structured ``(Delta, w)`` reproducing the data: an upper bound on gamma.

    Minimises ``max(max_k ||Delta_k||, ||w||)`` over the block values
    (real scalars real, complex scalars complex, full blocks via their
    ``(xi, eta)`` pair) by SLSQP from a few starts. Per frequency.

    Returns
    -------
    (ndarray (nf,), tuple of ndarray)
        Witness levels and the witness ``Delta_n`` matrices.
    """
    from scipy.optimize import minimize

    rng = np.random.default_rng(seed)
    nf = forms.Lxi.shape[0]
    nxi = forms.Lxi.shape[1]
    levels = np.full(nf, np.inf)
    deltas = []
    # parametrise the free vector xi directly (x = [xi; 1]); constraints per block
    slices = []
    i0 = j0 = 0
    for b in structure:
        slices.append((b, slice(i0, i0 + b.n_xi), slice(j0, j0 + b.n_eta)))
        i0, j0 = i0 + b.n_xi, j0 + b.n_eta
    full = gamma_full_block(forms)
    scalar_only = all(b.kind != "complex_full" for b in structure)
    for f in range(nf):
        Le, Lw = forms.Leta[f], forms.Lw[f]
        if scalar_only:
            tg = None if target is None else float(target[f])
            lev, x = _scalar_witness(forms, f, slices, _full_witness_xi(forms, f, full), rng,
                                     n_starts, tg)
            levels[f] = math.sqrt(lev) if np.isfinite(lev) else np.inf
            deltas.append(_delta_from_x(forms, f, x, slices) if x is not None else None)
            continue

        def unpack(z):
            xi = z[:nxi] + 1j * z[nxi:2 * nxi]
            return np.concatenate([xi, [1.0]]), z[-1]

        def cons(z):
            x, g = unpack(z)
            eta = Le @ x
            out = [g - np.vdot(Lw @ x, Lw @ x).real]
            for b, sx, se in slices:
                xi_k, eta_k = x[:-1][sx], eta[se]
                out.append(g * np.vdot(eta_k, eta_k).real - np.vdot(xi_k, xi_k).real)
            return np.array(out)

        def eqs(z):
            x, _ = unpack(z)
            eta = Le @ x
            out = []
            for b, sx, se in slices:
                if b.kind == "complex_full" or b.n_xi == 0:
                    continue
                xi_k, eta_k = x[:-1][sx], eta[se]
                # scalar block: xi_k parallel to eta_k (and in phase if real)
                M = np.outer(xi_k, np.conj(eta_k))
                if b.kind == "real_scalar":
                    out.extend(np.imag(np.diag(M)))
                    if b.n_xi > 1:
                        out.extend(np.abs(M - np.diag(np.diag(M))).ravel())
                        d = np.diag(M).real
                        ne = np.abs(eta_k) ** 2
                        out.extend(d[1:] * ne[0] - d[0] * ne[1:])
                else:
                    if b.n_xi > 1:
                        out.extend(np.abs(M - np.diag(np.diag(M))).ravel())
                        ne = np.abs(eta_k) ** 2
                        out.extend(np.abs(np.diag(M)[1:] * ne[0] - np.diag(M)[0] * ne[1:]))
            return np.array(out) if out else np.zeros(0)

        starts = []
        x0 = full.witness_delta[f]
        # start from the full-block witness xi and from random points
        xw = _full_witness_xi(forms, f, full)
        starts.append(xw)
        scale = max(np.linalg.norm(xw), 1e-3)
        for _ in range(n_starts):
            starts.append(scale * (rng.standard_normal(nxi) + 1j * rng.standard_normal(nxi)))
        starts.append(np.zeros(nxi, complex))
        best = (np.inf, None)
        for s in starts:
            x = np.concatenate([s, [1.0]])
            g0 = _level_at(forms, f, x, slices)
            z0 = np.concatenate([s.real, s.imag, [g0 * 1.01 + 1e-12]])
            cl = [{"type": "ineq", "fun": cons}]
            if eqs(z0).size:
                cl.append({"type": "eq", "fun": eqs})
            try:
                res = minimize(lambda z: z[-1], z0, method="SLSQP", constraints=cl,
                               options={"maxiter": 200, "ftol": 1e-12})
                zs = res.x
            except (ValueError, np.linalg.LinAlgError):
                zs = z0
            x, _ = unpack(zs)
            x = _project_structure(forms, f, x, slices)
            lev = _level_at(forms, f, x, slices)
            if lev < best[0]:
                best = (lev, x)
        levels[f] = math.sqrt(best[0]) if np.isfinite(best[0]) else np.inf
        deltas.append(_delta_from_x(forms, f, best[1], slices) if best[1] is not None else None)
        del x0
    return levels, tuple(deltas)


def _scalar_witness(forms, f, slices, xi_full, rng, n_starts, target=None):
    """Witness over the scalar block values directly (Nelder-Mead, multi-start).

    Parameters are ``delta_k`` (real, or real+imag for complex scalars);
    ``xi`` solves the loop ``xi = Delta (M11 xi + b)`` and ``w`` follows from
    the data, so every candidate reproduces the data exactly; the objective
    is ``max(max_k |delta_k|^2, ||w||^2)`` (= gamma^2 of the candidate).
    """
    from scipy.optimize import minimize

    Lx, Le = forms.Lxi[f], forms.Leta[f]
    n = Lx.shape[1] - 1
    npar = [(1 if b.kind == "real_scalar" else 2) for b, _, _ in slices]

    def delta_mat(p):
        d = np.zeros(n, complex)
        i = 0
        for (b, sx, _), k in zip(slices, npar):
            d[sx] = p[i] + (1j * p[i + 1] if k == 2 else 0.0)
            i += k
        return np.diag(d)

    def candidate(p):
        D = delta_mat(p)
        lhs = Lx[:, :-1] - D @ Le[:, :-1]
        rhs = D @ Le[:, -1] - Lx[:, -1]
        try:
            v = np.linalg.solve(lhs, rhs)
        except np.linalg.LinAlgError:
            return None
        return np.concatenate([v, [1.0]])

    def objective(p):
        x = candidate(p)
        if x is None:
            return np.inf
        w = forms.Lw[f] @ x
        return max(float(np.max(np.abs(p))) ** 2 if p.size else 0.0, np.vdot(w, w).real)

    # starts: the full-block witness projected on the structure, zero, random
    x0 = np.concatenate([xi_full, [1.0]])
    x0 = _project_structure(forms, f, x0, slices)
    eta = Le @ x0
    p0 = []
    for (b, sx, se), k in zip(slices, npar):
        ne = np.vdot(eta[se], eta[se]).real
        dk = np.vdot(eta[se], x0[:-1][sx]) / ne if ne > 0 else 0.0
        p0.extend([dk.real] if k == 1 else [dk.real, dk.imag])
    p0 = np.asarray(p0, float)
    scale = max(np.max(np.abs(p0)) if p0.size else 0.0, 0.1)
    starts = [p0, np.zeros_like(p0)] + [scale * rng.standard_normal(p0.size)
                                        for _ in range(n_starts)]
    best_val, best_p = np.inf, None
    goal = np.inf if target is None else (target * (1 + 1e-4)) ** 2
    for p in starts:
        res = minimize(objective, p, method="Nelder-Mead",
                       options={"xatol": 1e-9, "fatol": 1e-13, "maxiter": 1500})
        if res.fun < best_val:
            best_val, best_p = float(res.fun), res.x
        if best_val <= goal:
            return best_val, candidate(best_p)
    # one restart from the best point (Nelder-Mead may stall at the kink of the max)
    res = minimize(objective, best_p, method="Nelder-Mead",
                   options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 1500})
    if res.fun < best_val:
        best_val, best_p = float(res.fun), res.x
    if best_p is None or not np.isfinite(best_val):
        return np.inf, None
    return best_val, candidate(best_p)


def _full_witness_xi(forms, f, full):
    d = full.witness_delta[f]
    # xi = Delta eta with xi = Lxi x, eta = Leta x, x = [v; 1]
    Lx, Le = forms.Lxi[f], forms.Leta[f]
    lhs = Lx[:, :-1] - d @ Le[:, :-1]
    rhs = d @ Le[:, -1] - Lx[:, -1]
    try:
        return np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    except np.linalg.LinAlgError:
        return np.zeros(lhs.shape[1], complex)


def _project_structure(forms, f, x, slices):
    """Replace each block's xi by the exact structured image of eta (kills SLSQP residuals)."""
    x = x.copy()
    for _ in range(3):
        eta = forms.Leta[f] @ x
        for b, sx, se in slices:
            xi_k, eta_k = x[:-1][sx], eta[se]
            ne2 = np.vdot(eta_k, eta_k).real
            if ne2 <= 0 or b.kind == "complex_full":
                continue
            delta = np.vdot(eta_k, xi_k) / ne2
            if b.kind == "real_scalar":
                delta = delta.real
            x[:-1][sx] = delta * eta_k
    return x


def _level_at(forms, f, x, slices):
    """gamma^2 of the explicit candidate x (structure-consistent after projection)."""
    eta = forms.Leta[f] @ x
    w = forms.Lw[f] @ x
    g = np.vdot(w, w).real
    for b, sx, se in slices:
        xi_k, eta_k = x[:-1][sx], eta[se]
        nx = np.vdot(xi_k, xi_k).real
        ne = np.vdot(eta_k, eta_k).real
        if nx > 1e-300:
            if ne <= 0:
                return np.inf
            if b.kind != "complex_full":
                delta = np.vdot(eta_k, xi_k) / ne
                if b.kind == "real_scalar" and abs(delta.imag) > 1e-9 * max(abs(delta), 1e-300):
                    return np.inf
                if np.linalg.norm(xi_k - delta * eta_k) > 1e-9 * max(np.sqrt(nx), 1e-300):
                    return np.inf
            g = max(g, nx / ne)
    return g


def _delta_from_x(forms, f, x, slices):
    eta = forms.Leta[f] @ x
    n = forms.Lxi.shape[1]
    d = np.zeros((n, forms.Leta.shape[1]), complex)
    for b, sx, se in slices:
        xi_k, eta_k = x[:-1][sx], eta[se]
        ne = np.vdot(eta_k, eta_k).real
        if ne > 0:
            if b.kind == "complex_full":
                d[sx, se] = np.outer(xi_k, np.conj(eta_k)) / ne
            else:
                d[sx, se] = np.vdot(eta_k, xi_k) / ne * np.eye(b.n_xi)
    return d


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
             coverage_alpha=1e-3, method="auto", rtol=1e-4):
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
                            upper=gamma_full_block(forms).gamma_upper)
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
                            lower=full.gamma)
            notes.append(f"structured S-procedure: certified lower bound; witness gap max "
                         f"{float(np.max(res.gap)):.3g}")
        notes.append(f"complex relaxation (one full complex block) would give gamma_max "
                     f"{float(np.max(relaxed)):.4g}")
    if res.n_failed:
        notes.append(f"{res.n_failed} of {res.n_solves + res.n_failed} SDP solves stopped early "
                     f"(counted as 'no certificate': gamma stays a proven lower bound)")
    gamma = res.gamma
    gmax = float(np.max(gamma)) if gamma.size else 0.0
    inconc = (gamma <= 1 + tol) & (res.gamma_upper > 1 + tol)
    return FrequencyValidation(data.omega, gamma, res.gamma_upper, bool(gmax > 1 + tol), inconc,
                               gmax, res.method, tol, time.perf_counter() - t0, tuple(notes),
                               relaxed, structure)


__all__ = ["BlockSpec", "FrozenModel", "FrequencyData", "FrequencyValidation", "GammaResult",
           "ValidationSolverError", "build_forms", "excited_bins", "frequency_data",
           "frozen_model", "full_block", "gamma_full_block", "gamma_real_scalar", "gamma_sdp",
           "multisine", "noise_coverage", "noise_sigma", "pencil_level", "real_scalar_closed_form",
           "resolve_structure", "structured_witness", "validate", "LPVError"]
