"""Discrete-time sensor models for fixed-step plant simulation (pure numpy).

A sensor turns the true value of a signal into a measurement:
first-order (coloured) filter → bias → additive white Gaussian noise drawn
from a seeded ``np.random.default_rng(seed)`` once per sample. Noise is off
by default. The API mirrors :mod:`lpv_design.models.actuators`::

    gyro = pitch_rate_sensor(noise_std=1e-3, seed=7)
    gyro.reset(q0)
    q_meas = gyro.step(q_true, dt)

``reset`` also re-seeds the generator, so a reset sensor reproduces the
same noise sequence.
"""

from __future__ import annotations

import math

import numpy as np


class FirstOrderSensor:
    """Generic sensor: first-order filter, bias and seeded Gaussian noise.

    Parameters
    ----------
    corner : float or None
        Filter corner (pole) in rad/s; ``None`` or ``inf`` = no filter.
    bias : float
        Constant bias added to the filtered value (signal units).
    noise_std : float
        Standard deviation of the white noise per sample (signal units);
        0 disables noise.
    seed : int or None
        Seed of ``np.random.default_rng``.
    name, units : str
        Descriptive only.
    """

    def __init__(self, corner=None, bias=0.0, noise_std=0.0, seed=0, name="sensor", units=""):
        if corner is not None and not (corner > 0):
            raise ValueError(f"corner={corner!r} rad/s must be positive (or None for no filter)")
        if not (math.isfinite(noise_std) and noise_std >= 0):
            raise ValueError(f"noise_std={noise_std!r} must be finite and >= 0")
        if not math.isfinite(bias):
            raise ValueError(f"bias={bias!r} must be finite")
        self.corner = None if corner is None or math.isinf(corner) else float(corner)
        self.bias = float(bias)
        self.noise_std = float(noise_std)
        self.seed = seed
        self.name = name
        self.units = units
        self._rng = np.random.default_rng(seed)
        self.state = 0.0
        self._gain = None   # (dt, 1 - exp(-corner dt))

    def reset(self, value=0.0):
        """Set the filter state to ``value`` and re-seed the noise generator."""
        self.state = float(value)
        self._rng = np.random.default_rng(self.seed)

    def step(self, true_value, dt):
        """Advance the filter one step of ``dt`` s (input held) and return the measurement."""
        if not dt > 0:
            raise ValueError(f"dt={dt!r} s must be positive")
        if self.corner is None:
            self.state = float(true_value)
        else:
            if self._gain is None or self._gain[0] != dt:
                self._gain = (dt, -math.expm1(-self.corner * dt))
            self.state += self._gain[1] * (float(true_value) - self.state)
        y = self.state + self.bias
        if self.noise_std > 0.0:
            y += self.noise_std * float(self._rng.standard_normal())
        return y

    def measure(self, true_values, dt):
        """Step through a sequence of true values; returns the measurements, shape (n,)."""
        return np.array([self.step(v, dt) for v in np.asarray(true_values, dtype=float)])


def pitch_rate_sensor(corner=100.0, bias=0.0, noise_std=0.0, seed=0):
    """Pitch-rate gyro model (rad/s): filter corner 100 rad/s by default, no bias, no noise.

    Parameters
    ----------
    corner : float or None
        Filter corner, rad/s.
    bias : float
        rad/s.
    noise_std : float
        rad/s per sample.
    seed : int or None

    Returns
    -------
    FirstOrderSensor
    """
    return FirstOrderSensor(corner=corner, bias=bias, noise_std=noise_std, seed=seed,
                            name="pitch_rate", units="rad/s")


class ColouredNoiseSensor:
    """HL-20 sensor (paper 2): first-order coloured filter, bias, band-limited white noise.

    ``y = K / (s + K) [x + nu] + b`` where ``nu`` is Gaussian white noise
    sampled every ``noise_sample_time`` s (default 0.01) and held in between,
    with variance ``noise_power / noise_sample_time`` (the band-limited
    white-noise convention of the paper's Simulink block), drawn from
    ``np.random.default_rng(seed)``. The filter is stepped exactly under the
    held input, so the noise reaching ``y`` is coloured by the corner ``K``.

    Parameters
    ----------
    corner : float
        ``K`` in rad/s, > 0.
    bias : float
        ``b`` (signal units).
    noise_power : float
        Power spectral density height (signal units^2 s); 0 disables noise.
    noise_sample_time : float
        s, > 0.
    seed : int or None
    """

    def __init__(self, corner=50.0, bias=0.0, noise_power=0.0, noise_sample_time=0.01, seed=0,
                 name="sensor", units=""):
        if not (math.isfinite(corner) and corner > 0):
            raise ValueError(f"corner={corner!r} rad/s must be finite and positive")
        if not (math.isfinite(noise_power) and noise_power >= 0):
            raise ValueError(f"noise_power={noise_power!r} must be finite and >= 0")
        if not (math.isfinite(noise_sample_time) and noise_sample_time > 0):
            raise ValueError(f"noise_sample_time={noise_sample_time!r} s must be positive")
        if not math.isfinite(bias):
            raise ValueError(f"bias={bias!r} must be finite")
        self.corner = float(corner)
        self.bias = float(bias)
        self.noise_power = float(noise_power)
        self.noise_sample_time = float(noise_sample_time)
        self.noise_std = math.sqrt(self.noise_power / self.noise_sample_time)
        self.seed = seed
        self.name = name
        self.units = units
        self.reset(0.0)

    def reset(self, value=0.0):
        """Filter state to ``value``, time to 0, re-seed the generator (same noise sequence again)."""
        self.state = float(value)
        self.time = 0.0
        self._rng = np.random.default_rng(self.seed)
        self._sample_index = -1
        self.noise = 0.0

    def _noise_now(self):
        k = int(math.floor(self.time / self.noise_sample_time + 1e-9))
        while self._sample_index < k:
            self.noise = self.noise_std * float(self._rng.standard_normal()) if self.noise_std > 0 else 0.0
            self._sample_index += 1
        return self.noise

    def step(self, true_value, dt):
        """Advance ``dt`` s (true value and the current noise sample held); return the measurement."""
        if not dt > 0:
            raise ValueError(f"dt={dt!r} s must be positive")
        u = float(true_value) + self._noise_now()
        self.state += -math.expm1(-self.corner * dt) * (u - self.state)
        self.time += dt
        return self.state + self.bias

    def measure(self, true_values, dt):
        """Step through a sequence of true values; returns the measurements, shape (n,)."""
        return np.array([self.step(v, dt) for v in np.asarray(true_values, dtype=float)])
