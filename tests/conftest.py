"""Shared test setup: a ROS_DOMAIN_ID of this run's own so parallel runs do not collide;
the session's designed controller (``synth_controller``)."""

import fcntl
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sim_nodes.domains import ENV, default_domain_id, format_ids, worker_share

# OpenBLAS threading on a loaded 2-core machine makes small dense kernels ~90x slower
# (203x203 eigh: 0.52 s vs 0.006 s); one thread per process is faster here.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# ROS domains (sim_nodes.domains): every pytest-xdist worker gets a disjoint share of the
# usable ids, for itself and the processes it starts (the master's ROS_DOMAIN_ID, inherited
# by the workers, is replaced); within a share the id comes from the pid, as in a serial run.
if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ[ENV] = format_ids(worker_share(int(os.environ["PYTEST_XDIST_WORKER"][2:]),
                                              int(os.environ["PYTEST_XDIST_WORKER_COUNT"])))
    os.environ["ROS_DOMAIN_ID"] = str(default_domain_id())
os.environ.setdefault("ROS_DOMAIN_ID", str(default_domain_id()))
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ.setdefault("MPLBACKEND", "Agg")


ROOT = Path(__file__).resolve().parents[1]


def once_per_run(tmp_path_factory, name, build):
    """``build(directory)`` once per test run, also when pytest-xdist workers all ask for it.

    The run's shared directory is ``$LPV_TEST_SHARED_DIR`` when set (``make test`` sets it for
    both of its pytest passes), else under xdist the run's temporary root; without either,
    ``build`` gets a fresh temporary directory. In a shared directory the first process to
    take the lock file builds and stores the JSON-able result; the others wait for it and
    read it (a failed build stores nothing, so each process reports the failure).
    """
    root = os.environ.get("LPV_TEST_SHARED_DIR")
    if root:
        root = Path(root)
    elif os.environ.get("PYTEST_XDIST_WORKER"):
        root = tmp_path_factory.getbasetemp().parent
    else:
        return build(tmp_path_factory.mktemp(name))
    done = root / name / "result.json"
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            done.parent.mkdir(exist_ok=True)
            done.write_text(json.dumps(build(done.parent)))
        return json.loads(done.read_text())


def _design_synth_controller(d):
    full, out = d / "f16_controller_dkd.yaml", d / "f16_controller.yaml"
    design = ["--problem", "f16-paper", "--weights", str(ROOT / "params/f16_weights_dkd.yaml"),
              "--envelope-fraction", "0.5"]
    for cmd in (["dkd", *design, "--iterations", "3", "--out", str(full)],
                ["reduce", "--controller", str(full), "--order", "7", "--out", str(out),
                 *design]):
        proc = subprocess.run([sys.executable, "-m", "lpv_design.cli", *cmd, "--json"],
                              capture_output=True, text=True, timeout=1200)
        if proc.returncode != 0:
            pytest.fail(f"`lpv-design {' '.join(cmd)}` failed (exit {proc.returncode}):\n"
                        f"{proc.stderr[-3000:]}")
    from sim_nodes.offline import ensure_trim_schedule

    path, source = ensure_trim_schedule(out, d)
    return [str(path), source]


@pytest.fixture(scope="session")
def synth_controller(tmp_path_factory):
    """Controller designed in this session by the toolchain (no checked-in numbers).

    ``lpv-design dkd`` (LPV synthesis inside D-K-D, 3 iterations) with the weights of
    params/f16_weights_dkd.yaml on half the scheduling envelope, then ``lpv-design reduce``
    to 7 states. (The plain ``lpv-design synth`` controller of the team weights certifies the
    whole envelope with gamma ~ 61 and is too sluggish for Level 1: docs/synthesis.md.)
    Designed once per run (:func:`once_per_run`).
    """
    path, source = once_per_run(tmp_path_factory, "synth", _design_synth_controller)
    return Path(path), source
