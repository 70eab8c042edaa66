"""Exact discretisation of LTI models for fixed-step simulation and runtimes."""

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
