"""Scheduling-rate monitor: filtered Ṁ and ḣ against the controller's certified rate bounds.

A rate-bounded LPV controller is certified only while the scheduling parameters
change no faster than the bounds it was designed for (``meta.rate_bounds`` of
the controller file, written by the rate-bounded synthesis:
``{"mach": {"per_s": 0.1, "units": "1/s", ...}, "altitude": {"per_s": 250.0,
"units": "m/s", ...}}``; ``per_s: null`` = arbitrarily fast, not checked).
:class:`RateMonitor` estimates each parameter's rate from its measured samples
and flags those beyond their bound. ``scheduler_node`` feeds it every valid
Mach/altitude message and reports the rates on ``/diagnostics``
(docs/nodes.md).

Estimator (per parameter): the first-order filtered derivative
``d/dt x`` through ``1/(tau s + 1)``, discretised exactly for an input that is
linear between samples (ramp-invariant)::

    a   = exp(-(t_k - t_{k-1}) / tau)
    d_k = a d_{k-1} + (1 - a) (x_k - x_{k-1}) / (t_k - t_{k-1})

so a ramp ``x = r t`` gives ``d -> r`` exactly (no sampling bias), irregular
sample times are handled, and white measurement noise of standard deviation
``sigma`` sampled every ``h`` s leaves ``~ sigma sqrt(2 / (h tau))`` on ``d``
(for ``h << tau``). A sample whose time is not after the previous one (e.g. a
message stamped before the simulation clock advanced) is skipped: the next
later sample's difference spans both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from lpv_design.errors import ModelFileError

#: parameter name -> (units of the rate, diagnostics key of the estimate)
MONITORED = {"mach": ("1/s", "mach_rate_per_s"), "altitude": ("m/s", "altitude_rate_m_s")}


def parse_rate_bounds(meta_bounds, source="controller file"):
    """``{name: bound}`` from a controller file's ``meta.rate_bounds`` (finite bounds only).

    Parameters
    ----------
    meta_bounds : mapping or None
        ``meta.rate_bounds``: ``{name: {"per_s": float or None, "units": str, ...}}``.
        ``None`` (no bounds recorded) gives ``{}``.
    source : str
        Named in error messages (the file).

    Returns
    -------
    dict
        ``{name: bound}`` for the :data:`MONITORED` parameters with a finite bound.

    Raises
    ------
    ModelFileError
        Not a mapping, an entry without ``per_s``, a ``per_s`` that is not a positive
        number, or a unit other than the one the scheduler measures in (names the field
        and the value).
    """
    if meta_bounds is None:
        return {}
    if not isinstance(meta_bounds, dict):
        raise ModelFileError(f"{source}: field 'meta.rate_bounds': expected a mapping, got "
                             f"{meta_bounds!r}")
    bounds = {}
    for name, entry in meta_bounds.items():
        fld = f"meta.rate_bounds.{name}"
        if not isinstance(entry, dict) or "per_s" not in entry:
            raise ModelFileError(f"{source}: field '{fld}': expected a mapping with 'per_s', "
                                 f"got {entry!r}")
        value = entry["per_s"]
        if value is None:
            continue                    # arbitrarily fast: nothing to check
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise ModelFileError(f"{source}: field '{fld}.per_s': expected a number > 0 or "
                                 f"null, got {value!r}")
        if name not in MONITORED or math.isinf(value):
            continue
        units = entry.get("units", MONITORED[name][0])
        if units != MONITORED[name][0]:
            raise ModelFileError(f"{source}: field '{fld}.units': the scheduler measures "
                                 f"{name} rates in {MONITORED[name][0]}, got {units!r}")
        bounds[name] = float(value)
    return bounds


def runtime_rate_bounds(runtime):
    """Rate bounds of a loaded controller or bank runtime (``{}``: none recorded).

    A bank: :func:`bank_rate_bounds`.
    """
    bank = getattr(runtime, "bank", None)
    if bank is None:
        lf = runtime.ctrl.lft_file
        return parse_rate_bounds(lf.meta.get("rate_bounds"), lf.path or runtime.ctrl.path)
    return bank_rate_bounds(bank)


def bank_rate_bounds(bank):
    """Rate bounds of a :class:`lpv_design.bank.ControllerBank`: the bank file's
    ``meta.rate_bounds``; without one, the tightest bound per parameter over the patches
    that record one (``{}``: none)."""
    if "rate_bounds" in bank.meta:
        return parse_rate_bounds(bank.meta["rate_bounds"], str(bank.source))
    bounds = {}
    for p in bank.patches:
        for name, v in parse_rate_bounds(p.meta.get("rate_bounds"), str(p.path)).items():
            bounds[name] = min(v, bounds.get(name, math.inf))
    return bounds


def file_rate_bounds(path):
    """Rate bounds recorded in an ``lpv-lft/1`` controller or ``lpv-bank/1`` bank file."""
    from lpv_design.bank import is_bank_file, read_bank
    from lpv_design.io import read_lft

    if is_bank_file(path):
        return bank_rate_bounds(read_bank(path))
    return parse_rate_bounds(read_lft(path).meta.get("rate_bounds"), str(path))


@dataclass
class FilteredRate:
    """Ramp-invariant first-order filtered derivative of one signal (module docstring).

    Parameters
    ----------
    tau : float
        Filter time constant, s (> 0).
    """

    tau: float
    rate: float = 0.0                     #: current estimate, units/s
    max_abs: float = 0.0                  #: largest |rate| so far
    _t: float | None = field(default=None, repr=False)
    _x: float = field(default=0.0, repr=False)

    def __post_init__(self):
        if not (math.isfinite(self.tau) and self.tau > 0):
            raise ValueError(f"tau must be a finite time constant > 0 s, got {self.tau!r}")

    def update(self, t, x):
        """Feed the sample ``x`` taken at time ``t`` [s]; return the rate estimate."""
        if self._t is None:
            self._t, self._x = float(t), float(x)
            return self.rate
        dt = float(t) - self._t
        if not dt > 0:
            return self.rate
        a = math.exp(-dt / self.tau)
        self.rate = a * self.rate + (1.0 - a) * (float(x) - self._x) / dt
        self._t, self._x = float(t), float(x)
        self.max_abs = max(self.max_abs, abs(self.rate))
        return self.rate


class RateMonitor:
    """Filtered rates of the scheduling parameters and their bound checks.

    Parameters
    ----------
    bounds : dict
        ``{name: bound}`` (:func:`parse_rate_bounds`); names without a bound are
        estimated but not checked.
    tau : float
        Filter time constant, s.
    """

    def __init__(self, bounds, tau):
        self.bounds = dict(bounds)
        self.filters = {name: FilteredRate(tau) for name in MONITORED}
        self.exceeded_samples = 0

    def update(self, name, t, x):
        """Feed one sample of ``name`` (``"mach"`` or ``"altitude"``).

        Returns
        -------
        str or None
            A WARN text when the new estimate exceeds the bound, else None.
        """
        rate = self.filters[name].update(t, x)
        bound = self.bounds.get(name)
        if bound is None or abs(rate) <= bound:
            return None
        self.exceeded_samples += 1
        return (f"{name} rate {rate:.4g} {MONITORED[name][0]} exceeds the controller's "
                f"certified bound {bound:g} {MONITORED[name][0]}")

    def values(self):
        """``(key, value)`` pairs for ``/diagnostics`` (estimates, maxima, bounds)."""
        out = []
        for name, (_, key) in MONITORED.items():
            f = self.filters[name]
            bound = self.bounds.get(name)
            out += [(key, repr(f.rate)), (f"{key}_max_abs", repr(f.max_abs)),
                    (f"{key}_bound", "none" if bound is None else repr(bound))]
        out.append(("rate_exceeded_samples", self.exceeded_samples))
        return out
