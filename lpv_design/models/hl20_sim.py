"""Fixed-step nonlinear simulation of the HL-20 longitudinal plant (pure numpy, ROS-free).

Signal path per sample (paper 2, Figs III-3 and sensors): elevator command
-> control mixer (:func:`lpv_design.models.hl20.control_mixer`, speed brake
fixed) -> one :class:`~lpv_design.models.actuators.SecondOrderActuator` per
surface pair (wing flaps, upper body flaps, lower body flaps: 2nd-order
dynamics -> magnitude limit -> rate limit -> 0.005 s Padé delay) -> airframe
(:func:`lpv_design.models.hl20.dynamics`, RK4 with the surface deflections
held over the step) -> one :class:`~lpv_design.models.sensors.ColouredNoiseSensor`
per output (first-order filter, bias, band-limited noise sampled at 0.01 s,
seeded). SI units throughout.

Usage::

    sim = HL20Simulator.at_trim(trim_point)        # lpv_design.problems.hl20_longitudinal.trim
    y_meas = sim.step(elevator_cmd_rad, dt=0.01)   # dict output name -> measurement
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lpv_design.models import hl20 as H
from lpv_design.units import DEG
from lpv_design.models.actuators import SecondOrderActuator
from lpv_design.models.sensors import ColouredNoiseSensor

#: default sensor corners [rad/s] per output (assumed: no values in the seed)
SENSOR_CORNERS = {"q": 50.0, "nx": 50.0, "nz": 50.0, "alpha": 20.0, "gamma": 20.0,
                  "q_dyn": 20.0, "mach": 20.0, "h": 10.0}


@dataclass
class HL20Simulator:
    """Nonlinear HL-20 with actuators and sensors, stepped at a fixed sample time.

    Parameters
    ----------
    x : (5,) initial state [q, alpha, V, gamma, R] (SI)
    surfaces : (3,) initial [wing, upper, lower] deflections, rad
    delta : dict of normalised uncertainties of the simulated "true" vehicle
    config : HL20Config
    noise_power : dict output name -> noise power (units^2 s); default 0 (no noise)
    bias : dict output name -> bias (output units); default 0
    seed : int, base seed; sensor ``i`` uses ``seed + i``
    actuator : dict of SecondOrderActuator keyword arguments (wn, zeta, rate_limit, delay)
    """

    x: np.ndarray
    surfaces: np.ndarray
    delta: dict = field(default_factory=dict)
    config: H.HL20Config = field(default_factory=H.HL20Config)
    noise_power: dict = field(default_factory=dict)
    bias: dict = field(default_factory=dict)
    seed: int = 0
    actuator: dict = field(default_factory=dict)

    def __post_init__(self):
        self.x = np.asarray(self.x, dtype=float).copy()
        s = np.asarray(self.surfaces, dtype=float)
        kw = {"wn": 30.0, "zeta": 0.7, "rate_limit": 60.0 * DEG, "delay": 0.005, **self.actuator}
        limits = (30.0 * DEG, 30.0 * DEG, 30.0 * DEG)
        self.actuators = [SecondOrderActuator(position_limit=lim, initial=v, **kw) for lim, v in zip(limits, s)]
        unknown = (set(self.noise_power) | set(self.bias)) - set(H.OUTPUTS)
        if unknown:
            raise ValueError(f"noise_power/bias: unknown outputs {sorted(unknown)}; outputs are {H.OUTPUTS}")
        y0 = self.true_outputs()
        self.sensors = {}
        for i, name in enumerate(H.OUTPUTS):
            sen = ColouredNoiseSensor(corner=SENSOR_CORNERS[name], bias=self.bias.get(name, 0.0),
                                      noise_power=self.noise_power.get(name, 0.0), seed=self.seed + i,
                                      name=name)
            sen.reset(y0[i])
            self.sensors[name] = sen
        self.time = 0.0

    @classmethod
    def at_trim(cls, point, **kwargs):
        """Start in the trimmed glide ``point`` (a TrimPoint: ``x``, ``u``, ``mach``)."""
        cfg = kwargs.get("config") or H.HL20Config()
        surf = H.control_mixer(float(point.u[0]), cfg.speed_brake, float(point.mach))
        return cls(point.x, np.array(surf), **kwargs)

    def true_outputs(self):
        """Noise-free outputs (8,) of the airframe at the current state."""
        return H.dynamics(self.x, self.surface_deflections(), self.delta, self.config)[1]

    def surface_deflections(self):
        """Current [wing, upper, lower] deflections, rad."""
        return np.array([a.position for a in self.actuators])

    def _f(self, x, s):
        return H.dynamics(x, s, self.delta, self.config)[0]

    def step(self, elevator_cmd, dt=0.01):
        """Advance ``dt`` s; return ``{output: measurement}`` (SI) at the end of the step.

        Same order as :class:`lpv_design.models.f16_sim.F16Plant`: the airframe
        is integrated (RK4) with the surface deflections of the start of the
        step held, then the actuators are stepped with the mixed command
        ``elevator_cmd`` [rad] (mixer at the start-of-step Mach) and the
        sensors with the new true outputs.
        """
        if not dt > 0:
            raise ValueError(f"dt={dt!r} s must be positive")
        mach = float(self.true_outputs()[H.OUTPUTS.index("mach")])
        s = self.surface_deflections()
        x = self.x
        k1 = self._f(x, s)
        k2 = self._f(x + 0.5 * dt * k1, s)
        k3 = self._f(x + 0.5 * dt * k2, s)
        k4 = self._f(x + dt * k3, s)
        self.x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        cmds = H.control_mixer(float(elevator_cmd), self.config.speed_brake, mach)
        for a, c in zip(self.actuators, cmds):
            a.step(c, dt)
        self.time += dt
        y = self.true_outputs()
        self.measured = {n: self.sensors[n].step(v, dt) for n, v in zip(H.OUTPUTS, y)}
        return self.measured

    #: layout of :meth:`state_vector` (e.g. for ``/flight/state``)
    STATE_LAYOUT = H.STATES + ("wing_flap", "upper_body_flap", "lower_body_flap") + \
        tuple(f"{n}_meas" for n in H.OUTPUTS)

    def state_vector(self):
        """``x`` (5), surface deflections (3, rad), measured outputs (8), see :attr:`STATE_LAYOUT`."""
        meas = getattr(self, "measured", None) or {n: self.sensors[n].state + self.sensors[n].bias
                                                   for n in H.OUTPUTS}
        return np.concatenate([self.x, self.surface_deflections(), [meas[n] for n in H.OUTPUTS]])


def simulate(sim: HL20Simulator, elevator_cmd, dt=0.01):
    """Run ``sim`` over a command sequence (rad, one per step).

    Returns
    -------
    dict: ``t`` (n+1,), ``x`` (n+1, 5), ``y`` (n+1, 8) measured outputs (first row: sensors at start),
    ``surfaces`` (n+1, 3)
    """
    cmds = np.asarray(elevator_cmd, dtype=float)
    t = [sim.time]
    xs = [sim.x.copy()]
    ys = [[sim.sensors[n].state + sim.sensors[n].bias for n in H.OUTPUTS]]
    ss = [sim.surface_deflections()]
    for c in cmds:
        y = sim.step(c, dt)
        t.append(sim.time)
        xs.append(sim.x.copy())
        ys.append([y[n] for n in H.OUTPUTS])
        ss.append(sim.surface_deflections())
    return {"t": np.array(t), "x": np.array(xs), "y": np.array(ys), "surfaces": np.array(ss)}
