"""Shared test setup: a ROS_DOMAIN_ID of this run's own so parallel runs do not collide;
the session's designed controller (``synth_controller``)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

# OpenBLAS threading on a loaded 2-core machine makes small dense kernels ~90x slower
# (203x203 eigh: 0.52 s vs 0.006 s); one thread per process is faster here.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# Domain ids 0..101 are usable with Fast DDS defaults; derive one from the pid.
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ.setdefault("MPLBACKEND", "Agg")


ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def synth_controller(tmp_path_factory):
    """Controller designed in this session by the toolchain (no checked-in numbers).

    ``lpv-design dkd`` (LPV synthesis inside D-K-D, 3 iterations) with the weights of
    params/f16_weights_dkd.yaml on half the scheduling envelope, then ``lpv-design reduce``
    to 7 states. (The plain ``lpv-design synth`` controller of the team weights certifies the
    whole envelope with gamma ~ 61 and is too sluggish for Level 1: docs/synthesis.md.)
    """
    d = tmp_path_factory.mktemp("synth")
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
    return path, source
