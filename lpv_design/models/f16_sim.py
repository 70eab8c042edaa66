"""Fixed-step nonlinear simulation of the F-16 longitudinal plant (pure Python/numpy).

The airframe is integrated with classical RK4 at a fixed step (default
0.01 s = 100 Hz); the elevator actuator and the optional pitch-rate sensor
are stepped once per sample with the command held over the step (the way
``plant_node`` runs them). The integration runs on Python floats in book
units internally; inputs and outputs are SI.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from lpv_design.models.actuators import FirstOrderActuator
from lpv_design.models.f16 import F16Model, RTOD, STATE_NAMES
from lpv_design.models.f16_trim import trim_level
from lpv_design.units import FT


@dataclass(frozen=True)
class SimResult:
    """Time histories of a simulation (SI units).

    Attributes
    ----------
    t : ndarray (n+1,), s
    x : ndarray (n+1, 7), states ``vt m/s, alpha rad, theta rad, q rad/s, h m, x m, pow %``
    elevator : ndarray (n+1,), actuator deflection, rad
    elevator_cmd : ndarray (n+1,), command, rad (last entry repeats the previous)
    q_meas : ndarray (n+1,) or None, sensor output, rad/s
    mach : ndarray (n+1,)
    cpu_time : float, s of process CPU time spent in the integration loop
    """

    t: np.ndarray
    x: np.ndarray
    elevator: np.ndarray
    elevator_cmd: np.ndarray
    q_meas: np.ndarray | None
    mach: np.ndarray
    cpu_time: float

    def state(self, name):
        """Column of ``x`` by state name."""
        return self.x[:, STATE_NAMES.index(name)]

    @property
    def real_time_factor(self):
        """Simulated seconds per CPU second."""
        return float(self.t[-1] - self.t[0]) / max(self.cpu_time, 1e-12)


def rk4_step_book(model, s, thtl, el_deg, dt):
    """One RK4 step of the longitudinal equations in book units.

    Parameters
    ----------
    model : F16Model
    s : sequence of 7 floats, ``[vt ft/s, alpha, theta rad, q rad/s, h ft, x ft, pow %]``
    thtl : throttle ; el_deg : elevator deg (both held over the step) ; dt : s

    Returns
    -------
    list of 7 floats
    """
    f = model.derivatives_book
    k1 = f(s[0], s[1], s[2], s[3], s[4], s[6], thtl, el_deg)
    h2 = 0.5 * dt
    s2 = [a + h2 * b for a, b in zip(s, k1)]
    k2 = f(s2[0], s2[1], s2[2], s2[3], s2[4], s2[6], thtl, el_deg)
    s3 = [a + h2 * b for a, b in zip(s, k2)]
    k3 = f(s3[0], s3[1], s3[2], s3[3], s3[4], s3[6], thtl, el_deg)
    s4 = [a + dt * b for a, b in zip(s, k3)]
    k4 = f(s4[0], s4[1], s4[2], s4[3], s4[4], s4[6], thtl, el_deg)
    d6 = dt / 6.0
    return [a + d6 * (b + 2.0 * c + 2.0 * e + g) for a, b, c, e, g in zip(s, k1, k2, k3, k4)]


class F16Plant:
    """Fixed-step nonlinear F-16 plant with actuator and optional sensor (what a plant node steps).

    One call of :meth:`step` advances the plant by ``dt``: the airframe is
    integrated by RK4 with the actuator deflection of the start of the step
    held, then the actuator is stepped with the new command and the sensor
    with the new pitch rate. All interface quantities are SI.

    Parameters
    ----------
    model : F16Model, optional
        Default ``F16Model(0.30)``.
    dt : float
        Fixed step, s (default 0.01).
    actuator : object with ``reset(value)``, ``step(cmd, dt)``, ``position``, optional
        Default :class:`FirstOrderActuator` (20.2 rad/s, ±25 deg, 60 deg/s).
    sensor : object with ``reset(value)`` and ``step(true, dt)``, optional
        Pitch-rate sensor; without one the measured pitch rate is the true one.
    """

    #: layout of :meth:`state_vector` (for ``/flight/state``)
    STATE_LAYOUT = STATE_NAMES + ("elevator", "mach", "pitch_rate_meas")

    def __init__(self, model=None, *, dt=0.01, actuator=None, sensor=None):
        if not dt > 0:
            raise ValueError(f"dt={dt!r} s must be positive")
        self.model = model if model is not None else F16Model(0.30)
        self.dt = float(dt)
        self.actuator = actuator if actuator is not None else FirstOrderActuator()
        self.sensor = sensor
        self.t = 0.0
        self.k = 0
        self._s = None
        self.throttle = 0.0
        self.q_meas = 0.0

    @classmethod
    def trimmed(cls, mach, altitude_m, *, xcg=0.30, dt=0.01, actuator=None, sensor=None):
        """Plant reset to level-flight trim at (``mach``, ``altitude_m`` [m]); returns (plant, TrimPoint)."""
        model = F16Model(xcg)
        tp = trim_level(model, mach=mach, altitude_m=altitude_m)
        plant = cls(model, dt=dt, actuator=actuator, sensor=sensor)
        plant.reset(tp.x, tp.throttle, tp.elevator_rad)
        return plant, tp

    def reset(self, x0, throttle, elevator0):
        """Set the state (SI, shape (7,)), throttle and deflection [rad]; time back to 0."""
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (7,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be 7 finite numbers, got {x0!r}")
        self._s = [x0[0] / FT, x0[1], x0[2], x0[3], x0[4] / FT, x0[5] / FT, x0[6]]
        self.throttle = float(throttle)
        self.actuator.reset(float(elevator0))
        if self.sensor is not None:
            self.sensor.reset(x0[3])
        self.q_meas = float(x0[3])
        self.t = 0.0
        self.k = 0

    def _require(self):
        if self._s is None:
            raise RuntimeError("F16Plant.reset() must be called before stepping")

    def step(self, elevator_cmd, throttle=None):
        """Advance one step under ``elevator_cmd`` [rad] (and ``throttle``, default: unchanged)."""
        self._require()
        if throttle is not None:
            self.throttle = float(throttle)
        self._s = rk4_step_book(self.model, self._s, self.throttle,
                                self.actuator.position * RTOD, self.dt)
        self.actuator.step(float(elevator_cmd), self.dt)
        q = self._s[3]
        self.q_meas = self.sensor.step(q, self.dt) if self.sensor is not None else q
        self.k += 1
        self.t = self.k * self.dt
        return self

    @property
    def x(self):
        """Current state, SI, shape (7,)."""
        self._require()
        s = self._s
        return np.array([s[0] * FT, s[1], s[2], s[3], s[4] * FT, s[5] * FT, s[6]])

    @property
    def elevator(self):
        """Current actuator deflection, rad."""
        return self.actuator.position

    @property
    def altitude_m(self):
        """Current altitude, m."""
        self._require()
        return self._s[4] * FT

    @property
    def mach(self):
        """Current Mach number (book atmosphere)."""
        self._require()
        return self.model.air_data(self._s[0] * FT, self._s[4] * FT)[0]

    def state_vector(self):
        """``x`` followed by elevator [rad], Mach and measured pitch rate [rad/s] (see STATE_LAYOUT)."""
        return np.concatenate([self.x, [self.elevator, self.mach, self.q_meas]])


def simulate(model, x0, throttle, elevator_cmd, duration, *, dt=0.01, actuator=None,
             sensor=None, elevator0=None):
    """Simulate the longitudinal F-16 with actuator (and optional sensor) via :class:`F16Plant`.

    Parameters
    ----------
    model : F16Model
    x0 : array_like (7,)
        Initial SI state (e.g. ``TrimPoint.x``).
    throttle : float or callable ``t -> throttle``
        Throttle 0..1 held over each step.
    elevator_cmd : float, callable ``t -> rad`` or array_like (n,)
        Total elevator command (rad, positive trailing edge down) at each
        sample ``t_k = k dt``.
    duration : float
        s; ``n = round(duration / dt)`` steps.
    dt : float
        Fixed step, s (default 0.01 = 100 Hz).
    actuator, sensor : optional, see :class:`F16Plant`
    elevator0 : float, optional
        Initial deflection, rad (default: the first command).

    Returns
    -------
    SimResult
    """
    if not (dt > 0 and duration > 0):
        raise ValueError(f"need dt > 0 and duration > 0, got dt={dt!r}, duration={duration!r}")
    n = int(round(duration / dt))
    t = np.arange(n + 1) * dt
    if callable(elevator_cmd):
        cmd = np.array([float(elevator_cmd(tk)) for tk in t[:-1]])
    elif np.ndim(elevator_cmd) == 0:
        cmd = np.full(n, float(elevator_cmd))
    else:
        cmd = np.asarray(elevator_cmd, dtype=float)
        if cmd.shape != (n,):
            raise ValueError(f"elevator_cmd has shape {cmd.shape}, expected ({n},) for "
                             f"duration={duration} s at dt={dt} s")
    thr = (np.array([float(throttle(tk)) for tk in t[:-1]]) if callable(throttle)
           else np.full(n, float(throttle)))
    plant = F16Plant(model, dt=dt, actuator=actuator, sensor=sensor)
    plant.reset(x0, thr[0], cmd[0] if elevator0 is None else elevator0)
    traj = np.empty((n + 1, 7))
    el = np.empty(n + 1)
    qm = np.empty(n + 1) if sensor is not None else None
    traj[0] = plant._s
    el[0] = plant.elevator
    if qm is not None:
        qm[0] = plant.q_meas
    cmd_l = cmd.tolist()
    thr_l = thr.tolist()
    c0 = time.process_time()
    for k in range(n):
        plant.step(cmd_l[k], thr_l[k])
        traj[k + 1] = plant._s
        el[k + 1] = plant.actuator.position
        if qm is not None:
            qm[k + 1] = plant.q_meas
    cpu = time.process_time() - c0
    traj[:, 0] *= FT
    traj[:, 4] *= FT
    traj[:, 5] *= FT
    mach = np.array([model.air_data(v, h)[0] for v, h in zip(traj[:, 0], traj[:, 4])])
    return SimResult(t=t, x=traj, elevator=el, elevator_cmd=np.append(cmd, cmd[-1]), q_meas=qm,
                     mach=mach, cpu_time=cpu)
