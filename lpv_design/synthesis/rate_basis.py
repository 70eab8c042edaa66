"""Rate bounds, design grids and parameter-dependent Lyapunov bases (docs/synthesis.md, rate-bounded).

Shared by the rate-bounded synthesis (:mod:`lpv_design.synthesis.rate_bounded`) and the
rate-bounded analysis (:mod:`lpv_design.synthesis.rate_analysis`).

Scheduling parameters are normalised, ``θ_i = (p_i - c_i) / h_i`` with |θ_i| <= 1, so a
physical rate bound |ṗ_i| <= ν_i^phys (block units per second) is |θ̇_i| <= ν_i^phys / h_i.
A parameter may be declared arbitrarily fast (``inf``): the Lyapunov basis then does not
depend on it, so its rate never enters the conditions.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from lpv_design.errors import SynthesisError

__all__ = ["RateBounds", "parse_rate_bounds", "LyapunovBasis", "unit_grid", "rate_vertices",
           "midpoints"]


@dataclass(frozen=True)
class RateBounds:
    """Rate bounds per scheduling parameter, physical and normalised.

    Attributes
    ----------
    names : tuple of str
        Scheduling block names, in block order.
    physical : tuple of float
        |ṗ_i| bound in the block's units per second (``inf``: arbitrarily fast).
    normalised : tuple of float
        |θ̇_i| bound (physical / half range), 1/s.
    units : tuple of str
        Block units (the physical bound is in ``units``/s).
    """

    names: tuple
    physical: tuple
    normalised: tuple
    units: tuple

    @property
    def bounded(self):
        """Boolean mask: which parameters have a finite rate bound."""
        return tuple(math.isfinite(v) for v in self.normalised)

    def as_dict(self):
        """JSON form: ``{name: {"per_s": ν, "units": u, "normalised_per_s": ν/h}}``."""
        return {n: {"per_s": _json_float(p), "units": f"{u}/s" if u != "1" else "1/s",
                    "normalised_per_s": _json_float(v)}
                for n, p, v, u in zip(self.names, self.physical, self.normalised, self.units)}

    def scaled(self, factor):
        """The same bounds times ``factor`` (> 0)."""
        return RateBounds(self.names, tuple(p * factor for p in self.physical),
                          tuple(v * factor for v in self.normalised), self.units)


def _json_float(x):
    return None if not math.isfinite(x) else float(x)


def parse_rate_bounds(spec, blocks) -> RateBounds:
    """Validate rate bounds against a model's scheduling blocks.

    Parameters
    ----------
    spec : str or mapping
        ``"mach=0.1,altitude=250"`` or ``{"mach": 0.1, "altitude": 250}``; values in each
        block's own units per second (``inf`` allowed: arbitrarily fast). Every scheduling
        block must be named.
    blocks : sequence of Block
        The scheduling blocks (center, half_range, units).

    Returns
    -------
    RateBounds

    Raises
    ------
    SynthesisError
        A value that is not a number, <= 0 or NaN; a name that is no scheduling block; a
        scheduling block without a bound. The message names the field and the value.
    """
    blocks = [b for b in blocks if b.is_scheduling]
    names = [b.name for b in blocks]
    if isinstance(spec, str):
        items = {}
        for part in filter(None, (p.strip() for p in spec.split(","))):
            if "=" not in part:
                raise SynthesisError(f"--rate-bounds: expected NAME=VALUE, got {part!r}")
            key, val = (s.strip() for s in part.split("=", 1))
            if key in items:
                raise SynthesisError(f"--rate-bounds: {key!r} given twice")
            items[key] = val
    elif isinstance(spec, Mapping):
        items = dict(spec)
    else:
        raise SynthesisError(f"rate bounds must be a string or a mapping, got {spec!r}")
    if not items:
        raise SynthesisError("rate bounds: none given")
    unknown = sorted(set(items) - set(names))
    if unknown:
        raise SynthesisError(f"rate bounds: {unknown} name no scheduling parameter of the model "
                             f"(its parameters are {names})")
    missing = [n for n in names if n not in items]
    if missing:
        raise SynthesisError(f"rate bounds: no bound for scheduling parameter(s) {missing} "
                             f"(give NAME=inf for an arbitrarily fast parameter)")
    phys, norm = [], []
    for b in blocks:
        raw = items[b.name]
        try:
            v = float(raw)
        except (TypeError, ValueError):
            raise SynthesisError(f"rate bounds: {b.name}={raw!r} is not a number") from None
        if isinstance(raw, bool) or not (v > 0):      # also rejects NaN
            raise SynthesisError(f"rate bounds: {b.name}={raw!r} must be > 0 "
                                 f"({b.units}/s; inf for arbitrarily fast)")
        phys.append(v)
        norm.append(v / b.half_range)
    return RateBounds(tuple(names), tuple(phys), tuple(norm), tuple(b.units for b in blocks))


def unit_grid(n_params, n):
    """Tensor grid of ``n`` points per parameter on [-1, 1] (one point: the centre).

    Returns
    -------
    (n**n_params, n_params) ndarray
    """
    if n < 1:
        raise SynthesisError(f"grid: need >= 1 point per parameter, got {n}")
    axis = np.zeros(1) if n == 1 else np.linspace(-1.0, 1.0, n)
    if n_params == 0:
        return np.zeros((1, 0))
    return np.array(list(itertools.product(axis, repeat=n_params)), dtype=float)


def midpoints(n_params, n):
    """Cell centres of the ``n``-point grid (points between grid points); empty for n = 1."""
    if n < 2 or n_params == 0:
        return np.zeros((0, n_params))
    axis = np.linspace(-1.0, 1.0, n)
    mids = 0.5 * (axis[1:] + axis[:-1])
    return np.array(list(itertools.product(mids, repeat=n_params)), dtype=float)


def rate_vertices(rates: RateBounds):
    """Vertices of the rate box of the bounded parameters (others 0), shape (2**k, n_params)."""
    nu = np.array([v if math.isfinite(v) else 0.0 for v in rates.normalised])
    idx = [i for i, ok in enumerate(rates.bounded) if ok]
    out = []
    for signs in itertools.product((-1.0, 1.0), repeat=len(idx)):
        v = np.zeros(len(nu))
        v[idx] = np.asarray(signs) * nu[idx]
        out.append(v)
    return np.array(out) if out else np.zeros((1, len(nu)))


class LyapunovBasis:
    """Monomials of total degree <= ``degree`` in the rate-bounded parameters.

    Parameters
    ----------
    n_params : int
    degree : int
        0 gives a constant Lyapunov matrix (the arbitrarily-fast certificate on the grid).
    active : sequence of bool, optional
        Parameters the basis may depend on (default all); an arbitrarily fast parameter
        must be inactive.
    """

    def __init__(self, n_params, degree, active=None):
        if degree < 0 or int(degree) != degree:
            raise SynthesisError(f"basis degree must be an integer >= 0, got {degree!r}")
        active = [True] * n_params if active is None else list(active)
        idx = [i for i, a in enumerate(active) if a]
        exps = []
        for e in itertools.product(range(int(degree) + 1), repeat=len(idx)):
            if sum(e) <= degree:
                full = [0] * n_params
                for i, k in zip(idx, e):
                    full[i] = k
                exps.append(tuple(full))
        exps.sort(key=lambda e: (sum(e), tuple(-x for x in e)))
        self.n_params = n_params
        self.degree = int(degree)
        self.exponents = tuple(exps)

    def __len__(self):
        return len(self.exponents)

    def values(self, theta: Sequence[float]):
        """f_j(θ), shape (len(self),)."""
        th = np.asarray(theta, dtype=float)
        return np.array([np.prod(th ** np.asarray(e)) for e in self.exponents])

    def gradients(self, theta: Sequence[float]):
        """∂f_j/∂θ_i, shape (n_params, len(self))."""
        th = np.asarray(theta, dtype=float)
        g = np.zeros((self.n_params, len(self)))
        for j, e in enumerate(self.exponents):
            for i in range(self.n_params):
                if e[i]:
                    d = list(e)
                    d[i] -= 1
                    g[i, j] = e[i] * np.prod(th ** np.asarray(d))
        return g

    def rate_weights(self, theta, v):
        """Σ_i v_i ∂f_j/∂θ_i: the weights of the coefficient matrices in Ṗ at rate ``v``."""
        return np.asarray(v, dtype=float) @ self.gradients(theta)
