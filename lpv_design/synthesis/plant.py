"""Generalised plants: an LFT system plus the roles of its physical signals.

A :class:`GeneralizedPlant` holds an :class:`~lpv_design.lft.LFTSystem` whose
physical inputs are split into exogenous inputs d and control inputs u and
whose physical outputs are split into performance outputs e and measurements
y (docs/method.md §2), by signal name. Scheduling blocks are the plant's Θ;
uncertainty (Δ) blocks are extra performance channels for the plain LPV
synthesis (docs/file_format.md, "Channel order and signal roles"), optionally scaled by the caller (D-K-D: pass a plant
already scaled with :func:`scale_uncertainty_channels`).

Files: ``kind: generalized_plant`` with a ``partition`` (lpv-lft/1), so
``Fl(P, K)`` can be formed from a plant file and a controller file alone
(:func:`closed_loop`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lpv_design.errors import ModelFileError, SynthesisError
from lpv_design.io import read_lft, write_lft
from lpv_design.lft import Block, LFTSystem, Signal, star
from lpv_design.synthesis.lpv_hinf import PlantData

__all__ = ["GeneralizedPlant", "read_plant", "write_plant", "closed_loop", "open_uncertainty",
           "plant_from_matrices", "scale_uncertainty_channels", "controller_lft"]


@dataclass(frozen=True, eq=False)
class GeneralizedPlant:
    """LFT plant with a signal partition.

    Parameters
    ----------
    lft : LFTSystem
        Continuous-time plant; blocks may be scheduling or uncertainty blocks.
    exogenous_inputs, control_inputs : tuple of str
        Names of ``lft.inputs``; together every physical input exactly once.
    performance_outputs, measured_outputs : tuple of str
        Names of ``lft.outputs``; together every physical output exactly once.
    """

    lft: LFTSystem
    exogenous_inputs: tuple
    control_inputs: tuple
    performance_outputs: tuple
    measured_outputs: tuple

    def __post_init__(self):
        for key in ("exogenous_inputs", "control_inputs", "performance_outputs",
                    "measured_outputs"):
            object.__setattr__(self, key, tuple(str(x) for x in getattr(self, key)))
        ins = [s.name for s in self.lft.inputs]
        outs = [s.name for s in self.lft.outputs]
        if sorted(self.exogenous_inputs + self.control_inputs) != sorted(ins):
            raise SynthesisError(f"partition: exogenous_inputs {list(self.exogenous_inputs)} + "
                                 f"control_inputs {list(self.control_inputs)} must list every "
                                 f"plant input {ins} exactly once")
        if sorted(self.performance_outputs + self.measured_outputs) != sorted(outs):
            raise SynthesisError(f"partition: performance_outputs {list(self.performance_outputs)}"
                                 f" + measured_outputs {list(self.measured_outputs)} must list "
                                 f"every plant output {outs} exactly once")
        if not self.control_inputs or not self.measured_outputs:
            raise SynthesisError("partition: need at least one control input and one "
                                 "measured output")
        if self.lft.dt is not None:
            raise SynthesisError(f"generalized plant must be continuous-time, got dt={self.lft.dt}")

    @property
    def partition(self):
        """The partition as the lpv-lft/1 ``partition`` mapping."""
        return {"exogenous_inputs": list(self.exogenous_inputs),
                "control_inputs": list(self.control_inputs),
                "performance_outputs": list(self.performance_outputs),
                "measured_outputs": list(self.measured_outputs)}

    @property
    def scheduling_blocks(self):
        return self.lft.scheduling_blocks

    @property
    def uncertainty_blocks(self):
        return self.lft.uncertainty_blocks

    def ordered(self):
        """The LFT with physical channels reordered to [d, u] and [e, y]."""
        return self.lft.select(outputs=list(self.performance_outputs + self.measured_outputs),
                               inputs=list(self.exogenous_inputs + self.control_inputs))

    def plant_data(self):
        """Matrices partitioned for :mod:`lpv_design.synthesis.lpv_hinf`.

        Uncertainty block channels are prepended to d / e (unscaled performance
        channels). Returns a :class:`~lpv_design.synthesis.lpv_hinf.PlantData`.
        """
        sys = open_uncertainty(self.ordered())
        sched = sys.blocks
        n_unc_in = sys.ninputs - len(self.exogenous_inputs) - len(self.control_inputs)
        n_unc_out = sys.noutputs - len(self.performance_outputs) - len(self.measured_outputs)
        return PlantData(sys.A, sys.B, sys.C, sys.D, tuple(b.size for b in sched),
                         n_d=n_unc_in + len(self.exogenous_inputs), n_u=len(self.control_inputs),
                         n_e=n_unc_out + len(self.performance_outputs),
                         n_y=len(self.measured_outputs), theta_names=tuple(b.name for b in sched))


def open_uncertainty(sys: LFTSystem, keep=None):
    """Turn uncertainty block channels into leading physical channels.

    Parameters
    ----------
    sys : LFTSystem
    keep : callable(Block) -> bool, optional
        Blocks to keep as blocks (default: scheduling blocks).

    Returns
    -------
    LFTSystem
        Blocks: the kept ones (in order). Inputs: [opened block inputs (named
        ``<block>_in<k>``), original inputs]; outputs likewise (``<block>_out<k>``).
    """
    keep = keep or (lambda b: b.is_scheduling)
    sl = sys.block_slices()
    kept = [b for b in sys.blocks if keep(b)]
    opened = [b for b in sys.blocks if not keep(b)]
    nbi, nbo = sys.n_block_in, sys.n_block_out
    cols, rows, in_names, out_names = [], [], [], []
    for b in kept:
        cols += list(range(nbi))[sl[b.name][0]]
        rows += list(range(nbo))[sl[b.name][1]]
    for b in opened:
        ci = list(range(nbi))[sl[b.name][0]]
        ro = list(range(nbo))[sl[b.name][1]]
        cols += ci
        rows += ro
        in_names += [Signal(f"{b.name}_in{k}") for k in range(len(ci))]
        out_names += [Signal(f"{b.name}_out{k}") for k in range(len(ro))]
    cols += list(range(nbi, nbi + sys.ninputs))
    rows += list(range(nbo, nbo + sys.noutputs))
    return LFTSystem(sys.A, sys.B[:, cols], sys.C[rows, :], sys.D[np.ix_(rows, cols)], kept,
                     tuple(in_names) + sys.inputs, tuple(out_names) + sys.outputs, sys.states,
                     sys.dt)


def scale_uncertainty_channels(plant: GeneralizedPlant, scalings):
    """Constant D-scaling of uncertainty channels: Δ-output rows times d, Δ-input columns / d.

    Parameters
    ----------
    plant : GeneralizedPlant
    scalings : mapping block name -> float > 0
        Scalar scaling per (scalar or full) uncertainty block; the block's
        channels in M become ``d z`` (outputs) and ``w / d`` (inputs), which
        leaves ``Fu(M, Δ)`` unchanged for scalar blocks commuting with d.

    Returns
    -------
    GeneralizedPlant
    """
    sys = plant.lft
    sl = sys.block_slices()
    B, C, D = sys.B.copy(), sys.C.copy(), sys.D.copy()
    for name, d in scalings.items():
        b = sys.block(name)
        if b.is_scheduling:
            raise SynthesisError(f"scalings: {name!r} is a scheduling block")
        if not (np.isfinite(d) and d > 0):
            raise SynthesisError(f"scalings[{name!r}] must be > 0, got {d!r}")
        si, so = sl[name]
        C[so] *= d
        D[so] *= d
        B[:, si] /= d
        D[:, si] /= d
    return GeneralizedPlant(sys.with_matrices(sys.A, B, C, D), plant.exogenous_inputs,
                            plant.control_inputs, plant.performance_outputs,
                            plant.measured_outputs)


def write_plant(path, plant: GeneralizedPlant, name="generalized_plant", meta=None):
    """Write ``plant`` as ``kind: generalized_plant`` with its partition."""
    return write_lft(path, plant.lft, kind="generalized_plant", name=name, meta=meta,
                     partition=plant.partition)


def read_plant(path) -> GeneralizedPlant:
    """Read a ``kind: generalized_plant`` file.

    Raises
    ------
    ModelFileError
        Wrong kind, missing partition, or any format error (names the file/field).
    """
    f = read_lft(path)
    if f.kind != "generalized_plant":
        raise ModelFileError(f"{path}: kind: expected 'generalized_plant', got {f.kind!r}")
    p = f.partition
    try:
        return GeneralizedPlant(f.lft, p["exogenous_inputs"], p["control_inputs"],
                                p["performance_outputs"], p["measured_outputs"])
    except SynthesisError as exc:
        raise ModelFileError(f"{path}: partition: {exc}") from None


def controller_lft(ctrl, plant: GeneralizedPlant):
    """The synthesised controller as an LFTSystem (blocks = the plant's scheduling blocks).

    Parameters
    ----------
    ctrl : lpv_design.synthesis.lpv_hinf.ControllerData
    plant : GeneralizedPlant
        Gives the block metadata and signal names: controller inputs are the
        measured outputs, controller outputs the control inputs (same names/units).
    """
    sched = plant.scheduling_blocks
    if tuple(b.size for b in sched) != tuple(ctrl.theta_sizes):
        raise SynthesisError(f"controller theta sizes {ctrl.theta_sizes} do not match the "
                             f"plant's scheduling blocks {[b.size for b in sched]}")
    outs = {s.name: s for s in plant.lft.outputs}
    ins = {s.name: s for s in plant.lft.inputs}
    return LFTSystem(ctrl.A, ctrl.B, ctrl.C, ctrl.D, sched,
                     [outs[n] for n in plant.measured_outputs],
                     [ins[n] for n in plant.control_inputs],
                     [f"xk{k}" for k in range(ctrl.A.shape[0])])


def closed_loop(plant: GeneralizedPlant, controller: LFTSystem):
    """``Fl(P, K)``: controller inputs = measured outputs, outputs = control inputs (by name).

    The controller's scheduling blocks must match the plant's by name, kind and
    normalisation (their sizes may differ: a fitted controller LFT has its own
    repetitions); in the closed loop they merge (θ_i repeated r_i + r_i^K times).

    Returns
    -------
    LFTSystem
        Inputs: exogenous inputs; outputs: performance outputs; blocks: the
        merged scheduling blocks followed by the plant's uncertainty blocks.
    """
    pb = {b.name: b for b in plant.scheduling_blocks}
    kb = {b.name: b for b in controller.blocks}
    if set(pb) != set(kb):
        raise SynthesisError(f"controller blocks {sorted(kb)} do not match the plant's "
                             f"scheduling blocks {sorted(pb)}")
    for name, b in kb.items():
        p = pb[name]
        if not (b.kind == p.kind and b.same_parameter(p)):
            raise SynthesisError(f"controller block {name!r} ({b.kind}, center {b.center}, "
                                 f"half_range {b.half_range}, units {b.units}) does not match "
                                 f"the plant's ({p.kind}, center {p.center}, half_range "
                                 f"{p.half_range}, units {p.units})")
    kin = [s.name for s in controller.inputs]
    kout = [s.name for s in controller.outputs]
    if kin != list(plant.measured_outputs) or kout != list(plant.control_inputs):
        raise SynthesisError(f"controller inputs {kin} / outputs {kout} must be the plant's "
                             f"measured_outputs {list(plant.measured_outputs)} / control_inputs "
                             f"{list(plant.control_inputs)}")
    P = plant.ordered()
    cl = star(P, controller, controller.noutputs, controller.ninputs)
    # put scheduling blocks first (merged), then uncertainty blocks
    order = [b for b in cl.blocks if b.is_scheduling] + [b for b in cl.blocks if not b.is_scheduling]
    if [b.name for b in order] != [b.name for b in cl.blocks]:
        sl = cl.block_slices()
        nbi, nbo = cl.n_block_in, cl.n_block_out
        cols = [c for b in order for c in range(nbi)[sl[b.name][0]]] + \
            list(range(nbi, nbi + cl.ninputs))
        rows = [r for b in order for r in range(nbo)[sl[b.name][1]]] + \
            list(range(nbo, nbo + cl.noutputs))
        cl = LFTSystem(cl.A, cl.B[:, cols], cl.C[rows], cl.D[np.ix_(rows, cols)], order,
                       cl.inputs, cl.outputs, cl.states, cl.dt)
    return cl


def plant_from_matrices(pd, names=None, centers=None, half_ranges=None):
    """GeneralizedPlant from a :class:`~lpv_design.synthesis.lpv_hinf.PlantData` (tests, tools).

    Scheduling blocks are named ``pd.theta_names`` with center 0 and half range
    1 unless given; signals are named d0.., u0.., e0.., y0...
    """
    k = len(pd.theta_sizes)
    centers = centers or [0.0] * k
    half_ranges = half_ranges or [1.0] * k
    blocks = [Block.scheduling(nm, c, h, size=r) for nm, c, h, r in
              zip(pd.theta_names, centers, half_ranges, pd.theta_sizes)]
    ins = [f"d{i}" for i in range(pd.n_d)] + [f"u{i}" for i in range(pd.n_u)]
    outs = [f"e{i}" for i in range(pd.n_e)] + [f"y{i}" for i in range(pd.n_y)]
    lft = LFTSystem(pd.A, pd.B, pd.C, pd.D, blocks, ins, outs)
    return GeneralizedPlant(lft, ins[:pd.n_d], ins[pd.n_d:], outs[:pd.n_e], outs[pd.n_e:])
