"""Pointwise robust-performance screening of a design problem's weights.

Before a scheduled design (minutes to an hour), ask at each frozen flight condition what
*any* controller could reach with these weights, and what the resulting loop looks like:

1. the generalized plant is frozen at the point, its uncertainty channels opened;
2. a constant scaling ``d`` multiplies the uncertainty outputs and divides the uncertainty
   inputs (``diag(d I, I) P diag(d^-1 I, I)``, the constant-D upper bound of μ);
3. an LTI H∞ controller is synthesised for each ``d`` of a log grid (slycot ``sb10ad`` via
   ``control.hinfsyn``), and the closed loop's **achieved** H∞ norm is recomputed
   independently (``riccati.hinf_norm``), since the solver's reported γ can be optimistic;
4. the best ``d`` is refined by a bounded scalar search in log d between its grid
   neighbours.

The best γ at a point is an upper bound on the robust-performance μ achievable by an LTI
controller there (constant D; frequency-dependent D-scales can only lower it), and every
scheduled controller of the same weights is at least as constrained, so a point with
γ well above 1 tells that the weights ask for more than the envelope allows. The
pointwise controllers' handling qualities show whether the weights express the
handling-quality specification (loops that meet μ < 1 but miss Level 1 mean the weights
leave the response shape free). One uncertainty block is supported (its scaling is one
scalar); more blocks are refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np
from scipy.optimize import minimize_scalar
from slycot.exceptions import SlycotError

from lpv_design.errors import SynthesisError
from lpv_design.lft import LFTSystem, Signal
from lpv_design.synthesis.plant import (GeneralizedPlant, open_uncertainty,
                                        scale_uncertainty_channels)
from lpv_design.synthesis.riccati import hinf_norm

__all__ = ["PointDesign", "frozen_scaled_plant", "best_pointwise_design", "controller_system"]


@dataclass(frozen=True)
class PointDesign:
    """Best constant-D LTI design at one frozen point.

    Attributes
    ----------
    point : dict
        Scheduling block -> value (block units).
    gamma : float
        Achieved H∞ norm of the d-scaled closed loop (recomputed, not the solver's).
    d : float
        The scaling of the uncertainty channels.
    controller : tuple of ndarray
        ``(A, B, C, D)`` of the LTI controller (inputs: measurements, outputs: controls).
    evaluations : int
        Syntheses tried.
    """

    point: dict
    gamma: float
    d: float
    controller: tuple
    evaluations: int


def _uncertainty_block(plant):
    """The plant's one uncertainty block name (None without one); more are refused."""
    unc = plant.uncertainty_blocks
    if len(unc) > 1:
        raise SynthesisError(f"pointwise screening supports one uncertainty block, got "
                             f"{[b.name for b in unc]}")
    return unc[0].name if unc else None


def frozen_scaled_plant(plant: GeneralizedPlant, point, d=1.0):
    """Frozen plant, uncertainty channels scaled by ``d`` and opened:
    ``(A, B, C, D, n_unc_in, n_unc_out)``.

    The scaling is :func:`~lpv_design.synthesis.plant.scale_uncertainty_channels`. Inputs
    ``[uncertainty, exogenous, control]``, outputs ``[uncertainty, performance, measured]``.

    Raises
    ------
    SynthesisError
        When the plant has more than one uncertainty block.
    """
    name = _uncertainty_block(plant)
    if name is not None:
        plant = scale_uncertainty_channels(plant, {name: d})
    sys_ = open_uncertainty(plant.ordered()).evaluate(dict(point))
    n_exo_in = len(plant.exogenous_inputs) + len(plant.control_inputs)
    n_exo_out = len(plant.performance_outputs) + len(plant.measured_outputs)
    mats = tuple(np.atleast_2d(np.asarray(m, float)) for m in (sys_.A, sys_.B, sys_.C, sys_.D))
    return (*mats, mats[1].shape[1] - n_exo_in, mats[2].shape[0] - n_exo_out)


def _design(plant, point, d):
    """(achieved γ, controller) of the LTI H∞ design at scaling d; (inf, None) on failure."""
    A, B, C, D, _, _ = frozen_scaled_plant(plant, point, d)
    try:
        K, CL, _, _ = ct.hinfsyn(ct.ss(A, B, C, D), len(plant.measured_outputs),
                                 len(plant.control_inputs))
    except SlycotError:          # no γ found, or a singular problem at this scaling
        return np.inf, None
    cl, ks = ct.ss(CL), ct.ss(K)
    loop = [np.atleast_2d(np.asarray(m, float)) for m in (cl.A, cl.B, cl.C, cl.D)]
    kmats = tuple(np.atleast_2d(np.asarray(m, float)) for m in (ks.A, ks.B, ks.C, ks.D))
    if not all(np.isfinite(m).all() for m in (*loop, *kmats)):
        return np.inf, None      # the solver's controller overflowed at this scaling
    if loop[0].size and np.linalg.eigvals(loop[0]).real.max() >= 0:
        return np.inf, None
    try:
        return float(hinf_norm(*loop)), kmats
    except SynthesisError:       # a loop pole on the imaginary axis to working precision
        return np.inf, None


def best_pointwise_design(plant: GeneralizedPlant, point, log10_d=np.linspace(-2.0, 3.0, 11)):
    """Best constant-D LTI H∞ design at a frozen point (module docstring).

    Parameters
    ----------
    plant : GeneralizedPlant
        One uncertainty block at most (none: plain H∞).
    point : dict
        Scheduling block -> value (block units).
    log10_d : array_like
        Increasing grid of log10 d; the best grid point is refined between its neighbours.

    Returns
    -------
    PointDesign

    Raises
    ------
    SynthesisError
        When no scaling gives a stabilising controller.
    """
    grid = np.asarray(log10_d, float)
    if _uncertainty_block(plant) is None:
        grid = np.zeros(1)
    results = [_design(plant, point, 10.0 ** x) for x in grid]
    evals = len(grid)
    k = int(np.argmin([g for g, _ in results]))
    best = (results[k][0], grid[k], results[k][1])
    if not np.isfinite(best[0]):
        raise SynthesisError(f"pointwise design at {dict(point)}: no scaling d in "
                             f"10^[{grid[0]:g}, {grid[-1]:g}] gives a stabilising controller")
    if grid.size > 1:
        lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
        found = {}

        def gamma_at(x):
            found[x] = _design(plant, point, 10.0 ** x)
            return found[x][0] if np.isfinite(found[x][0]) else 1e300

        minimize_scalar(gamma_at, bounds=(lo, hi), method="bounded", options={"xatol": 0.02})
        evals += len(found)
        x = min(found, key=lambda v: found[v][0])
        if found[x][0] < best[0]:
            best = (found[x][0], x, found[x][1])
    g, x, K = best
    return PointDesign(dict(point), float(g), float(10.0 ** x), K, evals)


def controller_system(design: PointDesign, plant: GeneralizedPlant):
    """The design's controller as a block-free :class:`LFTSystem` with the plant's signal names."""
    A, B, C, D = design.controller
    units = {s.name: s.units for s in (*plant.lft.inputs, *plant.lft.outputs)}
    return LFTSystem(A, B, C, D, (),
                     [Signal(n, units.get(n, "")) for n in plant.measured_outputs],
                     [Signal(n, units.get(n, "")) for n in plant.control_inputs],
                     [f"k{i}" for i in range(A.shape[0])])
