"""Discrete-time actuator models for fixed-step plant simulation (pure numpy).

Every actuator offers the same small stepping API so that a plant node can
drive any of them at its fixed sample time::

    act = FirstOrderActuator()          # the paper's F-16 elevator actuator
    act.reset(trim_elevator_rad)
    for k in range(n):
        deflection = act.step(command_rad, dt)

``step(cmd, dt)`` holds ``cmd`` constant over ``[t, t + dt)`` (zero-order
hold) and returns the deflection at ``t + dt``. Angles are in rad, rates in
rad/s, times in s.

The building blocks are small, separately testable classes:
:class:`Saturation` (magnitude limit), :class:`RateLimit` and
:class:`SampleDelay` (transport delay as a whole number of samples). An
actuator composes them; a second-order actuator with a Padé delay (HL-20)
is meant to be added here as another class with the same ``reset``/``step``
/``position`` interface (see :class:`Actuator`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque

import control
import numpy as np

from lpv_design.units import DEG


class Saturation:
    """Symmetric or asymmetric magnitude limit ``lower <= y <= upper``.

    Parameters
    ----------
    lower, upper : float
        Limits (same units as the signal), ``lower < upper``.
    """

    def __init__(self, lower, upper):
        if not (math.isfinite(lower) and math.isfinite(upper) and lower < upper):
            raise ValueError(f"Saturation needs finite lower < upper, got lower={lower!r}, upper={upper!r}")
        self.lower = float(lower)
        self.upper = float(upper)

    def __call__(self, value):
        return min(max(value, self.lower), self.upper)


class RateLimit:
    """Limit the change of a signal over one step to ``±rate * dt``.

    Parameters
    ----------
    rate : float
        Maximum rate (units/s), positive; ``math.inf`` disables the limit.
    """

    def __init__(self, rate):
        if not (rate > 0):
            raise ValueError(f"RateLimit needs rate > 0, got rate={rate!r}")
        self.rate = float(rate)

    def __call__(self, previous, target, dt):
        dmax = self.rate * dt
        return previous + min(max(target - previous, -dmax), dmax)


class SampleDelay:
    """Pure transport delay of ``delay`` seconds implemented as a sample buffer.

    The delay must be a whole number of steps of the (fixed) ``dt`` used in
    :meth:`__call__`; the first call fixes ``dt``.

    Parameters
    ----------
    delay : float
        Delay in s, ``>= 0``.
    initial : float
        Output until the buffer has filled.
    """

    def __init__(self, delay, initial=0.0):
        if not (math.isfinite(delay) and delay >= 0):
            raise ValueError(f"SampleDelay needs a finite delay >= 0 s, got delay={delay!r}")
        self.delay = float(delay)
        self._dt = None
        self._buf = deque()
        self._initial = float(initial)

    def reset(self, value=0.0):
        """Fill the buffer with ``value`` (the output until new samples arrive)."""
        self._initial = float(value)
        self._buf.clear()
        if self._dt is not None:
            self._buf.extend([self._initial] * self._n)

    def __call__(self, value, dt):
        if self._dt is None:
            n = self.delay / dt
            self._n = int(round(n))
            if abs(n - self._n) > 1e-6:
                raise ValueError(f"SampleDelay: delay={self.delay} s is not a whole number of "
                                 f"steps of dt={dt} s ({n:.6g} steps)")
            self._dt = dt
            self._buf.extend([self._initial] * self._n)
        elif abs(dt - self._dt) > 1e-12 * max(1.0, self._dt):
            raise ValueError(f"SampleDelay: dt changed from {self._dt} s to {dt} s")
        if self._n == 0:
            return value
        self._buf.append(value)
        return self._buf.popleft()


class Actuator(ABC):
    """Interface of the discrete actuator models (abstract base class).

    Subclasses implement ``reset(value)``, ``step(cmd, dt) -> float`` and the
    ``position`` property, and ``linear_model()`` returning the unlimited,
    undelayed dynamics as a :class:`control.TransferFunction`.
    """

    position: float

    @abstractmethod
    def reset(self, value=0.0):
        """Put the actuator at rest at ``value``."""

    @abstractmethod
    def step(self, cmd, dt):
        """Advance by ``dt`` s with command ``cmd``; returns the new position."""

    @abstractmethod
    def linear_model(self):
        """Unlimited, undelayed dynamics as a ``control.TransferFunction``."""


class FirstOrderActuator(Actuator):
    """First-order actuator ``bandwidth / (s + bandwidth)`` with limits and delay.

    Signal path: command → transport delay → magnitude limit → first-order
    lag whose rate is limited to ``±rate_limit`` → output (kept within the
    magnitude limit). Over one step the lag is integrated exactly under a
    zero-order-held command, then the change is rate-limited.

    Parameters
    ----------
    bandwidth : float
        Pole in rad/s (default 20.2, the paper's elevator actuator).
    position_limit : float
        Magnitude limit in rad (default 25 deg).
    rate_limit : float
        Rate limit in rad/s (default 60 deg/s).
    delay : float
        Transport delay in s (default 0; must be a whole number of steps).
    initial : float
        Initial deflection, rad.
    """

    def __init__(self, bandwidth=20.2, position_limit=25.0 * DEG, rate_limit=60.0 * DEG,
                 delay=0.0, initial=0.0):
        if not (math.isfinite(bandwidth) and bandwidth > 0):
            raise ValueError(f"bandwidth={bandwidth!r} rad/s must be positive")
        self.bandwidth = float(bandwidth)
        self.saturation = Saturation(-position_limit, position_limit)
        self.rate = RateLimit(rate_limit)
        self.delay = SampleDelay(delay, initial)
        self.position = float(initial)
        self._decay = None   # (dt, exp(-bandwidth dt))

    @property
    def position_limit(self):
        """Magnitude limit, rad."""
        return self.saturation.upper

    @property
    def rate_limit(self):
        """Rate limit, rad/s."""
        return self.rate.rate

    def reset(self, value=0.0):
        """Set the deflection (and the delay buffer) to ``value`` [rad]."""
        self.position = self.saturation(float(value))
        self.delay.reset(self.position)

    def step(self, cmd, dt):
        """Advance one step of ``dt`` s under command ``cmd`` [rad]; return the deflection [rad]."""
        if not dt > 0:
            raise ValueError(f"dt={dt!r} s must be positive")
        c = self.saturation(self.delay(float(cmd), dt))
        if self._decay is None or self._decay[0] != dt:
            self._decay = (dt, math.exp(-self.bandwidth * dt))
        target = c + (self.position - c) * self._decay[1]
        self.position = self.saturation(self.rate(self.position, target, dt))
        return self.position

    def linear_model(self):
        """``bandwidth / (s + bandwidth)`` as a :class:`control.TransferFunction`."""
        return control.tf([self.bandwidth], [1.0, self.bandwidth], inputs="cmd", outputs="deflection")

    def simulate(self, commands, dt):
        """Step through a command sequence; returns the deflections, shape (n,)."""
        return np.array([self.step(c, dt) for c in np.asarray(commands, dtype=float)])


# --------------------------------------------------------------------------
# HL-20 (paper 2): 2nd-order dynamics -> magnitude limit -> rate limit -> Padé delay
# --------------------------------------------------------------------------
class PadeDelay:
    """First-order Padé approximation of a transport delay ``T``: ``(1 - s T/2) / (1 + s T/2)``.

    Realisation ``x' = -(2/T) x + u``, ``y = (4/T) x - u``; stepped exactly
    under a zero-order-held input. Unit DC gain, phase ``-2 atan(w T / 2)``.

    Parameters
    ----------
    delay : float
        ``T`` in s, > 0.
    initial : float
        Steady-state input/output value at start.
    """

    def __init__(self, delay=0.005, initial=0.0):
        if not (math.isfinite(delay) and delay > 0):
            raise ValueError(f"PadeDelay needs a finite delay > 0 s, got delay={delay!r}")
        self.delay = float(delay)
        self._a = 2.0 / self.delay
        self._disc = None   # (dt, exp(-a dt))
        self.reset(initial)

    def reset(self, value=0.0):
        """Steady state at ``value`` (output = input = value)."""
        self.state = float(value) / self._a
        self.output = float(value)

    def step(self, value, dt):
        """Advance ``dt`` s with input ``value`` held; return the output at ``t + dt``."""
        if not dt > 0:
            raise ValueError(f"dt={dt!r} s must be positive")
        if self._disc is None or self._disc[0] != dt:
            self._disc = (dt, math.exp(-self._a * dt))
        e = self._disc[1]
        self.state = e * self.state + (1.0 - e) / self._a * float(value)
        self.output = 2.0 * self._a * self.state - float(value)
        return self.output

    def linear_model(self):
        """``(1 - s T/2) / (1 + s T/2)`` as a :class:`control.TransferFunction`."""
        T = self.delay
        return control.tf([-T / 2.0, 1.0], [T / 2.0, 1.0], inputs="u", outputs="y")

    def phase(self, omega):
        """Analytic phase ``-2 atan(omega T / 2)`` [rad] at ``omega`` [rad/s]."""
        return -2.0 * np.arctan(np.asarray(omega, dtype=float) * self.delay / 2.0)


class SecondOrderActuator(Actuator):
    """HL-20 surface actuator: ``wn^2 / (s^2 + 2 zeta wn s + wn^2)`` -> magnitude limit -> rate limit -> Padé delay.

    The second-order dynamics are stepped exactly (zero-order-held command,
    matrix exponential); their output is clipped to ``±position_limit``, then
    rate limited to ``±rate_limit`` per second, then passed through the
    first-order Padé delay (:class:`PadeDelay`).

    Parameters
    ----------
    wn : float
        Natural frequency, rad/s (default 30).
    zeta : float
        Damping ratio (default 0.7).
    position_limit : float
        rad (default 30 deg).
    rate_limit : float
        rad/s (default 60 deg/s).
    delay : float
        s (default 0.005, the paper's value).
    initial : float
        Initial deflection, rad.
    """

    def __init__(self, wn=30.0, zeta=0.7, position_limit=30.0 * DEG, rate_limit=60.0 * DEG,
                 delay=0.005, initial=0.0):
        if not (math.isfinite(wn) and wn > 0):
            raise ValueError(f"wn={wn!r} rad/s must be positive")
        if not (math.isfinite(zeta) and zeta > 0):
            raise ValueError(f"zeta={zeta!r} must be positive")
        self.wn = float(wn)
        self.zeta = float(zeta)
        self.saturation = Saturation(-position_limit, position_limit)
        self.rate = RateLimit(rate_limit)
        self.pade = PadeDelay(delay)
        self._disc = None
        self.reset(initial)

    def reset(self, value=0.0):
        """Steady state at deflection ``value`` [rad] (clipped to the limit)."""
        v = self.saturation(float(value))
        self._x = np.array([v, 0.0])
        self._limited = v
        self.pade.reset(v)
        self.position = v

    def _matrices(self, dt):
        if self._disc is None or self._disc[0] != dt:
            from scipy.linalg import expm

            w, z = self.wn, self.zeta
            M = np.zeros((3, 3))
            M[:2, :2] = [[0.0, 1.0], [-w * w, -2.0 * z * w]]
            M[1, 2] = w * w
            E = expm(M * dt)
            self._disc = (dt, E[:2, :2], E[:2, 2])
        return self._disc[1], self._disc[2]

    def step(self, cmd, dt):
        """Advance one step of ``dt`` s under command ``cmd`` [rad]; return the deflection [rad]."""
        if not dt > 0:
            raise ValueError(f"dt={dt!r} s must be positive")
        Ad, Bd = self._matrices(dt)
        self._x = Ad @ self._x + Bd * float(cmd)
        self._limited = self.rate(self._limited, self.saturation(float(self._x[0])), dt)
        self.position = self.pade.step(self._limited, dt)
        return self.position

    def linear_model(self):
        """Second-order dynamics times the Padé delay (no limits), :class:`control.TransferFunction`."""
        w, z = self.wn, self.zeta
        g = control.tf([w * w], [1.0, 2.0 * z * w, w * w]) * self.pade.linear_model()
        return control.tf(g.num, g.den, inputs="cmd", outputs="deflection")

    def simulate(self, commands, dt):
        """Step through a command sequence; returns the deflections, shape (n,)."""
        return np.array([self.step(c, dt) for c in np.asarray(commands, dtype=float)])
