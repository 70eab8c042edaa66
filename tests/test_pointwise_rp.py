"""Pointwise constant-D robust-performance designs against independent computations."""

import control as ct
import numpy as np
import pytest

from lpv_design.errors import SynthesisError
from lpv_design.lft import Block, LFTSystem
from lpv_design.problems.design_sources import sources_from_problem
from lpv_design.synthesis.plant import GeneralizedPlant
from lpv_design.synthesis.pointwise_rp import (best_pointwise_design, controller_system,
                                               frozen_scaled_plant)
from lpv_design.synthesis.riccati import riccati_gamma_opt

POINT = {"mach": 0.6, "altitude": 4572.0}


@pytest.fixture(scope="module")
def design():
    plant = sources_from_problem("f16-envelope").plant()
    return plant, best_pointwise_design(plant, POINT, log10_d=[0.5, 1.5])


def _scaled_parts(plant, d):
    A, B, C, D, _, _ = frozen_scaled_plant(plant, POINT, d)
    nu, ny = len(plant.control_inputs), len(plant.measured_outputs)
    nw, nz = B.shape[1] - nu, C.shape[0] - ny
    return A, B[:, :nw], B[:, nw:], C[:nz], C[nz:], D[:nz, :nw], D[:nz, nw:], D[nz:, :nw], \
        D[nz:, nw:]


def test_gamma_is_the_riccati_optimum_of_the_scaled_plant(design):
    plant, r = design
    A, B1, B2, C1, C2, D11, D12, D21, _ = _scaled_parts(plant, r.d)
    g_opt = riccati_gamma_opt(A, B1, B2, C1, C2, D11, D12, D21, rtol=1e-7)
    assert r.gamma >= g_opt * (1 - 1e-6)
    assert r.gamma <= g_opt * 1.01


def test_achieved_norm_of_the_returned_controller_by_python_control(design):
    plant, r = design
    A, B1, B2, C1, C2, D11, D12, D21, D22 = _scaled_parts(plant, r.d)
    P = ct.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
              np.block([[D11, D12], [D21, D22]]))
    K = ct.ss(*r.controller)
    cl = P.lft(K, nu=B2.shape[1], ny=C2.shape[0])
    assert np.linalg.eigvals(cl.A).real.max() < 0
    # python-control's norm (slycot ab13dd) agrees to 1e-3 here; a dense frequency grid of the
    # loop python-control built is the tighter independent check (its peak is near DC)
    assert abs(ct.norm(cl, p="inf") - r.gamma) <= 1e-3 * r.gamma
    w = np.r_[0.0, np.logspace(-5, 4, 3000)]
    F = cl(1j * w)
    peak = max(np.linalg.norm(F[:, :, k], 2) for k in range(w.size))
    assert r.gamma * (1 - 1e-4) <= peak <= r.gamma * (1 + 1e-7)


def test_best_scaling_is_no_worse_than_the_grid(design):
    plant, r = design
    for x in (0.5, 1.5):
        A, B1, B2, C1, C2, D11, D12, D21, _ = _scaled_parts(plant, 10.0 ** x)
        assert r.gamma <= riccati_gamma_opt(A, B1, B2, C1, C2, D11, D12, D21) * 1.01


def test_controller_system_carries_the_plant_signal_names(design):
    plant, r = design
    k = controller_system(r, plant)
    assert [s.name for s in k.inputs] == list(plant.measured_outputs)
    assert [s.name for s in k.outputs] == list(plant.control_inputs)
    assert k.nstates == r.controller[0].shape[0]


def test_two_uncertainty_blocks_are_refused_by_name():
    blocks = [Block.uncertainty("a", "complex_scalar", 1), Block.uncertainty("b", "complex_scalar", 1)]
    sys_ = LFTSystem(-np.eye(1), np.ones((1, 4)), np.ones((4, 1)), np.zeros((4, 4)), blocks,
                     ["w", "u"], ["z", "y"])
    plant = GeneralizedPlant(sys_, ["w"], ["u"], ["z"], ["y"])
    with pytest.raises(SynthesisError, match=r"one uncertainty block.*\['a', 'b'\]"):
        best_pointwise_design(plant, {})


def test_screen_command_rates_each_grid_point(tmp_path, capsys):
    """`lpv-design screen` on a one-point problem: its JSON conforms and repeats the library."""
    import json
    from pathlib import Path

    from lpv_design.cli import main
    from lpv_design.commands.result_schema import check_result

    root = Path(__file__).resolve().parents[1]
    text = (root / "params/problems/f16-envelope.yaml").read_text()
    text = text.replace("../f16_weights_envelope.yaml",
                        str(root / "params/f16_weights_envelope.yaml"))
    text = text.replace("[0.4, 0.5, 0.6, 0.7, 0.8]", "[0.6]").replace(
        "[1524.0, 3048.0, 4572.0, 6096.0, 7620.0]", "[4572.0]")
    (tmp_path / "p.yaml").write_text(text.replace("name: f16-envelope", "name: one-point"))
    assert main(["screen", "--problem", str(tmp_path / "p.yaml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert check_result("screen", out, ("mach", "altitude_m")) == []
    (p,) = out["points"]
    assert (p["mach"], p["altitude_m"]) == (0.6, 4572.0)
    plant = sources_from_problem("f16-envelope").plant()
    A, B1, B2, C1, C2, D11, D12, D21, _ = _scaled_parts(plant, p["d"])
    g_opt = riccati_gamma_opt(A, B1, B2, C1, C2, D11, D12, D21)
    assert g_opt * (1 - 1e-6) <= p["gamma"] <= g_opt * 1.01
    assert out["gamma_max"] == out["gamma_min"] == p["gamma"]
    assert out["level_counts"][str(p["level"])] == 1
