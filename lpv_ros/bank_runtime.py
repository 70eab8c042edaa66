"""ROS-free runtime of a controller *bank* (switched LPV over envelope patches).

A bank file (``lpv-bank/1``, :mod:`lpv_design.bank`) lists patch controllers,
each an ordinary ``lpv-lft/1`` controller certified on its own box of the
scheduling parameters (e.g. Mach x altitude); the boxes overlap.
:class:`BankRuntime` holds one :class:`~lpv_ros.runtime.ControllerRuntime` per
patch, all built when the
bank is loaded (a switch allocates nothing but a state vector), and has the
same ``step`` / ``hold_trim`` / ``prime`` / ``reset`` / ``schedule`` /
``align`` API, so ``scheduler_node`` runs either.

Per sample :meth:`BankRuntime.step`:

1. ``i = bank.select(point, active)`` with the *unclamped* measured point:
   the active patch is kept while its closed box contains the point
   (hysteresis by the overlap: a point oscillating inside an overlap never
   switches); otherwise the containing patch with the nearest centre; outside
   every box the nearest box, whose runtime then clamps theta as a single
   controller does.
2. On a switch ``j -> i`` (bumpless transfer): the target is what patch ``j``
   would command *now* (its trim plus its unlimited output ``C x + D u`` at
   the current inputs and the measured point, one sample beyond its box:
   :func:`continuation`). Patch ``i`` starts from its warm-up state (below)
   or zero, and :meth:`ControllerRuntime.align` changes its state so its
   output equals that target; the rate limiter continues from the last
   command. The switch sample thus outputs exactly what the old patch would
   have output. With a warm state (tracked for at least ``align_horizon``
   samples) the correction is the one whose free response stays constant
   over ``align_horizon`` samples (``align(..., horizon=H)``): the
   minimum-norm correction lies mostly in fast controller modes that the
   next sample wipes out, which made the *next* sample jump (measured on a
   designed 2-patch F-16 bank: 3.2 mrad vs 0.21 mrad with H = 20, against
   0.07-0.14 mrad normal sample changes). From a zero state the minimum-norm
   correction is used (the horizon fit from zero put so much into the slow
   modes that the loop ran into the rate limit).
3. The active patch steps (limits, anti-windup as for one controller).
4. Warm-up (``warm_start=True``): every other patch whose box contains the
   point (i.e. the point is in an overlap) runs as a *standby* controller,
   :meth:`ControllerRuntime.track`: driven by the same inputs and
   conditioned on the deflection actually applied (the anti-windup observer
   update as a time-varying Kalman filter). Its state therefore carries the
   input history (integral action) when it takes over, and the final
   alignment is a small correction. A standby patch starts (zero state aligned
   to the applied deviation, one Riccati solve) when the point enters its box
   and stops when the point leaves it. Cost: one extra frozen discretisation
   (the fast path when the patch's check passed) and one Riccati recursion
   step per standby patch per overlap sample
   (bench/bank.py); ``warm_start=False`` switches from zero state + alignment.
"""

from __future__ import annotations

import math

import numpy as np

from lpv_design.bank import ControllerBank, is_bank_file, read_bank
from lpv_design.errors import ModelFileError, WellPosednessError
from lpv_design.io import LFTFile
from lpv_ros.runtime import (ControllerRuntime, block_point, controller_summary, frozen_matrices,
                             load_controller)

__all__ = ["BankRuntime", "make_runtime", "continue_from", "continuation"]


class BankRuntime:
    """Switched bank of scheduled pitch-rate controllers (see module docstring).

    Parameters
    ----------
    bank : str, Path or ControllerBank
        ``lpv-bank/1`` file or a loaded bank.
    dt : float
        Sample time, s.
    limits, theta_tolerance, antiwindup, aw_r, discretisation
        As for :class:`~lpv_ros.runtime.ControllerRuntime` (applied to every patch;
        each patch's fast path is checked on its own box).
    warm_start : bool
        Run standby patches in overlaps, conditioned on the applied deflection.
    align_horizon : int
        Samples of the constant-free-response fit of the switch alignment (warm
        standby states only; 1 = minimum-norm).

    Raises
    ------
    ModelFileError
        Bad bank file (from :func:`lpv_design.bank.read_bank`) or a patch the
        runtime cannot use (wrong inputs/outputs/blocks, trim, dt...); the text
        names the bank file and the patch.

    Attributes
    ----------
    active : int or None
        Index of the active patch (None before the first sample / after reset).
    switches : int
        Patch switches so far.
    last_switch : dict or None
        ``{"from", "to", "point", "mismatch", "warm", "residual"}`` of the latest
        switch: ``point`` = measured scheduling values in the blocks' units,
        ``mismatch`` = target minus the new patch's output before the alignment
        [rad], ``warm`` = horizon alignment of a warm standby state, ``residual`` =
        after it (0 unless ``C = 0``).
    """

    def __init__(self, bank, dt, *, limits=None, theta_tolerance=0.0, antiwindup=True,
                 aw_r=1.0, discretisation="auto", warm_start=True, align_horizon=20):
        self.bank = bank if isinstance(bank, ControllerBank) else read_bank(bank)
        self.path = str(self.bank.source)
        runtimes = []
        for p in self.bank.patches:
            lf = LFTFile(lft=p.lft, kind="controller", name=p.name, trim=p.trim,
                         meta=dict(p.meta), path=p.path)
            try:
                runtimes.append(ControllerRuntime(load_controller(lf), dt, limits=limits,
                                                  theta_tolerance=theta_tolerance,
                                                  antiwindup=antiwindup, aw_r=aw_r,
                                                  discretisation=discretisation))
            except ModelFileError as exc:
                raise ModelFileError(f"{self.path}: patch {p.name!r}: {exc}") from None
        self.runtimes = tuple(runtimes)
        self.names = tuple(p.name for p in self.bank.patches)
        self.dt = self.runtimes[0].dt
        self.warm_start = bool(warm_start)
        self.align_horizon = int(align_horizon)
        self.active = None
        self.switches = 0
        self.last_switch = None
        self._tracking = [0] * len(self.runtimes)

    # ------------------------------------------------------------ options / state
    def _set_all(self, name, value):
        for rt in self.runtimes:
            setattr(rt, name, value)

    limits = property(lambda self: self.runtimes[0].limits,
                      lambda self, v: self._set_all("limits", v))
    theta_tolerance = property(lambda self: self.runtimes[0].theta_tolerance,
                               lambda self, v: self._set_all("theta_tolerance", float(v)))
    antiwindup = property(lambda self: self.runtimes[0].antiwindup,
                          lambda self, v: self._set_all("antiwindup", bool(v)))
    aw_r = property(lambda self: self.runtimes[0].aw_r)
    requested_discretisation = property(lambda self: self.runtimes[0].requested_discretisation)

    @property
    def discretisation(self):
        """``"fast"`` / ``"exact"`` when every patch uses that path, else ``"mixed"``."""
        used = {rt.discretisation for rt in self.runtimes}
        return used.pop() if len(used) == 1 else "mixed"

    @property
    def discretisation_note(self):
        """Per patch: ``name: <its discretisation_note>``."""
        return "; ".join(f"{n}: {rt.discretisation_note}" for n, rt in zip(self.names,
                                                                          self.runtimes))

    @property
    def current(self):
        """Runtime of the active patch (patch 0 before the first selection)."""
        return self.runtimes[0 if self.active is None else self.active]

    @property
    def ctrl(self):
        """:class:`~lpv_ros.runtime.LoadedController` of the active patch."""
        return self.current.ctrl

    @property
    def active_patch(self):
        """Name of the active patch ("" before the first selection)."""
        return "" if self.active is None else self.names[self.active]

    @property
    def envelope(self):
        """``{block: (lo, hi)}`` bounding box of all patches (physical units)."""
        return self.bank.envelope

    @property
    def x(self):
        return self.current.x

    @x.setter
    def x(self, value):
        self.current.x = np.asarray(value, dtype=float)

    @property
    def last_elevator(self):
        return None if self.active is None else self.current.last_elevator

    @last_elevator.setter
    def last_elevator(self, value):
        self._set_all("last_elevator", value)

    @property
    def last_inputs(self):
        return self.current.last_inputs

    @property
    def recomputations(self):
        return sum(rt.recomputations for rt in self.runtimes)

    # ------------------------------------------------------------ selection
    @property
    def scheduling_names(self):
        """Block names (the same for every patch): the keys every ``sched`` needs."""
        return self.runtimes[0].scheduling_names

    def point(self, sched):
        """Block name -> measured (unclamped) value in the blocks' units, from SI ``sched``."""
        ctrl = self.runtimes[0].ctrl
        return block_point(ctrl.scheduling_names, ctrl.si_factors, sched)

    def _switch(self, i, sched, pitch_rate_cmd, pitch_rate, target_total, pt):
        """Make patch ``i`` active; align it so its output at these inputs is ``target_total``."""
        new = self.runtimes[i]
        old_name = self.active_patch
        warm = self.warm_start and self._tracking[i] >= self.align_horizon
        if not (self.warm_start and self._tracking[i]):
            new.x = np.zeros(new.ctrl.nstates)
        new.last_elevator = self.current.last_elevator if self.active is not None else None
        residual = mismatch = 0.0
        if target_total is not None:
            _, _, cpt = new.schedule(sched)
            mismatch = target_total - new.trim_at(cpt) - new.output_at(
                sched, pitch_rate_cmd, pitch_rate)
            residual = new.align(sched, pitch_rate_cmd, pitch_rate,
                                 target_total - new.trim_at(cpt),
                                 horizon=self.align_horizon if warm else 1)
        self.active = i
        self._tracking[i] = 0
        self.switches += 1
        self.last_switch = {"from": old_name, "to": self.names[i], "point": dict(pt),
                            "mismatch": float(mismatch), "warm": bool(warm),
                            "residual": float(residual)}

    def _select(self, sched, inputs=None, target="now"):
        """Select (and switch to) the patch for this point; returns the point.

        ``target="now"``: align the new patch to what the old one would output at
        ``inputs`` now; ``"applied"``: to the last applied deflection.
        """
        pt = self.point(sched)
        i = self.bank.select(pt, self.active)
        if self.active is None:
            self.active = i
        elif i != self.active:
            old = self.current
            r, q = (old.last_inputs if inputs is None else inputs)
            if old.last_elevator is None:
                total = None
            elif target == "now":
                total = continuation(old, sched, r, q)
            else:
                total = old.last_elevator
            self._switch(i, sched, float(r), float(q), total, pt)
        return pt

    # ------------------------------------------------------------ runtime API
    def schedule(self, sched):
        """Select the patch (bumpless switch if needed), then its ``schedule``."""
        self._select(sched, target="applied")
        return self.current.schedule(sched)

    def trim_at(self, point):
        """Trim elevator of the active patch at clamped physical values, rad."""
        return self.current.trim_at(point)

    def step(self, sched, pitch_rate_cmd, pitch_rate):
        """One controller sample (patch selection, bumpless switch, step, standby warm-up).

        Returns
        -------
        lpv_ros.runtime.StepResult
            Of the active patch (``theta`` and ``clamped`` in its box).
        """
        u = (float(pitch_rate_cmd), float(pitch_rate))
        if not all(math.isfinite(v) for v in u):
            raise ValueError(f"controller inputs must be finite, got pitch_rate_cmd="
                             f"{pitch_rate_cmd!r}, pitch_rate={pitch_rate!r}")
        pt = self._select(sched, inputs=u)
        res = self.current.step(sched, *u)
        if len(self.runtimes) > 1:
            self._standby(pt, sched, u, res.elevator)
        return res

    def _standby(self, pt, sched, u, applied_total):
        for s, rt in enumerate(self.runtimes):
            if s == self.active:
                continue
            if not (self.warm_start and self.bank.contains(s, pt)):
                self._tracking[s] = 0
                continue
            if not self._tracking[s]:
                rt.x = np.zeros(rt.ctrl.nstates)
                rt.track_reset()
                _, _, spt = rt.schedule(sched)
                rt.align(sched, *u, applied_total - rt.trim_at(spt))
            rt.track(sched, *u, applied_total)
            self._tracking[s] += 1

    def hold_trim(self, sched):
        """Fail-safe sample of the selected patch: trim through the rate limit, state frozen."""
        self._select(sched, target="applied")
        self._tracking = [0] * len(self.runtimes)
        return self.current.hold_trim(sched)

    def output_at(self, sched, pitch_rate_cmd, pitch_rate):
        """Unlimited deviation of the selected patch now (selection may switch)."""
        self._select(sched, target="applied")
        return self.current.output_at(sched, pitch_rate_cmd, pitch_rate)

    def align(self, sched, pitch_rate_cmd, pitch_rate, target_delta):
        """Bumpless transfer on the selected patch (see ControllerRuntime.align)."""
        self._select(sched, target="applied")
        return self.current.align(sched, pitch_rate_cmd, pitch_rate, target_delta)

    def prime(self, sched):
        """Select the patch and start from its trim at this condition."""
        self._select(sched, target="applied")
        return self.current.prime(sched)

    def reset(self):
        """Zero every patch state, forget the last output and the active patch."""
        for rt in self.runtimes:
            rt.reset()
        self.active = None
        self._tracking = [0] * len(self.runtimes)

    def reloaded(self, controller, sched, pitch_rate_cmd, pitch_rate):
        """New runtime (controller or bank file) continuing this one bumplessly
        (:func:`continue_from`); ``self`` is untouched on error."""
        new = make_runtime(controller, self.dt, limits=self.limits,
                           theta_tolerance=self.theta_tolerance, antiwindup=self.antiwindup,
                           aw_r=self.aw_r, discretisation=self.requested_discretisation)
        return continue_from(new, self, sched, pitch_rate_cmd, pitch_rate)


#: how far (normalised units beyond |theta| = 1) the patch being left is evaluated
#: unclamped for the handover target; farther points (a jump, e.g. after a data gap)
#: use the clamped output
EXTRAPOLATION = 0.1


def continuation(rt, sched, pitch_rate_cmd, pitch_rate):
    """Total deflection [rad] ``rt`` would command now, before limits: its trim plus
    ``C(theta) x + D(theta) u`` at the *measured* point.

    The switch happens on the first sample outside the patch being left, so its
    theta is just beyond 1: it is evaluated there unclamped (the LFT is rational in
    theta and well posed near the box) when ``max |theta| <= 1 + EXTRAPOLATION`` and
    well posed, else at the clamped theta. The trim schedule is evaluated at the
    measured point (it is held beyond its grid).
    """
    ctrl = rt.ctrl
    u = np.array([float(pitch_rate_cmd), float(pitch_rate)])
    point = block_point(ctrl.scheduling_names, ctrl.si_factors, sched)
    theta = tuple((point[b.name] - b.center) / b.half_range for b in ctrl.blocks)
    if max((abs(t) for t in theta), default=0.0) <= 1.0 + EXTRAPOLATION:
        try:
            _, _, C, D = frozen_matrices(ctrl, theta)
        except WellPosednessError:
            pass
        else:
            trim = 0.0 if ctrl.trim is None else ctrl.trim(point)
            return trim + float(C[0] @ rt.x + D[0] @ u)
    _, _, cpt = rt.schedule(sched)
    return rt.trim_at(cpt) + rt.output_at(sched, pitch_rate_cmd, pitch_rate)


def make_runtime(source, dt, **options):
    """:class:`BankRuntime` for an ``lpv-bank/1`` file (or ControllerBank), else a
    :class:`~lpv_ros.runtime.ControllerRuntime` (``options`` passed on; ``warm_start``
    only applies to banks)."""
    if isinstance(source, ControllerBank) or (
            isinstance(source, (str, bytes)) or hasattr(source, "__fspath__")) \
            and is_bank_file(source):
        return BankRuntime(source, dt, **options)
    options.pop("warm_start", None)
    return ControllerRuntime(source, dt, **options)


def continue_from(new, old, sched, pitch_rate_cmd, pitch_rate):
    """Hot reload: make ``new`` (fresh runtime or bank) continue ``old`` bumplessly.

    The semantics of :meth:`ControllerRuntime.reloaded` for any pair: the rate
    limiter continues from the last command; states are copied where they
    correspond (same patch name and size between banks -- also the active patch
    when it still contains the point; same size otherwise), then the new
    (active) controller is aligned so its output equals the deviation applied
    last. Returns ``new``.
    """
    last = old.last_elevator
    if isinstance(new, BankRuntime):
        new.active = None
        pt = new.point(sched)
        if isinstance(old, BankRuntime):
            new.switches = old.switches
            for i, name in enumerate(new.names):
                if name in old.names:
                    ort = old.runtimes[old.names.index(name)]
                    if ort.ctrl.nstates == new.runtimes[i].ctrl.nstates:
                        new.runtimes[i].x = ort.x.copy()
            if old.active_patch in new.names:
                j = new.names.index(old.active_patch)
                if new.bank.contains(j, pt):
                    new.active = j
        if new.active is None:
            new.active = new.bank.select(pt, None)
            if not isinstance(old, BankRuntime) and new.current.ctrl.nstates == \
                    old.ctrl.nstates:
                new.current.x = old.x.copy()
    elif new.ctrl.nstates == old.ctrl.nstates:
        new.x = old.x.copy()
    new.last_elevator = last
    if last is not None:
        _, _, point = new.schedule(sched)
        new.align(sched, pitch_rate_cmd, pitch_rate, last - new.trim_at(point))
    return new


def runtime_summary(rt):
    """Plain dict describing a runtime (single controller or bank) for diagnostics/JSON."""
    if isinstance(rt, BankRuntime):
        return {"bank": rt.path, "patches": list(rt.names), "active_patch": rt.active_patch,
                "patch_switches": rt.switches, "envelope": rt.envelope,
                "states": [r.ctrl.nstates for r in rt.runtimes]}
    return controller_summary(rt.ctrl)

