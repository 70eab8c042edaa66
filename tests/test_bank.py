"""Controller bank files and the switching rule (lpv_design.bank)."""

import itertools

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from lpv_design.bank import (ControllerBank, FORMAT, check_coverage, is_bank_file, read_bank,
                             write_bank)
from lpv_design.errors import ModelFileError
from lpv_design.io import write_lft
from lpv_design.lft import Block, LFTSystem, Signal

FT = 0.3048


def _controller(mach, alt, seed=0, inputs=("r", "q"), outputs=("elevator_cmd",),
                alt_units="m"):
    """1-state controller scheduled by mach / altitude boxes given as (lo, hi)."""
    rng = np.random.default_rng(seed)
    blocks = [Block.scheduling("mach", 0.5 * (mach[0] + mach[1]), 0.5 * (mach[1] - mach[0])),
              Block.scheduling("altitude", 0.5 * (alt[0] + alt[1]), 0.5 * (alt[1] - alt[0]),
                               alt_units)]
    nb = 2
    nu, ny = len(inputs), len(outputs)
    A = np.array([[-1.0]])
    B = 0.1 * rng.standard_normal((1, nb + nu))
    C = 0.1 * rng.standard_normal((nb + ny, 1))
    D = 0.1 * rng.standard_normal((nb + ny, nb + nu))
    return LFTSystem(A, B, C, D, blocks, [Signal(n, "rad/s") for n in inputs],
                     [Signal(n, "rad") for n in outputs], ["x0"])


H_LO, H_HI = 5000 * FT, 25000 * FT


def _grid_boxes(nm, nh, overlap):
    """nm x nh patches over M 0.4..0.8, h 5000..25000 ft, normalised overlap ``overlap``."""
    boxes = {}
    for i, j in itertools.product(range(nm), range(nh)):
        def span(lo, hi, k, n):
            w = (hi - lo) / n
            pad = overlap * (hi - lo) / 2  # overlap in full-envelope normalised units
            return (max(lo, lo + k * w - pad), min(hi, lo + (k + 1) * w + pad))
        boxes[f"m{i}_h{j}"] = (span(0.4, 0.8, i, nm), span(H_LO, H_HI, j, nh))
    return boxes


def _write_bank(tmp_path, boxes, **kw):
    entries = []
    for k, (name, (m, h)) in enumerate(boxes.items()):
        p = tmp_path / f"{name}.yaml"
        write_lft(p, _controller(m, h, seed=k, **kw), kind="controller", name=name)
        entries.append((name, p))
    return write_bank(tmp_path / "bank.yaml", entries, description="test bank",
                      meta={"overlap": 0.1})


@pytest.fixture(scope="module")
def bank_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("bank2x2")
    _write_bank(d, _grid_boxes(2, 2, 0.1))
    return d


@pytest.fixture(scope="module")
def bank2x2(bank_dir):
    return read_bank(bank_dir / "bank.yaml")


def test_round_trip_boxes_and_envelope(bank_dir, bank2x2):
    tmp_path = bank_dir
    b = bank2x2
    assert [p.name for p in b.patches] == ["m0_h0", "m0_h1", "m1_h0", "m1_h1"]
    assert b.names == ("mach", "altitude")
    env = b.envelope
    assert env["mach"] == pytest.approx((0.4, 0.8), abs=1e-12)
    assert env["altitude"] == pytest.approx((H_LO, H_HI), abs=1e-9)
    # patch m0_h0: M 0.4..0.62 (overlap 0.1 normalised = 0.02 Mach beyond M 0.6)
    assert b.patches[0].box["mach"] == pytest.approx((0.4, 0.62), abs=1e-12)
    assert b.patches[2].box["mach"] == pytest.approx((0.58, 0.8), abs=1e-12)
    assert b.meta == {"overlap": 0.1} and b.description == "test bank"
    assert is_bank_file(tmp_path / "bank.yaml")
    assert not is_bank_file(tmp_path / "m0_h0.yaml")
    assert not is_bank_file(tmp_path / "missing.yaml")
    text = yaml.safe_load((tmp_path / "bank.yaml").read_text())
    assert text["format"] == FORMAT and text["units"] == {"mach": "1", "altitude": "m"}
    assert text["patches"][0]["controller"] == "m0_h0.yaml"  # relative to the bank file
    # the controller is the one written
    K = b.patches[0].lft
    assert K.nstates == 1 and [s.name for s in K.inputs] == ["r", "q"]


def test_select_inside_single_patch(bank2x2):
    b = bank2x2
    assert b.select({"mach": 0.45, "altitude": 6000 * FT}) == b.index("m0_h0")
    assert b.select({"mach": 0.75, "altitude": 24000 * FT}) == b.index("m1_h1")
    assert b.select({"mach": 0.45, "altitude": 24000 * FT, "extra": 1.0}) == b.index("m0_h1")
    # the active patch is irrelevant when it does not contain the point
    assert b.select({"mach": 0.75, "altitude": 6000 * FT}, active=0) == b.index("m1_h0")


def test_select_hysteresis_in_overlap(bank2x2):
    b = bank2x2
    i0, i1 = b.index("m0_h0"), b.index("m1_h0")
    h = 6000 * FT
    # in the overlap M 0.58..0.62 both boxes contain the point
    for m in (0.58, 0.6, 0.605, 0.62):
        assert b.contains(i0, {"mach": m, "altitude": h})
        assert b.contains(i1, {"mach": m, "altitude": h})
        assert b.select({"mach": m, "altitude": h}, active=i0) == i0
        assert b.select({"mach": m, "altitude": h}, active=i1) == i1
    # without an active patch: the nearer centre (normalised) wins
    assert b.select({"mach": 0.595, "altitude": h}) == i0
    assert b.select({"mach": 0.605, "altitude": h}) == i1
    # a sweep up and down switches at the far edges of the overlap, not in the middle
    ms = np.concatenate([np.linspace(0.45, 0.75, 301), np.linspace(0.75, 0.45, 301)])
    active, switches = None, []
    for m in ms:
        new = b.select({"mach": float(m), "altitude": h}, active)
        if active is not None and new != active:
            switches.append((float(m), active, new))
        active = new
    assert len(switches) == 2
    (m_up, a, c), (m_down, d, e) = switches
    assert (a, c, d, e) == (i0, i1, i1, i0)
    assert 0.62 < m_up <= 0.622 and 0.578 <= m_down < 0.58


def test_select_ties_go_to_lowest_index(bank2x2):
    b = bank2x2
    # midway between the centres in Mach and altitude: all four patches at the same distance
    for h_ft in (5000.0, 10000.0, 15000.0):
        assert b.select({"mach": 0.6, "altitude": h_ft * FT}) in (0, 1)
    assert b.select({"mach": 0.6, "altitude": 15000 * FT}) == 0
    assert b.select({"mach": 0.6, "altitude": 25000 * FT}) == b.index("m0_h1")
    assert b.select({"mach": 0.8, "altitude": 15000 * FT}) == b.index("m1_h0")


def test_select_outside_nearest_box(bank2x2):
    b = bank2x2
    assert b.select({"mach": 0.3, "altitude": 2000 * FT}) == b.index("m0_h0")
    assert b.select({"mach": 0.9, "altitude": 30000 * FT}, active=0) == b.index("m1_h1")
    # beyond the Mach range at h inside m*_h1 only
    assert b.select({"mach": 0.95, "altitude": 20000 * FT}) == b.index("m1_h1")
    p = b.patches[b.index("m1_h1")]
    assert p.clamp({"mach": 0.95, "altitude": 30000 * FT}) == {"mach": 0.8,
                                                               "altitude": pytest.approx(H_HI)}


@settings(max_examples=200, deadline=None)
@given(m=st.floats(0.3, 0.9), h=st.floats(0.0, 10000.0), active=st.sampled_from([None, 0, 1, 2, 3]))
def test_select_properties(bank2x2, m, h, active):
    b = bank2x2
    pt = {"mach": m, "altitude": h}
    i = b.select(pt, active)
    inside = [k for k in range(4) if b.contains(k, pt)]
    if active is not None and active in inside:
        assert i == active
    elif inside:
        # brute force: containing patch with the nearest normalised centre
        d = {k: np.linalg.norm(list(b.patches[k].normalised(pt).values())) for k in inside}
        assert i in inside and d[i] == pytest.approx(min(d.values()))
    else:
        def dist(k):
            u = np.array(list(b.patches[k].normalised(pt).values()))
            return np.linalg.norm(np.maximum(np.abs(u) - 1, 0))
        assert dist(i) == pytest.approx(min(dist(k) for k in range(4)))


def test_select_bad_arguments(bank2x2):
    with pytest.raises(KeyError, match="altitude"):
        bank2x2.select({"mach": 0.5})
    with pytest.raises(ValueError, match="finite"):
        bank2x2.select({"mach": float("nan"), "altitude": 3000.0})
    with pytest.raises(ValueError, match="active"):
        bank2x2.select({"mach": 0.5, "altitude": 3000.0}, active=7)


def test_coverage_check_exact():
    a = {"x": (0.0, 1.0), "y": (0.0, 1.0)}
    b = {"x": (1.0, 2.0), "y": (0.0, 1.0)}   # touching: closed boxes cover
    assert check_coverage([a, b]) is None
    c = {"x": (0.0, 2.0), "y": (1.0, 2.0)}
    assert check_coverage([a, b, c]) is None
    # L-shape: the corner cell x in (1, 2), y in (1, 2) is missing
    gap = check_coverage([a, b, {"x": (0.0, 1.0), "y": (1.0, 2.0)}])
    assert gap is not None and 1 < gap["x"] < 2 and 1 < gap["y"] < 2
    # thin slit between boxes
    gap = check_coverage([{"x": (0.0, 0.999), "y": (0.0, 1.0)}, {"x": (1.0, 2.0), "y": (0.0, 1.0)}])
    assert gap is not None and 0.999 < gap["x"] < 1.0


def test_single_patch_and_memory_bank(tmp_path):
    p = tmp_path / "k.yaml"
    write_lft(p, _controller((0.4, 0.8), (H_LO, H_HI)), kind="controller", name="k")
    b = read_bank(write_bank(tmp_path / "sub" / "bank.yaml", [("all", p)]))
    assert len(b.patches) == 1 and b.select({"mach": 2.0, "altitude": 0.0}) == 0
    # a controller outside the bank directory is stored with an absolute path
    assert yaml.safe_load((tmp_path / "sub" / "bank.yaml").read_text())["patches"][0][
        "controller"] == str(p.resolve())
    assert isinstance(b, ControllerBank)


# ------------------------------------------------------------------ malformed files
def _bank_dict(tmp_path):
    _write_bank(tmp_path, _grid_boxes(2, 1, 0.1))
    return yaml.safe_load((tmp_path / "bank.yaml").read_text())


def _dump(tmp_path, data, name="bad.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def test_missing_patch_file(tmp_path):
    d = _bank_dict(tmp_path)
    d["patches"][1]["controller"] = "nowhere.yaml"
    with pytest.raises(ModelFileError, match=r"patch 'm1_h0'.*patches\[1\]\.controller.*"
                                             r"nowhere\.yaml.*cannot read"):
        read_bank(_dump(tmp_path, d))


def test_wrong_format_and_structure(tmp_path):
    d = _bank_dict(tmp_path)
    with pytest.raises(ModelFileError, match=r"'format'.*'lpv-bank/2'"):
        read_bank(_dump(tmp_path, {**d, "format": "lpv-bank/2"}))
    with pytest.raises(ModelFileError, match=r"'format'.*None"):
        read_bank(_dump(tmp_path, {k: v for k, v in d.items() if k != "format"}))
    with pytest.raises(ModelFileError, match=r"'patches'.*non-empty list"):
        read_bank(_dump(tmp_path, {**d, "patches": []}))
    with pytest.raises(ModelFileError, match=r"patches\[0\]\.name.*duplicate|patches\[1\]\.name.*"
                                             r"duplicate"):
        read_bank(_dump(tmp_path, {**d, "patches": [d["patches"][0], d["patches"][0]]}))
    with pytest.raises(ModelFileError, match=r"patches\[0\].*mapping"):
        read_bank(_dump(tmp_path, {**d, "patches": ["m0_h0.yaml"]}))
    with pytest.raises(ModelFileError, match=r"top level"):
        read_bank(_dump(tmp_path, ["format", FORMAT]))
    (tmp_path / "junk.yaml").write_text("format: [unclosed\n")
    with pytest.raises(ModelFileError, match="not valid YAML"):
        read_bank(tmp_path / "junk.yaml")
    # a controller file given as a bank
    with pytest.raises(ModelFileError, match=r"'format'.*lpv-lft/1"):
        read_bank(tmp_path / "m0_h0.yaml")
    # a model file given as a patch controller
    write_lft(tmp_path / "model.yaml", _controller((0.4, 0.8), (H_LO, H_HI)), kind="model")
    d2 = {**d, "patches": [d["patches"][0], {"name": "m", "controller": "model.yaml"}]}
    with pytest.raises(ModelFileError, match=r"patch 'm'.*'kind'.*'model'"):
        read_bank(_dump(tmp_path, d2))
    with pytest.raises(ModelFileError, match=r"altitude\.units.*'m' differs from the bank's units\.altitude = 'ft'"):
        read_bank(_dump(tmp_path, {**d, "units": {"mach": "1", "altitude": "ft"}}))


def test_mismatched_blocks_and_io(tmp_path):
    d = _bank_dict(tmp_path)
    m, h = (0.59, 0.8), (H_LO, H_HI)
    cases = {
        "io_in.yaml": (dict(inputs=("r", "nz")), r"patch 'x'.*field 'inputs'.*nz.*differs from "
                                                 r"patch 'm0_h0'"),
        "io_out.yaml": (dict(outputs=("elevator_cmd", "flap")), r"patch 'x'.*field 'outputs'"),
        "units.yaml": (dict(alt_units="ft"), r"patch 'x'.*field 'blocks'.*'ft'"),
    }
    for fname, (kw, pat) in cases.items():
        write_lft(tmp_path / fname, _controller(m, h, **kw), kind="controller")
        d2 = {**d, "patches": [d["patches"][0], {"name": "x", "controller": fname}]}
        with pytest.raises(ModelFileError, match=pat):
            read_bank(_dump(tmp_path, d2))
    # other block names
    K = _controller(m, h)
    K2 = LFTSystem(K.A, K.B, K.C, K.D, [Block.scheduling("mach", 0.7, 0.1),
                                        Block.scheduling("qbar", 0.5, 0.2)],
                   K.inputs, K.outputs, K.states)
    write_lft(tmp_path / "names.yaml", K2, kind="controller")
    d2 = {**d, "patches": [d["patches"][0], {"name": "x", "controller": "names.yaml"}]}
    with pytest.raises(ModelFileError, match=r"patch 'x'.*'blocks'.*qbar"):
        read_bank(_dump(tmp_path, d2))


def test_gap_in_coverage(tmp_path):
    boxes = _grid_boxes(2, 2, 0.1)
    # shrink m1_h1 so that the corner M 0.79..0.8, h 24000..25000 ft is uncovered
    (m, h) = boxes["m1_h1"]
    boxes["m1_h1"] = ((m[0], 0.79), h)
    with pytest.raises(ModelFileError, match=r"gap.*point \{'mach': 0\.79.*is in no patch"):
        _write_bank(tmp_path, boxes)
    # and a file written by hand with that gap
    d = _bank_dict(tmp_path / "ok")
    write_lft(tmp_path / "ok" / "shrunk.yaml", _controller((0.65, 0.8), (H_LO, H_HI)),
              kind="controller")
    d["patches"][1]["controller"] = "shrunk.yaml"
    with pytest.raises(ModelFileError, match=r"gap.*point \{'mach': 0\.63"):
        read_bank(_dump(tmp_path / "ok", d))
