"""ROS-free scheduled-controller runtime (the exact code ``scheduler_node`` runs).

A controller file (``lpv-lft/1``, ``kind: controller``) holds an LTI ``K`` and
scheduling blocks (any names, e.g. ``mach`` and ``altitude``, each with its
``units``, ``center`` and ``half_range``); the scheduled controller is
``Fl(K, Theta(theta))`` -- in this code base's storage convention (block
channels first) that is ``K.close({...})`` / :func:`frozen_matrices` below.

Per sample ``k`` (period ``dt``) :meth:`ControllerRuntime.step` does:

1. ``theta_i = clip((p_i - center_i) / half_range_i, -1, 1)`` from the
   measured scheduling values, a mapping block name -> SI value (``sched``,
   e.g. ``{"mach": 0.6, "altitude": 4572.0}``), each converted into its
   block's units first (``p_i = f_i sched[name_i]``, :mod:`lpv_design.units`:
   e.g. m -> ft for a block in ``units: ft``; a block in units without a known
   conversion is refused at load); ``clamped`` tells whether a clip was active.
2. Discretised controller at ``theta``, by one of two paths
   (``discretisation``):

   * ``"exact"``: frozen controller ``(A, B, C, D)(theta)`` (closed-form
     upper LFT, checked against :meth:`LFTSystem.close` in the tests) and its
     zero-order-hold discretisation ``Phi = e^{A dt}``, ``Gamma = int_0^dt
     e^{A s} ds B`` from one matrix exponential of ``[[A, B], [0, 0]] dt``:
     exact for frozen ``theta`` and inputs held over the sample (~1 ms);
   * ``"auto"`` (default): the fast path (:mod:`lpv_ros.fast_path`): a
     discrete-time LFT precomputed at load, closed at ``theta`` by an
     interpolated rational formula (tens of us), with weights fitted to the
     zero-order hold over the envelope; it is used only when
     :func:`lpv_ros.fast_path.check_fast_path` passes at load, otherwise the
     exact path runs and ``discretisation_note`` says why.

   The result is cached: it is recomputed when ``max |theta -
   theta_cached| > theta_tolerance`` (default 0: recompute whenever theta
   changes at all). A discrete-time controller file must have ``dt`` equal
   to the runtime's (its own matrices are used on both paths).
3. ``delta = C x + D u`` with ``u = [pitch_rate_cmd, pitch_rate]`` (rad/s,
   ordered as in the file), the elevator deviation from trim [rad].
4. ``trim`` = multilinear interpolation of the file's ``trim`` schedule
   (``values.elevator_cmd`` over ``grid`` axes in the blocks' physical units,
   evaluated at the clamped scheduling values, held constant beyond the grid);
   0 when the file has no ``trim``.
5. ``total = trim + delta`` limited to ``[-magnitude, +magnitude]`` and to a
   rate of ``rate`` rad/s (``|total_k - total_{k-1}| <= rate dt``).
6. State update with anti-windup by *conditioning on the limited output*
   (observer form): ``x+ = Phi x + Gamma u + L (delta_applied - delta)``,
   where ``delta_applied = total - trim``. ``L`` is the Kalman gain of ``(Phi,
   C)`` with ``Q = I``, ``R = aw_r``: at the first limited sample the
   steady-state gain (stabilising solution of the discrete Riccati equation,
   ``Phi - L C`` Schur, checked), then one step of the Riccati recursion per
   limited sample (:func:`riccati_step`; at frozen theta it stays at the
   steady state, as theta moves it follows at O(n^3) products instead of a
   Riccati solve per sample). While the output is limited the controller
   state is driven by the deflection actually applied and stays bounded. When
   no limit is active the correction is exactly zero (the linear controller).

Bumpless transfer (:meth:`ControllerRuntime.align`): the state is moved by the
minimum-norm change that makes the controller output at the current inputs
equal a target (the deviation currently applied). Used on resume after a
fail-safe hold and on hot reload (:meth:`ControllerRuntime.reloaded`).
"""

from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import scipy.linalg
from scipy.linalg.blas import dger

from lpv_design.errors import LPVError, ModelFileError, WellPosednessError
from lpv_design.io import LFTFile, read_lft
from lpv_design.discretize import zoh
from lpv_design.lft import ILL_POSED_COND
from lpv_design.units import DEG, block_si_factors
from lpv_ros.fast_path import DiscreteLFT, augmented, check_fast_path, scaled

#: physical input names of a pitch-rate controller file, and its output
INPUT_NAMES = ("pitch_rate_cmd", "pitch_rate")
OUTPUT_NAME = "elevator_cmd"
#: values of ``ControllerRuntime(discretisation=...)``
DISCRETISATIONS = ("auto", "exact")


class RuntimeControllerError(LPVError, RuntimeError):
    """The runtime cannot use a controller at some operating point (names it)."""


@dataclass(frozen=True)
class Limits:
    """Output limits on the *total* elevator deflection.

    Parameters
    ----------
    magnitude : float
        ``|total| <= magnitude`` [rad] (``inf`` = none). Default 25 deg.
    rate : float
        ``|d total / dt| <= rate`` [rad/s] (``inf`` = none). Default 60 deg/s.
    """

    magnitude: float = 25.0 * DEG
    rate: float = 60.0 * DEG

    def __post_init__(self):
        for name in ("magnitude", "rate"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0 and not math.isnan(v)):
                raise ValueError(f"Limits.{name} must be > 0 (inf allowed), got {v!r}")


class StepResult(NamedTuple):
    """What one controller sample produced (SI units; a named tuple: cheap to create)."""

    elevator: float          #: total deflection command, rad (trim + applied deviation)
    delta: float             #: applied deviation from trim, rad
    delta_linear: float      #: unlimited controller output C x + D u, rad
    trim: float              #: trim elevator at the (clamped) condition, rad
    theta: tuple             #: normalised scheduling values used (clamped), per block
    clamped: bool            #: a scheduling value was outside the envelope
    limited: bool            #: a magnitude or rate limit was active
    recomputed: bool         #: the frozen discretisation was recomputed this sample


@dataclass(frozen=True)
class TrimSchedule:
    """Multilinear table of the trim elevator over scheduling variables.

    Parameters
    ----------
    parameters : tuple of str
        Block names of the axes.
    axes : tuple of ndarray
        Strictly increasing physical grid values per axis.
    table : ndarray
        Shape ``tuple(len(a) for a in axes)``, rad.
    """

    parameters: tuple
    axes: tuple
    table: np.ndarray

    @classmethod
    def from_file(cls, lf: LFTFile, signal=OUTPUT_NAME):
        """The ``trim`` schedule of ``signal`` in a file, or None when the file has none.

        Parameters
        ----------
        lf : LFTFile
        signal : str
            Key of the table in ``trim.values`` (a controller's output
            ``elevator_cmd``; a plant model's control input).

        Raises
        ------
        ModelFileError
            The file has a ``trim`` without a table for ``signal``.
        """
        if lf.trim is None:
            return None
        values = lf.trim["values"]
        if signal not in values:
            raise ModelFileError(f"{lf.path}: field 'trim.values': has no {signal!r} "
                                 f"table (keys {sorted(values)}); the runtime needs the trim "
                                 f"of {signal!r}")
        axes = tuple(np.asarray(a, dtype=float) for a in lf.trim["grid"])
        return cls(tuple(lf.trim["parameters"]), axes,
                   np.asarray(values[signal], dtype=float))

    def __post_init__(self):
        # plain Python copies for the per-sample evaluation (no numpy call per sample)
        object.__setattr__(self, "_axes", tuple(tuple(float(v) for v in a) for a in self.axes))
        object.__setattr__(self, "_table", self.table.tolist())

    def __call__(self, point):
        """Interpolated value at ``point`` (mapping block name -> physical value), rad."""
        cell = []
        for axis, name in zip(self._axes, self.parameters):
            x = float(point[name])
            n = len(axis)
            if n == 1:
                cell.append((0, 0.0))
            elif x <= axis[0]:
                cell.append((0, 0.0))
            elif x >= axis[-1]:
                cell.append((n - 2, 1.0))
            else:
                i = bisect.bisect_right(axis, x) - 1
                cell.append((i, (x - axis[i]) / (axis[i + 1] - axis[i])))
        return float(_multilinear(self._table, cell))


def _multilinear(table, cell):
    """Multilinear interpolation of a nested list ``table`` in the cell ``[(i, w), ...]``
    (index and weight per axis, outermost first): only the cell's corners are read."""
    if not cell:
        return table
    (i, w), rest = cell[0], cell[1:]
    low = _multilinear(table[i], rest)
    if w == 0.0:
        return low
    return (1.0 - w) * low + w * _multilinear(table[i + 1], rest)


@dataclass(frozen=True, eq=False)
class LoadedController:
    """A validated pitch-rate controller file, partitioned for fast frozen evaluation.

    Attributes
    ----------
    path, name : str
    blocks : tuple of Block
        Scheduling blocks (any names and units).
    sizes : tuple of int
        Repetitions per block.
    si_factors : tuple of float
        Per block: ``value in the block's units = factor * SI value``
        (:func:`lpv_design.units.si_to_units_factor`).
    A, Bb, Bu, Cb, Dbb, Dbu, Cy, Dyb, Dyu : ndarray
        Partition of ``M``: ``b`` = block channels, ``u`` = physical inputs
        reordered to :data:`INPUT_NAMES`, ``y`` = the elevator output.
    dt : float or None
        None for continuous time.
    trim : TrimSchedule or None
    """

    path: str
    name: str
    blocks: tuple
    sizes: tuple
    A: np.ndarray
    Bb: np.ndarray
    Bu: np.ndarray
    Cb: np.ndarray
    Dbb: np.ndarray
    Dbu: np.ndarray
    Cy: np.ndarray
    Dyb: np.ndarray
    Dyu: np.ndarray
    dt: float | None
    trim: TrimSchedule | None
    si_factors: tuple
    lft_file: LFTFile = field(repr=False)

    @property
    def nstates(self):
        return self.A.shape[0]

    @property
    def scheduling_names(self):
        """Block names in file order: the keys of the ``sched`` mappings."""
        return tuple(b.name for b in self.blocks)

    @property
    def envelope(self):
        """``{block name: (low, high)}`` physical scheduling envelope (|theta| <= 1)."""
        return {b.name: (b.center - b.half_range, b.center + b.half_range) for b in self.blocks}


def load_controller(source) -> LoadedController:
    """Read and validate a controller file for the runtime.

    Parameters
    ----------
    source : str, Path or LFTFile

    Raises
    ------
    ModelFileError
        Bad file (from :func:`lpv_design.io.read_lft`), wrong kind, inputs
        other than ``pitch_rate_cmd``/``pitch_rate``, outputs other than
        ``elevator_cmd``, uncertainty blocks, a scheduling block in units
        without a known conversion from SI (:mod:`lpv_design.units`), a bad
        trim schedule, or a controller that is not well posed at the envelope
        centre.
    """
    lf = source if isinstance(source, LFTFile) else read_lft(source)
    where = lf.path or "<controller>"
    if lf.kind != "controller":
        raise ModelFileError(f"{where}: field 'kind': expected 'controller', got {lf.kind!r}")
    lft = lf.lft
    in_names = [s.name for s in lft.inputs]
    out_names = [s.name for s in lft.outputs]
    if sorted(in_names) != sorted(INPUT_NAMES):
        raise ModelFileError(f"{where}: field 'inputs': expected exactly {list(INPUT_NAMES)} "
                             f"(rad/s), got {in_names}")
    if out_names != [OUTPUT_NAME]:
        raise ModelFileError(f"{where}: field 'outputs': expected [{OUTPUT_NAME!r}] (rad), "
                             f"got {out_names}")
    for b in lft.blocks:
        if not b.is_scheduling:
            raise ModelFileError(f"{where}: field 'blocks': block {b.name!r} is an uncertainty "
                                 f"block ({b.kind}); a controller may only have scheduling "
                                 f"blocks")
    nb_in, nb_out = lft.n_block_in, lft.n_block_out
    perm = [lft.input_index(n) for n in INPUT_NAMES]
    B, C, D = lft.B, lft.C, lft.D
    Bu = B[:, nb_in:][:, perm]
    Dbu = D[:nb_out, nb_in:][:, perm]
    Dyu = D[nb_out:, nb_in:][:, perm]
    if lft.dt is not None and lft.dt <= 0:
        raise ModelFileError(f"{where}: field 'dt': must be > 0, got {lft.dt}")
    trim = TrimSchedule.from_file(lf)
    factors = block_si_factors(lft.blocks, where)
    loaded = LoadedController(
        path=str(lf.path), name=lf.name, blocks=tuple(lft.blocks),
        sizes=tuple(b.size for b in lft.blocks), A=lft.A, Bb=B[:, :nb_in], Bu=Bu,
        Cb=C[:nb_out], Dbb=D[:nb_out, :nb_in], Dbu=Dbu, Cy=C[nb_out:], Dyb=D[nb_out:, :nb_in],
        Dyu=Dyu, dt=lft.dt, trim=trim, si_factors=factors, lft_file=lf)
    try:
        frozen_matrices(loaded, tuple(0.0 for _ in loaded.blocks))
    except WellPosednessError as exc:
        raise ModelFileError(f"{where}: controller is not well posed at the envelope centre: "
                             f"{exc}") from None
    return loaded


def block_point(names, factors, sched):
    """``{name: value in the block's units}`` from a mapping name -> SI value.

    Raises
    ------
    ValueError
        A block without a value in ``sched`` or a value that is not finite (names it).
    """
    return {name: _si_value(sched, name) * f for name, f in zip(names, factors)}


def _si_value(sched, name):
    """``float(sched[name])``, finite (raises like :func:`block_point`)."""
    try:
        v = float(sched[name])
    except KeyError:
        raise ValueError(f"no value for scheduling block {name!r} (got "
                         f"{sorted(sched)})") from None
    if not math.isfinite(v):
        raise ValueError(f"scheduling value {name}={v!r} is not finite")
    return v


def frozen_matrices(ctrl: LoadedController, theta):
    """Frozen controller ``(A, B, C, D)`` at normalised ``theta`` (one value per block).

    ``Theta = blockdiag(theta_i I_{r_i})``; with block channels ``w = Theta z``,
    ``z = Cb x + Dbb w + Dbu u``: ``Q = Theta (I - Dbb Theta)^-1``,
    ``A + Bb Q Cb``, ``Bu + Bb Q Dbu``, ``Cy + Dyb Q Cb``, ``Dyu + Dyb Q Dbu``.

    Returns
    -------
    A : (n, n), B : (n, 2), C : (1, n), D : (1, 2)
        Inputs ordered as :data:`INPUT_NAMES`.

    Raises
    ------
    WellPosednessError
        When ``I - Dbb Theta`` has condition number above ``ILL_POSED_COND``.
    """
    if not ctrl.blocks:
        return ctrl.A, ctrl.Bu, ctrl.Cy, ctrl.Dyu
    th = np.repeat(np.asarray(theta, dtype=float), ctrl.sizes)
    nb = th.size
    W = np.eye(nb) - ctrl.Dbb * th[None, :]
    cond = np.linalg.cond(W)
    if not cond < ILL_POSED_COND:
        raise WellPosednessError(f"I - D_bb Theta has condition number {cond:.3e} at "
                                 f"theta={list(np.round(theta, 6))}")
    # Q = Theta W^-1 ; use solves on [Cb, Dbu]
    rhs = np.linalg.solve(W, np.hstack([ctrl.Cb, ctrl.Dbu])) * th[:, None]
    n = ctrl.nstates
    QC, QD = rhs[:, :n], rhs[:, n:]
    return (ctrl.A + ctrl.Bb @ QC, ctrl.Bu + ctrl.Bb @ QD,
            ctrl.Cy + ctrl.Dyb @ QC, ctrl.Dyu + ctrl.Dyb @ QD)


def antiwindup_riccati(Phi, C, r=1.0):
    """Stabilising solution ``P`` of the discrete Riccati equation of ``(Phi, C)`` (``Q = I``,
    ``R = r``) and its observer gain ``L = Phi P C' (C P C' + r)^-1``, ``Phi - L C`` Schur.

    Returns
    -------
    P : (n, n) ndarray
    L : (n, 1) ndarray

    Raises
    ------
    RuntimeControllerError
        When ``(Phi, C)`` is not detectable (no stabilising solution) or the
        result is not Schur; names the spectral radius.
    """
    n = Phi.shape[0]
    try:
        P = scipy.linalg.solve_discrete_are(Phi.T, C.T, np.eye(n), np.atleast_2d(r))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise RuntimeControllerError(f"anti-windup gain: discrete Riccati equation of "
                                     f"(Phi, C) has no stabilising solution ({exc})") from None
    S = C @ P @ C.T + r
    L = Phi @ P @ C.T @ np.linalg.inv(S)
    rho = float(np.max(np.abs(np.linalg.eigvals(Phi - L @ C)))) if n else 0.0
    if not rho < 1.0:
        raise RuntimeControllerError(f"anti-windup gain: Phi - L C has spectral radius "
                                     f"{rho:.6f} >= 1")
    return P, L


def riccati_step(P, Phi, c, r, phi_scale=1.0, c_scale=1.0):
    """One step of the Kalman filter's Riccati recursion on ``(phi_scale Phi, c_scale c)``
    (``Q = I``, ``R = r``; the scales let the runtime pass the fast path's unscaled rows
    and its determinant scalings as numbers instead of scaling the matrices).

    With ``Phi``, ``c`` the scaled ones: ``L = Phi P c / (c' P c + r)``, ``P+ = Phi P Phi'
    + I - (c' P c + r) L L'``, computed as ``Phi (P - P c c' P / (c' P c + r)) Phi' + I``
    (the same in exact arithmetic, fewer products) and symmetrised; at the stabilising
    solution of :func:`antiwindup_riccati` ``P+ = P`` and ``L`` is its gain.

    Returns
    -------
    L : (n,) ndarray
    P_next : (n, n) ndarray
    """
    PC = P.dot(c)
    c2 = c_scale * c_scale
    S = c2 * float(c.dot(PC)) + r
    X = Phi.dot(dger(-c2 / S, PC, PC, a=P)).dot(Phi.T)      # dger: P - P c c' P / S
    P_next = X + X.T
    P_next *= 0.5 * phi_scale * phi_scale
    P_next += _identity(P.shape[0])
    return Phi.dot(PC) * (phi_scale * c_scale / S), P_next


@functools.lru_cache(maxsize=8)
def _identity(n):
    """Read-only ``n x n`` identity (shared)."""
    eye = np.eye(n)
    eye.setflags(write=False)
    return eye


class ControllerRuntime:
    """Scheduled pitch-rate controller advanced at a fixed sample time.

    Parameters
    ----------
    controller : str, Path, LFTFile or LoadedController
    dt : float
        Sample time, s.
    limits : Limits, optional
        Default 25 deg / 60 deg/s; ``Limits(inf, inf)`` disables them.
    theta_tolerance : float
        Reuse the cached discretisation while ``max |theta - theta_cached|``
        stays at or below this (normalised units). 0 = exact every sample.
    antiwindup : bool
        Condition the state on the limited output (see module docstring).
    aw_r : float
        ``R`` weight of the anti-windup Riccati design (larger = slower
        tracking of the applied output).
    discretisation : {"auto", "exact"}
        ``"auto"``: the fast path when its accuracy check passes at load,
        else the exact zero-order hold; ``"exact"``: always the exact hold
        (see module docstring).

    Attributes
    ----------
    discretisation : {"fast", "exact"}
        The path in use.
    discretisation_note : str
        Why, with the accuracy check's numbers (for logs and /diagnostics).
    fast_check : lpv_ros.fast_path.AccuracyCheck or None
        The load-time check (None for ``discretisation="exact"``).

    Notes
    -----
    Not thread-safe: the node serialises calls (one callback group).
    """

    def __init__(self, controller, dt, *, limits=None, theta_tolerance=0.0, antiwindup=True,
                 aw_r=1.0, discretisation="auto"):
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if not (math.isfinite(theta_tolerance) and theta_tolerance >= 0):
            raise ValueError(f"theta_tolerance must be >= 0, got {theta_tolerance!r}")
        if not (math.isfinite(aw_r) and aw_r > 0):
            raise ValueError(f"aw_r must be > 0, got {aw_r!r}")
        if discretisation not in DISCRETISATIONS:
            raise ValueError(f"discretisation must be one of {DISCRETISATIONS}, got "
                             f"{discretisation!r}")
        self.ctrl = controller if isinstance(controller, LoadedController) \
            else load_controller(controller)
        self.dt = float(dt)
        if self.ctrl.dt is not None and abs(self.ctrl.dt - self.dt) > 1e-12 * self.dt:
            raise ModelFileError(f"{self.ctrl.path}: field 'dt': discrete controller has "
                                 f"dt={self.ctrl.dt} s but the runtime runs at dt={self.dt} s")
        self.limits = limits if limits is not None else Limits()
        self.theta_tolerance = float(theta_tolerance)
        self.antiwindup = bool(antiwindup)
        self.aw_r = float(aw_r)
        n = self.ctrl.nstates
        self._n = n
        # per-sample buffers: [x; u; 1] (the state lives in it), the product, the matrix
        self._xu = np.zeros(n + 3)
        self._xu[-1] = 1.0
        self._x = self._xu[:n]
        self._out = np.empty(n + 3)
        self._out_x = self._out[:n]
        self._N_flat = np.empty((n + 3) ** 2)
        self._N = self._N_flat.reshape(n + 3, n + 3)
        self.last_elevator = None     # total deflection of the previous sample, rad
        self.last_inputs = (0.0, 0.0)
        self.last_theta = tuple(0.0 for _ in self.ctrl.blocks)
        self._cache_theta = None
        self._cache_M = None          # augmented matrix at _cache_theta: _matrix
        self._kalman_P = None         # Riccati recursion of the output conditioning
        self.recomputations = 0
        self._names = self.ctrl.scheduling_names
        self._sched = tuple((b.name, f, b.center, b.half_range)
                            for b, f in zip(self.ctrl.blocks, self.ctrl.si_factors))
        self._select_discretisation(discretisation)

    @property
    def x(self):
        """Controller state (a copy; assign to change it)."""
        return self._x.copy()

    @x.setter
    def x(self, value):
        self._x[:] = value

    @property
    def fast_lft(self):
        """The :class:`~lpv_ros.fast_path.DiscreteLFT` in use (None on the exact path)."""
        return self._fast

    def _select_discretisation(self, requested):
        self.requested_discretisation = requested
        self._fast = self.fast_check = None
        if requested == "exact":
            self.discretisation = "exact"
            self.discretisation_note = "exact zero-order hold per theta (requested)"
            return
        try:
            dlft = DiscreteLFT(self.ctrl, self.dt)
        except (WellPosednessError, np.linalg.LinAlgError) as exc:
            self.discretisation = "exact"
            self.discretisation_note = (f"exact zero-order hold per theta: fast path not "
                                        f"usable ({exc})")
            return
        self.fast_check = check_fast_path(dlft)
        if self.fast_check.passed:
            self._fast = dlft
            self.discretisation = "fast"
            self.discretisation_note = ("fast path (precomputed discrete LFT): "
                                        + self.fast_check.describe())
        else:
            self.discretisation = "exact"
            self.discretisation_note = ("exact zero-order hold per theta: fast path check "
                                        "failed: " + self.fast_check.describe())

    # ------------------------------------------------------------ scheduling
    @property
    def scheduling_names(self):
        """Block names: the keys every ``sched`` mapping needs."""
        return self.ctrl.scheduling_names

    def schedule(self, sched):
        """Normalised, clamped ``theta`` per block and whether a clamp was active.

        Parameters
        ----------
        sched : mapping block name -> float
            Measured scheduling values in SI units (e.g. ``{"mach": 0.6,
            "altitude": 4572.0}``, altitude in m), converted to each block's
            units. Extra keys are ignored.

        Returns
        -------
        theta : tuple of float
        clamped : bool
        point : dict block name -> clamped value in the block's units

        Raises
        ------
        ValueError
            A block without a value, or a value that is not finite.
        """
        theta, point, clamped = [], {}, False
        for name, factor, center, half_range in self._sched:
            t = (_si_value(sched, name) * factor - center) / half_range
            if t > 1.0 or t < -1.0:
                clamped = True
                t = 1.0 if t > 1.0 else -1.0
            theta.append(t)
            point[name] = center + half_range * t
        return tuple(theta), clamped, point

    def trim_at(self, point):
        """Trim elevator [rad] at clamped physical scheduling values (0 without a schedule)."""
        return 0.0 if self.ctrl.trim is None else self.ctrl.trim(point)

    def discretised(self, theta):
        """``(Phi, Gamma, C, D)`` at ``theta`` (cached, see ``theta_tolerance``).

        Returns the matrices and whether they were recomputed.
        """
        N, recomputed = self._matrix(theta)
        n = self._n
        M = scaled(N, n)
        return (M[:n, :n], M[:n, n:], M[n:, :n], M[n:, n:]), recomputed

    def _matrix(self, theta):
        """The :func:`~lpv_ros.fast_path.augmented` matrix at ``theta`` (cached) and whether
        it was recomputed (the fast path's determinant scaling is applied to the product in
        :meth:`step`, not to the matrix)."""
        cached = self._cache_theta
        if cached is not None:
            if theta == cached:
                return self._cache_M, False
            if self.theta_tolerance > 0.0 and max(
                    (abs(a - b) for a, b in zip(theta, cached)), default=0.0) \
                    <= self.theta_tolerance:
                return self._cache_M, False
        self._cache_theta = None          # the fast path overwrites the cached buffer
        if self._fast is not None:
            self._fast.numerators(theta, out=self._N_flat)
            M = self._N
        else:
            A, B, C, D = frozen_matrices(self.ctrl, theta)
            Phi, Gam = zoh(A, B, self.dt) if self.ctrl.dt is None else (A, B)
            M = augmented(np.block([[Phi, Gam], [C, D]]))
        self._cache_M = M
        self._cache_theta = tuple(theta)
        self.recomputations += 1
        return M, True

    def _conditioning_gain(self, Phi, c, phi_scale=1.0, c_scale=1.0):
        """Gain ``L`` of one conditioning step on the applied output (anti-windup in
        :meth:`step`, standby tracking in :meth:`track`; ``phi_scale Phi`` the state
        transition, ``c_scale c`` the output row ``C``): the Riccati recursion, started at
        the stabilising Riccati solution at the current theta."""
        P = self._kalman_P
        if P is None:
            P, _ = antiwindup_riccati(Phi * phi_scale, c[None, :] * c_scale, self.aw_r)
        L, self._kalman_P = riccati_step(P, Phi, c, self.aw_r, phi_scale, c_scale)
        return L

    # ------------------------------------------------------------ stepping
    def _limit(self, total):
        mag, rate = self.limits.magnitude, self.limits.rate
        out = min(max(total, -mag), mag)
        last = self.last_elevator
        if last is not None and rate != math.inf:
            step = rate * self.dt
            out = min(max(out, last - step), last + step)
        return out

    def step(self, sched, pitch_rate_cmd, pitch_rate):
        """One controller sample.

        Parameters
        ----------
        sched : mapping block name -> float
            Scheduling values, SI (:meth:`schedule`).
        pitch_rate_cmd, pitch_rate : float, rad/s

        Returns
        -------
        StepResult
        """
        r, q = float(pitch_rate_cmd), float(pitch_rate)
        if not (math.isfinite(r) and math.isfinite(q)):
            raise ValueError(f"controller inputs must be finite, got pitch_rate_cmd="
                             f"{pitch_rate_cmd!r}, pitch_rate={pitch_rate!r}")
        theta, clamped, point = self.schedule(sched)
        N, recomputed = self._matrix(theta)
        n = self._n
        xu = self._xu                      # [x; u; 1], x = the state
        xu[n] = r
        xu[n + 1] = q
        # [det_state x+; det_out delta; det_state; det_out] in one product
        out = N.dot(xu, out=self._out).tolist()
        if not math.isfinite(sum(out)):
            # finite but absurd inputs (e.g. q = 1e308 rad/s) overflow the linear part:
            # reject the sample, keep the state (the node then holds trim and says so)
            raise ValueError(f"controller output/state not finite for pitch_rate_cmd="
                             f"{pitch_rate_cmd!r}, pitch_rate={pitch_rate!r}")
        d_state, d_out = out[n + 1], out[n + 2]
        delta_lin = out[n] / d_out
        trim = 0.0 if self.ctrl.trim is None else self.ctrl.trim(point)
        unlimited = trim + delta_lin
        total = self._limit(unlimited)
        # limited = the limiter changed the command (not "total - trim != delta_lin", which
        # rounding makes true on most samples and ran the anti-windup update for nothing)
        limited = total != unlimited
        delta = total - trim if limited else delta_lin
        if limited and self.antiwindup and n:
            gain = self._conditioning_gain(N[:n, :n], N[n, :n], 1.0 / d_state, 1.0 / d_out)
        else:
            gain = None
        np.divide(self._out_x, d_state, out=self._x)       # x+
        if gain is not None:
            self._x += gain * (delta - delta_lin)
        self.last_elevator = total
        self.last_inputs = (r, q)
        self.last_theta = theta
        return StepResult(total, delta, delta_lin, trim, theta, clamped, limited, recomputed)

    def hold_trim(self, sched):
        """Fail-safe sample: command the trim (through the rate limit), freeze the state.

        ``sched`` holds the last valid scheduling values (SI; clamped to the envelope).

        Returns
        -------
        StepResult
        """
        theta, clamped, point = self.schedule(sched)
        trim = self.trim_at(point)
        total = self._limit(trim)
        self.last_elevator = total
        return StepResult(elevator=total, delta=total - trim, delta_linear=0.0, trim=trim,
                          theta=theta, clamped=clamped, limited=total != trim,
                          recomputed=False)

    # ------------------------------------------------------------ bumpless
    def output_at(self, sched, pitch_rate_cmd, pitch_rate):
        """Unlimited deviation ``C x + D u`` the controller would output now (no state change)."""
        theta, _, _ = self.schedule(sched)
        (_, _, C, D), _ = self.discretised(theta)
        return float(C[0] @ self.x + D[0] @ np.array([pitch_rate_cmd, pitch_rate], float))

    def align(self, sched, pitch_rate_cmd, pitch_rate, target_delta, horizon=1):
        """Bumpless transfer: state change ``dx`` so that ``C x + D u = target_delta``.

        ``horizon=1``: the minimum-norm ``dx`` (along ``C``). ``horizon=H > 1``:
        among the ``dx`` meeting the target exactly, the one whose free response
        ``C Phi^j dx``, ``j = 0..H-1``, stays closest (least squares, then minimum
        norm) to the constant correction -- i.e. the correction is carried by the
        controller's slow (integral) modes instead of fast modes that ``Phi``
        wipes out in one sample, which would make the *next* sample jump.

        Returns the remaining mismatch [rad] (0 unless ``C(theta) = 0``, a
        static controller, whose output cannot be steered).
        """
        theta, _, _ = self.schedule(sched)
        (Phi, _, C, D), _ = self.discretised(theta)
        u = np.array([pitch_rate_cmd, pitch_rate], dtype=float)
        err = float(target_delta) - float(C[0] @ self.x + D[0] @ u)
        cc = float(C[0] @ C[0])
        if cc > 0.0:
            dx = C[0] * (err / cc)
            n = self.ctrl.nstates
            if horizon > 1 and n > 1:
                rows = [C[0]]
                for _ in range(int(horizon) - 1):
                    rows.append(rows[-1] @ Phi)
                O = np.array(rows)
                # null space of C: the remaining freedom once C dx = err holds
                _, _, vt = np.linalg.svd(C[0][None, :])
                N = vt[1:].T
                z = np.linalg.lstsq(O @ N, err - O @ dx, rcond=None)[0]
                dx = dx + N @ z
            self.x = self.x + dx
            err = float(target_delta) - float(C[0] @ self.x + D[0] @ u)
        return err

    def track(self, sched, pitch_rate_cmd, pitch_rate, applied_total):
        """Shadow sample: advance the state conditioned on a deflection applied by another
        controller (bumpless-transfer warm-up of a standby controller).

        A time-varying Kalman filter on the controller's own frozen
        discretisation: ``L = Phi P C' (C P C' + r)^-1``, ``x+ = Phi x + Gamma u
        + L (delta_applied - (C x + D u))`` with ``delta_applied = applied_total
        - trim`` (this controller's trim at its clamped point), ``P+ = Phi P Phi'
        + I - L (C P C' + r) L'``, ``r = aw_r`` (:func:`riccati_step`, the same
        recursion as the anti-windup of :meth:`step`). ``P`` starts (first call
        after :meth:`track_reset`) at the stabilising solution of the discrete
        Riccati equation at the current theta, so for frozen theta this is
        exactly the anti-windup observer update (``Phi - L C`` Schur); as theta
        moves one Riccati step per sample follows it. The state stays
        consistent with the inputs and the output follows the applied
        deviation. ``last_elevator`` is not changed (the standby controller
        commands nothing).

        Parameters
        ----------
        sched, pitch_rate_cmd, pitch_rate
            As for :meth:`step`.
        applied_total : float
            Total deflection applied this sample (by the active controller), rad.

        Returns
        -------
        float
            Output mismatch ``delta_applied - (C x + D u)`` before the update, rad.
        """
        u = np.array([float(pitch_rate_cmd), float(pitch_rate)])
        theta, _, point = self.schedule(sched)
        (Phi, Gam, C, D), _ = self.discretised(theta)
        err = float(applied_total) - self.trim_at(point) - float(C[0] @ self.x + D[0] @ u)
        x_next = Phi @ self.x + Gam @ u
        if self.ctrl.nstates:
            x_next = x_next + self._conditioning_gain(Phi, C[0]) * err
        if not (math.isfinite(err) and np.all(np.isfinite(x_next))):
            raise ValueError(f"standby controller state not finite for pitch_rate_cmd="
                             f"{pitch_rate_cmd!r}, pitch_rate={pitch_rate!r}")
        self.x = x_next
        self.last_inputs = (float(u[0]), float(u[1]))
        self.last_theta = theta
        return err

    def track_reset(self):
        """Forget the conditioning covariance (next :meth:`track` restarts from the DARE)."""
        self._kalman_P = None

    def reloaded(self, controller, sched, pitch_rate_cmd, pitch_rate):
        """A new runtime for ``controller`` that continues this one bumplessly.

        Same ``dt``, limits and options; the new state is chosen (from the old
        state when the sizes agree, else from zero) so the new controller's
        output at the current inputs equals the deviation applied last; the
        rate limiter continues from the last total deflection. Raises like
        :func:`load_controller` without touching ``self``.
        """
        new = ControllerRuntime(controller, self.dt, limits=self.limits,
                                theta_tolerance=self.theta_tolerance,
                                antiwindup=self.antiwindup, aw_r=self.aw_r,
                                discretisation=self.requested_discretisation)
        if new.ctrl.nstates == self.ctrl.nstates:
            new.x = self.x.copy()
        new.last_elevator = self.last_elevator
        if self.last_elevator is not None:
            _, _, point = new.schedule(sched)
            new.align(sched, pitch_rate_cmd, pitch_rate, self.last_elevator - new.trim_at(point))
        return new

    def prime(self, sched):
        """Start from the trim deflection at this condition (rate limiter reference)."""
        _, _, point = self.schedule(sched)
        self.last_elevator = self.trim_at(point)
        return self.last_elevator

    def reset(self):
        """Zero state, forget the last output (next sample is not rate limited) and the
        conditioning covariance."""
        self.x = np.zeros(self.ctrl.nstates)
        self.last_elevator = None
        self._kalman_P = None


def controller_summary(ctrl: LoadedController):
    """Plain dict describing a loaded controller (for diagnostics / JSON)."""
    return {"path": str(Path(ctrl.path)), "name": ctrl.name, "states": ctrl.nstates,
            "blocks": {b.name: b.size for b in ctrl.blocks},
            "units": {b.name: b.units for b in ctrl.blocks},
            "time": "continuous" if ctrl.dt is None else f"discrete dt={ctrl.dt}",
            "trim": ctrl.trim is not None, "envelope": ctrl.envelope}
