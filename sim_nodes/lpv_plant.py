"""An LPV model (LFT, ``lpv-lft/1``) flown as a fixed-step plant (ROS-free).

Used by :class:`sim_nodes.plant_sim.PlantSim` for the built-in ``f16_paper_lpv``
model and for any model file (``model: lpv_file``). The model is an
:class:`~lpv_design.lft.LFTSystem` with scheduling blocks (any names, each in its
declared ``units``) and optionally uncertainty blocks; its states are deviations
from trim and its control input is the deflection minus the trim at the current
scheduling point.

Per step of ``dt`` (input held):

* the scheduling point: SI values per block (``scheduling``), converted into each
  block's units (:func:`lpv_design.units.block_si_factors`); the uncertainty blocks
  at their given normalised values (default 0: the nominal model);
* the frozen model ``(A, B, C, D)`` at that point (:meth:`LFTSystem.close`),
  discretised exactly by a zero-order hold of the control-input column
  (:func:`lpv_design.discretize.zoh`), cached while the point does not change;
* ``x+ = Phi x + Gamma u``; other inputs of the model are held at 0;
* the attitude ``theta`` integrates the measured output (trapezoidal rule): it is the
  pitch attitude when that output is the pitch rate;
* the scheduling values then follow their prescribed rates (SI per second).
"""

from __future__ import annotations

import math

import numpy as np

from lpv_design.discretize import zoh
from lpv_design.errors import ModelFileError
from lpv_design.units import block_si_factors


class LPVPlant:
    """Fixed-step simulation of a scheduled LFT model (see module docstring).

    Parameters
    ----------
    lft : lpv_design.lft.LFTSystem
        Continuous-time model.
    dt : float
        Step, s.
    control_input, measured_output : str
        Names of the model's control input (rad) and of the output the sensor
        measures (rad/s for a pitch-rate sensor).
    scheduling : mapping, optional
        Initial SI value per scheduling block (default: each block's centre).
    rates : mapping, optional
        Prescribed SI rate per scheduling block, 1/s (default 0).
    uncertainty : mapping, optional
        Normalised value (-1..1) per scalar uncertainty block (default 0: nominal).
    trim : callable, optional
        ``trim(point) -> float``: the trim deflection [rad] at the scheduling values
        in the blocks' units (e.g. a :class:`lpv_ros.runtime.TrimSchedule`; default 0).
    where : str
        The model's source (file), named in errors.

    Raises
    ------
    ModelFileError
        A discrete-time model, no such control input / measured output (names
        ``where``, the field and the names available), a scheduling block in units
        without a known conversion.
    ValueError
        A scheduling value, rate or uncertainty value for no such block, a value
        that is not finite, an uncertainty value outside -1..1 or for a full
        complex block (names the parameter).
    """

    def __init__(self, lft, dt, *, control_input="elevator", measured_output="q",
                 scheduling=None, rates=None, uncertainty=None, trim=None, where="model"):
        self.lft, self.where, self._dt = lft, where, float(dt)
        if lft.dt is not None:
            raise ModelFileError(f"{where}: field 'time': the plant needs a continuous-time "
                                 f"model, got dt={lft.dt}")
        in_names = [s.name for s in lft.inputs]
        out_names = [s.name for s in lft.outputs]
        if control_input not in in_names:
            raise ModelFileError(f"{where}: field 'inputs': no input {control_input!r} "
                                 f"(inputs {in_names}); set the plant's control_input")
        if measured_output not in out_names:
            raise ModelFileError(f"{where}: field 'outputs': no output {measured_output!r} "
                                 f"(outputs {out_names}); set the plant's measured_output")
        self.control_input, self.measured_output = control_input, measured_output
        self._u = in_names.index(control_input)
        self._y = out_names.index(measured_output)
        self._alpha = out_names.index("alpha") if "alpha" in out_names else None
        blocks = lft.scheduling_blocks
        self.names = tuple(b.name for b in blocks)
        self.factors = dict(zip(self.names, block_si_factors(lft.blocks, where)))
        self.units = {b.name: b.units for b in blocks}
        given = dict(scheduling or {})
        _check_names(given, self.names, "scheduling_values")
        self.scheduling = {b.name: float(given.get(b.name, b.center / self.factors[b.name]))
                           for b in blocks}
        self.rates = {n: float(v) for n, v in (rates or {}).items()}
        _check_names(self.rates, self.names, "scheduling_rates")
        self.uncertainty = self._uncertainty(dict(uncertainty or {}))
        self._trim = trim
        self.x = np.zeros(lft.nstates)
        self.theta = 0.0
        self._frozen_at = None
        self._frozen = None

    def _uncertainty(self, values):
        blocks = {b.name: b for b in self.lft.uncertainty_blocks}
        _check_names(values, tuple(blocks), "uncertainty_values", "uncertainty")
        for name, v in values.items():
            if not blocks[name].is_scalar:
                raise ValueError(f"parameter uncertainty_values: {name!r} is a full complex "
                                 f"block; only scalar blocks can be set (it stays 0)")
            if not (math.isfinite(v) and abs(v) <= 1.0):
                raise ValueError(f"parameter uncertainty_values: {name}={v!r} must be in "
                                 f"[-1, 1] (normalised)")
        return {n: float(v) for n, v in values.items()}

    # ------------------------------------------------------------------ model
    def trim(self):
        """Trim deflection at the current scheduling point, rad."""
        return 0.0 if self._trim is None else float(self._trim(self.point()))

    def point(self):
        """Current scheduling values in the blocks' units."""
        return {n: v * self.factors[n] for n, v in self.scheduling.items()}

    def frozen(self):
        """``(Phi, gamma, c, d, c_alpha, d_alpha)`` at the current point: ZOH of the control
        column, measured-output row (``c x + d u``), the ``alpha`` output row (or None)."""
        key = tuple(self.scheduling.values())
        if self._frozen_at != key:
            # uncertainty blocks without a given value are closed at 0 (nominal)
            values = {b.name: self.uncertainty.get(b.name, 0.0) if b.is_scalar
                      else np.zeros(b.shape) for b in self.lft.uncertainty_blocks}
            sys = self.lft.close({**self.point(), **values})
            Phi, Gam = zoh(sys.A, sys.B[:, [self._u]], self._dt)
            ca = da = None
            if self._alpha is not None:
                ca, da = sys.C[self._alpha], float(sys.D[self._alpha, self._u])
            self._frozen = (Phi, Gam[:, 0], sys.C[self._y], float(sys.D[self._y, self._u]),
                            ca, da)
            self._frozen_at = key
        return self._frozen

    def measured(self, u):
        """True measured output ``c x + d u`` for the input deviation ``u``."""
        _, _, c, d, _, _ = self.frozen()
        return float(c @ self.x + d * u)

    def alpha(self, u):
        """The ``alpha`` output for the input deviation ``u`` (NaN when the model has none)."""
        _, _, _, _, ca, da = self.frozen()
        return math.nan if ca is None else float(ca @ self.x + da * u)

    def step(self, u):
        """Advance one step with the input deviation ``u`` (deflection - trim) held."""
        Phi, gam, c, d, _, _ = self.frozen()
        y0 = float(c @ self.x + d * u)
        self.x = Phi @ self.x + gam * u
        dt = self._dt
        self.theta += 0.5 * dt * (y0 + float(c @ self.x + d * u))
        if not np.all(np.isfinite(self.x)):
            raise FloatingPointError(f"{self.where}: plant state diverged: {self.x}")
        for name, rate in self.rates.items():
            self.scheduling[name] += rate * dt


def _check_names(values, names, parameter, kind="scheduling"):
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise ValueError(f"parameter {parameter}: {unknown} are not {kind} blocks of the model "
                         f"({list(names)})")
    for name, v in values.items():
        if not math.isfinite(float(v)):
            raise ValueError(f"parameter {parameter}: {name}={v!r} is not finite")
