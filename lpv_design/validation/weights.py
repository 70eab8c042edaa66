"""Weight design from data (paper 2 §V, Fig. V-5) and the weights file.

1. Per frequency, the smallest uncertainty weight that leaves every run
   un-invalidated (:func:`minimal_weights`): the noise weight is fixed from
   the data (coverage factor x period-to-period noise estimate) and
   ``|W_Delta(omega)|`` is the smallest value with ``gamma(omega) <= 1`` for
   every run (bisection, vectorised over frequencies; ``gamma`` is
   non-increasing in ``W_Delta``). ``mode="scale"`` instead scales given
   weight shapes jointly (``W = max_runs gamma(omega) * W0``).
2. A low-order stable, minimum-phase ``W_Delta(s) = k prod (s + z_i)/(s + p_i)``
   (real ``z_i, p_i > 0``) fitted in log-magnitude and lifted so that it
   over-bounds every required value (:func:`fit_overbound`).
3. ``lpv-weights/1`` YAML file (:func:`write_weights`, :func:`read_weights`),
   format in docs/validation.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from lpv_design.errors import DataError, ModelFileError
from lpv_design.validation import frequency as F

FORMAT = "lpv-weights/1"


@dataclass(frozen=True)
class MinimalWeights:
    """Per-frequency minimal weights over all runs.

    Attributes
    ----------
    omega : ndarray (nf,)
        [rad/s], sorted union of the runs' frequencies.
    w_delta : ndarray (nf,)
        Smallest ``|W_Delta|`` leaving every run un-invalidated (0 where the
        noise alone explains the data).
    w_noise_sigma : ndarray (nf,)
        Noise level used, as a per-sample white-noise std [output units]
        (per-bin bound = coverage x sigma / sqrt(N P)).
    per_run : list of ndarray
        Each run's requirement at its own frequencies.
    mode : str
    """

    omega: np.ndarray
    w_delta: np.ndarray
    w_noise_sigma: np.ndarray
    per_run: tuple = field(default=())
    mode: str = "delta"
    coverage_alpha: float = 1e-3
    noise_gain: float = 1.0


def _noise_bound(fd, alpha, gain):
    """Model-free noise bound (:func:`lpv_design.validation.frequency.noise_sigma`)."""
    c = F.noise_coverage(fd.omega.size, alpha, fd.Y.shape[1])
    sig = F.noise_sigma(fd)
    if not np.isfinite(sig).all():
        raise DataError("weight design needs >= 2 averaged periods per run to estimate the noise")
    return gain * c * F.smooth_sigma(sig)


def required_delta_weight(model, fd, wnoise, hi=1e4, rtol=1e-6):
    """Smallest ``|W_Delta(omega)|`` with ``gamma(omega) <= 1`` (full block), per frequency.

    Returns
    -------
    ndarray (nf,)
        ``0`` where ``gamma <= 1`` already at ``W_Delta = 0``.

    Raises
    ------
    DataError
        If even ``W_Delta = hi`` leaves ``gamma > 1`` (names the frequencies).
    """
    nf = fd.omega.size
    g0 = F.gamma_full_block(F.build_forms(model, fd, 0.0, wnoise)).gamma
    need = g0 > 1.0
    ghi = F.gamma_full_block(F.build_forms(model, fd, hi, wnoise)).gamma
    bad = need & (ghi > 1.0)
    if bad.any():
        raise DataError(f"{int(bad.sum())} frequencies cannot be explained even with "
                        f"|W_Delta| = {hi:g} (first {fd.omega[bad][0]:.4g} rad/s, gamma "
                        f"{ghi[bad][0]:.3g}): the model structure does not fit the data")
    lo = np.zeros(nf)
    up = np.full(nf, float(hi))
    # geometric bisection where needed (gamma non-increasing in W_Delta)
    lo = np.where(need, hi * 1e-9, 0.0)
    for _ in range(80):
        mid = np.where(need, np.sqrt(lo * up), 0.0)
        g = F.gamma_full_block(F.build_forms(model, fd, np.maximum(mid, 0.0), wnoise)).gamma
        ok = g <= 1.0
        up = np.where(need & ok, mid, up)
        lo = np.where(need & ~ok, mid, lo)
        if np.all(~need | (up - lo <= rtol * up)):
            break
    return np.where(need, up, 0.0)


def minimal_weights(model, runs, mode="delta", coverage_alpha=1e-3, noise_gain=1.0,
                    shapes=None):
    """Smallest per-frequency weights leaving every run un-invalidated.

    Parameters
    ----------
    model : FrozenModel
    runs : sequence of FrequencyData
    mode : {"delta", "scale"}
        ``delta``: noise from data, minimal ``W_Delta``. ``scale``: scale
        the given ``shapes = (w_delta0, w_noise0)`` (callables of omega or
        constants) by ``max_runs gamma(omega)``.
    coverage_alpha, noise_gain : float
        Noise bound = ``noise_gain x noise_coverage(nf, alpha) x sigma``.

    Returns
    -------
    MinimalWeights
    """
    if not runs:
        raise DataError("weight design needs at least one run")
    per_w, per_om, per_sig = [], [], []
    for fd in runs:
        wn = _noise_bound(fd, coverage_alpha, noise_gain)
        if mode == "delta":
            req = required_delta_weight(model, fd, wn)
        elif mode == "scale":
            if shapes is None:
                raise ValueError("mode='scale' needs shapes=(w_delta0, w_noise0)")
            wd0 = np.broadcast_to(_eval(shapes[0], fd.omega), fd.omega.shape)
            wn0 = np.broadcast_to(_eval(shapes[1], fd.omega), fd.omega.shape)
            g = F.gamma_full_block(F.build_forms(model, fd, wd0, wn0)).gamma
            req = g * wd0
            wn = (g * wn0)[:, None]
        else:
            raise ValueError(f"mode must be 'delta' or 'scale', got {mode!r}")
        per_w.append(req)
        per_om.append(fd.omega)
        per_sig.append(np.max(wn, axis=1) / (F.noise_coverage(fd.omega.size, coverage_alpha,
                                                                fd.Y.shape[1]) * noise_gain)
                       * math.sqrt(fd.period * fd.n_periods))
    omega = np.unique(np.concatenate(per_om))
    wd = np.zeros(omega.size)
    sig = np.zeros(omega.size)
    for om, req, sg in zip(per_om, per_w, per_sig):
        idx = np.searchsorted(omega, om)
        wd[idx] = np.maximum(wd[idx], req)
        sig[idx] = np.maximum(sig[idx], sg)
    return MinimalWeights(omega, wd, sig, tuple(per_w), mode, coverage_alpha, noise_gain)


def _eval(w, omega):
    if callable(w):
        return np.asarray(w(omega), float)
    if isinstance(w, FittedWeight):
        return w.magnitude(omega)
    return np.asarray(w, float)


@dataclass(frozen=True)
class FittedWeight:
    """``W(s) = gain * prod_i (s + z_i) / (s + p_i)`` with ``z_i, p_i > 0`` [rad/s]."""

    gain: float
    zeros: tuple
    poles: tuple

    @property
    def order(self):
        return len(self.poles)

    def magnitude(self, omega):
        """``|W(j omega)|``, omega in rad/s."""
        s = 1j * np.asarray(omega, float)
        out = np.full(s.shape, self.gain, complex)
        for z, p in zip(self.zeros, self.poles):
            out = out * (s + z) / (s + p)
        return np.abs(out)

    def tf(self):
        """``(num, den)`` polynomial coefficients in descending powers of s."""
        num = self.gain * np.poly([-z for z in self.zeros]) if self.zeros else np.array([self.gain])
        den = np.poly([-p for p in self.poles]) if self.poles else np.array([1.0])
        return np.real(num), np.real(den)


def fit_overbound(omega, target, order=1):
    """Low-order stable minimum-phase weight with ``|W(j omega_i)| >= target_i``.

    Least squares on ``log|W| - log target`` over the points with a positive
    requirement (parameters ``log z_i, log p_i, log k``), then the gain is
    raised by the largest ratio ``target / |W|`` so the fit over-bounds every
    point (exactly, at the data frequencies).

    Parameters
    ----------
    omega : ndarray (nf,)
        [rad/s].
    target : ndarray (nf,)
        Required magnitudes (>= 0).
    order : int
        Number of real pole/zero pairs (0 = constant).

    Returns
    -------
    (FittedWeight, dict)
        The weight and fit statistics (``max_over_db``: largest excess over
        the requirement in dB, ``mean_over_db``).
    """
    from scipy.optimize import least_squares

    omega = np.asarray(omega, float)
    target = np.asarray(target, float)
    pos = target > 0
    if not pos.any():
        return FittedWeight(0.0, (), ()), {"max_over_db": 0.0, "mean_over_db": 0.0}
    om, tg = omega[pos], np.log(target[pos])
    K = int(order)
    if K < 0:
        raise ValueError(f"order must be >= 0, got {order}")
    grid = np.geomspace(om.min(), om.max(), K + 2)[1:-1] if K else np.array([])

    def unpack(p):
        return math.exp(p[0]), np.exp(p[1:K + 1]), np.exp(p[K + 1:])

    def resid(p):
        k, z, pl = unpack(p)
        w = FittedWeight(k, tuple(z), tuple(pl)).magnitude(om)
        return np.log(w) - tg

    best = None
    for spread in (1.0, 3.0, 0.3):
        p0 = np.concatenate([[np.mean(tg)], np.log(grid * spread), np.log(grid / spread)])
        try:
            res = least_squares(resid, p0, method="trf", max_nfev=4000)
        except ValueError:
            continue
        if best is None or res.cost < best.cost:
            best = res
    k, z, pl = unpack(best.x)
    w = FittedWeight(k, tuple(z), tuple(pl))
    lift = float(np.max(target[pos] / w.magnitude(om)))
    w = FittedWeight(k * lift, tuple(float(x) for x in z), tuple(float(x) for x in pl))
    over = 20 * np.log10(w.magnitude(om) / target[pos])
    return w, {"max_over_db": float(over.max()), "mean_over_db": float(over.mean()),
               "min_over_db": float(over.min())}


# ---------------------------------------------------------------------------
# file
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class WeightsFile:
    """Contents of an ``lpv-weights/1`` file."""

    uncertainty: FittedWeight
    blocks: tuple
    noise_sigma: float
    coverage_alpha: float
    noise_gain: float
    data: dict
    meta: dict
    structure: str = "full"

    def delta_weight(self, omega):
        """``|W_Delta(j omega)|`` at omega [rad/s]."""
        return self.uncertainty.magnitude(omega)

    def noise_bound(self, fd):
        """Per-bin noise bound for frequency data ``fd`` (coverage over its bins)."""
        c = F.noise_coverage(fd.omega.size, self.coverage_alpha, fd.Y.shape[1])
        return self.noise_gain * c * self.noise_sigma / math.sqrt(fd.period * fd.n_periods)


def write_weights(path, weight, minimal, blocks, name="weights", outputs=("q",), meta=None,
                  fit_stats=None):
    """Write the fitted weights and the per-frequency requirement to YAML."""
    num, den = weight.tf()
    data = {
        "format": FORMAT,
        "name": name,
        "time": "continuous",
        "frequency_units": "rad/s",
        "uncertainty": {
            "blocks": list(blocks),
            "order": weight.order,
            "gain": float(weight.gain),
            "zeros": [-float(z) for z in weight.zeros],
            "poles": [-float(p) for p in weight.poles],
            "num": [float(x) for x in num],
            "den": [float(x) for x in den],
            "fit": dict(fit_stats or {}),
            "structure": "full",     # designed as the bound of one full complex block
        },
        "noise": {
            "outputs": list(outputs),
            "sigma_per_sample": float(np.max(minimal.w_noise_sigma)),
            "coverage_alpha": float(minimal.coverage_alpha),
            "gain": float(minimal.noise_gain),
        },
        "data": {
            "mode": minimal.mode,
            "frequencies": [float(x) for x in minimal.omega],
            "w_delta_min": [float(x) for x in minimal.w_delta],
            "w_noise_sigma": [float(x) for x in minimal.w_noise_sigma],
        },
        "meta": dict(meta or {}),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"# {FORMAT}: validation weights (W_Delta(s) over-bounds the data)\n"
                    + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=120))
    return path


def read_weights(path):
    """Load an ``lpv-weights/1`` file (ModelFileError naming file and field)."""
    path = str(path)
    try:
        raw = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ModelFileError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        raise ModelFileError(f"{path}: field 'format' must be {FORMAT!r}, got "
                             f"{raw.get('format') if isinstance(raw, dict) else raw!r}")

    def get(d, key, where):
        if not isinstance(d, dict) or key not in d:
            raise ModelFileError(f"{path}: missing field '{where}{key}'")
        return d[key]

    unc = get(raw, "uncertainty", "")
    noise = get(raw, "noise", "")
    try:
        zeros = tuple(-float(z) for z in get(unc, "zeros", "uncertainty."))
        poles = tuple(-float(p) for p in get(unc, "poles", "uncertainty."))
        gain = float(get(unc, "gain", "uncertainty."))
        sigma = float(get(noise, "sigma_per_sample", "noise."))
        alpha = float(noise.get("coverage_alpha", 1e-3))
        ngain = float(noise.get("gain", 1.0))
    except (TypeError, ValueError) as exc:
        raise ModelFileError(f"{path}: non-numeric weight field: {exc}") from None
    if len(zeros) != len(poles):
        raise ModelFileError(f"{path}: uncertainty.zeros ({len(zeros)}) and poles "
                             f"({len(poles)}) differ in number")
    if any(p <= 0 for p in poles) or any(z <= 0 for z in zeros):
        raise ModelFileError(f"{path}: uncertainty poles/zeros must be in the open left half "
                             f"plane (stable, minimum phase), got poles {[-p for p in poles]}, "
                             f"zeros {[-z for z in zeros]}")
    if not (gain >= 0 and np.isfinite(gain)) or not (sigma > 0 and np.isfinite(sigma)):
        raise ModelFileError(f"{path}: need uncertainty.gain >= 0 and noise.sigma_per_sample > 0, "
                             f"got {gain}, {sigma}")
    structure = unc.get("structure", "full")
    if structure not in ("full", "structured"):
        raise ModelFileError(f"{path}: field 'uncertainty.structure' must be 'full' or "
                             f"'structured', got {structure!r}")
    return WeightsFile(FittedWeight(gain, zeros, poles), tuple(unc.get("blocks", ())), sigma,
                       alpha, ngain, raw.get("data", {}), raw.get("meta", {}), structure)
