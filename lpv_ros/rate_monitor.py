"""Scheduling-rate monitor: filtered rates of the scheduling parameters against the
controller's certified rate bounds.

A rate-bounded LPV controller is certified only while the scheduling parameters
change no faster than the bounds it was designed for (``meta.rate_bounds`` of
the controller file, written by the rate-bounded synthesis, per scheduling
block in the block's units per second, e.g. ``{"mach": {"per_s": 0.1,
"units": "1/s", ...}, "altitude": {"per_s": 250.0, "units": "m/s", ...}}``;
``per_s: null`` = arbitrarily fast, not checked). :class:`RateMonitor`
estimates each parameter's rate from its measured samples (in the block's
units) and flags those beyond their bound. ``scheduler_node`` feeds it every
valid scheduling message and reports the rates on ``/diagnostics`` as
``NAME_rate_per_s`` (docs/nodes.md).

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

from lpv_design.bank import is_bank_file, read_bank
from lpv_design.errors import ModelFileError
from lpv_design.io import read_lft
from lpv_design.units import rate_units


def rate_key(name):
    """Diagnostics key of the rate estimate of scheduling parameter ``name``."""
    return f"{name}_rate_per_s"


def block_units(blocks):
    """``{name: units}`` of the scheduling blocks among ``blocks``."""
    return {b.name: b.units for b in blocks if b.is_scheduling}


def parse_rate_bounds(meta_bounds, units, source="controller file"):
    """``{name: bound}`` from a controller file's ``meta.rate_bounds`` (finite bounds only).

    Parameters
    ----------
    meta_bounds : mapping or None
        ``meta.rate_bounds``: ``{name: {"per_s": float or None, "units": str, ...}}``.
        ``None`` (no bounds recorded) gives ``{}``.
    units : mapping
        ``{block name: block units}`` of the controller's scheduling blocks
        (:func:`block_units`); entries for other names are ignored.
    source : str
        Named in error messages (the file).

    Returns
    -------
    dict
        ``{name: bound}`` (block units per second) for the blocks with a finite bound.

    Raises
    ------
    ModelFileError
        Not a mapping, an entry without ``per_s``, a ``per_s`` that is not a positive
        number, or a rate unit other than the block's units per second (names the field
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
        if name not in units or math.isinf(value):
            continue
        want = rate_units(units[name])
        got = entry.get("units", want)
        if got != want:
            raise ModelFileError(f"{source}: field '{fld}.units': block {name!r} is in "
                                 f"{units[name]!r}, so its rate is measured in {want}, got "
                                 f"{got!r}")
        bounds[name] = float(value)
    return bounds


def runtime_rate_bounds(runtime):
    """Rate bounds of a loaded controller or bank runtime (``{}``: none recorded).

    A bank: :func:`bank_rate_bounds`.
    """
    bank = getattr(runtime, "bank", None)
    if bank is None:
        lf = runtime.ctrl.lft_file
        return parse_rate_bounds(lf.meta.get("rate_bounds"), block_units(runtime.ctrl.blocks),
                                 lf.path or runtime.ctrl.path)
    return bank_rate_bounds(bank)


def bank_rate_bounds(bank):
    """Rate bounds of a :class:`lpv_design.bank.ControllerBank`: the bank file's
    ``meta.rate_bounds``; without one, the tightest bound per parameter over the patches
    that record one (``{}``: none)."""
    units = block_units(bank.patches[0].lft.blocks)
    if "rate_bounds" in bank.meta:
        return parse_rate_bounds(bank.meta["rate_bounds"], units, str(bank.source))
    bounds = {}
    for p in bank.patches:
        for name, v in parse_rate_bounds(p.meta.get("rate_bounds"), units,
                                         str(p.path)).items():
            bounds[name] = min(v, bounds.get(name, math.inf))
    return bounds


def file_rate_bounds(path):
    """Rate bounds recorded in an ``lpv-lft/1`` controller or ``lpv-bank/1`` bank file."""
    if is_bank_file(path):
        return bank_rate_bounds(read_bank(path))
    lf = read_lft(path)
    return parse_rate_bounds(lf.meta.get("rate_bounds"), block_units(lf.lft.blocks), str(path))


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
    units : mapping
        ``{name: units}`` of the monitored parameters (:func:`block_units`): one
        filter each, samples in these units.
    """

    def __init__(self, bounds, tau, units):
        self.bounds = dict(bounds)
        self.units = {name: rate_units(u) for name, u in units.items()}
        self.filters = {name: FilteredRate(tau) for name in units}
        self.exceeded_samples = 0

    def update(self, name, t, x):
        """Feed one sample of parameter ``name`` (in its block's units).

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
        units = self.units[name]
        return (f"{name} rate {rate:.4g} {units} exceeds the controller's certified bound "
                f"{bound:g} {units}")

    def values(self):
        """``(key, value)`` pairs for ``/diagnostics``: per parameter ``NAME_rate_per_s``
        (estimate), ``NAME_rate_per_s_max_abs``, ``NAME_rate_per_s_bound`` ("none"
        without one), ``NAME_rate_units``; and ``rate_exceeded_samples``."""
        out = []
        for name, f in self.filters.items():
            key = rate_key(name)
            bound = self.bounds.get(name)
            out += [(key, repr(f.rate)), (f"{key}_max_abs", repr(f.max_abs)),
                    (f"{key}_bound", "none" if bound is None else repr(bound)),
                    (f"{name}_rate_units", self.units[name])]
        out.append(("rate_exceeded_samples", self.exceeded_samples))
        return out
