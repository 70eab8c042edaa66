"""Frozen closed-loop handling-quality analysis (closed_loop_hq.py) and `lpv-design analyze`."""

import json

import numpy as np
import pytest

from lpv_design.errors import LPVError
from lpv_design.lft import LFTSystem, Signal
from lpv_design.problems.f16_pitch import FT, paper_coefficients, paper_lpv_model
from lpv_design.synthesis.closed_loop_hq import (GRID_ALT_FT, GRID_MACH, frozen_closed_loop,
                                                 hq_grid, step_response)

ACT = ([20.2], [1.0, 20.2])


def pi_controller(kp=0.4, ki=2.0, sizes=(3, 3)):
    """delta_e = kp (q - r) + ki * integral(q - r), scheduled by zero-gain channels.

    Blocks: the paper model's scheduling blocks with the given sizes (so the closed loop with the
    weighted design plant is well formed).
    """
    from lpv_design.problems.f16_pitch import scheduling_blocks

    blocks = tuple(b.with_size(r) for b, r in zip(scheduling_blocks(), sizes))
    rt = sum(sizes)
    A = np.zeros((1, 1))
    B = np.zeros((1, rt + 2))
    B[0, rt:] = [-1.0, 1.0]
    C = np.zeros((rt + 1, 1))
    C[rt, 0] = ki
    D = np.zeros((rt + 1, rt + 2))
    D[rt, rt:] = [-kp, kp]
    return LFTSystem(A, B, C, D, blocks, [Signal("pitch_rate_cmd", "rad/s"),
                                          Signal("pitch_rate", "rad/s")],
                     [Signal("elevator_cmd", "rad")], ["xi"])


def _by_hand(mach, h_ft, kp, ki):
    """Independent closed loop with python-control from the paper polynomials."""
    import control

    c = paper_coefficients(mach, h_ft)
    za, ma, mq, zd, md = (c[k] for k in ("Z_alpha", "M_alpha", "M_q", "Z_de", "M_de"))
    G = control.ss([[za, 1.0], [ma, mq]], [[zd], [md]], [[0.0, 1.0]], [[0.0]])
    act = control.tf2ss(*ACT)
    plant = control.series(act, G)                      # u -> q
    # u = kp (q - r) + ki/s (q - r) = C(s) (q - r)
    Cs = control.tf([kp, ki], [1.0, 0.0])
    # q = P u, u = C (q - r)  ->  q/r = -P C / (1 - P C)
    L = control.series(Cs, plant)
    return control.minreal(control.feedback(-L, 1, sign=-1), verbose=False)   # r -> q: -L/(1+(-L))


@pytest.mark.parametrize("mach,h_ft", [(0.6, 15000.0), (0.4, 25000.0), (0.8, 5000.0)])
def test_frozen_closed_loop_matches_python_control(mach, h_ft):
    import control

    kp, ki = 0.4, 2.0
    (A, B, C, D), _ = frozen_closed_loop(paper_lpv_model(), ACT, pi_controller(kp, ki), mach,
                                         h_ft * FT)
    ref = _by_hand(mach, h_ft, kp, ki)
    w = np.logspace(-2, 2, 30)
    ours = np.array([(C @ np.linalg.solve(1j * x * np.eye(A.shape[0]) - A, B) + D).item() for x in w])
    theirs = np.array([complex(ref(1j * x)) for x in w])
    assert np.abs(ours - theirs).max() <= 1e-8 * np.abs(theirs).max()
    # same closed-loop poles (our realisation is minimal here: 2 + 1 + 1 states)
    assert A.shape[0] == len(control.poles(ref)) == 4
    assert np.allclose(np.sort_complex(np.linalg.eigvals(A)), np.sort_complex(control.poles(ref)),
                       rtol=1e-6, atol=1e-8)


def test_step_response_matches_python_control():
    import control

    (A, B, C, D), _ = frozen_closed_loop(paper_lpv_model(), ACT, pi_controller(), 0.6, 4572.0)
    t, y = step_response(A, B, C, D, t_end=4.0, dt=0.01)
    r = control.step_response(control.ss(A, B, C, D), T=t)
    assert np.abs(y - np.squeeze(r.outputs)).max() <= 1e-8 * np.abs(y).max()


def test_controller_io_checked():
    K = pi_controller().rename(inputs=["a", "b"])
    with pytest.raises(LPVError, match="pitch_rate_cmd"):
        frozen_closed_loop(paper_lpv_model(), ACT, K, 0.6, 4572.0)


def test_hq_grid_levels_and_unstable_point_flagged():
    pts = hq_grid(paper_lpv_model(), ACT, pi_controller(), t_end=10.0, dt=0.005)
    assert len(pts) == len(GRID_MACH) * len(GRID_ALT_FT)
    assert {(p.mach, round(p.altitude_m / FT)) for p in pts} == \
        {(m, h) for m in GRID_MACH for h in GRID_ALT_FT}
    for p in pts:
        d = p.as_dict()
        if p.assessment is not None:
            assert d["level"] in (1, 2, 3)
            assert d["t1_s"] == pytest.approx(p.assessment.metrics.t1)
            assert d["delta_t_s"] == pytest.approx(p.assessment.metrics.dt)
            assert (d["level"] == 1) == (p.miss() is None)
            assert (d["level"] == 1) == (min(d["level1_margin"].values()) >= 0)
    # a destabilising gain is reported as unstable, not rated
    bad = hq_grid(paper_lpv_model(), ACT, pi_controller(kp=-5.0, ki=-5.0), machs=(0.6,),
                  alts_ft=(15000.0,))
    assert not bad[0].stable and bad[0].assessment is None and "unstable" in bad[0].error


def test_cli_analyze(tmp_path, capsys):
    from lpv_design.cli import main
    from lpv_design.io import write_lft

    kf = tmp_path / "pi.yaml"
    write_lft(kf, pi_controller(), kind="controller", name="pi")
    rc = main(["analyze", "--controller", str(kf), "--omega-points", "20", "--dt", "0.005",
               "--check-grid", "3", "--figures", str(tmp_path), "--json"])
    assert rc in (0, None)
    out = json.loads(capsys.readouterr().out)
    assert len(out["hq"]) == 25
    assert set(out["hq"][0]) >= {"mach", "altitude_m", "t1_s", "dq2_dq1", "delta_t_s", "level"}
    assert isinstance(out["stable_everywhere"], bool)
    assert out["mu_peak"] is None or out["mu_peak"] > 0
    if out["stable_everywhere"]:
        assert np.isfinite(out["mu_peak"])
    assert out["level1_everywhere"] == (len(out["misses"]) == 0)
    # the off-grid check: 3 x 3 over the same box (corners shared with the grid), own counts
    chk = out["check_grid"]
    assert chk["points_per_axis"] == 3 and len(chk["hq"]) == 9
    grid_pts = {(h["mach"], h["altitude_m"]): h["level"] for h in out["hq"]}
    for h in chk["hq"]:
        key = (h["mach"], h["altitude_m"])
        if key in grid_pts:
            assert h["level"] == grid_pts[key]
    assert {h["mach"] for h in chk["hq"]} == {0.4, 0.6, 0.8}
    assert sum(chk["level_counts"][k] for k in ("1", "2", "3", "none")) == 9
    assert len(chk["misses"]) == 9 - chk["level_counts"]["1"]
    assert out["files"]["figures"] == [str(tmp_path / "step_grid.png")]
    assert (tmp_path / "step_grid.png").stat().st_size > 1000


def test_cli_analyze_mu_is_the_grid_mu(tmp_path, capsys):
    """analyze rates one task per point; its μ peak and where it is are :func:`mu_on_grid`'s on
    all points at once (independent call), and the progress bar is on stderr only."""
    from lpv_design.cli import main
    from lpv_design.commands.result_schema import condition
    from lpv_design.io import write_lft
    from lpv_design.problems.design_sources import sources_from_problem
    from lpv_design.problems.problem_file import analysis_points
    from lpv_design.synthesis.dkd import default_omegas, mu_on_grid

    kf = tmp_path / "pi.yaml"
    write_lft(kf, pi_controller(), kind="controller", name="pi")
    rc = main(["analyze", "--controller", str(kf), "--omega-points", "12", "--t-end", "3",
               "--check-grid", "0", "--rate-bounds", "mach=0.1,altitude=250", "--no-certify",
               "--json"])
    assert rc in (0, None)
    out, err = capsys.readouterr()
    out = json.loads(out)
    assert out["certified_rate_bounded"] is None          # --no-certify wins over the bounds
    assert "analyze" in err and "25/25" in err
    src = sources_from_problem("f16-paper")
    plant = src.plant()
    blk = {b.name: b for b in plant.scheduling_blocks}
    pts = analysis_points(src.problem, src.model)
    theta = np.array([[blk[n].normalize(p[n]) for n in blk] for p in pts])
    g = mu_on_grid(plant, pi_controller(), default_omegas(12), points=theta)
    assert out["mu_peak"] == g.peak_upper
    assert out["mu_peak_at"] == pytest.approx(condition({n: blk[n].physical(v)
                                                         for n, v in zip(blk, g.points[g.worst])},
                                                        blk), rel=1e-12)


def test_analyze_refuses_a_bad_worker_count(capsys):
    from lpv_design.cli import main

    assert main(["analyze", "--controller", "k.yaml", "--workers", "0"]) == 2
    assert "--workers=0 must be >= 1" in capsys.readouterr().err


def test_analyze_refuses_a_negative_refinement_count(capsys):
    from lpv_design.cli import main

    assert main(["analyze", "--controller", "k.yaml", "--certify-refine", "-1"]) == 2
    assert "--certify-refine=-1 must be >= 0" in capsys.readouterr().err
