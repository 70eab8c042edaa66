"""Shared pieces of the ``dkd``, ``reduce`` and ``analyze`` commands (no CLI parsing here).

* :func:`apply_envelope`, :func:`shrink_envelope`, :func:`box_envelope`,
  :func:`match_envelope`: exact re-normalisation of a model's scheduling ranges.
* :func:`controller_trim`: the trim schedule a controller file inherits from
  its source, keyed by controller output names (docs/file_format.md): a source trim
  already keyed by controller outputs is kept as is; an F-16 model file's
  ``elevator_rad`` table becomes ``elevator_cmd`` (the runtime adds it to the
  controller's elevator deviation); other plant-side entries are dropped.
* :func:`read_controller`: a ``kind: controller`` file with only scheduling blocks.
* :func:`recorded_scalings`: the D-scalings a D-K-D controller file records
  (``meta.d_scalings``), so a reduced controller is certified on the same scaled plant.
"""

from __future__ import annotations

import sys

from lpv_design.errors import LPVError, ModelFileError

__all__ = ["controller_trim", "read_controller", "recorded_scalings", "say", "shrink_envelope", "box_envelope",
           "parse_envelope_box", "apply_envelope", "match_envelope", "check_dkd_arguments"]

#: plant-side trim names that map onto a controller output (F-16 elevator)
TRIM_ALIASES = {"elevator_rad": "elevator_cmd"}


def say(cmd, msg):
    """Progress line on stderr."""
    print(f"{cmd}: {msg}", file=sys.stderr, flush=True)


def apply_envelope(model, fraction=1.0, box=None):
    """The model for ``--envelope-fraction`` or ``--envelope-box`` (text or mapping).

    Returns ``(model, box_dict_or_None)``; both options at once raise LPVError.
    """
    frac = 1.0 if fraction is None else fraction
    if box is not None:
        if frac != 1.0:
            raise LPVError(f"--envelope-fraction ({frac}) and --envelope-box ({box}) are "
                           f"mutually exclusive")
        bx = parse_envelope_box(box) if isinstance(box, str) else dict(box)
        return box_envelope(model, bx), bx
    return shrink_envelope(model, frac), None


def shrink_envelope(model, fraction):
    """Same LPV model, scheduling half ranges multiplied by ``fraction`` (0 < fraction <= 1).

    The centred special case of :func:`box_envelope`: the block input columns of
    ``B``/``D`` are scaled by ``fraction`` so that the normalised ``|theta'| <= 1``
    covers ``center ± fraction * half_range``; frozen evaluations at the same physical
    values are unchanged (tested).
    """
    if not (0 < fraction <= 1):
        raise LPVError(f"--envelope-fraction must be in (0, 1], got {fraction!r}")
    if fraction == 1:
        return model
    return _reparametrise(model, {b.name: (b.center, b.half_range * fraction)
                                  for b in model.scheduling_blocks})


def parse_envelope_box(text):
    """``"mach=0.4:0.62,altitude=1524:4000"`` -> ``{"mach": (0.4, 0.62), "altitude": (1524.0, 4000.0)}``.

    Raises
    ------
    LPVError
        Naming the malformed item (``--envelope-box``).
    """
    import math

    out = {}
    items = [t.strip() for t in str(text).split(",")]
    for item in items:
        name, eq, rng = item.partition("=")
        lo, colon, hi = rng.partition(":")
        name = name.strip()
        if not (name and eq and colon):
            raise LPVError(f"--envelope-box: expected NAME=LO:HI items separated by commas, got "
                           f"{item!r} in {text!r}")
        try:
            lo_v, hi_v = float(lo), float(hi)
        except ValueError:
            raise LPVError(f"--envelope-box: {name}: LO and HI must be numbers, got "
                           f"{rng!r}") from None
        if not (math.isfinite(lo_v) and math.isfinite(hi_v)) or not lo_v < hi_v:
            raise LPVError(f"--envelope-box: {name}: need finite LO < HI, got {rng!r}")
        if name in out:
            raise LPVError(f"--envelope-box: {name} given twice in {text!r}")
        out[name] = (lo_v, hi_v)
    return out


def box_envelope(model, box, tol=1e-9):
    """Same LPV model re-normalised to a sub-box of its scheduling range.

    For each scheduling block named in ``box`` the normalised parameter is
    substituted exactly: ``theta = c + s theta'`` with ``c = (center' - center) /
    half_range`` and ``s = half_range' / half_range``, so that ``|theta'| <= 1`` is
    ``[lo, hi]``. The constant part is absorbed into the matrices through
    ``(I - D_bb C)^-1`` (an affine map is an LFT); frozen evaluations at the same
    physical point are unchanged (tested to 1e-10).

    Parameters
    ----------
    model : LFTSystem
    box : mapping
        Scheduling block name -> ``(lo, hi)`` in the block's physical units (Mach,
        metres); blocks not named keep their range.
    tol : float
        Relative tolerance (of the half range) for "inside the model's range".

    Returns
    -------
    LFTSystem

    Raises
    ------
    LPVError
        Unknown block, ``lo >= hi`` or a box outside the model's range (names the
        block and the values).
    """
    sched = {b.name: b for b in model.scheduling_blocks}
    new = {}
    for name, rng in box.items():
        if name not in sched:
            raise LPVError(f"--envelope-box: {name!r} is not a scheduling block of the model "
                           f"({sorted(sched)})")
        lo, hi = float(rng[0]), float(rng[1])
        b = sched[name]
        blo, bhi = b.center - b.half_range, b.center + b.half_range
        if not lo < hi:
            raise LPVError(f"--envelope-box: {name}: need LO < HI, got {lo}:{hi}")
        if lo < blo - tol * b.half_range or hi > bhi + tol * b.half_range:
            raise LPVError(f"--envelope-box: {name}={lo}:{hi} [{b.units}] is outside the model's "
                           f"range {blo:.6g}:{bhi:.6g}")
        new[name] = (0.5 * (lo + hi), 0.5 * (hi - lo))
    return _reparametrise(model, new)


def match_envelope(model, controller, tol=1e-9):
    """``model`` re-normalised to exactly the controller's scheduling ranges (center, half_range).

    Same substitution as :func:`box_envelope`, but the controller's ``center`` and
    ``half_range`` are copied bit for bit (a box ``center ∓ half_range`` recomputed
    in floating point need not give back the same numbers, and plant/controller
    blocks merge only when they are equal). Raises LPVError for a block the model
    lacks or a range outside the model's.
    """
    sched = {b.name: b for b in model.scheduling_blocks}
    new = {}
    for b in controller.scheduling_blocks:
        m = sched.get(b.name)
        if m is None:
            raise LPVError(f"controller scheduling block {b.name!r} is not a block of the model "
                           f"({sorted(sched)})")
        lo, hi = b.center - b.half_range, b.center + b.half_range
        if lo < m.center - m.half_range * (1 + tol) or hi > m.center + m.half_range * (1 + tol):
            raise LPVError(f"controller block {b.name!r} range {lo:.6g}:{hi:.6g} [{b.units}] is "
                           f"outside the model's {m.center - m.half_range:.6g}:"
                           f"{m.center + m.half_range:.6g}")
        new[b.name] = (b.center, b.half_range)
    return _reparametrise(model, new)


def _reparametrise(model, new):
    """``model`` with scheduling blocks ``name`` re-centred/scaled to ``new[name] = (center, half)``."""
    from dataclasses import replace

    import numpy as np

    from lpv_design.lft import LFTSystem

    if not new:
        return model
    sl = model.block_slices()
    nbi, nbo = model.n_block_in, model.n_block_out
    cvec_in = np.zeros(nbi)   # c per block input (w) channel
    svec_in = np.ones(nbi)
    blocks = []
    for b in model.blocks:
        if b.is_scheduling and b.name in new:
            centre, half = new[b.name]
            rows = sl[b.name][0]
            cvec_in[rows] = (centre - b.center) / b.half_range
            svec_in[rows] = half / b.half_range
            blocks.append(replace(b, center=centre, half_range=half))
        else:
            blocks.append(b)
    # Delta = Cm + Sm Delta'  with Cm = diag(c) (nbi x nbo: scheduling blocks are square theta*I)
    Cm = np.zeros((nbi, nbo))
    for b in model.blocks:
        if b.is_scheduling:
            i_sl, o_sl = sl[b.name]
            Cm[i_sl, o_sl] = np.diag(cvec_in[i_sl])
    Sm = np.diag(svec_in)
    A, B, C, D = model.A, model.B, model.C, model.D
    Bb, Bu = B[:, :nbi], B[:, nbi:]
    Cb, Cy = C[:nbo], C[nbo:]
    Dbb, Dbu = D[:nbo, :nbi], D[:nbo, nbi:]
    Dyb, Dyu = D[nbo:, :nbi], D[nbo:, nbi:]
    M = np.eye(nbo) - Dbb @ Cm
    cond = np.linalg.cond(M)
    if not np.isfinite(cond) or cond > 1e12:
        from lpv_design.errors import WellPosednessError

        raise WellPosednessError(f"I - D_bb*C is singular (cond={cond:.3g}) at the new centre "
                                 f"{ {k: v[0] for k, v in new.items()} }")
    Q = np.linalg.inv(M)
    G = Cm @ Q                        # w = G (Cb x + Dbb Sm w' + Dbu u) + Sm w'
    Wb = G @ Dbb @ Sm + Sm
    A2 = A + Bb @ G @ Cb
    Bb2 = Bb @ Wb
    Bu2 = Bu + Bb @ G @ Dbu
    Cb2 = Q @ Cb
    Dbb2 = Q @ Dbb @ Sm
    Dbu2 = Q @ Dbu
    Cy2 = Cy + Dyb @ G @ Cb
    Dyb2 = Dyb @ Wb
    Dyu2 = Dyu + Dyb @ G @ Dbu
    return LFTSystem(A2, np.hstack([Bb2, Bu2]), np.vstack([Cb2, Cy2]),
                     np.block([[Dbb2, Dbu2], [Dyb2, Dyu2]]), tuple(blocks), model.inputs,
                     model.outputs, model.states, model.dt)


def check_dkd_arguments(args):
    """Refuse D-K-D command arguments out of range (``--iterations``, ``--grid``,
    ``--omega-points``) with an LPVError naming the option and its value."""
    if args.iterations < 1:
        raise LPVError(f"--iterations={args.iterations} must be >= 1")
    if args.grid < 1:
        raise LPVError(f"--grid={args.grid} must be >= 1")
    if args.omega_points < 8:
        raise LPVError(f"--omega-points={args.omega_points} must be >= 8")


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


def recorded_scalings(meta, path, blocks):
    """The D-scalings ``meta.d_scalings`` of a controller file, as ``{block: DFit}``.

    Parameters
    ----------
    meta : dict
        The controller file's meta.
    path : str
        The file (for messages).
    blocks : iterable of str
        The design plant's uncertainty blocks.

    Returns
    -------
    dict
        Empty when the file records none (not a D-K-D controller, or L_Δ = I).

    Raises
    ------
    ModelFileError
        A malformed entry, or a block the plant does not have; the message names it.
    """
    from lpv_design.synthesis.dfit import DFit

    raw = (meta or {}).get("d_scalings") or {}
    if not isinstance(raw, dict):
        raise ModelFileError(f"{path}: meta.d_scalings must be a mapping block -> "
                             f"{{num, den}}, got {type(raw).__name__}")
    known = set(blocks)
    out = {}
    for name, entry in raw.items():
        where = f"{path}: meta.d_scalings.{name}"
        if name not in known:
            raise ModelFileError(f"{where}: the design plant has no uncertainty block {name!r} "
                                 f"(it has {sorted(known)})")
        if not isinstance(entry, dict) or set(entry) != {"num", "den"}:
            raise ModelFileError(f"{where}: expected {{num: [...], den: [...]}}, got {entry!r}")
        out[name] = DFit.from_polynomials(entry["num"], entry["den"], where)
    return out
