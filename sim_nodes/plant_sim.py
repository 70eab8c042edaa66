"""ROS-free fixed-step plant simulation shared by ``plant_node`` and offline runs.

Four plant models (``PlantConfig.model``):

``f16``
    The nonlinear Stevens & Lewis F-16 longitudinal model
    (:mod:`lpv_design.models.f16`), trimmed in level flight at the initial
    (Mach, altitude), throttle at its trim value (or ``throttle``) until commanded,
    integrated with RK4 (:func:`lpv_design.models.f16_sim.rk4_step_book`), with
    the first-order elevator actuator (20.2 rad/s, +-25 deg, 60 deg/s) and the
    pitch-rate gyro (first-order filter, optional seeded white noise).
``f16_paper_lpv``
    The paper's short-period LPV model (:func:`lpv_design.problems.f16_pitch.
    paper_lpv_model`) closed at the current Mach/altitude and advanced with
    an exact zero-order-hold step (:class:`sim_nodes.lpv_plant.LPVPlant`); states are deviations from trim, and its
    elevator input is ``deflection - trim_elevator(M, h)`` where the trim is
    0 (``lpv_trim="zero"``) or the nonlinear F-16's level-flight trim
    (``lpv_trim="f16"``: exact at a fixed condition, bilinear in a trim table
    when Mach/altitude move). Mach and altitude follow prescribed ramps
    ``mach_rate`` [1/s] and ``climb_rate`` [m/s] (a scheduled manoeuvre).
``lpv_file``
    Any ``lpv-lft/1`` model file (``model_file``; frozen or scheduled, any block
    names and units) flown by :class:`sim_nodes.lpv_plant.LPVPlant` like
    ``f16_paper_lpv``: exact zero-order hold per step at the current scheduling
    point, states = deviations from trim, control input ``control_input`` =
    deflection minus the file's ``trim`` schedule for that input (0 without one),
    the pitch-rate sensor on output ``measured_output``, scheduling values from
    ``scheduling_values`` (SI) moving at ``scheduling_rates``, uncertainty blocks at
    ``uncertainty_values`` (default 0: nominal). ``/flight/state`` has ``mach`` /
    ``altitude_m`` from blocks of those names (else NaN), ``vt`` NaN, ``alpha`` from
    an output ``alpha`` (else NaN), ``theta`` the integral of the measured output.
``hl20``
    The nonlinear HL-20 lifting body (:class:`lpv_design.models.hl20_sim.
    HL20Simulator`: spherical-Earth longitudinal equations, TM-4302
    aerodynamics, control mixer, 2nd-order actuators with rate limits and
    Padé delay, coloured-noise sensors), started in the equilibrium glide of
    the reference trajectory at ``mach`` (its altitude follows from the
    trajectory; ``altitude_m`` is not used). ``noise_std`` is the pitch-rate
    noise standard deviation per 0.01 s sample.

Throttle (f16 only): :meth:`PlantSim.step` takes an optional throttle
command in [0, 1] (the book's throttle: 0.77 = military power, 1 = full
afterburner; the engine's power lag follows it); without one the throttle
stays where it is (the trim value or ``PlantConfig.throttle``).

Timing: sample ``k`` is at ``t_k = k dt_ns`` ns (integer nanoseconds, so the
ROS ``/clock`` carries it exactly). :meth:`PlantSim.output` is the
measurement at ``t_k``; :meth:`PlantSim.step` holds the actuator deflection
over ``[t_k, t_k+1)``, integrates, then advances actuator and sensor with the
command received at ``t_k`` (the order used by
:func:`lpv_design.models.f16_sim.simulate`).

``/flight/state`` layout (:data:`STATE_LAYOUT`, SI): ``t [s], mach [1],
altitude [m], vt [m/s], alpha [rad], theta [rad], q [rad/s] (true),
elevator [rad] (actuator deflection), elevator_cmd [rad] (last command),
q_meas [rad/s], throttle [0..1] (applied; NaN for the models without an
engine)``; for ``f16_paper_lpv`` alpha, theta, q are deviations from
trim and vt is Mach times the book speed of sound; for ``hl20`` theta is
alpha + gamma and elevator the wing-flap deflection.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import numpy as np

from lpv_design.errors import TrimError

# Each plant model's modules are imported where that model is set up, not here: the actuator
# and trim modules pull in python-control (2.6-3.7 s to import on the shared 2-core machine),
# which plant_node's other models and pilot-only runs never need.

MODELS = ("f16", "f16_paper_lpv", "hl20", "lpv_file")
LPV_TRIMS = ("zero", "f16")
STATE_LAYOUT = ("t", "mach", "altitude_m", "vt_mps", "alpha_rad", "theta_rad", "q_rad_s",
                "elevator_rad", "elevator_cmd_rad", "q_meas_rad_s", "throttle")
#: trim-table grid of the f16_paper_lpv plant when Mach/altitude move
TRIM_TABLE_MACH = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
TRIM_TABLE_ALT_M = (0.0, 1500.0, 3000.0, 4500.0, 6000.0, 7500.0, 9000.0)


@dataclass(frozen=True)
class PlantConfig:
    """Plant simulation settings (SI units).

    Parameters
    ----------
    model : {"f16", "f16_paper_lpv", "hl20", "lpv_file"}
    mach, altitude_m : float
        Initial trim condition (the built-in models).
    xcg : float
        Centre of gravity, chord fraction (f16 and the f16 trim of the LPV plant).
    dt : float
        Step, s; must be a whole number of nanoseconds.
    noise_std : float
        Pitch-rate sensor white noise, rad/s per sample (0 = none).
    seed : int
        Noise seed (``np.random.default_rng``).
    sensor_corner : float
        Gyro filter corner, rad/s (``inf`` = no filter).
    throttle : float or None
        f16 only: throttle 0..1 (None = trim value).
    lpv_trim : {"zero", "f16"}
        Trim elevator used by the f16_paper_lpv plant.
    mach_rate, climb_rate : float
        f16_paper_lpv only: prescribed dM/dt [1/s] and dh/dt [m/s].
    actuator_bandwidth, actuator_position_limit, actuator_rate_limit : float
        rad/s, rad, rad/s.
    model_file : str
        lpv_file only: the ``lpv-lft/1`` model file (``kind: model`` or ``plant``).
    control_input, measured_output : str
        lpv_file only: the model's control input (driven by the actuator) and the
        output the pitch-rate sensor measures.
    scheduling_values, scheduling_rates : mapping
        lpv_file only: initial SI value per scheduling block (default: its centre)
        and its prescribed rate, SI per second (default 0).
    uncertainty_values : mapping
        lpv_file only: normalised value per scalar uncertainty block (default 0).
    """

    model: str = "f16"
    mach: float = 0.6
    altitude_m: float = 4572.0
    xcg: float = 0.30
    dt: float = 0.01
    noise_std: float = 0.0
    seed: int = 0
    sensor_corner: float = 100.0
    throttle: float | None = None
    lpv_trim: str = "f16"
    mach_rate: float = 0.0
    climb_rate: float = 0.0
    actuator_bandwidth: float = 20.2
    actuator_position_limit: float = math.radians(25.0)
    actuator_rate_limit: float = math.radians(60.0)
    model_file: str = ""
    control_input: str = "elevator"
    measured_output: str = "q"
    scheduling_values: dict = field(default_factory=dict)
    scheduling_rates: dict = field(default_factory=dict)
    uncertainty_values: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}, got {self.model!r}")
        if self.lpv_trim not in LPV_TRIMS:
            raise ValueError(f"lpv_trim must be one of {LPV_TRIMS}, got {self.lpv_trim!r}")
        for name in ("mach", "dt", "sensor_corner", "actuator_bandwidth",
                     "actuator_position_limit", "actuator_rate_limit"):
            v = getattr(self, name)
            if not (v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        for name in ("altitude_m", "noise_std", "mach_rate", "climb_rate", "xcg"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")
        if self.noise_std < 0:
            raise ValueError(f"noise_std must be >= 0, got {self.noise_std!r}")
        ns = self.dt * 1e9
        if abs(ns - round(ns)) > 1e-6 or round(ns) < 1:
            raise ValueError(f"dt={self.dt!r} s must be a whole number of nanoseconds")
        if self.throttle is not None and not (0.0 <= self.throttle <= 1.0):
            raise ValueError(f"throttle must be in [0, 1] or None, got {self.throttle!r}")
        if self.model != "f16_paper_lpv" and (self.mach_rate or self.climb_rate):
            raise ValueError("mach_rate/climb_rate prescribe the scheduling trajectory of the "
                             "f16_paper_lpv plant only; the nonlinear f16 flies its own "
                             "(an lpv_file plant: scheduling_rates)")
        if self.model == "lpv_file" and not self.model_file:
            raise ValueError("model 'lpv_file' needs model_file (an lpv-lft/1 model file)")
        for name in ("model_file", "scheduling_values", "scheduling_rates",
                     "uncertainty_values"):
            if self.model != "lpv_file" and getattr(self, name):
                raise ValueError(f"{name} is for model 'lpv_file' only (model is "
                                 f"{self.model!r})")

    @property
    def dt_ns(self):
        return int(round(self.dt * 1e9))


@dataclass(frozen=True)
class PlantOutput:
    """Measurement at sample ``k`` (SI)."""

    k: int
    t_ns: int
    mach: float
    altitude_m: float
    pitch_rate: float        #: sensor output, rad/s
    state: tuple             #: values in :data:`STATE_LAYOUT` order
    scheduling: dict         #: scheduling parameter name -> SI value (one topic each)

    @property
    def t(self):
        return self.t_ns / 1e9


@functools.lru_cache(maxsize=8)
def _f16_trim_table(xcg):
    from lpv_design.models.f16_trim import trim_level

    tab = np.empty((len(TRIM_TABLE_MACH), len(TRIM_TABLE_ALT_M)))
    for i, m in enumerate(TRIM_TABLE_MACH):
        for j, h in enumerate(TRIM_TABLE_ALT_M):
            tab[i, j] = trim_level(mach=m, altitude_m=h, xcg=xcg).elevator_rad
    return tab


def f16_trim_schedule(xcg=0.30):
    """Trim elevator of the nonlinear F-16 as an ``lpv-lft/1`` ``trim`` schedule.

    Level-flight trims on :data:`TRIM_TABLE_MACH` x :data:`TRIM_TABLE_ALT_M`
    (the table the ``f16_paper_lpv`` plant interpolates), keyed by the
    controller blocks ``mach`` and ``altitude`` [m], output ``elevator_cmd``
    [rad].
    """
    tab = _f16_trim_table(xcg)
    return {"parameters": ["mach", "altitude"],
            "grid": [list(TRIM_TABLE_MACH), list(TRIM_TABLE_ALT_M)],
            "values": {"elevator_cmd": tab.tolist()},
            "source": f"nonlinear F-16 level-flight trims, xcg={xcg} (sim_nodes.plant_sim)"}


def _bilinear(xs, ys, tab, x, y):
    xs, ys = np.asarray(xs), np.asarray(ys)
    x = min(max(x, xs[0]), xs[-1])
    y = min(max(y, ys[0]), ys[-1])
    i = min(int(np.searchsorted(xs, x, side="right")) - 1, len(xs) - 2)
    j = min(int(np.searchsorted(ys, y, side="right")) - 1, len(ys) - 2)
    u = (x - xs[i]) / (xs[i + 1] - xs[i])
    v = (y - ys[j]) / (ys[j + 1] - ys[j])
    return float((1 - u) * (1 - v) * tab[i, j] + u * (1 - v) * tab[i + 1, j]
                 + (1 - u) * v * tab[i, j + 1] + u * v * tab[i + 1, j + 1])


class PlantSim:
    """Fixed-step plant with actuator and pitch-rate sensor (see module docstring).

    Parameters
    ----------
    config : PlantConfig

    Raises
    ------
    TrimError
        No level-flight trim at the initial condition.
    """

    def __init__(self, config: PlantConfig):
        from lpv_design.models.actuators import FirstOrderActuator
        from lpv_design.models.sensors import pitch_rate_sensor

        self.config = config
        c = config
        self.actuator = FirstOrderActuator(c.actuator_bandwidth, c.actuator_position_limit,
                                           c.actuator_rate_limit)
        corner = None if math.isinf(c.sensor_corner) else c.sensor_corner
        self.sensor = pitch_rate_sensor(corner=corner, noise_std=c.noise_std, seed=c.seed)
        self._dt = c.dt_ns / 1e9
        self.k = 0
        self.last_cmd = None
        self.model_meta = {}       #: ``meta`` of the model file (lpv_file)
        if c.model == "f16":
            self._init_f16()
        elif c.model == "hl20":
            self._init_hl20()
        elif c.model == "lpv_file":
            self._init_lpv_file()
        else:
            self._init_lpv()
        self.sensor.reset(self._true_q())
        self._q_meas = self._true_q()

    # ------------------------------------------------------------------ f16
    def _init_f16(self):
        from lpv_design.units import FT
        from lpv_design.models.f16 import F16Model
        from lpv_design.models.f16_trim import trim_level

        c = self.config
        self.model = F16Model(c.xcg)
        self.trim = trim_level(self.model, mach=c.mach, altitude_m=c.altitude_m)
        self.throttle = self.trim.throttle if c.throttle is None else c.throttle
        x = self.trim.x
        self._FT = FT
        self._s = [x[0] / FT, x[1], x[2], x[3], x[4] / FT, x[5] / FT, x[6]]
        self.trim_elevator = self.trim.elevator_rad
        self.actuator.reset(self.trim_elevator)

    # ------------------------------------------------------------------ hl20
    def _init_hl20(self):
        from lpv_design.models.hl20_sim import HL20Simulator
        from lpv_design.problems.hl20_longitudinal import trim as trim_hl20

        c = self.config
        noise = {"q": c.noise_std ** 2 * 0.01} if c.noise_std else {}
        self.trim = trim_hl20(c.mach)     # equilibrium glide on the default trajectory
        self.hl20 = HL20Simulator.at_trim(self.trim, noise_power=noise, seed=c.seed)
        self.trim_elevator = float(self.trim.u[0])
        self.hl20.measured = dict(zip(self._hl20_outputs(), self.hl20.true_outputs()))

    @staticmethod
    def _hl20_outputs():
        from lpv_design.models.hl20 import OUTPUTS

        return OUTPUTS

    # ------------------------------------------------------------------ lpv
    def _init_lpv(self):
        from lpv_design.problems.f16_pitch import paper_lpv_model
        from sim_nodes.lpv_plant import LPVPlant

        c = self.config
        self._fixed_trim = None
        if c.lpv_trim == "f16":
            from lpv_design.models.f16_trim import trim_level

            if not (c.mach_rate or c.climb_rate):
                self._fixed_trim = trim_level(mach=c.mach, altitude_m=c.altitude_m,
                                              xcg=c.xcg).elevator_rad
        # states: alpha, q deviations from trim; theta: pitch-attitude deviation
        self.lpv = LPVPlant(paper_lpv_model(), self._dt,
                            scheduling={"mach": c.mach, "altitude": c.altitude_m},
                            rates={"mach": c.mach_rate, "altitude": c.climb_rate},
                            trim=lambda p: self._lpv_trim(p["mach"], p["altitude"]),
                            where="f16_paper_lpv")
        self.trim_elevator = self.lpv.trim()
        self.actuator.reset(self.trim_elevator)

    def _init_lpv_file(self):
        from lpv_design.errors import ModelFileError
        from lpv_design.io import read_lft
        from lpv_ros.runtime import TrimSchedule
        from sim_nodes.lpv_plant import LPVPlant

        c = self.config
        lf = read_lft(c.model_file)
        if lf.kind not in ("model", "plant"):
            raise ModelFileError(f"{c.model_file}: field 'kind': plant_node flies a 'model' "
                                 f"or 'plant' file, got {lf.kind!r}")
        self.model_meta = lf.meta
        trim = TrimSchedule.from_file(lf, c.control_input)
        self.lpv = LPVPlant(lf.lft, self._dt, control_input=c.control_input,
                            measured_output=c.measured_output,
                            scheduling=c.scheduling_values, rates=c.scheduling_rates,
                            uncertainty=c.uncertainty_values, trim=trim,
                            where=str(c.model_file))
        self.trim_elevator = self.lpv.trim()
        self.actuator.reset(self.trim_elevator)

    def _lpv_trim(self, mach, alt):
        c = self.config
        if c.lpv_trim == "zero":
            return 0.0
        if self._fixed_trim is not None:
            return self._fixed_trim
        try:
            tab = _f16_trim_table(c.xcg)
        except TrimError as exc:
            raise TrimError(f"f16_paper_lpv trim table at xcg={c.xcg}: {exc}") from None
        return _bilinear(TRIM_TABLE_MACH, TRIM_TABLE_ALT_M, tab, mach, alt)

    # ------------------------------------------------------------------ common
    def _true_q(self):
        if self.config.model == "hl20":
            return float(self.hl20.x[0])
        if self.config.model == "f16":
            return self._s[3]
        return self.lpv.measured(self.actuator.position - self.lpv.trim())

    def _flight(self):
        """(mach, altitude_m, vt, alpha, theta, q) now and the scheduling values (SI)."""
        if self.config.model == "hl20":
            y = dict(zip(self._hl20_outputs(), self.hl20.true_outputs()))
            q, alpha, v, gamma, _ = (float(v_) for v_ in self.hl20.x)
            return (y["mach"], y["h"], v, alpha, alpha + gamma, q), self._air_scheduling(
                y["mach"], y["h"], y["q_dyn"])
        if self.config.model == "f16":
            s = self._s
            vt, h = s[0] * self._FT, s[4] * self._FT
            mach, qbar = self.model.air_data(vt, h)
            return (mach, h, vt, s[1], s[2], s[3]), self._air_scheduling(mach, h, qbar)
        lpv = self.lpv
        u = self.actuator.position - lpv.trim()
        mach = lpv.scheduling.get("mach", math.nan)
        alt = lpv.scheduling.get("altitude", math.nan)
        vt = math.nan
        if self.config.model == "f16_paper_lpv":
            from lpv_design.units import FT
            from lpv_design.models.atmosphere import speed_of_sound_book_fps

            vt = mach * speed_of_sound_book_fps(alt / FT) * FT
        return (mach, alt, vt, lpv.alpha(u), lpv.theta, lpv.measured(u)), dict(lpv.scheduling)

    @staticmethod
    def _air_scheduling(mach, altitude_m, dynamic_pressure_pa):
        """Scheduling values a nonlinear model publishes (SI): Mach, altitude [m] and
        dynamic pressure [Pa]."""
        return {"mach": float(mach), "altitude": float(altitude_m),
                "dynamic_pressure": float(dynamic_pressure_pa)}

    def output(self) -> PlantOutput:
        """The measurement at the current sample."""
        (mach, h, vt, al, th, q), sched = self._flight()
        position = (self.hl20.surface_deflections()[0] if self.config.model == "hl20"
                    else self.actuator.position)
        cmd = position if self.last_cmd is None else self.last_cmd
        t_ns = self.k * self.config.dt_ns
        throttle = self.throttle if self.config.model == "f16" else math.nan
        state = (t_ns / 1e9, mach, h, vt, al, th, q, position, cmd, self._q_meas, throttle)
        return PlantOutput(self.k, t_ns, float(mach), float(h), float(self._q_meas), state,
                           sched)

    def step(self, elevator_cmd, throttle=None) -> PlantOutput:
        """Advance one step; return the new output.

        Parameters
        ----------
        elevator_cmd : float
            Total elevator command, rad.
        throttle : float, optional
            Throttle command in [0, 1], held from now on (f16 only; the other models have
            no engine and ignore it). None keeps the current throttle.
        """
        cmd = float(elevator_cmd)
        if not math.isfinite(cmd):
            raise ValueError(f"elevator_cmd must be finite, got {elevator_cmd!r}")
        if throttle is not None:
            thr = float(throttle)
            if not 0.0 <= thr <= 1.0:        # also rejects NaN
                raise ValueError(f"throttle must be in [0, 1], got {throttle!r}")
            if self.config.model == "f16":
                self.throttle = thr
        dt = self._dt
        if self.config.model == "hl20":
            meas = self.hl20.step(cmd, dt)
            if not np.all(np.isfinite(self.hl20.x)):
                raise FloatingPointError(f"hl20 state diverged at k={self.k}: {self.hl20.x}")
            self.last_cmd = cmd
            self._q_meas = float(meas["q"])
            self.k += 1
            return self.output()
        deflection = self.actuator.position
        if self.config.model == "f16":
            from lpv_design.models.f16 import RTOD
            from lpv_design.models.f16_sim import rk4_step_book

            self._s = rk4_step_book(self.model, self._s, self.throttle, deflection * RTOD, dt)
            if not all(math.isfinite(v) for v in self._s):
                raise FloatingPointError(f"f16 state diverged at k={self.k}: {self._s}")
        else:
            self.lpv.step(deflection - self.lpv.trim())
        self.actuator.step(cmd, dt)
        self.last_cmd = cmd
        self._q_meas = self.sensor.step(self._true_q(), dt)
        self.k += 1
        return self.output()


def make_plant(**kwargs) -> PlantSim:
    """``PlantSim(PlantConfig(**kwargs))``."""
    return PlantSim(PlantConfig(**kwargs))


def with_changes(config: PlantConfig, **changes) -> PlantConfig:
    """A copy of ``config`` with fields replaced (validated)."""
    return replace(config, **changes)


def paper_lpv_sim_record(effectiveness=1.2, *, T=300, mach=0.55, mach_rate=0.05, dt=0.01,
                         amplitude=np.deg2rad(0.5), noise_std=2e-4, seed=1):
    """Open-loop multisine run of ``PlantSim(f16_paper_lpv)`` accelerating at ``mach_rate``.

    The independent simulator behind the time-domain validation test with measured θ(t)
    (the model side is :func:`lpv_design.problems.validation_cases.paper_lpv_sim_steps`).

    The command is ``effectiveness * multisine`` (lpv trim "zero").

    Returns
    -------
    dict ``u`` (command, rad), ``y`` (measured q), ``mach``, ``altitude`` (per sample).
    """
    from lpv_design.problems.validation_cases import ALT0_M
    from lpv_design.validation.frequency import multisine

    m = multisine(T, dt, np.arange(1, min(T // 2 - 1, 15)), amplitude, seed=seed)
    sim = PlantSim(PlantConfig(model="f16_paper_lpv", mach=mach, altitude_m=ALT0_M,
                               mach_rate=mach_rate, noise_std=noise_std, seed=seed,
                               sensor_corner=100.0, lpv_trim="zero"))
    out = sim.output()
    y, ma, h = [], [], []
    for k in range(T):
        y.append(out.pitch_rate)
        ma.append(out.mach)
        h.append(out.altitude_m)
        out = sim.step(effectiveness * m[k])
    return {"u": m, "y": np.array(y), "mach": np.array(ma), "altitude": np.array(h), "dt": dt}


# ---------------------------------------------------------------------------
# wrong-model matrix on recorded closed-loop flights (docs/validation.md)
# ---------------------------------------------------------------------------
#: (id, label, effectiveness, delay [samples], short-period scale, bound, invalidated?)
