"""Read and write ``lpv-lft/1`` model, plant and controller files (YAML).

The format is specified in docs/file_format.md.
Files are written with full float precision (the round trip is exact) and
read with ``yaml.safe_load``; every problem found on load raises
:class:`~lpv_design.errors.ModelFileError` naming the file, the field and
what is wrong.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from lpv_design.errors import ModelFileError
from lpv_design.lft import BLOCK_KINDS, Block, LFTSystem, Signal

FORMAT = "lpv-lft/1"
KINDS = ("model", "plant", "generalized_plant", "controller")
PARTITION_KEYS = ("exogenous_inputs", "control_inputs", "performance_outputs",
                  "measured_outputs")
#: largest matrix dimension accepted on load (guards against absurd files)
MAX_DIMENSION = 2000


@dataclass(frozen=True, eq=False)
class LFTFile:
    """Contents of an ``lpv-lft/1`` file."""

    lft: LFTSystem
    kind: str
    name: str
    trim: dict | None = None
    meta: dict = field(default_factory=dict)
    partition: dict | None = None
    path: str | None = None
    bounds: dict = field(default_factory=dict)
    validation: dict | None = None


def plain_data(value):
    """``value`` with numpy scalars and arrays replaced by plain Python (for YAML and JSON).

    Dicts (keys made strings), lists and tuples are converted recursively; numpy arrays
    become nested lists, numpy floats/ints/bools Python ones, and complex numbers
    ``{"re": ..., "im": ...}``. Anything else is returned unchanged.
    """
    if isinstance(value, dict):
        return {str(k): plain_data(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain_data(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain_data(value.tolist())
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, (complex, np.complexfloating)):
        return {"re": float(value.real), "im": float(value.imag)}
    return value


def _block_dict(b: Block, bound=None):
    d = {"name": b.name, "kind": b.kind}
    if b.kind == "complex_full":
        d["shape"] = list(b.shape)
    else:
        d["size"] = b.size
    if b.is_scheduling:
        d.update(center=b.center, half_range=b.half_range, units=b.units)
    if bound is not None:
        d["bound"] = bound
    return d


def lft_to_dict(lft: LFTSystem, kind="model", name="unnamed", trim=None, meta=None,
                partition=None, bounds=None, validation=None):
    """The file's mapping (what :func:`write_lft` dumps)."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if np.iscomplexobj(lft.system_matrix()):
        raise ValueError("lpv-lft/1 stores real matrices only")
    out = {"format": FORMAT, "kind": kind, "name": name}
    if lft.dt is None:
        out["time"] = "continuous"
    else:
        out["time"] = "discrete"
        out["dt"] = float(lft.dt)
    out.update(A=lft.A.tolist(), B=lft.B.tolist(), C=lft.C.tolist(), D=lft.D.tolist())
    bounds = dict(bounds or {})
    unknown = sorted(set(bounds) - {b.name for b in lft.uncertainty_blocks})
    if unknown:
        raise ValueError(f"bounds given for {unknown}, which are not uncertainty blocks")
    out["blocks"] = [_block_dict(b, bounds.get(b.name)) for b in lft.blocks]
    out["states"] = list(lft.states)
    out["inputs"] = [{"name": s.name, "units": s.units} for s in lft.inputs]
    out["outputs"] = [{"name": s.name, "units": s.units} for s in lft.outputs]
    if trim is not None:
        out["trim"] = trim
    if validation is not None:
        out["validation"] = dict(validation)
    out["meta"] = dict(meta or {})
    if partition is not None:
        out["partition"] = {k: list(partition[k]) for k in PARTITION_KEYS}
    elif kind == "generalized_plant":
        raise ValueError("a generalized_plant file needs a partition")
    return plain_data(out)


def write_lft(path, lft: LFTSystem, kind="model", name="unnamed", trim=None, meta=None,
              partition=None, bounds=None, validation=None):
    """Write ``lft`` as an ``lpv-lft/1`` YAML file (parents created).

    Parameters
    ----------
    path : str or Path
    lft : LFTSystem
        Real matrices; block channels first (docs/file_format.md).
    kind : {"model", "plant", "generalized_plant", "controller"}
    name : str
    trim : dict, optional
        Operating-point schedule (see docs/file_format.md).
    meta : dict, optional
        Free-form provenance (gamma, solver, times, command line).
    partition : dict, optional
        Signal roles, required for ``generalized_plant``.
    bounds : dict, optional
        Uncertainty block name -> bound on its normalised ``Delta``: a number
        ``>= 0`` or a weight ``{"num": [...], "den": [...]}`` (continuous
        transfer function in ``s``; the bound at ``omega`` is ``|W(j omega)|``).
    validation : dict, optional
        The rest of the validation hypothesis (noise spec, operating point;
        docs/file_format.md).
    """
    data = lft_to_dict(lft, kind, name, trim, meta, partition, bounds, validation)
    # validate what we write with the same checks as on read
    _from_dict(data, str(path))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = f"# {FORMAT} {kind} file written by lpv_design; units are SI (see blocks/inputs/outputs)\n"
    text += yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=120)
    path.write_text(text)
    return path


def read_lft(path) -> LFTFile:
    """Load and validate an ``lpv-lft/1`` file.

    Raises
    ------
    ModelFileError
        Naming the file, the field and the problem.
    """
    path = str(path)
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read file: {exc.strerror or exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else "parse error"
        raise ModelFileError(f"{path}: not valid YAML ({first})") from None
    return _from_dict(data, path)


class _Checker:
    def __init__(self, path):
        self.path = path

    def fail(self, fieldname, problem):
        raise ModelFileError(f"{self.path}: field '{fieldname}': {problem}")

    def get(self, data, key, types, where=None):
        where = where or key
        if key not in data:
            self.fail(where, "missing")
        value = data[key]
        # bool is an int subclass: `true` is not a valid size or number
        if not isinstance(value, types) or isinstance(value, bool):
            self.fail(where, f"expected {_typename(types)}, got {type(value).__name__} "
                             f"{_short(value)}")
        return value

    def number(self, value, where):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(where, f"expected a number, got {_short(value)}")
        if not np.isfinite(value):
            self.fail(where, f"must be finite, got {value}")
        return float(value)

    def matrix(self, data, key, rows, cols):
        value = self.get(data, key, list)
        if rows == 0 or cols == 0:
            if value not in ([], [[]]) and not all(v == [] for v in value):
                self.fail(key, f"expected an empty {rows}x{cols} matrix")
            return np.zeros((rows, cols))
        if len(value) != rows:
            self.fail(key, f"expected {rows} rows, got {len(value)}")
        for i, row in enumerate(value):
            if not isinstance(row, list) or len(row) != cols:
                n = len(row) if isinstance(row, list) else type(row).__name__
                self.fail(f"{key}[{i}]", f"expected a list of {cols} numbers, got {n}")
            for j, v in enumerate(row):
                self.number(v, f"{key}[{i}][{j}]")
        return np.array(value, dtype=float)


def _typename(types):
    names = {list: "a list", dict: "a mapping", str: "a string", int: "an integer",
             float: "a number"}
    types = types if isinstance(types, tuple) else (types,)
    return " or ".join(names.get(t, t.__name__) for t in types)


def _short(value):
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _read_block(chk, d, i):
    where = f"blocks[{i}]"
    if not isinstance(d, dict):
        chk.fail(where, f"expected a mapping, got {_short(d)}")
    name = chk.get(d, "name", str, f"{where}.name")
    kind = chk.get(d, "kind", str, f"{where}.kind")
    if kind not in BLOCK_KINDS:
        chk.fail(f"{where}.kind", f"unknown block kind {kind!r} (known: {', '.join(BLOCK_KINDS)})")
    if kind == "complex_full":
        shape = chk.get(d, "shape", list, f"{where}.shape")
        if len(shape) != 2 or not all(isinstance(s, int) and not isinstance(s, bool) and
                                      1 <= s <= MAX_DIMENSION for s in shape):
            chk.fail(f"{where}.shape", f"expected [rows, cols] of integers in 1..{MAX_DIMENSION},"
                                       f" got {_short(shape)}")
        return Block(name, kind, shape=tuple(shape))
    size = chk.get(d, "size", int, f"{where}.size")
    if not 1 <= size <= MAX_DIMENSION:
        chk.fail(f"{where}.size", f"must be in 1..{MAX_DIMENSION}, got {size}")
    if kind != "scheduling":
        return Block(name, kind, size=size)
    if "bound" in d:
        chk.fail(f"{where}.bound", "only uncertainty blocks carry a bound")
    center = chk.number(chk.get(d, "center", (int, float), f"{where}.center"), f"{where}.center")
    half = chk.number(chk.get(d, "half_range", (int, float), f"{where}.half_range"),
                      f"{where}.half_range")
    if half <= 0:
        chk.fail(f"{where}.half_range", f"must be > 0, got {half}")
    units = chk.get(d, "units", str, f"{where}.units")
    return Block.scheduling(name, center, half, units, size)


def _read_bound(chk, value, where):
    """A block bound: number >= 0, or {num, den} of a stable continuous transfer function."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        v = chk.number(value, where)
        if v < 0:
            chk.fail(where, f"must be >= 0, got {v}")
        return v
    if not isinstance(value, dict):
        chk.fail(where, f"expected a number or a mapping {{num, den}}, got {_short(value)}")
    extra = sorted(set(value) - {"num", "den"})
    if extra:
        chk.fail(where, f"unknown keys {extra} (expected num, den)")
    poly = {}
    for key in ("num", "den"):
        c = chk.get(value, key, list, f"{where}.{key}")
        if not c:
            chk.fail(f"{where}.{key}", "must be a non-empty list of numbers")
        poly[key] = [chk.number(x, f"{where}.{key}") for x in c]
    num, den = poly["num"], poly["den"]
    if den[0] == 0:
        chk.fail(f"{where}.den", "leading coefficient must be non-zero")
    if len(num) > len(den):
        chk.fail(where, f"improper weight: num degree {len(num) - 1} > den degree {len(den) - 1}")
    roots = np.roots(den)
    if roots.size and np.max(roots.real) >= 0:
        chk.fail(f"{where}.den", f"poles must lie in the open left half plane, got "
                                 f"{np.round(roots, 6).tolist()}")
    return {"num": num, "den": den}


def _read_validation(chk, val, outputs):
    """The optional ``validation`` section (noise spec, operating point and tolerance)."""
    if not isinstance(val, dict):
        chk.fail("validation", f"expected a mapping, got {_short(val)}")
    known = ("noise_std", "operating_point", "operating_tolerance")
    extra = sorted(set(val) - set(known))
    if extra:
        chk.fail("validation", f"unknown keys {extra} (known: {', '.join(known)})")
    out = {}
    names = [s.name for s in outputs]
    for key in known:
        if key not in val:
            continue
        m = val[key]
        if not isinstance(m, dict) or not m:
            chk.fail(f"validation.{key}", f"expected a non-empty mapping, got {_short(m)}")
        out[key] = {}
        for k, v in m.items():
            x = chk.number(v, f"validation.{key}.{k}")
            if key == "noise_std" and k not in names:
                chk.fail(f"validation.{key}.{k}", f"not a model output (outputs: {names})")
            if key != "operating_point" and not x > 0:
                chk.fail(f"validation.{key}.{k}", f"must be > 0, got {x}")
            out[key][str(k)] = x
    if "operating_tolerance" in out:
        point = out.get("operating_point")
        if point is None:
            chk.fail("validation.operating_tolerance", "given without validation.operating_point")
        if set(out["operating_tolerance"]) != set(point):
            chk.fail("validation.operating_tolerance", f"keys {sorted(out['operating_tolerance'])} "
                                                       f"differ from operating_point {sorted(point)}")
    return out


def _read_signals(chk, data, key):
    items = chk.get(data, key, list)
    out = []
    for i, s in enumerate(items):
        if not isinstance(s, dict):
            chk.fail(f"{key}[{i}]", f"expected a mapping with name and units, got {_short(s)}")
        out.append(Signal(chk.get(s, "name", str, f"{key}[{i}].name"),
                          chk.get(s, "units", str, f"{key}[{i}].units")))
    names = [s.name for s in out]
    if len(set(names)) != len(names):
        chk.fail(key, f"names must be unique, got {names}")
    return out


def _read_trim(chk, trim, blocks):
    if not isinstance(trim, dict):
        chk.fail("trim", f"expected a mapping, got {_short(trim)}")
    params = chk.get(trim, "parameters", list, "trim.parameters")
    sched = {b.name for b in blocks if b.is_scheduling}
    for p in params:
        if p not in sched:
            chk.fail("trim.parameters", f"{p!r} is not a scheduling block ({sorted(sched)})")
    grid = chk.get(trim, "grid", list, "trim.grid")
    if len(grid) != len(params):
        chk.fail("trim.grid", f"expected {len(params)} axes, got {len(grid)}")
    shape = []
    for k, axis in enumerate(grid):
        if not isinstance(axis, list) or len(axis) < 1:
            chk.fail(f"trim.grid[{k}]", "expected a non-empty list of numbers")
        vals = [chk.number(v, f"trim.grid[{k}]") for v in axis]
        if any(b <= a for a, b in zip(vals, vals[1:])):
            chk.fail(f"trim.grid[{k}]", "must be strictly increasing")
        shape.append(len(vals))
    values = chk.get(trim, "values", dict, "trim.values")
    for name, table in values.items():
        arr = np.asarray(table, dtype=object)
        if arr.shape != tuple(shape):
            chk.fail(f"trim.values.{name}", f"expected shape {tuple(shape)}, got {arr.shape}")
        for v in arr.ravel():
            chk.number(v, f"trim.values.{name}")
    return trim


def _from_dict(data, path) -> LFTFile:
    chk = _Checker(path)
    if not isinstance(data, dict):
        raise ModelFileError(f"{path}: expected a YAML mapping at top level, got "
                             f"{type(data).__name__}")
    fmt = chk.get(data, "format", str)
    if fmt != FORMAT:
        chk.fail("format", f"unsupported version {fmt!r} (this reader knows {FORMAT!r})")
    kind = chk.get(data, "kind", str)
    if kind not in KINDS:
        chk.fail("kind", f"expected one of {KINDS}, got {kind!r}")
    name = chk.get(data, "name", str)
    time = chk.get(data, "time", str)
    dt = None
    if time == "discrete":
        dt = chk.number(chk.get(data, "dt", (int, float)), "dt")
        if dt <= 0:
            chk.fail("dt", f"must be > 0, got {dt}")
    elif time != "continuous":
        chk.fail("time", f"expected 'continuous' or 'discrete', got {time!r}")
    raw_blocks = chk.get(data, "blocks", list)
    blocks = [_read_block(chk, b, i) for i, b in enumerate(raw_blocks)]
    bounds = {b.name: _read_bound(chk, raw_blocks[i]["bound"], f"blocks[{i}].bound")
              for i, b in enumerate(blocks) if "bound" in raw_blocks[i]}
    names = [b.name for b in blocks]
    if len(set(names)) != len(names):
        chk.fail("blocks", f"block names must be unique, got {names}")
    inputs = _read_signals(chk, data, "inputs")
    outputs = _read_signals(chk, data, "outputs")
    nbi = sum(b.n_in for b in blocks)
    nbo = sum(b.n_out for b in blocks)
    A_raw = chk.get(data, "A", list)
    n = len(A_raw)
    for label, size in (("A", n), ("inputs", nbi + len(inputs)), ("outputs", nbo + len(outputs))):
        if size > MAX_DIMENSION:
            chk.fail(label, f"dimension {size} exceeds the limit {MAX_DIMENSION}")
    A = chk.matrix(data, "A", n, n)
    B = chk.matrix(data, "B", n, nbi + len(inputs))
    C = chk.matrix(data, "C", nbo + len(outputs), n)
    D = chk.matrix(data, "D", nbo + len(outputs), nbi + len(inputs))
    states = data.get("states", [f"x{k}" for k in range(n)])
    if not isinstance(states, list) or len(states) != n or not all(isinstance(s, str)
                                                                   for s in states):
        chk.fail("states", f"expected {n} state names")
    lft = LFTSystem(A, B, C, D, blocks, inputs, outputs, states, dt)
    trim = data.get("trim")
    if trim is not None:
        _read_trim(chk, trim, blocks)
    meta = data.get("meta", {}) or {}
    if not isinstance(meta, dict):
        chk.fail("meta", f"expected a mapping, got {_short(meta)}")
    partition = data.get("partition")
    if kind == "generalized_plant" and partition is None:
        chk.fail("partition", "missing (required for kind generalized_plant)")
    if partition is not None:
        partition = _read_partition(chk, partition, inputs, outputs)
    validation = data.get("validation")
    if validation is not None:
        validation = _read_validation(chk, validation, outputs)
    return LFTFile(lft, kind, name, trim, meta, partition, path, bounds, validation)


def _read_partition(chk, partition, inputs, outputs):
    if not isinstance(partition, dict):
        chk.fail("partition", f"expected a mapping, got {_short(partition)}")
    in_names = [s.name for s in inputs]
    out_names = [s.name for s in outputs]
    out = {}
    for key in PARTITION_KEYS:
        names = chk.get(partition, key, list, f"partition.{key}")
        pool = in_names if key.endswith("inputs") else out_names
        for nm in names:
            if nm not in pool:
                chk.fail(f"partition.{key}", f"{nm!r} is not one of the "
                                             f"{'inputs' if pool is in_names else 'outputs'} {pool}")
        out[key] = list(names)
    for side, keys, pool in (("inputs", PARTITION_KEYS[:2], in_names),
                             ("outputs", PARTITION_KEYS[2:], out_names)):
        used = out[keys[0]] + out[keys[1]]
        if sorted(used) != sorted(pool):
            chk.fail("partition", f"{keys[0]} + {keys[1]} must list every physical {side} "
                                  f"exactly once; got {used}, {side} are {pool}")
    return out
