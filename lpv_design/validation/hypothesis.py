"""The validation hypothesis: how large the model says its uncertainty and the noise are.

A model is (in)validated *together with* its uncertainty and noise bounds, so
both must be stated; nothing here falls back to a default size:

* **uncertainty**: per uncertainty block the bound on its normalised
  ``Delta`` -- from the model file (``bound:`` on the block, a number or a
  weight ``{num, den}``), from an ``lpv-weights/1`` file, or given
  explicitly (``--delta-bound``). None of them is an error.
* **noise**: the sensor specification (white noise std per sample, from the
  model file's ``validation.noise_std`` or the weights file), or a
  model-free estimate from the data (:func:`lpv_design.validation.frequency.
  noise_sigma`, the scatter of the data's own nonparametric frequency
  response). Either way one value per frequency, the same for every
  candidate model.
* **operating point** of a frozen model (``validation.operating_point`` and
  ``operating_tolerance``): the flight must stay within it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lpv_design.errors import LPVError
from lpv_design.validation import frequency as F

NOISE_SOURCES = ("auto", "spec", "data")


def bound_magnitude(bound, omega):
    """``|W(j omega)|`` of a block bound (number or ``{"num", "den"}``), shape (nf,)."""
    omega = np.asarray(omega, float)
    if isinstance(bound, dict):
        s = 1j * omega
        return np.abs(np.polyval(bound["num"], s) / np.polyval(bound["den"], s))
    return np.full(omega.shape, float(bound))


def _describe(bound):
    if isinstance(bound, dict):
        return f"W(s) = ({' '.join(f'{c:+g}' for c in bound['num'])}) / " \
               f"({' '.join(f'{c:+g}' for c in bound['den'])}) (descending powers of s)"
    return f"{float(bound):g}"


@dataclass(frozen=True)
class Hypothesis:
    """Uncertainty and noise bounds a model is validated with (see module docstring).

    Attributes
    ----------
    bounds : dict
        Uncertainty block name -> bound (number or ``{"num", "den"}``), or
        ``None`` when a weights file gives one weight for all blocks.
    weights : WeightsFile or None
    delta_source : str
    noise_std : dict or None
        Output name -> sensor noise std per sample (the spec), or ``None``
        for the model-free estimate.
    noise_origin : str
        Where the spec came from (file and field) or ``"data"``.
    noise_gain, alpha : float
        Noise bound = ``noise_gain x coverage(alpha) x sigma``.
    operating_point, operating_tolerance : dict
        Frozen model's flight condition (data roles) and the largest
        deviation accepted; empty when not stated.
    """

    bounds: dict | None
    weights: object
    delta_source: str
    noise_std: dict | None
    noise_origin: str
    noise_gain: float = 1.0
    alpha: float = 1e-3
    operating_point: dict | None = None
    operating_tolerance: dict | None = None

    @property
    def structure(self):
        """Uncertainty structure the bound was stated for (``None``: the model's blocks)."""
        return None if self.weights is None else self.weights.structure

    def delta_weight(self, omega, blocks):
        """Per-block ``|W_Delta(omega)|``: dict block -> ndarray (nf,)."""
        if self.weights is not None:
            w = self.weights.delta_weight(omega)
            return {b: w for b in blocks}
        return {b: bound_magnitude(self.bounds[b], omega) for b in blocks}

    def noise_weight(self, fd, outputs):
        """Per-bin noise bound ``(nf, ny)`` for frequency data ``fd`` and its description.

        Parameters
        ----------
        fd : FrequencyData
        outputs : sequence of str
            Model output names (columns of ``fd.Y``).

        Raises
        ------
        LPVError
            The data hold fewer than two averaged periods (no model-free estimate).
        """
        ny = fd.Y.shape[1]
        c = F.noise_coverage(fd.omega.size, self.alpha, ny)
        if self.noise_std is not None:
            missing = [o for o in outputs if o not in self.noise_std]
            if missing:
                raise LPVError(f"noise spec ({self.noise_origin}) has no std for output(s) "
                               f"{missing}")
            sig = np.array([self.noise_std[o] for o in outputs]) / math.sqrt(
                fd.period * fd.n_periods)
            bound = self.noise_gain * c * np.broadcast_to(sig, (fd.omega.size, ny))
            text = (f"sensor spec ({self.noise_origin}): white noise std per sample "
                    + ", ".join(f"{o} {self.noise_std[o]:g}" for o in outputs)
                    + f"; per-bin bound = {self.noise_gain:g} x {c:.3f} (coverage alpha "
                      f"{self.alpha:g} over {fd.omega.size} bins) x std / sqrt(N P)")
            return np.array(bound), text
        sig = F.noise_sigma(fd)
        if fd.n_periods < 2 or not np.isfinite(sig).all():
            raise LPVError("model-free noise estimate needs at least 2 averaged periods; give "
                           "a sensor spec (validation.noise_std in the model file) or a longer "
                           "record")
        bound = self.noise_gain * c * F.smooth_sigma(sig)
        text = (f"model-free estimate: {self.noise_gain:g} x {c:.3f} (coverage alpha "
                f"{self.alpha:g} over {fd.omega.size} bins) x per-bin noise std from the "
                f"period-to-period scatter of the data's nonparametric frequency response "
                f"(smoothed over 5 bins; the tested model is not used)")
        return bound, text

    def summary(self):
        """JSON-ready description (``delta_bound``, ``delta_source``, ``noise_source``)."""
        if self.weights is not None:
            w = self.weights.uncertainty
            num, den = w.tf()
            delta = {b: {"num": [float(x) for x in num], "den": [float(x) for x in den]}
                     for b in self.weights.blocks}
        else:
            delta = {k: v for k, v in self.bounds.items()}
        return {"delta_bound": delta, "delta_source": self.delta_source,
                "noise_source": "spec" if self.noise_std is not None else "data",
                "noise_origin": self.noise_origin,
                "noise_std_per_sample": self.noise_std}


def hypothesis(model_file, weights_file=None, delta_bound=None, noise_source="auto",
               noise_gain=1.0, alpha=1e-3):
    """The validation hypothesis of a model file, with optional explicit overrides.

    Parameters
    ----------
    model_file : LFTFile
        Its uncertainty blocks' ``bound`` and its ``validation`` section.
    weights_file : str, optional
        ``lpv-weights/1`` file: ``W_Delta(s)`` for the listed blocks and the
        noise std per sample (a spec).
    delta_bound : float, optional
        Explicit bound for every block (overrides the file's).
    noise_source : {"auto", "spec", "data"}
        ``auto``: the spec when the model or weights file states one, else
        the model-free estimate from the data.
    noise_gain, alpha : float

    Returns
    -------
    Hypothesis

    Raises
    ------
    LPVError
        No uncertainty bound for some block, or ``spec`` without a spec.
    """
    if noise_source not in NOISE_SOURCES:
        raise LPVError(f"noise source {noise_source!r} must be one of {NOISE_SOURCES}")
    if not (noise_gain > 0 and math.isfinite(noise_gain)):
        raise LPVError(f"noise gain {noise_gain!r} must be > 0")
    blocks = [b.name for b in model_file.lft.uncertainty_blocks]
    where = model_file.path or model_file.name
    val = model_file.validation or {}
    weights, bounds = None, None
    spec, origin = val.get("noise_std"), f"{where}: validation.noise_std"
    if weights_file is not None and delta_bound is not None:
        raise LPVError("give either a weights file or --delta-bound, not both")
    if weights_file is not None:
        from lpv_design.validation.weights import read_weights

        weights = read_weights(weights_file)
        other = sorted(set(blocks) - set(weights.blocks))
        if other:
            raise LPVError(f"weights file {weights_file} lists blocks {list(weights.blocks)}; "
                           f"the model also has {other}")
        source = f"weights file {weights_file}"
        if spec is None:
            outs = [s.name for s in model_file.lft.outputs]
            spec = {o: weights.noise_sigma for o in outs}
            origin = f"{weights_file}: noise.sigma_per_sample"
            noise_gain = noise_gain * weights.noise_gain
    elif delta_bound is not None:
        if not (delta_bound >= 0 and math.isfinite(delta_bound)):
            raise LPVError(f"--delta-bound={delta_bound} must be a finite number >= 0")
        bounds = {b: float(delta_bound) for b in blocks}
        source = f"--delta-bound {delta_bound:g} (every block)"
    else:
        missing = [b for b in blocks if b not in model_file.bounds]
        if missing:
            raise LPVError(f"{where}: no uncertainty bound for block(s) {missing}: a model is "
                           f"validated with its uncertainty size, and none is assumed. Add "
                           f"'bound: B' (or a weight {{num, den}}) to the block in the model "
                           f"file, or give a weights file (--weights, weights_file) or an "
                           f"explicit --delta-bound B")
        bounds = {b: model_file.bounds[b] for b in blocks}
        source = f"{where}: " + ", ".join(f"{b} bound {_describe(v)}" for b, v in bounds.items())
    if noise_source == "data":
        spec, origin = None, "data"
    elif spec is None:
        if noise_source == "spec":
            raise LPVError(f"noise source 'spec' but neither {where} (validation.noise_std) nor "
                           f"a weights file states the sensor noise")
        origin = "data"
    point = val.get("operating_point")
    tol = val.get("operating_tolerance")
    return Hypothesis(bounds, weights, source, dict(spec) if spec is not None else None,
                      origin, float(noise_gain), float(alpha), point, tol)
