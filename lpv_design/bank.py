"""Controller banks: switched LPV controllers over envelope patches (``lpv-bank/1`` files).

A bank is a YAML file listing patch controllers (ordinary ``lpv-lft/1``
controller files). Each controller's scheduling blocks define its patch box:
``center ± half_range`` in physical units (no box is duplicated in the bank
file). Patches overlap; the switching rule (:meth:`ControllerBank.select`)
keeps the active patch while its closed box contains the operating point
(hysteresis by overlap), otherwise takes the containing patch whose centre is
nearest in normalised coordinates, and outside every box the nearest box.

File format (docs/bank.md)::

    format: lpv-bank/1
    description: "F-16 pitch-rate, 2x2 patches, overlap 0.1"
    units: {mach: "1", altitude: "m"}      # optional; checked against the controllers
    patches:
      - {name: m0_h0, controller: m0_h0.yaml}   # relative to the bank file's directory
    meta: {...}                            # free design record

Every problem found on load raises :class:`~lpv_design.errors.ModelFileError`
naming the bank file, the patch, the field and the value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path

import numpy as np
import yaml

from lpv_design.errors import ModelFileError
from lpv_design.io import plain_data, read_lft  # plain_data: the same conversion as lpv-lft/1
from lpv_design.lft import LFTSystem

__all__ = ["FORMAT", "Patch", "ControllerBank", "read_bank", "write_bank", "is_bank_file",
           "check_coverage"]

FORMAT = "lpv-bank/1"
#: box edges are ``center ± half_range`` recomputed in floating point; a point within
#: ``EDGE_TOL * half_range`` of an edge counts as inside (closed boxes, round-off)
EDGE_TOL = 1e-9
#: normalised distances equal within this (relative) tolerance are ties -> lowest patch index
TIE_TOL = 1e-9


@dataclass(frozen=True, eq=False)
class Patch:
    """One patch of a bank.

    Attributes
    ----------
    name : str
        Patch name (unique in the bank).
    path : str
        Controller file path (resolved, as opened).
    lft : LFTSystem
        The patch controller (scheduling blocks only).
    box : dict
        Block name -> ``(lo, hi)``, physical units (``center ∓ half_range``).
    trim : dict or None
        The controller file's trim schedule (``LFTFile.trim``).
    meta : dict
        The controller file's meta.
    """

    name: str
    path: str
    lft: LFTSystem
    box: dict
    trim: dict | None = None
    meta: dict = field(default_factory=dict)

    @property
    def centre(self):
        """Block name -> physical centre of the box."""
        return {n: 0.5 * (lo + hi) for n, (lo, hi) in self.box.items()}

    def normalised(self, point):
        """Block name -> ``(value - center) / half_range`` for this patch's box."""
        return {n: (float(point[n]) - 0.5 * (lo + hi)) / (0.5 * (hi - lo))
                for n, (lo, hi) in self.box.items()}

    def clamp(self, point):
        """``point`` (block name -> value) clamped into this patch's box."""
        return {n: min(max(float(point[n]), lo), hi) for n, (lo, hi) in self.box.items()}


@dataclass(frozen=True, eq=False)
class ControllerBank:
    """Patch controllers with the switching rule.

    Attributes
    ----------
    patches : tuple of Patch
    source : str
        The bank file path (or ``"<memory>"``).
    meta : dict
        The bank file's free design record.
    description : str
    """

    patches: tuple
    source: str = "<memory>"
    meta: dict = field(default_factory=dict)
    description: str = ""

    @property
    def names(self):
        """Scheduling block names (the same for every patch, in controller order)."""
        return tuple(self.patches[0].box)

    @property
    def envelope(self):
        """Block name -> ``(lo, hi)`` bounding box of all patches (physical units)."""
        return {n: (min(p.box[n][0] for p in self.patches),
                    max(p.box[n][1] for p in self.patches)) for n in self.names}

    def _point(self, point):
        out = {}
        for n in self.names:
            if n not in point:
                raise KeyError(f"point has no value for scheduling block {n!r} "
                               f"(got {sorted(point)})")
            v = float(point[n])
            if not math.isfinite(v):
                raise ValueError(f"point[{n!r}] must be finite, got {point[n]!r}")
            out[n] = v
        return out

    def contains(self, i, point):
        """True when patch ``i``'s closed box contains ``point`` (block name -> value).

        Points within ``EDGE_TOL * half_range`` (1e-9) outside an edge count as inside.

        Extra keys in ``point`` are ignored; a missing block raises KeyError and a
        non-finite value ValueError.
        """
        pt = self._point(point)
        return _inside(self.patches[i].box, pt)

    def select(self, point, active=None):
        """Index of the patch to use at ``point``.

        Parameters
        ----------
        point : mapping
            Block name -> physical value (Mach, metres...).
        active : int or None
            The currently active patch.

        Returns
        -------
        int
            ``active`` while its closed box contains the point (hysteresis by the
            overlap); otherwise the containing patch whose centre is nearest in its
            own normalised coordinates (Euclidean norm of ``(value - center) /
            half_range``); if no box contains the point, the patch whose box is
            nearest (normalised Euclidean distance to the box, ties by centre
            distance); remaining ties (within ``TIE_TOL``) go to the lowest index. The caller clamps the
            scheduling values for a point outside the selected box.
        """
        pt = self._point(point)
        if active is not None:
            if isinstance(active, bool) or not isinstance(active, (int, np.integer)) \
                    or not 0 <= active < len(self.patches):
                raise ValueError(f"active must be None or a patch index in "
                                 f"0..{len(self.patches) - 1}, got {active!r}")
            if self.contains(int(active), pt):
                return int(active)
        keys = []
        for i, p in enumerate(self.patches):
            u = np.array(list(p.normalised(pt).values()))
            outside = float(np.linalg.norm(np.maximum(np.abs(u) - 1.0, 0.0)))
            inside = self.contains(i, pt)
            keys.append((0 if inside else 1, 0.0 if inside else outside,
                         float(np.linalg.norm(u))))
        # lexicographic minimum; distances equal within TIE_TOL count as ties (-> lowest index),
        # so that a point midway between two centres does not depend on round-off
        cand = list(range(len(keys)))
        for k in range(3):
            m = min(keys[i][k] for i in cand)
            cand = [i for i in cand if keys[i][k] <= m + TIE_TOL * max(1.0, abs(m))]
        return cand[0]

    def index(self, name):
        """Index of the patch called ``name`` (KeyError naming the patches)."""
        for i, p in enumerate(self.patches):
            if p.name == name:
                return i
        raise KeyError(f"no patch {name!r}; patches are {[p.name for p in self.patches]}")


# ------------------------------------------------------------------ coverage
def _inside(box, pt):
    for n, (lo, hi) in box.items():
        tol = EDGE_TOL * 0.5 * (hi - lo)
        if not lo - tol <= pt[n] <= hi + tol:
            return False
    return True


def check_coverage(boxes):
    """First point of the bounding box not covered by the union of closed ``boxes``, or None.

    Parameters
    ----------
    boxes : list of dict
        Block name -> ``(lo, hi)``; all with the same keys.

    Notes
    -----
    Edges within ``EDGE_TOL * half_range`` count (round-off of ``center ± half_range``).
    Exact for axis-aligned boxes: all box edges cut the bounding box into cells on
    whose interiors coverage is constant; every cell midpoint is tested (and the
    edges themselves), and closed boxes covering every cell cover its closure.
    """
    names = list(boxes[0])
    axes = []
    for n in names:
        edges = sorted({float(e) for b in boxes for e in b[n]})
        mids = [0.5 * (a + b) for a, b in zip(edges, edges[1:])]
        axes.append(sorted(edges + mids))
    for combo in product(*axes):
        pt = dict(zip(names, combo))
        if not any(_inside(b, pt) for b in boxes):
            return pt
    return None


# ------------------------------------------------------------------ files
def _fail(path, where, problem):
    raise ModelFileError(f"{path}: {where}: {problem}")


def _short(value):
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _load_yaml(path):
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read file: {exc.strerror or exc}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else "parse error"
        raise ModelFileError(f"{path}: not valid YAML ({first})") from None


def is_bank_file(path):
    """True if ``path`` is a readable YAML mapping with ``format: lpv-bank/1``."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError, UnicodeDecodeError):
        return False
    return isinstance(data, dict) and data.get("format") == FORMAT


def _signals(sigs):
    return [(s.name, s.units) for s in sigs]


def _from_dict(data, path, base):
    if not isinstance(data, dict):
        _fail(path, "top level", f"expected a YAML mapping, got {type(data).__name__}")
    fmt = data.get("format")
    if fmt != FORMAT:
        _fail(path, "field 'format'", f"expected {FORMAT!r}, got {_short(fmt)}")
    description = data.get("description", "")
    if not isinstance(description, str):
        _fail(path, "field 'description'", f"expected a string, got {_short(description)}")
    meta = data.get("meta", {}) or {}
    if not isinstance(meta, dict):
        _fail(path, "field 'meta'", f"expected a mapping, got {_short(meta)}")
    units = data.get("units")
    if units is not None and (not isinstance(units, dict)
                              or not all(isinstance(v, str) for v in units.values())):
        _fail(path, "field 'units'", f"expected a mapping block name -> units string, got "
                                     f"{_short(units)}")
    items = data.get("patches")
    if not isinstance(items, list) or not items:
        _fail(path, "field 'patches'", f"expected a non-empty list, got {_short(items)}")
    patches, seen = [], set()
    ref = None
    for i, item in enumerate(items):
        where = f"patches[{i}]"
        if not isinstance(item, dict):
            _fail(path, f"field '{where}'", f"expected a mapping with name and controller, got "
                                            f"{_short(item)}")
        name = item.get("name")
        if not isinstance(name, str) or not name:
            _fail(path, f"field '{where}.name'", f"expected a non-empty string, got {_short(name)}")
        if name in seen:
            _fail(path, f"field '{where}.name'", f"duplicate patch name {name!r}")
        seen.add(name)
        ctrl = item.get("controller")
        if not isinstance(ctrl, str) or not ctrl:
            _fail(path, f"patch {name!r}: field '{where}.controller'",
                  f"expected a file name, got {_short(ctrl)}")
        cpath = Path(ctrl) if Path(ctrl).is_absolute() else Path(base) / ctrl
        try:
            f = read_lft(cpath)
        except ModelFileError as exc:
            raise ModelFileError(f"{path}: patch {name!r}: field '{where}.controller' = "
                                 f"{ctrl!r}: {exc}") from None
        pw = f"patch {name!r} ({ctrl})"
        if f.kind != "controller":
            _fail(path, f"{pw}: field 'kind'", f"expected 'controller', got {f.kind!r}")
        K = f.lft
        bad = [b.name for b in K.blocks if not b.is_scheduling]
        if bad:
            _fail(path, f"{pw}: field 'blocks'", f"a controller has scheduling blocks only, got "
                                                 f"uncertainty blocks {bad}")
        if not K.blocks:
            _fail(path, f"{pw}: field 'blocks'", "a patch controller needs scheduling blocks "
                                                 "(they define its box), got none")
        sig = {"blocks": [(b.name, b.units) for b in K.blocks],
               "inputs": _signals(K.inputs), "outputs": _signals(K.outputs),
               "time": "continuous" if K.dt is None else f"discrete dt={K.dt}"}
        if ref is None:
            ref = (name, sig)
        else:
            for key in ("blocks", "inputs", "outputs", "time"):
                if sig[key] != ref[1][key]:
                    _fail(path, f"{pw}: field '{key}'",
                          f"{_short(sig[key])} differs from patch {ref[0]!r}: "
                          f"{_short(ref[1][key])}")
        if units is not None:
            for b in K.blocks:
                if b.name not in units:
                    _fail(path, "field 'units'", f"no entry for scheduling block {b.name!r} "
                                                 f"(got {sorted(units)})")
                if units[b.name] != b.units:
                    _fail(path, f"{pw}: field 'blocks.{b.name}.units'",
                          f"{b.units!r} differs from the bank's units.{b.name} = "
                          f"{units[b.name]!r}")
        box = {b.name: (b.center - b.half_range, b.center + b.half_range) for b in K.blocks}
        patches.append(Patch(name, str(cpath), K, box, f.trim, dict(f.meta or {})))
    gap = check_coverage([p.box for p in patches])
    if gap is not None:
        _fail(path, "field 'patches'", f"the patch boxes leave a gap in their bounding box: "
                                       f"point {gap} is in no patch")
    return ControllerBank(tuple(patches), str(path), meta, description)


def read_bank(path):
    """Load and validate an ``lpv-bank/1`` file and every patch controller.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    ControllerBank

    Raises
    ------
    ModelFileError
        Naming the bank file, the patch, the field and the value: unreadable file,
        wrong ``format``, a patch controller that does not load or is not a
        controller, differing block names/units, inputs, outputs or time domain
        between patches, bank ``units`` not matching, or a gap in the coverage.
    """
    path = str(path)
    data = _load_yaml(path)
    return _from_dict(data, path, Path(path).parent)


def write_bank(path, patches, description="", meta=None):
    """Write an ``lpv-bank/1`` file (validated with the same checks as on read).

    Parameters
    ----------
    path : str or Path
        Bank file; parents created.
    patches : list of (name, controller_path)
        Controller paths are stored relative to the bank file's directory.
    description : str
    meta : dict, optional
        Free design record (must be YAML-serialisable plain data).

    Returns
    -------
    Path
    """
    path = Path(path)
    base = path.parent
    entries = []
    for name, cpath in patches:
        cp = Path(cpath).resolve()
        try:
            rel = cp.relative_to(base.resolve())
        except ValueError:
            rel = cp  # not below the bank's directory: stored absolute
        entries.append({"name": str(name), "controller": str(rel)})
    data = {"format": FORMAT, "description": str(description)}
    data["patches"] = entries
    data["meta"] = plain_data(dict(meta or {}))
    bank = _from_dict(data, str(path), base)
    data = {"format": FORMAT, "description": str(description),
            "units": {b.name: b.units for b in bank.patches[0].lft.blocks},
            "patches": entries, "meta": data["meta"]}
    base.mkdir(parents=True, exist_ok=True)
    text = f"# {FORMAT} controller bank written by lpv_design (docs/bank.md)\n"
    text += yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    path.write_text(text)
    return path
