"""plant_node flying any LPV model file (``model: lpv_file``), offline and over real DDS.

The reference is the built-in ``f16_paper_lpv`` plant: the same paper LPV model written
to a file (with the F-16 trim table as the file's ``trim`` schedule), also with its
blocks renamed to ``M`` / ``h`` in feet, must fly exactly like it; the renamed model with
the renamed PI controller closes a loop that tracks a pitch-rate step.
"""

import math
import subprocess
import sys

import numpy as np
import pytest

from _ros_fixtures import rename_blocks, write_pi_controller
from lpv_design.errors import ModelFileError
from lpv_design.handling import handling_qualities
from lpv_design.io import write_lft
from lpv_design.lft import Block, LFTSystem
from lpv_design.problems.f16_pitch import paper_lpv_model
from sim_nodes.demo_flight import default_domain_id, run_lockstep
from sim_nodes.offline import ensure_trim_schedule
from sim_nodes.plant_sim import PlantConfig, PlantSim, f16_trim_schedule

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
RENAME = {"mach": ("M", "1"), "altitude": ("h", "ft")}
STEP = math.radians(5.0)


def _paper_file(path, trim=True):
    """The paper LPV model as an lpv-lft/1 model file (trim schedule keyed by its input)."""
    sched = None
    if trim:
        sched = f16_trim_schedule()
        sched["values"] = {"elevator": sched["values"]["elevator_cmd"]}
    return write_lft(path, paper_lpv_model(), kind="model", name="f16_paper", trim=sched)


@pytest.fixture(scope="module")
def model_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("lpv_file")
    plain = _paper_file(d / "paper.yaml", trim=False)
    trimmed = _paper_file(d / "paper_trim.yaml")
    renamed = rename_blocks(trimmed, d / "paper_Mh.yaml", RENAME, meta={"scheduling": {
        "M": {"topic": "/flight/mach"}, "h": {"topic": "/flight/altitude"}}})
    return plain, trimmed, renamed


def _fly(cfg, n=400):
    sim = PlantSim(cfg)
    rows = [sim.output().state]
    for k in range(n):
        rows.append(sim.step(sim.trim_elevator + 0.03 * math.sin(0.04 * k)
                             + (0.02 if k > 100 else 0.0)).state)
    return np.array(rows, dtype=float)


def test_lpv_file_equals_the_built_in_f16_paper_lpv(model_files):
    plain, trimmed, renamed = model_files
    ramp = {"mach_rate": 0.05, "climb_rate": 300.0}
    cases = [
        (PlantConfig(model="f16_paper_lpv", mach=0.6, altitude_m=4572.0, lpv_trim="zero",
                     noise_std=1e-3, seed=2),
         PlantConfig(model="lpv_file", model_file=str(plain), noise_std=1e-3, seed=2,
                     scheduling_values={"mach": 0.6, "altitude": 4572.0})),
        (PlantConfig(model="f16_paper_lpv", mach=0.45, altitude_m=2000.0, **ramp),
         PlantConfig(model="lpv_file", model_file=str(trimmed),
                     scheduling_values={"mach": 0.45, "altitude": 2000.0},
                     scheduling_rates={"mach": 0.05, "altitude": 300.0})),
        (PlantConfig(model="f16_paper_lpv", mach=0.45, altitude_m=2000.0, **ramp),
         PlantConfig(model="lpv_file", model_file=str(renamed),
                     scheduling_values={"M": 0.45, "h": 2000.0},          # h in m (SI)
                     scheduling_rates={"M": 0.05, "h": 300.0})),
    ]
    for built_in, from_file in cases:
        a, b = _fly(built_in), _fly(from_file)
        cols = [0, 4, 5, 6, 7, 8, 9]             # t, alpha, theta, q, elevator, cmd, q_meas
        err = float(np.max(np.abs(a[:, cols] - b[:, cols])))
        print(f"{from_file.model_file}: max |state - built-in| {err:.3e}")
        assert err < 1e-12
        assert np.ptp(a[:, 6]) > 0.01            # the plant really moved
        if "M" not in from_file.scheduling_values:
            assert np.max(np.abs(a[:, 1:3] - b[:, 1:3])) < 1e-9     # mach, altitude_m
        else:
            assert np.all(np.isnan(b[:, 1:4]))   # no block named mach/altitude: NaN
    sim = PlantSim(cases[2][1])
    assert sim.output().scheduling == {"M": 0.45, "h": 2000.0}       # published in SI


def _bad_files(tmp_path):
    lft = paper_lpv_model()
    blocks = (lft.blocks[0], Block.scheduling("altitude", 15000.0, 10000.0, "furlong", 3))
    furlong = write_lft(tmp_path / "furlong.yaml", LFTSystem(lft.A, lft.B, lft.C, lft.D,
                                                            blocks, lft.inputs, lft.outputs),
                        kind="model", name="x")
    ctrl = write_pi_controller(tmp_path / "pi.yaml")
    return furlong, ctrl


def test_bad_model_files_and_signals_are_named(model_files, tmp_path):
    plain = str(model_files[0])
    furlong, ctrl = _bad_files(tmp_path)
    cases = [
        (dict(model_file=plain, control_input="de"), ModelFileError,
         r"paper\.yaml: field 'inputs': no input 'de' \(inputs \['elevator'\]\); set the "
         r"plant's control_input"),
        (dict(model_file=plain, measured_output="nz"), ModelFileError,
         r"field 'outputs': no output 'nz' \(outputs \['q', 'alpha'\]\)"),
        (dict(model_file=str(furlong)), ModelFileError,
         r"furlong\.yaml: field 'blocks\[1\]\.units': scheduling block 'altitude' has unknown "
         r"units 'furlong'"),
        (dict(model_file=str(ctrl)), ModelFileError, r"field 'kind'.*'controller'"),
        (dict(model_file=str(tmp_path / "missing.yaml")), ModelFileError, "missing.yaml"),
        (dict(model_file=plain, scheduling_values={"M": 0.5}), ValueError,
         r"parameter scheduling_values: \['M'\] are not scheduling blocks"),
        (dict(model_file=plain, uncertainty_values={"d": 0.5}), ValueError,
         r"parameter uncertainty_values: \['d'\] are not uncertainty blocks"),
    ]
    for kw, exc, match in cases:
        with pytest.raises(exc, match=match):
            PlantSim(PlantConfig(model="lpv_file", **kw))
    with pytest.raises(ValueError, match="needs model_file"):
        PlantConfig(model="lpv_file")
    with pytest.raises(ValueError, match="scheduling_values is for model 'lpv_file' only"):
        PlantConfig(model="f16", scheduling_values={"mach": 0.5})


def test_uncertainty_blocks_are_nominal_unless_given(tmp_path):
    """A model with a real uncertainty block: 0 by default, a given value changes the
    model exactly as closing the block at that value does."""
    base = paper_lpv_model()
    # q-row gain uncertainty: q_out = q (1 + 0.2 delta); the block reads q, adds to output q
    nb_in, nb_out = base.n_block_in, base.n_block_out
    n, m, p = base.nstates, base.ninputs, base.noutputs
    A = base.A
    B = np.hstack([base.B[:, :nb_in], np.zeros((n, 1)), base.B[:, nb_in:]])
    C = np.vstack([base.C[:nb_out], base.C[nb_out:][[0]], base.C[nb_out:]])
    D = np.zeros((nb_out + 1 + p, nb_in + 1 + m))
    D[:nb_out, :nb_in] = base.D[:nb_out, :nb_in]
    D[:nb_out, nb_in + 1:] = base.D[:nb_out, nb_in:]
    D[nb_out + 1:, :nb_in] = base.D[nb_out:, :nb_in]
    D[nb_out + 1, nb_in] = 0.2                              # w_d -> q output
    blocks = (*base.blocks, Block.uncertainty("dq", "real_scalar"))
    # reorder: block channels of 'dq' come after the scheduling channels (already so)
    unc = LFTSystem(A, B, C, D, blocks, base.inputs, base.outputs, base.states)
    path = write_lft(tmp_path / "unc.yaml", unc, kind="model", name="unc")
    sched = {"mach": 0.6, "altitude": 4572.0}
    nominal = _fly(PlantConfig(model="lpv_file", model_file=str(path),
                               scheduling_values=sched), 50)
    ref = _fly(PlantConfig(model="lpv_file", model_file=str(_paper_file(
        tmp_path / "p.yaml", trim=False)), scheduling_values=sched), 50)
    assert np.max(np.abs(nominal[:, 6] - ref[:, 6])) < 1e-14
    perturbed = _fly(PlantConfig(model="lpv_file", model_file=str(path),
                                 scheduling_values=sched, uncertainty_values={"dq": 1.0}), 50)
    assert np.max(np.abs(perturbed[:, 6] - 1.2 * ref[:, 6])) < 1e-12
    with pytest.raises(ValueError, match=r"uncertainty_values: dq=1\.5 must be in \[-1, 1\]"):
        PlantSim(PlantConfig(model="lpv_file", model_file=str(path),
                             uncertainty_values={"dq": 1.5}))


@pytest.mark.ros
@pytest.mark.realtime
def test_plant_node_refuses_a_bad_model_file_with_one_error_line(model_files, tmp_path):
    env = {"ROS_DOMAIN_ID": str(default_domain_id(46)), "HOME": str(tmp_path),
           "PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)}
    plain = str(model_files[0])
    for args, needle in ((["model_file:=" + plain, "control_input:=de"],
                          "field 'inputs': no input 'de'"),
                         (["model_file:=" + plain, "scheduling_values:=[M=0.5]"],
                          "parameter scheduling_values: ['M']")):
        cmd = [sys.executable, "-m", "sim_nodes.plant_node", "--ros-args", "-p",
               "model:=lpv_file"]
        for a in args:
            cmd += ["-p", a]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=60, env=env)
        assert p.returncode == 2, p.stderr[-2000:]
        assert "Traceback" not in p.stderr and needle in p.stderr, p.stderr
        assert "[ERROR]" in p.stderr and "plant not started" in p.stderr, p.stderr


@pytest.mark.ros
@pytest.mark.realtime
def test_renamed_model_and_controller_close_the_loop_over_dds(model_files, tmp_path):
    """Renamed (M, h [ft]) model file + renamed controller vs built-in plant + original
    controller, lockstep over DDS: equal; the loop is stable and tracks a pitch-rate step."""
    _, _, model = model_files
    ctrl, _ = ensure_trim_schedule(write_pi_controller(tmp_path / "pi.yaml", kp=2.0, ki=8.0),
                                   tmp_path)
    ctrl_r = rename_blocks(ctrl, tmp_path / "pi_Mh.yaml", RENAME)
    n, start = 400, 0.5
    kw = dict(mach=0.45, altitude_m=2000.0, profile="step", amplitude=STEP, start_s=start,
              width_s=10.0)
    ref, _ = run_lockstep(ctrl, n, model="f16_paper_lpv",
                          plant_extra={"mach_rate": 0.02, "climb_rate": 100.0}, **kw)
    arr, _ = run_lockstep(ctrl_r, n, model="lpv_file", plant_extra={
        "model_file": str(model), "scheduling_values": ["M=0.45", "h=2000.0"],
        "scheduling_rates": ["M=0.02", "h=100.0"]},
        scheduler_extra={"scheduling_topics": ["M=/flight/mach", "h=/flight/altitude"]}, **kw)
    dq = float(np.max(np.abs(arr["q"] - ref["q"])))
    du = float(np.max(np.abs(arr["elevator"] - ref["elevator"])))
    t = np.arange(n) * 0.01
    q = arr["q"]
    hq = handling_qualities(t, q, 0.45 + 0.02 * t[-1] / 2, 2000.0 + 100.0 * t[-1] / 2,
                            t_step=start).metrics
    final = float(np.max(np.abs(q[-50:] - STEP)) / STEP)
    print(f"renamed model file + renamed controller vs built-in + original over {n} lockstep "
          f"samples: max |dq| {dq:.3e} rad/s, max |d elevator| {du:.3e} rad; step "
          f"{math.degrees(STEP):.0f} deg/s: t1 {hq.t1:.3f} s, peak {q.max() / STEP:.4f} x "
          f"command, error over the last 0.5 s {100 * final:.2f} %")
    assert arr["q"].shape == (n,) and np.all(np.isfinite(arr["q"]))
    assert dq < 1e-9 and du < 1e-9
    assert np.all(np.isnan(arr["state"][:, 1])) and arr["altitude"][-1] > 2000.0
    assert q.max() < 1.2 * STEP and final < 0.02 and hq.t1 < 0.2
