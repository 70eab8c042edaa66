"""lpv-lft/1 file format: exact round trip and one test per kind of malformed file."""

import numpy as np
import pytest
import yaml

from lpv_design.errors import ModelFileError
from lpv_design.io import read_lft, write_lft
from lpv_design.lft import Block, LFTSystem, Signal
from lpv_design.problems.f16_pitch import paper_lpv_model


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("io") / "f16.yaml"
    write_lft(path, paper_lpv_model(), name="f16_paper", meta={"gamma": 0.97})
    return path


def test_round_trip_is_bit_exact(model_file):
    lft = paper_lpv_model()
    back = read_lft(model_file)
    assert back.kind == "model" and back.name == "f16_paper" and back.meta["gamma"] == 0.97
    for name in "ABCD":
        assert np.array_equal(getattr(back.lft, name), getattr(lft, name))
    assert [(b.name, b.size, b.center, b.half_range, b.units) for b in back.lft.blocks] == \
        [(b.name, b.size, b.center, b.half_range, b.units) for b in lft.blocks]


def test_generalized_plant_partition_round_trip(tmp_path):
    lft = LFTSystem(np.zeros((1, 1)), np.ones((1, 2)), np.ones((2, 1)), np.zeros((2, 2)), (),
                    ["d", "u"], ["e", "y"], ["x"])
    part = {"exogenous_inputs": ["d"], "control_inputs": ["u"],
            "performance_outputs": ["e"], "measured_outputs": ["y"]}
    write_lft(tmp_path / "p.yaml", lft, kind="generalized_plant", partition=part)
    assert read_lft(tmp_path / "p.yaml").partition == part


def _mutated(model_file, tmp_path, mutate):
    data = yaml.safe_load(model_file.read_text())
    mutate(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _set(key, value):
    def f(d):
        d[key] = value
    return f


def _block(key, value):
    def f(d):
        d["blocks"][0][key] = value
    return f


def _nan_entry(d):
    d["A"][0][1] = float("nan")


def _huge(d):
    d["A"] = [[0.0] for _ in range(3000)]  # 3000 rows announce a 3000-state system


CASES = [
    ("missing field", lambda d: d.pop("B"), r"field 'B': missing"),
    ("wrong shape", lambda d: d["C"].pop(), r"field 'C': expected \d+ rows"),
    ("row length", lambda d: d["D"][0].append(1.0), r"field 'D\[0\]'"),
    ("NaN", _nan_entry, r"field 'A\[0\]\[1\]': must be finite"),
    ("unknown block kind", _block("kind", "fuzzy"), r"blocks\[0\]\.kind.*unknown block kind"),
    ("zero half range", _block("half_range", 0.0), r"blocks\[0\]\.half_range.*> 0"),
    ("wrong version", _set("format", "lpv-lft/9"), r"field 'format': unsupported version"),
    ("huge dimensions", _huge, r"field 'A': dimension 3000 exceeds"),
    ("bad kind", _set("kind", "spaceship"), r"field 'kind'"),
    ("string number", lambda d: d["A"][0].__setitem__(0, "one"), r"A\[0\]\[0\]"),
    ("bad time", _set("time", "sometimes"), r"field 'time'"),
    ("duplicate input", lambda d: d["outputs"].append(dict(d["outputs"][0])), r"'outputs'"),
]


@pytest.mark.parametrize("label,mutate,pattern", CASES, ids=[c[0] for c in CASES])
def test_malformed_file_names_the_field(model_file, tmp_path, label, mutate, pattern):
    path = _mutated(model_file, tmp_path, mutate)
    with pytest.raises(ModelFileError, match=pattern) as info:
        read_lft(path)
    assert str(path) in str(info.value)


def test_not_yaml(tmp_path):
    path = tmp_path / "x.yaml"
    path.write_text("A: [[1, 2]\n  - : :")
    with pytest.raises(ModelFileError, match="not valid YAML"):
        read_lft(path)


def test_top_level_not_mapping(tmp_path):
    path = tmp_path / "x.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ModelFileError, match="top level"):
        read_lft(path)


def test_missing_file(tmp_path):
    with pytest.raises(ModelFileError, match="cannot read"):
        read_lft(tmp_path / "nope.yaml")


def test_partition_must_name_existing_signals(tmp_path):
    lft = LFTSystem(np.zeros((1, 1)), np.ones((1, 2)), np.ones((2, 1)), np.zeros((2, 2)), (),
                    ["d", "u"], ["e", "y"])
    part = {"exogenous_inputs": ["d"], "control_inputs": ["u"],
            "performance_outputs": ["e"], "measured_outputs": ["y"]}
    path = write_lft(tmp_path / "p.yaml", lft, kind="generalized_plant", partition=part)
    data = yaml.safe_load(path.read_text())
    data["partition"]["measured_outputs"] = ["nope"]
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ModelFileError, match=r"partition.measured_outputs.*'nope'"):
        read_lft(path)


def test_trim_schedule_shape_checked(model_file, tmp_path):
    def add_trim(d):
        d["trim"] = {"parameters": ["mach"], "grid": [[0.4, 0.6, 0.8]],
                     "values": {"elevator_cmd": [0.01, 0.02]}}
    with pytest.raises(ModelFileError, match=r"trim.values.elevator_cmd.*shape"):
        read_lft(_mutated(model_file, tmp_path, add_trim))


def test_uncertainty_blocks_round_trip(tmp_path):
    blocks = [Block.uncertainty("du", "complex_full", shape=(1, 2)),
              Block.uncertainty("dr", "real_scalar", size=2)]
    D = np.arange(25.0).reshape(5, 5) * 0.01
    lft = LFTSystem(np.zeros((0, 0)), np.zeros((0, 5)), np.zeros((5, 0)), D, blocks)
    back = read_lft(write_lft(tmp_path / "u.yaml", lft)).lft
    assert [(b.kind, b.n_in, b.n_out) for b in back.blocks] == [("complex_full", 1, 2),
                                                                  ("real_scalar", 2, 2)]
    assert np.array_equal(back.D, D)


def test_validation_hypothesis_round_trip_and_errors(tmp_path):
    """Block bounds (number or weight) and the validation section survive a round trip;
    every malformed entry names its field."""
    blocks = [Block.uncertainty("du", "complex_scalar"), Block.uncertainty("dr", "real_scalar")]
    D = np.zeros((3, 3))
    lft = LFTSystem(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((3, 0)), D, blocks,
                    [Signal("u", "rad")], [Signal("q", "rad/s")])
    bounds = {"du": {"num": [0.5, 2.0], "den": [1.0, 20.0]}, "dr": 0.2}
    val = {"noise_std": {"q": 2e-4}, "operating_point": {"mach": 0.6, "altitude": 4572.0},
           "operating_tolerance": {"mach": 0.02, "altitude": 200.0}}
    path = write_lft(tmp_path / "h.yaml", lft, kind="plant", bounds=bounds, validation=val)
    back = read_lft(path)
    assert back.bounds == bounds and back.validation == val
    assert read_lft(write_lft(tmp_path / "n.yaml", lft)).bounds == {}
    bad = [
        (lambda d: d["blocks"][1].__setitem__("bound", -0.1), r"blocks\[1\]\.bound.*>= 0"),
        (lambda d: d["blocks"][0]["bound"].__setitem__("den", [1.0, -20.0]),
         r"blocks\[0\]\.bound\.den.*left half plane"),
        (lambda d: d["blocks"][0]["bound"].__setitem__("num", [1.0, 0.0, 0.0]), "improper"),
        (lambda d: d["blocks"][0].__setitem__("bound", "big"), r"blocks\[0\]\.bound"),
        (lambda d: d["validation"]["noise_std"].__setitem__("alpha", 1e-4),
         r"validation\.noise_std\.alpha.*not a model output"),
        (lambda d: d["validation"]["operating_tolerance"].pop("mach"),
         r"validation\.operating_tolerance.*differ"),
        (lambda d: d["validation"].__setitem__("colour", 1), r"validation.*unknown keys"),
        (lambda d: d["validation"]["noise_std"].__setitem__("q", 0.0), r"noise_std\.q.*> 0"),
    ]
    for mutate, pattern in bad:
        with pytest.raises(ModelFileError, match=pattern):
            read_lft(_mutated(path, tmp_path, mutate))
    with pytest.raises(ValueError, match="not uncertainty blocks"):
        write_lft(tmp_path / "x.yaml", lft, bounds={"mach": 0.1})
