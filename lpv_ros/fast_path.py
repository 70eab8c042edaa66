"""Fast path of the scheduled controller: a discrete-time LFT precomputed at load.

The exact path (:meth:`lpv_ros.runtime.ControllerRuntime.discretised` with
``discretisation="exact"``) closes ``Theta`` on the continuous LFT and takes
a matrix exponential every time theta changes (~1 ms). Here the LFT is
discretised once, so each sample only closes ``Theta`` on small matrices:

* state update: the one-stage scheme of :mod:`lpv_design.discretize`, ``E d
  = dt (A(theta) (x + Lam d) + B(theta) u)``, ``x+ = x + d``, with weights
  ``(E, Lam)`` fitted (least squares) to the zero-order hold of the frozen
  ``A(theta)`` on a 7-point-per-axis grid of the envelope. With ``G0 = dt (E
  - dt A0 Lam)^-1`` (``A0`` = the file's ``A``, ``Theta = 0``) this is the
  discrete LFT::

      x+ = (I + G0 A0) x + G0 Bb w + G0 Bu u
      z  = Cb (I + Lam G0 A0) x + (Dbb + Cb Lam G0 Bb) w + (Dbu + Cb Lam G0 Bu) u,  w = Theta z

  (the block outputs read at the interpolated state ``x + Lam d``). Closing
  ``Theta`` on it is *exactly* :func:`lpv_design.discretize.fitted_step` of
  the frozen controller (derivation in docs/nodes.md, identity tested to
  1e-12); poles far beyond Nyquist map to ~0 as under the hold (neither
  warped nor kept as lightly damped modes);
* output: ``delta = C(theta) x + D(theta) u`` from the continuous LFT
  (unchanged, as in the exact path);
* per sample: every entry of ``[[Phi, Gamma], [C, D]](theta)`` is a ratio of
  polynomials of degree ``r_i`` in ``theta_i`` (``r_i`` = block repetitions)
  with denominator ``det(I - D_bb Theta)`` of its LFT. The numerators and
  denominators are interpolated once in a tensor Chebyshev basis on
  Chebyshev-Lobatto nodes (exact for polynomials of that degree) and
  evaluated in cosine form (``T_k(t) = cos(k arccos t)``, products of cosines
  as sums), so a sample costs ``arccos`` of theta, one small phase product,
  one ``cos`` and one vector-matrix product -- no solve, no Python loop. The
  result is one ``(n + 3) x (n + 3)`` matrix holding the numerators and both
  determinants (:func:`augmented`): the runtime's state update and output are
  then a single product with ``[x; u; 1]``.

:func:`check_fast_path` compares the fast path against the exact zero-order
hold on a 6-point-per-axis theta grid of the envelope (frequency responses,
stability, the interpolated closure against direct closure); the runtime uses
the fast path only when the check passes and otherwise says why
(``ControllerRuntime.discretisation_note``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import product

import numpy as np

from lpv_design.discretize import fitted_step, fitted_weights, zoh
from lpv_design.errors import WellPosednessError
from lpv_design.lft import ILL_POSED_COND

__all__ = ["DiscreteLFT", "AccuracyCheck", "check_fast_path", "augmented", "scaled",
           "RESPONSE_TOLERANCE"]

#: largest relative frequency-response difference to the exact zero-order hold (any
#: theta of the check grid, any input channel, 1e-3..0.5 x Nyquist) for the fast path
RESPONSE_TOLERANCE = 0.03
#: largest relative difference of the interpolated closure to the direct closure
CLOSURE_TOLERANCE = 1e-9
#: theta values per block of the grid the scheme's weights are fitted on
FIT_GRID = tuple(np.linspace(-1.0, 1.0, 7))
#: theta values per block of the check grid (off the fit grid and the interpolation
#: nodes except +-1)
CHECK_GRID = tuple(np.linspace(-1.0, 1.0, 6))
#: frequencies of the response check, fractions of the Nyquist frequency
CHECK_BAND = (1e-3, 0.5)
CHECK_FREQUENCIES = 40
#: a response below this fraction of the channel's peak over the band counts as this much
#: (relative errors in a response dip say little: a lightly damped pair of a designed
#: controller put a 1.8 %-of-peak notch in its pitch-rate channel)
RESPONSE_FLOOR = 0.1
#: smallest determinant of ``I - D_bb Theta`` accepted per sample (1 at the centre)
MIN_DET = 1e-12


def _closure(S_xu, S_b, Z_xu, Z_b, th):
    """``S_xu + S_b Theta (I - Z_b Theta)^-1 Z_xu`` and ``det(I - Z_b Theta)``."""
    if th.size == 0:
        return S_xu.copy(), 1.0
    W = np.eye(th.size) - Z_b * th[None, :]
    cond = np.linalg.cond(W)
    if not cond < ILL_POSED_COND:
        raise WellPosednessError(f"I - D_bb Theta has condition number {cond:.3e}")
    return S_xu + S_b @ (np.linalg.solve(W, Z_xu) * th[:, None]), float(np.linalg.det(W))


def _cosine_form(degrees, coef):
    """``(P, W)`` with ``cos(P @ arccos(theta)) @ W`` equal to the tensor Chebyshev sum
    ``sum_k T_k1(theta_1) ... T_knb(theta_nb) coef[k]`` (``k`` in C order) for theta in
    ``[-1, 1]^nb``.

    ``T_k(t) = cos(k arccos t)`` and ``prod_j cos(a_j) = 2^(1 - nb) sum_s cos(a_1 + s_2 a_2
    + ... + s_nb a_nb)`` over the sign patterns ``s``: the tensor Chebyshev sum becomes
    one cosine per (sign pattern, multi-index).
    """
    nb = len(degrees)
    if nb == 0:
        return np.zeros((1, 0)), coef.copy()
    idx = np.array(list(product(*(range(r + 1) for r in degrees))), dtype=float)
    signs = np.array([(1.0,) + s for s in product((1.0, -1.0), repeat=nb - 1)])
    P = np.vstack([idx * s[None, :] for s in signs])
    W = np.vstack([coef] * len(signs)) / len(signs)
    return np.ascontiguousarray(P), np.ascontiguousarray(W)


class DiscreteLFT:
    """The discrete-time LFT of a loaded controller at sample time ``dt``, and its
    interpolated closure (see module docstring).

    Parameters
    ----------
    ctrl : lpv_ros.runtime.LoadedController
    dt : float
        Sample time, s. A discrete controller file (``ctrl.dt`` set, equal to
        ``dt``) is used as it is.

    Raises
    ------
    WellPosednessError
        The discrete LFT is not well posed at an interpolation node.
    numpy.linalg.LinAlgError
        The weights cannot be fitted (a mode aliased onto the sampling frequency).
    """

    def __init__(self, ctrl, dt):
        self.ctrl = ctrl
        self.dt = float(dt)
        n = ctrl.nstates
        self.n = n
        B = np.hstack([ctrl.Bb, ctrl.Bu])
        nb = ctrl.Bb.shape[1]
        if ctrl.dt is None:
            from lpv_ros.runtime import frozen_matrices  # here: lpv_ros.runtime imports this module

            self.E, self.Lam = fitted_weights(
                [frozen_matrices(ctrl, th)[0] for th in product(*(FIT_GRID for _ in
                                                                   ctrl.blocks))], self.dt)
            Phi0, Gam0 = fitted_step(ctrl.A, B, self.dt, self.E, self.Lam)
            CL = ctrl.Cb @ self.Lam
            Cdb = ctrl.Cb + CL @ (Phi0 - np.eye(n))
            Ddb = np.hstack([ctrl.Dbb, ctrl.Dbu]) + CL @ Gam0
        else:
            self.E = self.Lam = None
            Phi0, Gam0 = ctrl.A, B
            Cdb, Ddb = ctrl.Cb, np.hstack([ctrl.Dbb, ctrl.Dbu])
        #: (S_xu, S_b, Z_xu, Z_b) of the state-update LFT and of the output LFT
        self.state_lft = (np.hstack([Phi0, Gam0[:, nb:]]), Gam0[:, :nb],
                          np.hstack([Cdb, Ddb[:, nb:]]), Ddb[:, :nb])
        self.output_lft = (np.hstack([ctrl.Cy, ctrl.Dyu]), ctrl.Dyb,
                           np.hstack([ctrl.Cb, ctrl.Dbu]), ctrl.Dbb)
        self.degrees = tuple(ctrl.sizes)
        self._sizes = np.asarray(ctrl.sizes, dtype=int)
        self._fit()

    # ------------------------------------------------------------ direct closure
    def direct(self, theta):
        """``[[Phi, Gamma], [C, D]]`` at ``theta`` by direct closure (solves), and the two
        determinants ``det(I - D_bb Theta)`` (state-update LFT, output LFT).

        Raises
        ------
        WellPosednessError
            ``I - D_bb Theta`` of either LFT is (numerically) singular.
        """
        th = np.repeat(np.asarray(theta, dtype=float), self._sizes)
        top, d_state = _closure(*self.state_lft, th)
        bottom, d_out = _closure(*self.output_lft, th)
        return np.vstack([top, bottom]), d_state, d_out

    # ------------------------------------------------------------ interpolation
    def _fit(self):
        n = self.n
        m = n + 3
        nodes = [np.cos(np.pi * np.arange(r + 1) / r) if r else np.zeros(1)
                 for r in self.degrees]
        shape = tuple(len(x) for x in nodes)
        F = np.zeros(shape + (m, m))
        for idx in product(*(range(s) for s in shape)):
            theta = [nodes[i][j] for i, j in enumerate(idx)]
            try:
                M, d_state, d_out = self.direct(theta)
            except WellPosednessError as exc:
                raise WellPosednessError(f"discrete LFT at theta={np.round(theta, 6).tolist()}: "
                                         f"{exc}") from None
            F[idx] = augmented(M, d_state, d_out)
        coef = F.reshape(shape + (m * m,))
        for axis, x in enumerate(nodes):
            V = np.polynomial.chebyshev.chebvander(x, len(x) - 1)
            coef = np.moveaxis(np.tensordot(np.linalg.inv(V), coef, axes=(1, axis)), 0, axis)
        self._coef = np.ascontiguousarray(coef.reshape(-1, m * m))
        self._shape = (m, m)
        self._phase, self._coef_cos = _cosine_form(self.degrees, self._coef)

    def numerators(self, theta, out=None):
        """Augmented closure at ``theta`` (each in ``[-1, 1]``), flattened (row major): the
        ``(n + 3) x (n + 3)`` matrix of :func:`augmented` with ``[[Phi, Gamma]]`` times
        ``det_state = det(I - D_bb Theta)`` of the state-update LFT and ``[[C, D]]`` times
        ``det_out`` of the output LFT, the determinants in its last column.

        Parameters
        ----------
        theta : sequence of float
        out : ndarray, optional
            C-contiguous float buffer of ``(n + 3)^2`` entries written in place (returned).

        Raises
        ------
        WellPosednessError
            A determinant ``det(I - D_bb Theta)`` is at or below :data:`MIN_DET`
            (it is 1 at the centre and cannot change sign while well posed).
        """
        # cosine form of the Chebyshev sum: four numpy calls, no Python loop (theta is in
        # [-1, 1]: the runtime clamps it); ndarray.dot: a third of matmul's call overhead
        v = np.cos(self._phase.dot(np.arccos(theta))).dot(self._coef_cos, out=out)
        m = self.n + 3
        d_state, d_out = v.item(m * m - m - 1), v.item(m * m - 1)
        if not (d_state > MIN_DET and d_out > MIN_DET):
            raise WellPosednessError(f"I - D_bb Theta is singular at theta={list(theta)} "
                                     f"(determinants {d_state:.3e}, {d_out:.3e})")
        return v

    def matrices(self, theta):
        """``[[Phi, Gamma], [C, D]]`` (``(n + 1) x (n + 2)``) at ``theta`` from the
        interpolated closure (raises like :meth:`numerators`)."""
        return scaled(self.numerators(theta).reshape(self._shape), self.n)


def augmented(M, d_state=1.0, d_out=1.0):
    """The runtime's per-theta matrix: ``[[Phi, Gamma], [C, D]]`` (``M``, ``(n + 1) x (n +
    2)``) as ``(n + 3) x (n + 3)``::

        [[d_state Phi, d_state Gamma, 0      ],
         [d_out C,     d_out D,       0      ],
         [0,           0,             d_state],
         [0,           0,             d_out  ]]

    so that one product with ``[x; u; 1]`` gives the unscaled next state and output and
    the two scalings (:func:`scaled` undoes it).
    """
    n = M.shape[0] - 1
    A = np.zeros((n + 3, n + 3))
    A[:n, :n + 2] = M[:n] * d_state
    A[n, :n + 2] = M[n] * d_out
    A[n + 1, n + 2] = d_state
    A[n + 2, n + 2] = d_out
    return A


def scaled(N, n):
    """``[[Phi, Gamma], [C, D]]`` from an :func:`augmented` matrix ``N`` of ``n`` states."""
    return np.vstack([N[:n, :n + 2] / N[n + 1, n + 2], N[n:n + 1, :n + 2] / N[n + 2, n + 2]])


@dataclass(frozen=True)
class AccuracyCheck:
    """Outcome of :func:`check_fast_path`.

    Attributes
    ----------
    passed : bool
    response_error : float
        Largest relative frequency-response difference to the exact zero-order hold.
    closure_error : float
        Largest relative difference of the interpolated to the direct closure.
    worst_theta : tuple
        Grid point of ``response_error``.
    reason : str
        Why the check failed ("" when it passed).
    """

    passed: bool
    response_error: float
    closure_error: float
    worst_theta: tuple
    reason: str = ""

    def describe(self):
        """One line for logs and /diagnostics."""
        text = (f"response error {100 * self.response_error:.3g} % (limit "
                f"{100 * RESPONSE_TOLERANCE:g} %), closure error {self.closure_error:.2g}")
        return text if self.passed else f"{self.reason}; {text}"


def _responses(Phi, Gam, C, D, z):
    """Frequency responses ``D + C (zI - Phi)^-1 Gam`` at the points ``z``, shape (len(z), m)."""
    n = Phi.shape[0]
    if n == 0:
        return np.broadcast_to(D[0].astype(complex), (z.size, D.shape[1]))
    Z = z[:, None, None] * np.eye(n)[None] - Phi[None]
    return D[0][None, :] + np.einsum("j,fjm->fm", C[0], np.linalg.solve(Z, Gam[None]))


def check_fast_path(dlft, grid=CHECK_GRID):
    """Compare the fast path with the exact zero-order hold over the envelope.

    At every ``theta`` of ``grid`` (per block; the full tensor grid): the frozen
    controller's exact discretisation (``zoh`` of ``frozen_matrices``) against
    :meth:`DiscreteLFT.matrices` -- frequency responses of both input channels at
    :data:`CHECK_FREQUENCIES` log-spaced frequencies in :data:`CHECK_BAND`
    (relative error, responses below :data:`RESPONSE_FLOOR` of the channel's peak
    counted as that floor), stability (the fast ``Phi`` must be Schur where the
    exact one is), and the interpolated closure against :meth:`DiscreteLFT.direct`.

    Returns
    -------
    AccuracyCheck
    """
    from lpv_ros.runtime import frozen_matrices  # here: lpv_ros.runtime imports this module

    ctrl, dt, n = dlft.ctrl, dlft.dt, dlft.n
    w = math.pi / dt * np.logspace(math.log10(CHECK_BAND[0]), math.log10(CHECK_BAND[1]),
                                   CHECK_FREQUENCIES)
    z = np.exp(1j * w * dt)
    resp = clos = 0.0
    worst = ()
    for theta in product(*(grid for _ in ctrl.blocks)):
        try:
            A, B, C, D = frozen_matrices(ctrl, theta)
            fast = dlft.matrices(theta)
            ref, _, _ = dlft.direct(theta)
        except WellPosednessError as exc:
            return AccuracyCheck(False, math.inf, math.inf, tuple(theta),
                                 f"not well posed at theta={np.round(theta, 3).tolist()}: {exc}")
        scale = max(1.0, float(np.max(np.abs(ref))))
        clos = max(clos, float(np.max(np.abs(fast - ref))) / scale)
        Pf, Gf = fast[:n, :n], fast[:n, n:]
        Pz, Gz = zoh(A, B, dt) if ctrl.dt is None else (A, B)
        rho_f = float(np.max(np.abs(np.linalg.eigvals(Pf)))) if n else 0.0
        rho_z = float(np.max(np.abs(np.linalg.eigvals(Pz)))) if n else 0.0
        if rho_f >= 1.0 > rho_z:
            return AccuracyCheck(False, math.inf, clos, tuple(theta),
                                 f"fast path unstable at theta={np.round(theta, 3).tolist()} "
                                 f"(spectral radius {rho_f:.6f}, exact {rho_z:.6f})")
        Kf = _responses(Pf, Gf, C, D, z)
        Kz = _responses(Pz, Gz, C, D, z)
        floor = np.maximum(RESPONSE_FLOOR * np.max(np.abs(Kz), axis=0), 1e-300)
        err = float(np.max(np.abs(Kf - Kz) / np.maximum(np.abs(Kz), floor[None, :])))
        if err > resp:
            resp, worst = err, tuple(float(t) for t in theta)
    if clos > CLOSURE_TOLERANCE:
        return AccuracyCheck(False, resp, clos, worst, f"interpolated closure differs from the "
                             f"direct closure by {clos:.3g} (> {CLOSURE_TOLERANCE:g})")
    if not resp <= RESPONSE_TOLERANCE:
        return AccuracyCheck(False, resp, clos, worst, f"fast path response differs from the "
                             f"exact zero-order hold beyond the limit (worst at theta="
                             f"{np.round(worst, 3).tolist()})")
    return AccuracyCheck(True, resp, clos, worst)
