"""Sub-envelope re-normalisation of an LPV model (dkd_io.box_envelope, --envelope-box)."""

import numpy as np
import pytest

from lpv_design.errors import LPVError
from lpv_design.lft import Block, LFTSystem
from lpv_design.synthesis.dkd_io import (apply_envelope, box_envelope, parse_envelope_box,
                                         shrink_envelope)

FT = 0.3048


def _same(a, b, tol=1e-10):
    for x, y in ((a.A, b.A), (a.B, b.B), (a.C, b.C), (a.D, b.D)):
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape
        assert np.abs(x - y).max() <= tol * max(1.0, np.abs(x).max())


def test_paper_model_box_same_frozen_models():
    from lpv_design.problems.f16_pitch import paper_lpv_model

    m = paper_lpv_model()
    box = {"mach": (0.4, 0.62), "altitude": (14000 * FT, 25000 * FT)}
    s = box_envelope(m, box)
    assert s.block("mach").center == pytest.approx(0.51)
    assert s.block("mach").half_range == pytest.approx(0.11)
    assert s.block("altitude").physical(-1.0) == pytest.approx(14000 * FT)
    assert s.block("altitude").physical(1.0) == pytest.approx(25000 * FT)
    rng = np.random.default_rng(1)
    for _ in range(20):
        p = {"mach": rng.uniform(*box["mach"]), "altitude": rng.uniform(*box["altitude"])}
        _same(m.evaluate(p), s.evaluate(p))
    # the normalised edges of the new model are the box corners
    a = s.evaluate({"mach": 1.0, "altitude": -1.0}, normalised=True)
    _same(m.evaluate({"mach": 0.62, "altitude": 14000 * FT}), a)


def _random_lft(seed):
    """3 states; blocks: mach (2x), real uncertainty (1), altitude (1), full complex 2x1."""
    rng = np.random.default_rng(seed)
    blocks = [Block.scheduling("mach", 0.6, 0.2, size=2),
              Block.uncertainty("d", "real_scalar", 1),
              Block.scheduling("altitude", 4572.0, 3048.0, "m"),
              Block.uncertainty("f", "complex_full", shape=(2, 1))]
    nbi = 2 + 1 + 1 + 2
    nbo = 2 + 1 + 1 + 1
    n, nu, ny = 3, 2, 2
    A = rng.standard_normal((n, n)) - 3 * np.eye(n)
    B = rng.standard_normal((n, nbi + nu))
    C = rng.standard_normal((nbo + ny, n))
    D = 0.3 * rng.standard_normal((nbo + ny, nbi + nu))
    return LFTSystem(A, B, C, D, blocks)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_lft_with_uncertainty_blocks(seed):
    m = _random_lft(seed)
    box = {"mach": (0.45, 0.7), "altitude": (2000.0, 6000.0)}
    s = box_envelope(m, box)
    assert [b.name for b in s.blocks] == [b.name for b in m.blocks]
    rng = np.random.default_rng(10 + seed)
    for _ in range(10):
        vals = {"mach": rng.uniform(*box["mach"]), "altitude": rng.uniform(*box["altitude"]),
                "d": rng.uniform(-1, 1), "f": 0.5 * rng.standard_normal((2, 1))}
        a, b = m.close(vals), s.close(vals)
        _same(a, b)
        # closing only the scheduling blocks leaves the same uncertain LFT
        sv = {"mach": vals["mach"], "altitude": vals["altitude"]}
        _same(m.close(sv), s.close(sv))
    # only one block named: the other keeps its normalisation
    s1 = box_envelope(m, {"altitude": (2000.0, 6000.0)})
    assert s1.block("mach") == m.block("mach")
    p = {"mach": 0.73, "altitude": 5000.0}
    _same(m.evaluate(p), s1.evaluate(p))


def test_fraction_is_the_centred_box():
    from lpv_design.problems.f16_pitch import paper_lpv_model

    m = paper_lpv_model()
    a = shrink_envelope(m, 0.5)
    b = box_envelope(m, {"mach": (0.5, 0.7), "altitude": (10000 * FT, 20000 * FT)})
    for x, y in zip(a.blocks, b.blocks):
        assert x.center == pytest.approx(y.center) and x.half_range == pytest.approx(y.half_range)
    _same(a, b, 1e-9)  # same matrices (the centre shift is zero)
    assert shrink_envelope(m, 1.0) is m
    assert apply_envelope(m, 1.0, None) == (m, None)


def test_box_errors():
    from lpv_design.problems.f16_pitch import paper_lpv_model

    m = paper_lpv_model()
    with pytest.raises(LPVError, match=r"mach=0\.3:0\.6.*outside the model's range 0\.4:0\.8"):
        box_envelope(m, {"mach": (0.3, 0.6)})
    with pytest.raises(LPVError, match=r"'qbar' is not a scheduling block"):
        box_envelope(m, {"qbar": (0.3, 0.6)})
    with pytest.raises(LPVError, match="LO < HI"):
        box_envelope(m, {"mach": (0.6, 0.5)})
    with pytest.raises(LPVError, match="mutually exclusive"):
        apply_envelope(m, 0.5, "mach=0.5:0.6")
    assert parse_envelope_box("mach=0.4:0.62, altitude=1524:4000") == {
        "mach": (0.4, 0.62), "altitude": (1524.0, 4000.0)}
    for bad, pat in (("mach=0.4", "NAME=LO:HI"), ("mach:0.4:0.5", "NAME=LO:HI"),
                     ("mach=a:0.5", "numbers"), ("mach=0.5:0.4", "LO < HI"),
                     ("mach=0.4:0.5,mach=0.5:0.6", "twice"), ("mach=0.4:inf", "finite")):
        with pytest.raises(LPVError, match=pat):
            parse_envelope_box(bad)


def test_cli_box_and_fraction_exclusive(capsys):
    from lpv_design.cli import main

    with pytest.raises(SystemExit) as e:
        main(["dkd", "--problem", "f16-paper", "--out", "/tmp/x.yaml", "--envelope-fraction",
              "0.5", "--envelope-box", "mach=0.4:0.6"])
    assert e.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["analyze", "--controller", "/tmp/none.yaml", "--envelope-fraction", "0.5",
              "--envelope-box", "mach=0.4:0.6"])
    assert e.value.code == 2
