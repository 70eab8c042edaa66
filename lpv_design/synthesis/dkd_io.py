"""Shared pieces of the ``dkd``, ``reduce`` and ``analyze`` commands (no CLI parsing here).

* :func:`add_problem_arguments` / :func:`load_problem`: the weighted plant from
  ``--problem f16-paper`` (optionally ``--model FILE``, ``--weights FILE``) or
  ``--plant FILE`` (a ``generalized_plant`` file).
* :func:`controller_trim`: the trim schedule a controller file inherits from
  its source, keyed by controller output names (DESIGN.md): a source trim
  already keyed by controller outputs is kept as is; an F-16 model file's
  ``elevator_rad`` table becomes ``elevator_cmd`` (the runtime adds it to the
  controller's elevator deviation); other plant-side entries are dropped.
* :func:`read_controller`: a ``kind: controller`` file with only scheduling blocks.
"""

from __future__ import annotations

import sys

from lpv_design.errors import LPVError, ModelFileError

__all__ = ["add_problem_arguments", "load_problem", "controller_trim", "read_controller", "say",
           "shrink_envelope"]

PROBLEMS = ("f16-paper",)
#: plant-side trim names that map onto a controller output (F-16 elevator)
TRIM_ALIASES = {"elevator_rad": "elevator_cmd"}


def say(cmd, msg):
    """Progress line on stderr."""
    print(f"{cmd}: {msg}", file=sys.stderr, flush=True)


def add_problem_arguments(parser, required=True, default_problem=None):
    """``--problem`` | ``--plant``, plus ``--model`` and ``--weights``."""
    src = parser.add_mutually_exclusive_group(required=required)
    src.add_argument("--problem", choices=PROBLEMS, default=default_problem,
                     help="named design problem (f16-paper: SPEC.md §4 weighted plant)")
    src.add_argument("--plant", metavar="FILE", help="lpv-lft/1 generalized_plant file")
    parser.add_argument("--model", metavar="FILE",
                        help="with --problem: LPV aircraft model file (input elevator, output q) "
                             "instead of the paper polynomials")
    parser.add_argument("--weights", metavar="FILE",
                        help="weights file (default params/f16_weights.yaml)")
    parser.add_argument("--envelope-fraction", type=float, default=1.0, metavar="C",
                        help="with --problem: design for the scheduling ranges shrunk to C times "
                             "their half ranges around the centre (exploration; default 1)")


def shrink_envelope(model, fraction):
    """Same LPV model, scheduling half ranges multiplied by ``fraction`` (0 < fraction <= 1).

    The block input columns of ``B``/``D`` are scaled by ``fraction`` so that the normalised
    ``|theta'| <= 1`` covers ``center ± fraction * half_range``; frozen evaluations at the same
    physical values are unchanged (tested).
    """
    from dataclasses import replace


    from lpv_design.lft import LFTSystem

    if not (0 < fraction <= 1):
        raise LPVError(f"--envelope-fraction must be in (0, 1], got {fraction!r}")
    if fraction == 1:
        return model
    sl = model.block_slices()
    B, D = model.B.copy(), model.D.copy()
    blocks = []
    for b in model.blocks:
        if b.is_scheduling:
            cols = sl[b.name][0]
            B[:, cols] *= fraction
            D[:, cols] *= fraction
            blocks.append(replace(b, half_range=b.half_range * fraction))
        else:
            blocks.append(b)
    return LFTSystem(model.A, B, model.C, D, tuple(blocks), model.inputs, model.outputs,
                     model.states, model.dt)


def load_problem(args):
    """Return ``(plant, model, weights, source, trim)`` for the problem arguments.

    ``model``/``weights`` are None for ``--plant`` (the file already holds them);
    ``trim`` is the source file's trim schedule (or None).
    """
    from lpv_design.io import read_lft
    from lpv_design.synthesis.plant import read_plant

    frac = getattr(args, "envelope_fraction", 1.0)
    if getattr(args, "plant", None):
        if frac != 1.0:
            raise LPVError("--envelope-fraction applies to --problem only")
        if args.model or args.weights:
            raise LPVError("--model/--weights apply to --problem only (a plant file already "
                           "contains its weights)")
        f = read_lft(args.plant)
        return read_plant(args.plant), None, None, {"plant_file": args.plant}, f.trim
    from lpv_design.problems.f16_design import design_plant, load_weights

    weights = load_weights(args.weights)
    trim = None
    if args.model:
        f = read_lft(args.model)
        model, src, trim = f.lft, args.model, f.trim
    else:
        from lpv_design.problems.f16_pitch import paper_lpv_model

        model, src = paper_lpv_model(), "paper polynomials (lpv_design.problems.f16_pitch)"
    model = shrink_envelope(model, frac)
    return (design_plant(model, weights), model, weights,
            {"problem": args.problem or "f16-paper", "model": src, "weights": weights.source,
             "envelope_fraction": frac}, trim)


def controller_trim(trim, controller):
    """Trim schedule for a controller file from a source schedule (or None).

    Parameters
    ----------
    trim : dict or None
        Source ``trim`` (``parameters``, ``grid``, ``values``).
    controller : LFTSystem

    Returns
    -------
    dict or None
        Values keyed by controller output names only (None if nothing maps).
    """
    if not trim:
        return None
    outs = {s.name for s in controller.outputs}
    sched = {b.name for b in controller.blocks}
    if any(p not in sched for p in trim.get("parameters", [])):
        return None
    vals = {}
    for k, v in trim.get("values", {}).items():
        if k in outs:
            vals[k] = v
        elif TRIM_ALIASES.get(k) in outs and TRIM_ALIASES[k] not in trim["values"]:
            vals[TRIM_ALIASES[k]] = v
    if not vals:
        return None
    return {"parameters": list(trim["parameters"]), "grid": trim["grid"], "values": vals}


def read_controller(path):
    """Read a controller file; returns the :class:`lpv_design.io.LFTFile`.

    Raises
    ------
    ModelFileError
        Not ``kind: controller`` or has non-scheduling blocks.
    """
    from lpv_design.io import read_lft

    f = read_lft(path)
    if f.kind != "controller":
        raise ModelFileError(f"{path}: kind: expected 'controller', got {f.kind!r}")
    bad = [b.name for b in f.lft.blocks if not b.is_scheduling]
    if bad:
        raise ModelFileError(f"{path}: blocks: a controller has scheduling blocks only, got "
                             f"uncertainty blocks {bad}")
    return f
