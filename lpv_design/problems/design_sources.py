"""Which model, weights, envelope and rate bounds a design or an analysis uses, and why.

Two ways in:

* :func:`sources_from_problem` for the design commands (``synth``, ``dkd``,
  ``bank``): the problem file's entries, each replaceable by an explicit
  choice (``--model``, ``--weights``, ``--envelope-*``, ``--rate-bounds``); every
  replacement is listed in ``replaced`` so that the result says so.
* :func:`sources_from_record` for the commands that read a controller
  (``reduce``, ``analyze``): the design model, weights, envelope and rate bounds
  recorded in the controller's meta. An explicit choice that contradicts the
  record raises :class:`~lpv_design.errors.SourceConflictError` unless
  ``override=True`` (then it is listed in ``replaced``). A controller without a
  record uses its problem (default ``f16-paper``) and says so in ``notes``.

Files are compared by content (SHA-256 recorded next to the path), so a moved
or copied file is still recognised and an edited one is not.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lpv_design.errors import LPVError, ModelFileError
from lpv_design.problems.problem_file import (file_digest, find_problem, load_model)

__all__ = ["DesignSources", "sources_from_problem", "sources_from_record", "DEFAULT_PROBLEM",
           "SourceConflictError"]

DEFAULT_PROBLEM = "f16-paper"
#: meta ``model`` text of the built-in paper model in files written before problem files
_LEGACY_BUILTIN = ("paper polynomials", "generator ")


class SourceConflictError(LPVError):
    """An explicit option contradicts what the controller file records."""


@dataclass
class DesignSources:
    """Everything a command needs besides its own options.

    Attributes
    ----------
    problem : Problem
    model : LFTSystem
        Aircraft model re-normalised to the envelope.
    full_model : LFTSystem
        The model over its own ranges.
    model_source : str
        Model file path or ``generator NAME``.
    trim : dict or None
        The model file's trim schedule.
    weights : Weights
    envelope_fraction : float
    envelope_box : dict or None
        ``{name: (lo, hi)}``.
    rate_bounds : dict or None
        ``{name: bound per s or "inf"}``.
    replaced : dict
        Entry -> what replaced the file's value (design commands: the problem's; reduce/analyze:
        the controller's record, with ``override``).
    notes : list of str
    """

    problem: object
    model: object
    full_model: object
    model_source: str
    trim: object
    weights: object
    envelope_fraction: float = 1.0
    envelope_box: dict | None = None
    rate_bounds: dict | None = None
    replaced: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)

    def plant(self):
        """The weighted design plant (:func:`lpv_design.synthesis.pitch_rate_plant.design_plant`)."""
        from lpv_design.synthesis.pitch_rate_plant import design_plant

        return design_plant(self.model, self.weights, control=self.problem.control,
                            measured=self.problem.measured)

    def record(self):
        """Provenance for a controller meta and a result JSON (paths with SHA-256 digests).

        Also ``scheduling``: per parameter its units and ROS topic, which
        ``scheduler_node`` subscribes by default.
        """
        out = dict(self.problem.record())
        out["model"] = self.model_source
        if not self.model_source.startswith("generator "):
            out["model_sha256"] = file_digest(self.model_source)
        out["weights"] = self.weights.source
        out["weights_sha256"] = file_digest(self.weights.source)
        out["envelope_fraction"] = self.envelope_fraction
        if self.envelope_box is not None:
            out["envelope_box"] = {k: [float(v[0]), float(v[1])] for k, v in self.envelope_box.items()}
        out["scheduling"] = {p.name: {"units": p.units, "topic": p.topic}
                             for p in self.problem.scheduling}
        if self.replaced:
            out["replaced"] = dict(self.replaced)
        return out


def _load_weights(path):
    from lpv_design.synthesis.pitch_rate_plant import load_weights

    return load_weights(path)


def _envelope(problem, model, fraction, box):
    from lpv_design.synthesis.dkd_io import apply_envelope

    if box is None and (fraction is None or fraction == 1.0) and problem.envelope_box():
        box = problem.envelope_box()
    return apply_envelope(model, 1.0 if fraction is None else fraction, box)


def sources_from_problem(problem, model_file=None, weights_file=None, fraction=None, box=None,
                         rate_bounds=None):
    """Design sources: the problem file's entries, each optionally replaced.

    Parameters
    ----------
    problem : Problem or str
        A problem or a shipped name / file (:func:`find_problem`).
    model_file, weights_file : str, optional
        Replace the problem's model / weights file.
    fraction : float, optional
        Envelope fraction (replaces the problem's ranges).
    box : str or dict, optional
        Envelope box (replaces the problem's ranges).
    rate_bounds : str or dict, optional
        Replace the problem's rate bounds (``"mach=0.1,altitude=250"``).

    Returns
    -------
    DesignSources
    """
    if not hasattr(problem, "scheduling"):
        problem = find_problem(problem)
    replaced = {}
    full, src, trim = load_model(problem)
    if model_file:
        full, src, trim = _model_file(problem, model_file)
        replaced["model"] = model_file
    weights = _load_weights(weights_file or problem.weights_file)
    if weights_file:
        replaced["weights"] = weights_file
    if (fraction not in (None, 1.0) or box is not None) and problem.envelope_box():
        replaced["envelope"] = box if box is not None else f"fraction {fraction}"
    model, bx = _envelope(problem, full, fraction, box)
    rates = problem.rate_bounds
    if rate_bounds is not None:
        rates = rate_bounds
        if problem.rate_bounds is not None:
            replaced["rate_bounds"] = rate_bounds
    return DesignSources(problem, model, full, src, trim, weights,
                         1.0 if fraction is None else fraction, bx, rates, replaced)


def _model_file(problem, path):
    from lpv_design.io import read_lft
    from lpv_design.problems.problem_file import check_model

    f = read_lft(path)
    check_model(problem, f.lft)
    return f.lft, str(path), f.trim


def _recorded_file(meta, key, controller_path):
    """The file a controller's meta names under ``key``: ``(recorded text, path found, digest)``.

    The path is looked for as recorded and beside the controller, and must have the
    recorded digest; ``path found`` is None when it is not there (or no file is recorded).
    """
    rec = meta.get(key)
    if not isinstance(rec, str) or rec.startswith(_LEGACY_BUILTIN):
        return None, None, None
    digest = meta.get(f"{key}_sha256")
    for cand in (Path(rec), Path(controller_path).parent / rec,
                 Path(controller_path).parent / Path(rec).name):
        if cand.is_file() and (digest is None or file_digest(cand) == digest):
            return rec, str(cand), digest
    return rec, None, digest


def _missing(controller_path, key, rec, digest):
    return ModelFileError(f"{controller_path}: meta.{key}: the design {key} file {rec!r} "
                          f"{'(sha256 ' + digest[:12] + '...) ' if digest else ''}is not found "
                          f"(looked beside the controller too); pass --{key} FILE --override "
                          f"to use another file")


def _same_file(path, recorded, digest):
    if digest is not None:
        return file_digest(path) == digest
    return Path(path).resolve() == Path(recorded).resolve()


def sources_from_record(meta, controller_path, problem=None, model_file=None, weights_file=None,
                        fraction=None, box=None, rate_bounds=None, override=False):
    """Analysis sources of a controller: its recorded design sources, checked against options.

    Parameters
    ----------
    meta : dict
        The controller (or bank) file's meta.
    controller_path : str
    problem, model_file, weights_file, fraction, box, rate_bounds : optional
        Explicit choices (None = not given).
    override : bool
        Let explicit choices replace the record instead of raising.

    Returns
    -------
    DesignSources

    Raises
    ------
    SourceConflictError
        An explicit choice differs from the record and ``override`` is False; the
        message names the option, the recorded and the given value.
    """
    meta = meta or {}
    replaced, notes = {}, []

    def conflict(option, given, recorded):
        if not override:
            raise SourceConflictError(
                f"{option} {given} contradicts the controller's design record ({recorded}, "
                f"{controller_path} meta); drop the option or add --override")
        replaced[option.lstrip("-")] = given

    rec_problem = meta.get("problem_file") if meta.get("problem_file") and Path(
        meta["problem_file"]).is_file() else meta.get("problem")
    if problem is not None:
        prob = find_problem(problem)
        if rec_problem is not None and find_problem(rec_problem).path != prob.path:
            conflict("--problem", problem, meta.get("problem"))
    else:
        prob = find_problem(rec_problem or DEFAULT_PROBLEM)
        if rec_problem is None:
            notes.append(f"{controller_path} records no design problem; using {prob.name}")

    rec_text, rec_model, model_digest = _recorded_file(meta, "model", controller_path)
    rec_builtin = isinstance(meta.get("model"), str) and meta["model"].startswith(_LEGACY_BUILTIN)
    if model_file is not None:
        if rec_text is not None and not _same_file(model_file, rec_model or rec_text,
                                                   model_digest):
            conflict("--model", model_file, rec_text)
        elif rec_builtin:
            conflict("--model", model_file, meta["model"])
        full, src, trim = _model_file(prob, model_file)
    elif rec_model is not None:
        full, src, trim = _model_file(prob, rec_model)
    elif rec_text is not None:
        raise _missing(controller_path, "model", rec_text, model_digest)
    else:
        if "model" not in meta:
            notes.append(f"{controller_path} records no design model; using the {prob.name} "
                         f"problem's")
        full, src, trim = load_model(prob)

    rec_text, rec_weights, w_digest = _recorded_file(meta, "weights", controller_path)
    if weights_file is not None:
        if rec_text is not None and not _same_file(weights_file, rec_weights or rec_text,
                                                   w_digest):
            conflict("--weights", weights_file, rec_text)
        weights = _load_weights(weights_file)
    elif rec_text is not None and rec_weights is None:
        raise _missing(controller_path, "weights", rec_text, w_digest)
    else:
        if rec_weights is None:
            notes.append(f"{controller_path} records no design weights; using the {prob.name} "
                         f"problem's ({prob.weights_file})")
        weights = _load_weights(rec_weights or prob.weights_file)

    rec_frac = meta.get("envelope_fraction")
    rec_box = meta.get("envelope_box")
    if fraction is not None or box is not None:
        given = box if box is not None else fraction
        same = (box is None and rec_box is None and float(fraction) == float(rec_frac or 1.0))
        if not same and box is not None and rec_box is not None:
            from lpv_design.synthesis.dkd_io import parse_envelope_box

            bx = parse_envelope_box(box) if isinstance(box, str) else dict(box)
            same = {k: [float(a), float(b)] for k, (a, b) in bx.items()} == rec_box
        if not same and ("envelope_fraction" in meta or rec_box is not None):
            conflict("--envelope-box" if box is not None else "--envelope-fraction", given,
                     rec_box if rec_box is not None else f"fraction {rec_frac}")
    else:
        fraction = rec_frac
        box = rec_box
    model, bx = _envelope(prob, full, fraction, box)

    rec_rates = meta.get("rate_bounds")
    rates = None
    if rec_rates:
        rates = {n: (v["per_s"] if isinstance(v, dict) and v.get("per_s") is not None else
                     ("inf" if isinstance(v, dict) else v)) for n, v in rec_rates.items()}
    if rate_bounds is not None:
        from lpv_design.synthesis.rate_basis import parse_rate_bounds

        given = parse_rate_bounds(rate_bounds, model.scheduling_blocks).as_dict()
        recorded = (parse_rate_bounds(rates, model.scheduling_blocks).as_dict()
                    if rates is not None else None)
        if recorded is not None and given != recorded:
            conflict("--rate-bounds", rate_bounds, rates)
        rates = rate_bounds
    return DesignSources(prob, model, full, src, trim, weights,
                         1.0 if fraction is None else float(fraction), bx, rates, replaced, notes)
