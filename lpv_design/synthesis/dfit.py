"""Fit stable, minimum-phase transfer functions to D-scaling magnitudes (for D-K-D).

Given magnitudes ``m_k = |d(j w_k)| > 0`` on a frequency grid, find a real,
biproper ``H(s) = N(s) / D(s)`` of order ``n`` (``deg N = deg D = n``) with
all poles *and* zeros in the open left half-plane, minimising the weighted
log-magnitude error

    sum_k  wt_k * (log10 |H(j w_k)| - log10 m_k)^2 .

Method:

1. Initial guess by Sanathanan–Koerner iterations on the magnitude squared,
   ``|H|^2 = A(w^2) / B(w^2)`` (linear least squares in the coefficients of
   ``A`` and ``B``, relative weighting), followed by spectral factorisation:
   the roots of ``A(-s^2)`` and ``B(-s^2)`` come in ``+-`` pairs; the left
   half-plane ones (reflected if needed) give ``N`` and ``D``.
2. Non-linear least squares (scipy ``least_squares``) on the log-magnitude
   residual with ``N`` and ``D`` written as products of factors ``(s + a)``
   and ``(s^2 + a s + b)`` with ``a = exp(.) > 0``, ``b = exp(.) > 0`` — so
   every iterate is stable and minimum phase — started from step 1 and from a
   log-spaced all-real pole/zero pattern; the best result is kept.

Frequencies are scaled by the geometric mean of the grid for conditioning.
``H`` and ``1/H`` are both stable and proper, as D-K-D needs for the scaled
plant ``D P D^-1``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np
from scipy.optimize import least_squares

from lpv_design.errors import DataError, ModelFileError, SynthesisError
from lpv_design.synthesis.mu import as_blocks

__all__ = ["DFit", "fit_magnitude", "fit_scaling", "fit_mu_scalings", "block_scalings"]


@dataclass(frozen=True)
class DFit:
    """A fitted scaling ``H(s)`` (stable, minimum phase, biproper).

    Attributes
    ----------
    order : int
    num, den : ndarray
        Polynomial coefficients (highest power first) of ``H = num / den``, s in rad/s.
    zeros, poles : ndarray (complex)
        All with negative real part.
    max_err_db, rms_err_db : float
        Max / RMS of ``20 log10 |H(j w)| - 20 log10 m`` over the (weighted) fit points, dB.
    omega, magnitude : ndarray
        The data that were fitted.
    met_tolerance : bool
        Whether ``max_err_db`` met the requested tolerance (True when no tolerance was given).
    """

    order: int
    num: np.ndarray
    den: np.ndarray
    zeros: np.ndarray
    poles: np.ndarray
    max_err_db: float
    rms_err_db: float
    omega: np.ndarray
    magnitude: np.ndarray
    met_tolerance: bool = True

    def tf(self):
        """``control.TransferFunction`` of ``H``."""
        import control

        return control.tf(self.num, self.den)

    def inverse_tf(self):
        """``control.TransferFunction`` of ``1 / H`` (stable: the zeros of H are in the LHP)."""
        import control

        return control.tf(self.den, self.num)

    def ss(self):
        """Minimal ``control.StateSpace`` realisation of ``H``."""
        import control

        return control.tf2ss(self.num, self.den) if self.order > 0 else control.ss([], [], [], [[self.gain]])

    def inverse_ss(self):
        """Minimal ``control.StateSpace`` realisation of ``1 / H``."""
        import control

        return control.tf2ss(self.den, self.num) if self.order > 0 else control.ss([], [], [], [[1.0 / self.gain]])

    def as_dict(self) -> dict:
        """``{"num": [...], "den": [...]}`` (highest power first): how files record a fit."""
        return {"num": [float(c) for c in self.num], "den": [float(c) for c in self.den]}

    @classmethod
    def from_polynomials(cls, num, den, where="scaling"):
        """The fit ``num / den`` read back from a file (:meth:`as_dict`).

        Raises
        ------
        ModelFileError
            Coefficients that are not finite, orders that differ, or a pole or zero with
            ``Re >= 0`` (a D-scaling must be stable and minimum phase); ``where`` names it.
        """
        num, den = (np.atleast_1d(np.asarray(c, dtype=float)) for c in (num, den))
        if num.ndim != 1 or den.ndim != 1 or not (np.all(np.isfinite(num)) and
                                                  np.all(np.isfinite(den))):
            raise ModelFileError(f"{where}: num and den must be finite coefficient lists, got "
                           f"num={num.tolist()}, den={den.tolist()}")
        if len(num) != len(den) or num[0] == 0 or den[0] == 0:
            raise ModelFileError(f"{where}: a D-scaling is biproper (num and den of equal degree, "
                           f"nonzero leading terms), got num={num.tolist()}, den={den.tolist()}")
        zeros, poles = np.roots(num), np.roots(den)
        for what, r in (("zero", zeros), ("pole", poles)):
            if r.size and r.real.max() >= 0:
                raise ModelFileError(f"{where}: a D-scaling must be stable and minimum phase; {what} "
                               f"{r[np.argmax(r.real)]:.6g} has Re >= 0")
        nan = float("nan")
        return cls(order=len(den) - 1, num=num, den=den, zeros=zeros, poles=poles,
                   max_err_db=nan, rms_err_db=nan, omega=np.zeros(0), magnitude=np.zeros(0))

    @property
    def gain(self) -> float:
        """High-frequency gain ``num[0] / den[0]``."""
        return float(self.num[0] / self.den[0])

    def __call__(self, omega: Any) -> np.ndarray:
        """``|H(j omega)|`` for omega in rad/s."""
        s = 1j * np.asarray(omega, dtype=float)
        return np.abs(np.polyval(self.num, s) / np.polyval(self.den, s))


# --------------------------------------------------------------------------- helpers
def _check(omega, mag, weights):
    w = np.asarray(omega, dtype=float).reshape(-1)
    m = np.asarray(mag, dtype=float).reshape(-1)
    if w.size != m.size:
        raise DataError(f"omega and magnitude must have the same length, got {w.size} and {m.size}")
    if w.size < 2:
        raise DataError(f"need at least 2 frequency points, got {w.size}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise DataError("omega must be finite and >= 0 (rad/s)")
    if np.any(np.diff(w) <= 0):
        raise DataError("omega must be strictly increasing")
    if not np.all(np.isfinite(m)) or np.any(m <= 0):
        k = int(np.argmax(~np.isfinite(m) | (m <= 0)))
        raise DataError(f"magnitude must be finite and > 0, got magnitude[{k}]={m[k]!r}")
    if weights is None:
        wt = np.ones_like(w)
    else:
        wt = np.asarray(weights, dtype=float).reshape(-1)
        if wt.size != w.size or not np.all(np.isfinite(wt)) or np.any(wt < 0) or not np.any(wt > 0):
            raise DataError("weights must be finite, >= 0, not all zero, one per frequency")
    return w, m, wt


def _poly_from_factors(real_roots, pairs):
    p = np.array([1.0])
    for a in real_roots:
        p = np.polymul(p, [1.0, a])
    for a, b in pairs:
        p = np.polymul(p, [1.0, a, b])
    return p


def _factors_from_roots(roots, tol=1e-9):
    """Split LHP roots into real roots (s + a) and conjugate pairs (s^2 + a s + b)."""
    roots = np.asarray(roots, dtype=complex)
    real = sorted(float(-r.real) for r in roots if abs(r.imag) <= tol * max(1.0, abs(r)))
    cplx = [r for r in roots if r.imag > tol * max(1.0, abs(r))]
    pairs = [(float(-2 * r.real), float(abs(r) ** 2)) for r in cplx]
    return real, pairs


def _lhp(roots, n):
    """n roots in the open LHP from the 2n roots of a +-symmetric polynomial (reflect / nudge)."""
    roots = np.asarray(roots, dtype=complex)
    order = np.argsort(roots.real)
    chosen = roots[order[:n]]
    out = []
    for r in chosen:
        re = -abs(r.real)
        if abs(re) < 1e-3 * max(abs(r), 1e-6):
            re = -1e-3 * max(abs(r), 1e-6)
        out.append(complex(re, r.imag))
    # enforce conjugate symmetry
    out = np.array(out)
    fixed = []
    used = np.zeros(len(out), dtype=bool)
    for i, r in enumerate(out):
        if used[i]:
            continue
        used[i] = True
        if abs(r.imag) < 1e-9 * max(1.0, abs(r)):
            fixed.append(complex(r.real, 0.0))
            continue
        j = [k for k in range(len(out)) if not used[k]]
        if j:
            k = min(j, key=lambda k: abs(out[k] - np.conj(r)))
            if abs(out[k] - np.conj(r)) < 1e-6 * max(1.0, abs(r)):
                used[k] = True
                fixed += [r, np.conj(r)]
                continue
        fixed.append(complex(r.real, 0.0))  # unmatched: project to real
    return np.array(fixed[:n])


def _sk_initial(x, m, wt, n, iters=15):
    """Sanathanan–Koerner on |H|^2 = A(x)/B(x), x = (w/wc)^2; returns (zeros, poles, k) or None."""
    V = np.vander(x, n + 1, increasing=True)
    m2 = m ** 2
    Bprev = np.ones_like(x)
    c = None
    for _ in range(iters):
        scale = np.sqrt(wt) / (m2 * np.abs(Bprev))
        L = np.hstack([V, -m2[:, None] * V]) * scale[:, None]
        colscale = np.linalg.norm(L, axis=0)
        colscale[colscale == 0] = 1.0
        _, _, Vh = np.linalg.svd(L / colscale, full_matrices=False)
        c = Vh[-1] / colscale
        Bnew = V @ c[n + 1:]
        if np.any(~np.isfinite(Bnew)) or np.all(Bnew == 0):
            return None
        Bprev = np.where(np.abs(Bnew) > 1e-300, Bnew, 1e-300)
    a, b = c[:n + 1], c[n + 1:]
    if a[-1] == 0 or b[-1] == 0:
        return None

    def roots_of(coef):
        # P(s) = sum coef_i (-1)^i s^(2i), highest power first
        poly = np.zeros(2 * n + 1)
        for i, ci in enumerate(coef):
            poly[2 * n - 2 * i] = ci * (-1) ** i
        return np.roots(poly)

    z = _lhp(roots_of(a), n)
    p = _lhp(roots_of(b), n)
    if len(z) != n or len(p) != n:
        return None
    return z, p


def _unpack(theta, nzr, nzp, npr, npp):
    i = 0
    zr = np.exp(theta[i:i + nzr]); i += nzr
    zp = np.exp(theta[i:i + 2 * nzp]).reshape(-1, 2); i += 2 * nzp
    pr = np.exp(theta[i:i + npr]); i += npr
    pp = np.exp(theta[i:i + 2 * npp]).reshape(-1, 2); i += 2 * npp
    logk = theta[i]
    return zr, zp, pr, pp, logk


def _logmag(theta, struct, s):
    zr, zp, pr, pp, logk = _unpack(theta, *struct)
    out = np.full(s.shape, logk / np.log(10.0))
    for a in zr:
        out += np.log10(np.abs(s + a))
    for a, b in zp:
        out += np.log10(np.abs(s * s + a * s + b))
    for a in pr:
        out -= np.log10(np.abs(s + a))
    for a, b in pp:
        out -= np.log10(np.abs(s * s + a * s + b))
    return out


def _refine(zeros, poles, s, logm, sw, bounds_log):
    zr, zp = _factors_from_roots(zeros)
    pr, pp = _factors_from_roots(poles)
    struct = (len(zr), len(zp), len(pr), len(pp))
    theta0 = np.concatenate([np.log(np.maximum(zr, 1e-12)), np.log(np.maximum(np.array(zp).reshape(-1), 1e-12)),
                             np.log(np.maximum(pr, 1e-12)), np.log(np.maximum(np.array(pp).reshape(-1), 1e-12)),
                             [0.0]])
    # gain: least squares in log
    theta0[-1] = 0.0
    lm0 = _logmag(theta0, struct, s)
    theta0[-1] = np.log(10.0) * np.sum(sw ** 2 * (logm - lm0)) / np.sum(sw ** 2)
    lo, hi = bounds_log
    nf = len(theta0) - 1
    lb = np.concatenate([np.full(nf, lo), [-np.inf]])
    ub = np.concatenate([np.full(nf, hi), [np.inf]])
    theta0[:nf] = np.clip(theta0[:nf], lo + 1e-9, hi - 1e-9)

    def res(th):
        return sw * (_logmag(th, struct, s) - logm)

    if nf == 0:
        th = theta0
    else:
        sol = least_squares(res, theta0, bounds=(lb, ub), method="trf", x_scale="jac", max_nfev=400,
                            xtol=1e-12, ftol=1e-12, gtol=1e-12)
        th = sol.x
    return th, struct, float(np.sum(res(th) ** 2))


def fit_magnitude(omega: Any, magnitude: Any, order: int, *, weights: Any = None) -> DFit:
    """Fit a stable, minimum-phase, biproper ``H(s)`` of given order to ``|d(j omega)|``.

    Parameters
    ----------
    omega : array_like, shape (nw,)
        Frequencies, rad/s, strictly increasing, >= 0.
    magnitude : array_like, shape (nw,)
        Positive magnitudes ``|d(j omega)|`` (e.g. ``MuResult.d_magnitude(i)``).
    order : int
        Number of poles (= number of zeros), >= 0.
    weights : array_like, shape (nw,), optional
        Non-negative weights on the squared log-magnitude error (e.g. the μ upper bound,
        to fit best where μ is large). Default: uniform.

    Returns
    -------
    DFit
    """
    w, m, wt = _check(omega, magnitude, weights)
    if int(order) != order or order < 0:
        raise DataError(f"order must be an integer >= 0, got order={order!r}")
    order = int(order)
    if w.size < 2 * order + 1:
        raise DataError(f"order {order} needs at least {2 * order + 1} frequency points, got {w.size}")
    pos = w[w > 0]
    wc = float(np.exp(np.mean(np.log(pos)))) if pos.size else 1.0
    s = 1j * w / wc
    logm = np.log10(m)
    sw = np.sqrt(wt / np.sum(wt))
    if order == 0:
        k = 10 ** (np.sum(sw ** 2 * logm))
        num, den, zeros, poles = np.array([k]), np.array([1.0]), np.array([], complex), np.array([], complex)
    else:
        wmin = pos.min() / wc if pos.size else 1e-3
        wmax = w.max() / wc
        bounds_log = (np.log(min(wmin, 1.0) * 1e-3) * 2, np.log(max(wmax, 1.0) * 1e3) * 2)
        starts = []
        sk = _sk_initial((w / wc) ** 2, m, wt, order)
        if sk is not None:
            starts.append(sk)
        # log-spaced all-real pattern; zeros/poles interleaved according to the overall trend
        grid = np.exp(np.linspace(np.log(max(wmin, 1e-3)), np.log(max(wmax, 2 * max(wmin, 1e-3))), 2 * order))
        slope_up = logm[-1] >= logm[0]
        zz = -grid[0::2] if slope_up else -grid[1::2]
        pp = -grid[1::2] if slope_up else -grid[0::2]
        starts.append((zz.astype(complex), pp.astype(complex)))
        starts.append((pp.astype(complex), zz.astype(complex)))
        best = None
        for z0, p0 in starts:
            th, struct, cost = _refine(z0, p0, s, logm, sw, bounds_log)
            if best is None or cost < best[2]:
                best = (th, struct, cost)
        th, struct, _ = best
        zr, zp, pr, pp_, logk = _unpack(th, *struct)
        # back to unscaled s: (s/wc + a) -> (s + a wc)/wc ; (s^2/wc^2 + a s/wc + b) -> (s^2 + a wc s + b wc^2)/wc^2
        numn = _poly_from_factors(zr * wc, [(a * wc, b * wc * wc) for a, b in zp])
        denn = _poly_from_factors(pr * wc, [(a * wc, b * wc * wc) for a, b in pp_])
        num, den = np.exp(logk) * numn, denn
        zeros, poles = np.roots(num), np.roots(den)
    H = np.abs(np.polyval(num, 1j * w) / np.polyval(den, 1j * w))
    err_db = 20 * (np.log10(H) - logm)
    used = wt > 0
    max_db = float(np.max(np.abs(err_db[used])))
    rms_db = float(np.sqrt(np.sum(wt * err_db ** 2) / np.sum(wt)))
    if order > 0 and (np.any(np.real(poles) >= 0) or np.any(np.real(zeros) >= 0)):
        raise SynthesisError(f"dfit: order-{order} fit has a pole/zero in the closed RHP "
                             f"(max Re pole {np.max(np.real(poles)):.3e}, zero {np.max(np.real(zeros)):.3e})")
    return DFit(order=order, num=num, den=den, zeros=zeros, poles=poles, max_err_db=max_db, rms_err_db=rms_db,
                omega=w, magnitude=m)


def fit_scaling(omega: Any, magnitude: Any, *, order: int | None = None, tol_db: float = 1.0,
                max_order: int = 6, weights: Any = None, require_tol: bool = True) -> DFit:
    """Fit with a given order, or pick the smallest order ``<= max_order`` whose max error <= ``tol_db``.

    Parameters
    ----------
    omega, magnitude, weights : see :func:`fit_magnitude`
    order : int or None
        Fixed order; None selects automatically.
    tol_db : float
        Tolerance on the max log-magnitude error, dB (automatic selection).
    max_order : int
    require_tol : bool
        Raise SynthesisError when no order up to ``max_order`` meets ``tol_db``; if False,
        return the best fit with ``met_tolerance=False``.

    Returns
    -------
    DFit
    """
    if order is not None:
        f = fit_magnitude(omega, magnitude, order, weights=weights)
        return replace(f, met_tolerance=bool(f.max_err_db <= tol_db))
    if not (np.isfinite(tol_db) and tol_db > 0):
        raise DataError(f"tol_db must be > 0, got tol_db={tol_db!r}")
    w, _, _ = _check(omega, magnitude, weights)
    max_order = min(int(max_order), (w.size - 1) // 2)
    fits = []
    for n in range(0, max_order + 1):
        f = fit_magnitude(omega, magnitude, n, weights=weights)
        fits.append(f)
        if f.max_err_db <= tol_db:
            return f
    best = min(fits, key=lambda f: f.max_err_db)
    if require_tol:
        errs = ", ".join(f"order {f.order}: {f.max_err_db:.3g} dB" for f in fits)
        raise SynthesisError(f"dfit: no order <= {max_order} meets tol_db={tol_db} ({errs})")
    return replace(best, met_tolerance=False)


def fit_mu_scalings(result: Any, blocks: Sequence[int] | None = None, **kwargs) -> dict[int, DFit]:
    """Fit every scalar-D block of a :class:`lpv_design.synthesis.mu.MuResult` (except the reference).

    Parameters
    ----------
    result : MuResult
    blocks : indices of blocks to fit; default all scalar-D blocks whose D is not identically 1.
    **kwargs : passed to :func:`fit_scaling` (``order``, ``tol_db``, ``max_order``, ``weights``...).

    Returns
    -------
    dict block index -> DFit
    """
    if blocks is None:
        blocks = [i for i, b in enumerate(result.blocks)
                  if b.scalar_d and not np.allclose(result.d_magnitude(i), 1.0, rtol=1e-12)]
    return {i: fit_scaling(result.omega, result.d_magnitude(i), **kwargs) for i in blocks}


def block_scalings(blocks: Sequence[Any], fits: dict, *, n_extra_out: int = 0, n_extra_in: int = 0):
    """Block-diagonal scaling systems ``D_L(s)`` and ``D_R(s)^-1`` from fitted scalars.

    For a system ``M`` whose first rows/columns are the block channels (block order,
    rows by ``n_out``, columns by ``n_in``) followed by ``n_extra_out`` / ``n_extra_in``
    other channels, the scaled system is ``D_L M D_R^-1`` with

    * ``D_L  = blockdiag(h_i(s) I_{n_out_i}, ..., I_{n_extra_out})``,
    * ``D_R^-1 = blockdiag(h_i(s)^-1 I_{n_in_i}, ..., I_{n_extra_in})``,

    ``h_i`` the fit of block ``i`` (identity for blocks without a fit). Both are
    stable (minimum-phase fits), so the scaling keeps stability.

    Parameters
    ----------
    blocks : block specs (see :func:`lpv_design.synthesis.mu.as_blocks`)
    fits : dict block index -> DFit
    n_extra_out, n_extra_in : int

    Returns
    -------
    (control.StateSpace, control.StateSpace)
        ``D_L`` (square, rows of M) and ``D_R^-1`` (square, columns of M).
    """
    import control

    bl = as_blocks(blocks)
    for i in fits:
        if not -len(bl) <= i < len(bl):
            raise DataError(f"fits has block index {i}, but there are {len(bl)} blocks")
        if not bl[i].scalar_d:
            raise DataError(f"block {i} ({bl[i].kind}, size {bl[i].size}) has a matrix D: scalar fits do not apply")
    fits = {i % len(bl): f for i, f in fits.items()}

    def diag(parts):
        parts = [p for p in parts if p.ninputs > 0]
        out = parts[0]
        for p in parts[1:]:
            out = control.append(out, p)
        return out

    def static(k):
        return control.ss(np.zeros((0, 0)), np.zeros((0, k)), np.zeros((k, 0)), np.eye(k))

    left, right = [], []
    for i, b in enumerate(bl):
        f = fits.get(i)
        for n, side, inv in ((b.n_out, left, False), (b.n_in, right, True)):
            if f is None or f.order == 0 and f.gain == 1.0:
                side.append(static(n))
            else:
                h = f.inverse_ss() if inv else f.ss()
                side.append(diag([h] * n))
    if n_extra_out:
        left.append(static(int(n_extra_out)))
    if n_extra_in:
        right.append(static(int(n_extra_in)))
    return diag(left), diag(right)
