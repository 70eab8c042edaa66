"""Weighted pitch-rate design plant of any aircraft, and its weights file (docs/method.md §4).

Model matching: the pilot's pitch-rate command ``r`` drives the reference
model ``T_ref(s)`` (F-16: ``16/(s² + 4s + 16)``); the performance output is
``Wp (q - q_ref)``. The elevator command ``u`` passes through the actuator
(F-16: ``20.2/(s + 20.2)``, deflection ``de``) and the input multiplicative
uncertainty ``de + Δ Wu de`` (Δ a complex scalar block ``input_unc``) into
the LPV aircraft model (any LFT with an elevator input [rad] and a pitch-rate
output [rad/s], named by the design problem; e.g. the F-16 paper polynomials
or a nonlinear-fit model). The elevator rate, weighted by ``Wc = 1/(rate
limit)``, is the second performance output. The controller measures ``[pitch_rate_cmd,
pitch_rate]`` = ``[r, q + Wn n]`` and commands ``elevator_cmd``.

The uncertainty sits after the actuator: placed before a first-order
actuator it would drive the weighted elevator rate through a feed-through
20.2·Wc ≈ 16.5 that no controller can reduce (a floor on γ).

Signals (SI): exogenous inputs ``pitch_rate_cmd_ref`` [1] (normalised; the
command is ``r = command_gain * pitch_rate_cmd_ref`` rad/s),
``sensor_noise`` [1]; control input ``elevator_cmd`` [rad]; performance
outputs ``tracking_error``, ``elevator_rate_weighted`` [1]; measured outputs
``pitch_rate_cmd``, ``pitch_rate`` [rad/s]. Weights come from an
``lpv-design-weights/1`` file (:func:`load_weights`; the F-16's is
``params/f16_weights.yaml``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from lpv_design.errors import ModelFileError
from lpv_design.lft import Block, LFTSystem, Signal, connect, from_matrix, scalar_block_system
from lpv_design.synthesis.plant import GeneralizedPlant

__all__ = ["Weights", "load_weights", "design_plant", "tf_lft",
           "UNCERTAINTY_BLOCK"]

UNCERTAINTY_BLOCK = "input_unc"
_TF_FIELDS = ("reference_model", "actuator", "uncertainty_weight", "performance_weight")
_SCALAR_FIELDS = ("command_gain", "noise_gain", "rate_limit_deg_s")
FORMAT = "lpv-design-weights/1"
#: the same format under its name before problem files (still read)
LEGACY_FORMATS = ("f16-weights/1",)


@dataclass(frozen=True)
class Weights:
    """Design weights (transfer functions as (num, den) in descending powers of s)."""

    reference_model: tuple
    actuator: tuple
    uncertainty_weight: tuple
    performance_weight: tuple
    command_gain: float
    noise_gain: float
    rate_limit_deg_s: float
    source: str = "<memory>"
    noise_weight: tuple | None = None

    @property
    def noise_tf(self):
        """Wn(s) as (num, den): ``noise_weight``, or the constant ``noise_gain``."""
        return self.noise_weight or ((self.noise_gain,), (1.0,))

    @property
    def rate_weight(self):
        """Wc = 1 / (rate limit in rad/s)."""
        return 1.0 / np.deg2rad(self.rate_limit_deg_s)


def _poly(path, field, key, value):
    where = f"{path}: {field}.{key}"
    if not isinstance(value, list) or not value:
        raise ModelFileError(f"{where}: expected a non-empty list of numbers, got {value!r}")
    out = []
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise ModelFileError(f"{where}[{i}]: expected a finite number, got {v!r}")
        out.append(float(v))
    return out


def _tf(path, field, value, strictly_proper=False):
    if not isinstance(value, dict) or set(value) != {"num", "den"}:
        raise ModelFileError(f"{path}: {field}: expected a mapping with keys num and den, "
                             f"got {value!r}")
    num = _poly(path, field, "num", value["num"])
    den = _poly(path, field, "den", value["den"])
    if den[0] == 0.0:
        raise ModelFileError(f"{path}: {field}.den: leading coefficient must be nonzero, got {den}")
    while len(num) > 1 and num[0] == 0.0:
        num = num[1:]
    if len(num) > len(den) or (strictly_proper and len(num) >= len(den)):
        raise ModelFileError(f"{path}: {field}: transfer function must be "
                             f"{'strictly ' if strictly_proper else ''}proper, got "
                             f"num degree {len(num) - 1}, den degree {len(den) - 1}")
    poles = np.roots(den)
    if poles.size and poles.real.max() >= 0:
        raise ModelFileError(f"{path}: {field}.den: weight must be stable, poles {poles.tolist()}")
    return tuple(num), tuple(den)


def load_weights(path) -> Weights:
    """Read and validate a weights file.

    Parameters
    ----------
    path : str or Path

    Raises
    ------
    ModelFileError
        Unreadable file, wrong format tag, missing/extra field, bad value
        (message names the file and the field).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read weights file: {exc.strerror or exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ModelFileError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ModelFileError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    if data.get("format") == "lpv-weights/1":
        raise ModelFileError(
            f"{path}: format: 'lpv-weights/1' is a validation weights file (W_Delta on the "
            f"validated model's own uncertainty blocks, written by `lpv-design weights`, read by "
            f"`lpv-design validate --weights`); the design commands need design weights "
            f"({FORMAT!r}: reference model, actuator, Wu, Wp, gains; docs/file_format.md); the two "
            f"weight different uncertainty channels, so neither converts into the other")
    if data.get("format") != FORMAT and data.get("format") not in LEGACY_FORMATS:
        raise ModelFileError(f"{path}: format: expected {FORMAT!r}, got {data.get('format')!r}")
    known = set(_TF_FIELDS) | set(_SCALAR_FIELDS) | {"format", "noise_weight"}
    extra = sorted(set(data) - known)
    if extra:
        raise ModelFileError(f"{path}: unknown field(s) {extra}; expected {sorted(known)}")
    noise = None
    if "noise_weight" in data:
        if "noise_gain" in data:
            raise ModelFileError(f"{path}: noise_gain and noise_weight both given; give one "
                                 f"(noise_gain is a constant Wn)")
        noise = _tf(path, "noise_weight", data["noise_weight"])
        if len(noise[0]) != len(noise[1]) or noise[0][0] == 0.0:
            raise ModelFileError(f"{path}: noise_weight: must be biproper (num and den of equal "
                                 f"degree): a sensor-noise weight that vanishes at high "
                                 f"frequency makes the H-infinity problem singular")
        data = {**data, "noise_gain": abs(noise[0][0] / noise[1][0])}
    for f in _TF_FIELDS + _SCALAR_FIELDS:
        if f not in data:
            raise ModelFileError(f"{path}: {f}: missing")
    tfs = {f: _tf(path, f, data[f], strictly_proper=(f == "actuator")) for f in _TF_FIELDS}
    scal = {}
    for f in _SCALAR_FIELDS:
        v = data[f]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
            raise ModelFileError(f"{path}: {f}: expected a finite number > 0, got {v!r}")
        scal[f] = float(v)
    return Weights(**tfs, **scal, source=str(path), noise_weight=noise)


def tf_lft(num, den, inp, out, prefix):
    """Controllable-canonical realisation of num/den as a block-free LFTSystem."""
    num = np.asarray(num, float)
    den = np.asarray(den, float)
    num, den = num / den[0], den / den[0]
    n = len(den) - 1
    num = np.r_[np.zeros(n + 1 - len(num)), num]
    d0 = num[0]
    rem = num[1:] - d0 * den[1:]           # strictly proper part numerator
    if n == 0:
        return from_matrix([[d0]], inputs=[inp], outputs=[out])
    A = np.zeros((n, n))
    A[0, :] = -den[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = rem.reshape(1, n)
    return LFTSystem(A, B, C, [[d0]], (), [inp], [out], [f"{prefix}{k}" for k in range(n)])


def design_plant(model: LFTSystem, weights: Weights, control: str = "elevator",
                 measured: str = "q") -> GeneralizedPlant:
    """Weighted pitch-rate design plant around an LPV aircraft model.

    Parameters
    ----------
    model : LFTSystem
        LPV aircraft model with physical input ``control`` [rad] and output
        ``measured`` [rad/s] (other inputs and outputs are ignored); any blocks
        (scheduling, uncertainty) are kept.
    weights : Weights
    control, measured : str
        The model's elevator input and pitch-rate output (default ``elevator``, ``q``).

    Returns
    -------
    GeneralizedPlant
        Blocks: the model's blocks plus ``input_unc`` (complex scalar).
    """
    w = weights
    names_in = [s.name for s in model.inputs]
    names_out = [s.name for s in model.outputs]
    if control not in names_in or measured not in names_out:
        raise ModelFileError(f"design_plant: model needs input {control!r} and output "
                             f"{measured!r}, got inputs {names_in}, outputs {names_out}")
    ac = model.select(outputs=[measured], inputs=[control]).rename(
        inputs=[Signal("elevator_true", "rad")], outputs=[Signal("q_true", "rad/s")])
    # actuator with rate output: x' = a x + b v, de = c x, rate = c (a x + b v)
    act_tf = tf_lft(*w.actuator, "act_in", "elevator", "act")
    a, b, c = act_tf.A, act_tf.B[:, 0:1], act_tf.C
    act = LFTSystem(a, b, np.vstack([c, c @ a]), np.vstack([[0.0], c @ b]), (),
                    [Signal("act_in", "rad")], [Signal("elevator", "rad"),
                                                Signal("elevator_rate", "rad/s")],
                    list(act_tf.states))
    wu = tf_lft(*w.uncertainty_weight, "elevator", "unc_z", "wu")
    unc = scalar_block_system(Block.uncertainty(UNCERTAINTY_BLOCK, "complex_scalar", 1),
                              inputs=["unc_z"], outputs=["unc_w"])
    upass = from_matrix([[1.0]], inputs=[Signal("elevator_cmd", "rad")],
                        outputs=[Signal("u_cmd", "rad")])
    ref = tf_lft(*w.reference_model, "r_ref", "q_ref", "ref")
    wp = tf_lft(*w.performance_weight, "track_raw", "tracking_error", "wp")
    wc = from_matrix([[w.rate_weight]], inputs=["elevator_rate"],
                     outputs=[Signal("elevator_rate_weighted", "1")])
    wn = tf_lft(*w.noise_tf, Signal("sensor_noise", "1"), Signal("noise_q", "rad/s"), "wn")
    meas = from_matrix([[1.0]], inputs=["meas_in"], outputs=[Signal("pitch_rate", "rad/s")])
    wr = from_matrix([[w.command_gain]], inputs=[Signal("pitch_rate_cmd_ref", "1")],
                     outputs=[Signal("r", "rad/s")])
    cmd = from_matrix([[1.0]], inputs=["r_in"], outputs=[Signal("pitch_rate_cmd", "rad/s")])
    sys = connect(
        [upass, wu, unc, act, ac, wr, ref, wp, wc, wn, meas, cmd],
        {"act_in": "u_cmd", "unc_z": "unc_z", "elevator_true": ["elevator", "unc_w"],
         "track_raw": ["q_true", "-q_ref"], "elevator_rate": "elevator_rate",
         "meas_in": ["q_true", "noise_q"], "elevator": "elevator", "r_ref": "r", "r_in": "r"},
        inputs=["pitch_rate_cmd_ref", "sensor_noise", "elevator_cmd"],
        outputs=["tracking_error", "elevator_rate_weighted", "pitch_rate_cmd", "pitch_rate"])
    return GeneralizedPlant(sys, ["pitch_rate_cmd_ref", "sensor_noise"], ["elevator_cmd"],
                            ["tracking_error", "elevator_rate_weighted"],
                            ["pitch_rate_cmd", "pitch_rate"])
