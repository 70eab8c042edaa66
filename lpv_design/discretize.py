"""Discretisation of LTI models for fixed-step simulation and runtimes.

* :func:`zoh`: exact zero-order hold (one matrix exponential).
* :func:`fitted_weights`, :func:`fitted_step`: a one-stage implicit scheme
  whose two weight matrices are fitted to the zero-order hold of a set of
  matrices (used by the scheduled-controller fast path,
  :mod:`lpv_ros.fast_path`; derivation in docs/nodes.md).

The fitted scheme advances ``x+ = x + d`` with::

    E d = dt (A (x + Lam d) + B u),   i.e.   d = G (A x + B u),  G = dt (E - dt A Lam)^-1

while the hold has ``G = dt phi1(dt A)``, ``phi1(a) = (e^a - 1)/a``. For
constant ``(E, Lam)`` the scheme of ``A = A0 + Bb Q(theta) Cb`` is an LFT in
``theta`` (the block channels are read at ``x + Lam d``), which is what makes
it cheap for a scheduled controller. ``E = I, Lam = I/2`` is the trapezoidal
rule with held input; a single sample ``A0`` gives ``G = dt phi1(dt A0)``
exactly; modes far beyond Nyquist get ``E -> 0``, ``Lam -> 1`` (the
quasi-steady state the hold reaches within one step).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg


def zoh(A, B, dt):
    """Zero-order-hold discretisation ``(Phi, Gamma)`` via one matrix exponential.

    ``expm([[A, B], [0, 0]] dt) = [[Phi, Gamma], [0, I]]``: exact for inputs
    held constant over each step.

    Parameters
    ----------
    A : (n, n) array
    B : (n, m) array
    dt : float
        Step, s.

    Returns
    -------
    Phi : (n, n) ndarray
    Gamma : (n, m) ndarray
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * dt
    M[:n, n:] = B * dt
    E = scipy.linalg.expm(M)
    return E[:n, :n], E[:n, n:]


def fitted_weights(samples, dt):
    """Weights ``(E, Lam)`` of the scheme fitted to the zero-order hold of ``samples``.

    Linear least squares over the samples ``A_k``: minimise ``sum_k ||phi1(dt A_k)
    (E - dt A_k Lam) - I||_F^2``, the first-order relative error of the scheme's
    ``G_k`` against the hold's ``dt phi1(dt A_k)`` (``G_k^-1 = (E - dt A_k Lam)/dt``).
    Directions of ``Lam`` that no sample constrains get the minimum-norm value 0.

    Parameters
    ----------
    samples : sequence of (n, n) arrays
        E.g. a scheduled controller's frozen ``A(theta)`` on a grid of its envelope.
    dt : float
        Step, s.

    Returns
    -------
    E, Lam : (n, n) ndarray

    Raises
    ------
    numpy.linalg.LinAlgError
        When ``phi1(dt A_k)`` is singular for a sample (an eigenvalue at a non-zero
        multiple of ``2 pi i / dt``: a mode aliased onto the sampling frequency).
    """
    samples = [np.asarray(A, dtype=float) for A in samples]
    n = samples[0].shape[0]
    rows = []
    for A in samples:
        p1 = zoh(A, np.eye(n), dt)[1] / dt
        cond = np.linalg.cond(p1) if n else 1.0
        if not cond < 1e12:
            raise np.linalg.LinAlgError(f"phi1(dt A) is singular (condition number "
                                        f"{cond:.3g}): a mode at a multiple of the "
                                        f"sampling frequency")
        rows.append(np.hstack([p1, -dt * p1 @ A]))
    X = np.linalg.lstsq(np.vstack(rows), np.vstack([np.eye(n)] * len(samples)),
                        rcond=None)[0]
    return X[:n], X[n:]


def fitted_step(A, B, dt, E, Lam):
    """``(Phi, Gamma)`` of the fitted scheme for the frozen system ``(A, B)``.

    ``x+ = x + dt (E - dt A Lam)^-1 (A x + B u)``: the direct discretisation of
    one frozen system (the fast path closes a precomputed discrete LFT
    instead; the tests check that both agree).

    Returns
    -------
    Phi : (n, n) ndarray
    Gamma : (n, m) ndarray
    """
    A = np.asarray(A, dtype=float)
    G = dt * np.linalg.inv(E - dt * A @ Lam)
    return np.eye(A.shape[0]) + G @ A, G @ np.asarray(B, dtype=float)
