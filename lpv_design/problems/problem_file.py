"""Design problems as data: the ``lpv-problem/1`` file (docs/problems.md).

A problem file names everything a design command needs besides its own
options: the aircraft model (an lpv-lft/1 file or a built-in generator), the
model's control input and measured output, the scheduling parameters (units,
ROS topic, envelope), the weights file, optional rate bounds, the analysis
grid and how the handling-quality rating gets the true airspeed. Paths in the
file are relative to the file. ``--problem NAME`` finds ``NAME.yaml`` among the
shipped problems (``params/problems/``); ``--problem FILE`` reads any file.

Example (the shipped ``f16-paper.yaml``)::

    format: lpv-problem/1
    name: f16-paper
    model: {generator: f16-paper}
    signals: {control: elevator, measured: q}
    scheduling:
      mach: {units: "1", topic: /flight/mach}
      altitude: {units: m, topic: /flight/altitude}
    weights: ../f16_weights.yaml
    analysis:
      grid: {mach: [0.4, 0.5, 0.6, 0.7, 0.8],
             altitude: [1524.0, 3048.0, 4572.0, 6096.0, 7620.0]}
    handling: {airspeed: {mach: mach, altitude: altitude}}
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from lpv_design.errors import ModelFileError
from lpv_design.units import SI_PER_UNIT

__all__ = ["FORMAT", "Problem", "SchedulingParameter", "read_problem", "find_problem",
           "problem_names", "problems_dir", "file_digest", "GENERATORS", "load_model",
           "analysis_points", "airspeed_function"]

FORMAT = "lpv-problem/1"
_TOP = {"format", "name", "description", "model", "signals", "scheduling", "weights",
        "rate_bounds", "analysis", "handling"}


def _f16_paper(**options):
    from lpv_design.problems.f16_pitch import paper_lpv_model

    if options:
        raise ModelFileError(f"model.generator f16-paper takes no options, got {sorted(options)}")
    return paper_lpv_model()


def _hl20(fit_order=3, uncertainty=True, states=None, outputs=None):
    """HL-20 LFT-LPV model scheduled on Mach (docs/hl20.md).

    ``fit_order``: polynomial order of the Mach fit; ``uncertainty``: keep the physical
    uncertainty blocks (False: nominal, Δ = 0); ``states``: state names to keep (the others
    are truncated: their coupling into the kept states is dropped, e.g. the slow phugoid
    and range states for a short-period design model); ``outputs``: output names to keep,
    after which the LFT is n-D Kalman reduced (:func:`lpv_design.reduce.nd_kalman_reduce`:
    Mach repetitions and Δ channels that no kept output sees are removed, ``Fu`` unchanged).
    """
    from lpv_design.lft import LFTSystem
    from lpv_design.problems.hl20_longitudinal import fit_lpv

    if isinstance(fit_order, bool) or not isinstance(fit_order, int) or not 1 <= fit_order <= 6:
        raise ModelFileError(f"model.options.fit_order: expected an integer 1..6, got "
                             f"{fit_order!r}")
    if not isinstance(uncertainty, bool):
        raise ModelFileError(f"model.options.uncertainty: expected true or false, got "
                             f"{uncertainty!r}")
    m = fit_lpv(fit_order).lft
    if not uncertainty:
        m = m.close({b.name: 0.0 for b in m.uncertainty_blocks})
    if states is not None:
        bad = [x for x in (states or []) if x not in m.states]
        if not isinstance(states, list) or not states or bad:
            raise ModelFileError(f"model.options.states: expected a non-empty list of the "
                                 f"model's states {list(m.states)}, got {states!r}")
        k = [m.states.index(x) for x in states]
        m = LFTSystem(m.A[np.ix_(k, k)], m.B[k], m.C[:, k], m.D, m.blocks, m.inputs, m.outputs,
                      list(states), m.dt)
    if outputs is not None:
        from lpv_design.reduce import nd_kalman_reduce

        names = [s.name for s in m.outputs]
        if not isinstance(outputs, list) or not outputs or any(x not in names for x in outputs):
            raise ModelFileError(f"model.options.outputs: expected a non-empty list of the "
                                 f"model's outputs {names}, got {outputs!r}")
        m = nd_kalman_reduce(m.select(outputs=list(outputs)))[0]
    return m


#: built-in model generators: name -> callable(**options) -> LFTSystem
GENERATORS = {"f16-paper": _f16_paper, "hl20": _hl20}


@dataclass(frozen=True)
class SchedulingParameter:
    """One scheduling parameter of a problem.

    Attributes
    ----------
    name : str
        The model's scheduling block name.
    units : str
        Units of the block (checked against the model's block).
    topic : str
        ROS topic carrying its value in SI units.
    range : tuple of float or None
        Envelope ``(lo, hi)`` in ``units``; None = the model block's range.
    """

    name: str
    units: str
    topic: str
    range: tuple | None = None


@dataclass(frozen=True)
class Problem:
    """A design problem read from an ``lpv-problem/1`` file.

    Attributes
    ----------
    name, path : str
    model_file : str or None
        Absolute path of the lpv-lft/1 aircraft model, or None with ``generator``.
    generator : str or None
        Built-in model generator (:data:`GENERATORS`) and its ``generator_options``.
    control, measured : str
        The model's control input (e.g. ``elevator`` [rad]) and measured output
        (e.g. ``q`` [rad/s]).
    scheduling : tuple of SchedulingParameter
    weights_file : str
        Absolute path of the design weights file.
    rate_bounds : dict or None
        Scheduling parameter -> bound on ``|d/dt|`` in its units per second (None = arbitrarily fast).
    grid : dict or None
        Scheduling parameter -> analysis grid values (units of the block); None =
        ``grid_points`` evenly over the envelope.
    grid_points : int
    airspeed : dict
        How the handling-quality rating gets the true airspeed: ``{"mach": X,
        "altitude": Y}`` (ISA) or ``{"true_airspeed_m_s": X}``, each X a scheduling
        parameter name or a number (SI).
    """

    name: str
    path: str
    model_file: str | None
    generator: str | None
    generator_options: dict = field(default_factory=dict)
    control: str = "elevator"
    measured: str = "q"
    scheduling: tuple = ()
    weights_file: str = ""
    rate_bounds: dict | None = None
    grid: dict | None = None
    grid_points: int = 5
    airspeed: dict = field(default_factory=dict)
    description: str = ""

    def parameter(self, name):
        """The :class:`SchedulingParameter` called ``name`` (KeyError-free: ModelFileError)."""
        for p in self.scheduling:
            if p.name == name:
                return p
        raise ModelFileError(f"{self.path}: scheduling: no parameter {name!r} "
                             f"(have {[p.name for p in self.scheduling]})")

    def envelope_box(self):
        """``{name: (lo, hi)}`` of the parameters whose range the file narrows (may be empty)."""
        return {p.name: p.range for p in self.scheduling if p.range is not None}

    def record(self):
        """Provenance for a result or controller meta: name, file and its digest."""
        return {"problem": self.name, "problem_file": self.path,
                "problem_sha256": file_digest(self.path)}


def problems_dir():
    """``params/problems`` of the source tree (the shipped problem files)."""
    return Path(__file__).resolve().parents[2] / "params" / "problems"


def problem_names():
    """Names of the shipped problems (``params/problems/*.yaml`` stems), sorted."""
    return sorted(p.stem for p in problems_dir().glob("*.yaml"))


def find_problem(spec):
    """Read a problem given by shipped name (``f16-paper``) or by file path.

    Raises
    ------
    ModelFileError
        Neither a shipped name nor a readable file (lists the shipped names).
    """
    spec = str(spec)
    shipped = problems_dir() / f"{spec}.yaml"
    if "/" not in spec and not spec.endswith((".yaml", ".yml")) and shipped.is_file():
        return read_problem(shipped)
    if Path(spec).is_file():
        return read_problem(spec)
    raise ModelFileError(f"--problem {spec!r}: not a shipped problem ({problem_names()}) and not "
                         f"a readable file")


def file_digest(path):
    """SHA-256 hex digest of a file's bytes (None if it cannot be read)."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def _mapping(path, where, value, required=(), optional=()):
    if not isinstance(value, dict):
        raise ModelFileError(f"{path}: {where}: expected a mapping, got {value!r}")
    missing = [k for k in required if k not in value]
    if missing:
        raise ModelFileError(f"{path}: {where}.{missing[0]}: missing")
    extra = sorted(set(value) - set(required) - set(optional))
    if extra:
        raise ModelFileError(f"{path}: {where}: unknown field(s) {extra}; expected "
                             f"{sorted(set(required) | set(optional))}")
    return value


def _number(path, where, v, positive=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or (positive and v <= 0):
        raise ModelFileError(f"{path}: {where}: expected a finite number{' > 0' if positive else ''}"
                             f", got {v!r}")
    return float(v)


def _text(path, where, v):
    if not isinstance(v, str) or not v.strip():
        raise ModelFileError(f"{path}: {where}: expected a non-empty string, got {v!r}")
    return v.strip()


def _relative_file(path, where, v):
    f = (Path(path).parent / _text(path, where, v)).resolve()
    if not f.is_file():
        raise ModelFileError(f"{path}: {where}: file {v!r} not found (looked at {f})")
    return str(f)


def _altitude_table(path, table, names):
    """``{NAME: [x...], altitude_m: [h...]}``: altitude [m] piecewise linear in parameter NAME."""
    where = "handling.airspeed.altitude"
    keys = [k for k in table if k != "altitude_m"]
    if "altitude_m" not in table or len(keys) != 1 or keys[0] not in names:
        raise ModelFileError(f"{path}: {where}: expected {{PARAMETER: [...], altitude_m: [...]}} "
                             f"with PARAMETER one of {names}, got {table!r}")
    xs, hs = table[keys[0]], table["altitude_m"]
    if not isinstance(xs, list) or not isinstance(hs, list) or len(xs) != len(hs) or len(xs) < 2:
        raise ModelFileError(f"{path}: {where}: need two lists of the same length >= 2")
    xs = [_number(path, f"{where}.{keys[0]}", v) for v in xs]
    hs = [_number(path, f"{where}.altitude_m", v) for v in hs]
    if any(b <= a for a, b in zip(xs, xs[1:])):
        raise ModelFileError(f"{path}: {where}.{keys[0]}: values must increase, got {xs}")
    return {"parameter": keys[0], "x": tuple(xs), "altitude_m": tuple(hs)}


def read_problem(path):
    """Read and validate an ``lpv-problem/1`` file.

    Raises
    ------
    ModelFileError
        Unreadable file, wrong format, unknown/missing field or bad value; the
        message names the file and the field.
    """
    path = str(Path(path).resolve())
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read problem file: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ModelFileError(f"{path}: not valid YAML: {exc}") from None
    d = _mapping(path, "top level", data, required=("format", "name", "model", "scheduling",
                                                    "weights"),
                 optional=_TOP)
    if d["format"] != FORMAT:
        raise ModelFileError(f"{path}: format: expected {FORMAT!r}, got {d['format']!r}")
    m = _mapping(path, "model", d["model"], optional=("file", "generator", "options"))
    if ("file" in m) == ("generator" in m):
        raise ModelFileError(f"{path}: model: give exactly one of file or generator, got "
                             f"{sorted(m)}")
    model_file = generator = None
    options = m.get("options") or {}
    if "file" in m:
        model_file = _relative_file(path, "model.file", m["file"])
        if options:
            raise ModelFileError(f"{path}: model.options: apply to a generator only")
    else:
        generator = _text(path, "model.generator", m["generator"])
        if generator not in GENERATORS:
            raise ModelFileError(f"{path}: model.generator: unknown {generator!r}; known "
                                 f"{sorted(GENERATORS)}")
        _mapping(path, "model.options", options, optional=tuple(options))
    sig = _mapping(path, "signals", d.get("signals", {}), optional=("control", "measured"))
    control = _text(path, "signals.control", sig.get("control", "elevator"))
    measured = _text(path, "signals.measured", sig.get("measured", "q"))
    sch = _mapping(path, "scheduling", d["scheduling"], optional=tuple(d["scheduling"] or {}))
    if not sch:
        raise ModelFileError(f"{path}: scheduling: at least one parameter is needed")
    params = []
    for name, spec in sch.items():
        where = f"scheduling.{name}"
        s = _mapping(path, where, spec, required=("units",), optional=("topic", "range"))
        units = str(s["units"])
        topic = _text(path, f"{where}.topic", s.get("topic", f"/flight/{name}"))
        rng = s.get("range")
        if rng is not None:
            if not isinstance(rng, list) or len(rng) != 2:
                raise ModelFileError(f"{path}: {where}.range: expected [lo, hi], got {rng!r}")
            lo, hi = (_number(path, f"{where}.range", v) for v in rng)
            if not lo < hi:
                raise ModelFileError(f"{path}: {where}.range: need lo < hi, got {rng!r}")
            rng = (lo, hi)
        params.append(SchedulingParameter(str(name), units, topic, rng))
    names = [p.name for p in params]
    rates = d.get("rate_bounds")
    if rates is not None:
        _mapping(path, "rate_bounds", rates, optional=names)
        rates = {k: _number(path, f"rate_bounds.{k}", v, positive=True) for k, v in rates.items()}
    an = _mapping(path, "analysis", d.get("analysis", {}), optional=("grid", "points"))
    grid = an.get("grid")
    if grid is not None:
        _mapping(path, "analysis.grid", grid, required=names)
        grid = {k: tuple(_number(path, f"analysis.grid.{k}", v) for v in (vals or []))
                for k, vals in grid.items()}
        empty = [k for k, v in grid.items() if not v]
        if empty:
            raise ModelFileError(f"{path}: analysis.grid.{empty[0]}: expected a non-empty list")
    points = an.get("points", 5)
    if isinstance(points, bool) or not isinstance(points, int) or points < 1:
        raise ModelFileError(f"{path}: analysis.points: expected an integer >= 1, got {points!r}")
    hq = _mapping(path, "handling", d.get("handling", {}), optional=("airspeed",))
    air = hq.get("airspeed", {})
    if air:
        _mapping(path, "handling.airspeed", air,
                 optional=("mach", "altitude", "true_airspeed_m_s"))
        if set(air) not in ({"mach", "altitude"}, {"true_airspeed_m_s"}):
            raise ModelFileError(f"{path}: handling.airspeed: give mach and altitude, or "
                                 f"true_airspeed_m_s; got {sorted(air)}")
        for k, v in air.items():
            if isinstance(v, str):
                if v not in names:
                    raise ModelFileError(f"{path}: handling.airspeed.{k}: {v!r} is not a "
                                         f"scheduling parameter ({names})")
            elif isinstance(v, dict) and k == "altitude":
                air[k] = _altitude_table(path, v, names)
            else:
                _number(path, f"handling.airspeed.{k}", v, positive=(k != "altitude"))
    return Problem(name=_text(path, "name", d["name"]), path=path, model_file=model_file,
                   generator=generator, generator_options=dict(options), control=control,
                   measured=measured, scheduling=tuple(params),
                   weights_file=_relative_file(path, "weights", d["weights"]), rate_bounds=rates,
                   grid=grid, grid_points=points, airspeed=dict(air),
                   description=str(d.get("description", "")))


def load_model(problem):
    """The problem's aircraft model, checked against the file: ``(model, source, trim)``.

    Every scheduling parameter of the problem must be a scheduling block of the
    model with the declared units; the control input and measured output must
    exist.

    Raises
    ------
    ModelFileError
        Names the problem file, the field and the model's actual names/units.
    """
    if problem.model_file:
        from lpv_design.io import read_lft

        f = read_lft(problem.model_file)
        model, source, trim = f.lft, problem.model_file, f.trim
    else:
        try:
            model = GENERATORS[problem.generator](**problem.generator_options)
        except TypeError as exc:
            raise ModelFileError(f"{problem.path}: model.options: {exc}") from None
        source, trim = f"generator {problem.generator}", None
    check_model(problem, model)
    return model, source, trim


def check_model(problem, model):
    """Raise ModelFileError unless ``model`` has the problem's signals and scheduling blocks."""
    ins = [s.name for s in model.inputs]
    outs = [s.name for s in model.outputs]
    if problem.control not in ins:
        raise ModelFileError(f"{problem.path}: signals.control: {problem.control!r} is not an "
                             f"input of the model (inputs {ins})")
    if problem.measured not in outs:
        raise ModelFileError(f"{problem.path}: signals.measured: {problem.measured!r} is not an "
                             f"output of the model (outputs {outs})")
    blocks = {b.name: b for b in model.scheduling_blocks}
    for p in problem.scheduling:
        b = blocks.get(p.name)
        if b is None:
            raise ModelFileError(f"{problem.path}: scheduling.{p.name}: not a scheduling block "
                                 f"of the model (blocks {sorted(blocks)})")
        if str(b.units) != p.units:
            raise ModelFileError(f"{problem.path}: scheduling.{p.name}.units: {p.units!r}, but "
                                 f"the model's block is in {b.units!r}")
    extra = sorted(set(blocks) - {p.name for p in problem.scheduling})
    if extra:
        raise ModelFileError(f"{problem.path}: scheduling: the model also schedules on {extra}; "
                             f"declare them")


def analysis_points(problem, model, fraction=1.0):
    """Analysis grid of the problem as a list of ``{block: value}`` (block units).

    ``problem.grid`` if given (each axis shrunk towards the block centre by
    ``fraction``), else ``problem.grid_points`` evenly spaced values over each
    block's range of ``model`` (the model already re-normalised to the envelope).
    Grid values outside the model's range raise ModelFileError.
    """
    blocks = {b.name: b for b in model.scheduling_blocks}
    axes = []
    for p in problem.scheduling:
        b = blocks[p.name]
        if problem.grid is not None:
            vals = [b.center + (v - b.center) * fraction for v in problem.grid[p.name]]
            lo, hi = b.center - b.half_range, b.center + b.half_range
            bad = [v for v in vals if not lo - 1e-9 * b.half_range <= v <= hi + 1e-9 * b.half_range]
            if bad:
                raise ModelFileError(f"{problem.path}: analysis.grid.{p.name}: {bad[0]:.6g} "
                                     f"{p.units} is outside the envelope {lo:.6g}..{hi:.6g}")
        else:
            vals = [float(v) for v in b.physical(np.linspace(-1.0, 1.0, problem.grid_points))]
        axes.append([float(v) for v in vals])
    return _grid_points([p.name for p in problem.scheduling], axes)


def _grid_points(names, axes):
    """Every combination of the ``axes`` values as ``{name: value}``, first parameter fastest."""
    mesh = np.meshgrid(*axes, indexing="ij")
    flat = [m.ravel(order="F") for m in mesh]     # first parameter fastest (Mach rows)
    return [{n: float(v[k]) for n, v in zip(names, flat)} for k in range(flat[0].size)]


def check_points(points, n):
    """An ``n``-per-axis grid over the box the analysis ``points`` span (same order).

    The off-grid check of ``lpv-design analyze``: with the 5-point analysis axes of the
    F-16 and ``n = 9`` it adds the midpoints between them (81 points, 56 not analysed).

    Parameters
    ----------
    points : list of dict
        ``{block: value}`` analysis points (:func:`analysis_points`).
    n : int
        Points per axis (>= 2).

    Returns
    -------
    list of dict
    """
    if isinstance(n, bool) or int(n) != n or n < 2:
        raise ModelFileError(f"check grid needs >= 2 points per axis, got {n!r}")
    names = list(points[0])
    # 12 significant digits: a check value that is an analysis value compares equal to it
    axes = [[float(f"{v:.12g}") for v in np.linspace(min(p[k] for p in points),
                                                     max(p[k] for p in points), int(n))]
            for k in names]
    return _grid_points(names, axes)


def airspeed_function(problem):
    """``f(point) -> true airspeed [m/s]`` for the handling-quality limits.

    From ``handling.airspeed`` of the problem: Mach and altitude (ISA; a length
    parameter in ft/kft/km is converted to metres) or a true airspeed. Without
    that field, parameters named ``mach`` and ``altitude`` are used; otherwise
    ModelFileError says what to declare.
    """
    from lpv_design.handling import true_airspeed_m_s

    air = dict(problem.airspeed)
    names = {p.name for p in problem.scheduling}
    if not air:
        if not {"mach", "altitude"} <= names:
            raise ModelFileError(f"{problem.path}: handling.airspeed: needed to rate handling "
                                 f"qualities (scheduling parameters {sorted(names)} are not "
                                 f"mach and altitude); give mach and altitude, or "
                                 f"true_airspeed_m_s")
        air = {"mach": "mach", "altitude": "altitude"}

    def value(key, point):
        v = air[key]
        if isinstance(v, dict):      # altitude table in one parameter (already metres)
            return float(np.interp(float(point[v["parameter"]]), v["x"], v["altitude_m"]))
        if not isinstance(v, str):
            return float(v)
        x = float(point[v])
        if key == "altitude":
            units = problem.parameter(v).units
            lengths = sorted(u for u, (_, si) in SI_PER_UNIT.items() if si == "m")
            if units not in lengths:
                raise ModelFileError(f"{problem.path}: scheduling.{v}.units: {units!r} is not a "
                                     f"length unit ({lengths})")
            x *= SI_PER_UNIT[units][0]
        return x

    if "true_airspeed_m_s" in air:
        return lambda point: value("true_airspeed_m_s", point)
    return lambda point: true_airspeed_m_s(value("mach", point), value("altitude", point))
