"""Frequency data from periodic (multisine) excitation: period-averaged spectra, excited
lines, noise levels (docs/validation.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lpv_design.errors import DataError

__all__ = ["FrequencyData", "noise_sigma", "excited_bins", "multisine", "frequency_data",
           "noise_coverage", "smooth_sigma"]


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
