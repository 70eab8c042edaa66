"""Sweep executor: serial and a 2-worker Dask LocalCluster give the same results; a killed
worker's task runs again elsewhere; a raising task is retried, then named."""

import os
import sys
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
from distributed import LocalCluster

from lpv_design.errors import LPVError
from lpv_design.sweep import run_tasks

# the workers are separate processes that cannot import this test module: ship its
# functions by value
cloudpickle.register_pickle_by_value(sys.modules[__name__])


def _spectrum(seed):
    """A real computation with a seeded input: the eigenvalues of a random symmetric matrix."""
    a = np.random.default_rng(seed).standard_normal((40, 40))
    return np.linalg.eigvalsh(a + a.T)


def _die_once(arg):
    """Kill the worker process the first time (marker file), succeed on the retry."""
    marker, value = arg
    if value == 2 and not Path(marker).exists():
        Path(marker).write_text(str(os.getpid()))
        os._exit(1)                      # the worker dies mid-sweep, without cleanup
    return value * value, os.getpid()


def _fails(x):
    raise ValueError(f"bad item {x}")


@pytest.fixture(scope="module")
def cluster():
    """A running 2-worker cluster, reached by address like a remote one (``scheduler=``)."""
    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    try:
        yield c.scheduler_address
    finally:
        c.close()


def test_serial_equals_a_two_worker_cluster(cluster, capsys):
    seeds = list(range(6))
    serial = run_tasks(_spectrum, seeds)
    parallel = run_tasks(_spectrum, seeds, scheduler=cluster, progress=True)
    assert len(parallel) == len(seeds)
    for s, p, seed in zip(serial, parallel, seeds):
        np.testing.assert_array_equal(s, p)
        np.testing.assert_array_equal(s, _spectrum(seed))       # order kept
    out, err = capsys.readouterr()
    assert out == "" and "sweep" in err                          # progress on stderr only


def test_a_killed_worker_task_runs_again_elsewhere(tmp_path):
    # its own cluster (workers=2): the kill must not disturb the shared one
    marker = tmp_path / "killed"
    out = run_tasks(_die_once, [(str(marker), v) for v in range(5)], workers=2)
    assert [r[0] for r in out] == [0, 1, 4, 9, 16]
    killed_pid = int(marker.read_text())
    assert out[2][1] != killed_pid                               # rerun in another process


def test_raising_task_is_named_after_retries(cluster):
    with pytest.raises(LPVError, match=r"sweep task 3 failed after 2 attempt\(s\): ValueError: bad item 3"):
        run_tasks(_fails, [3], retries=1)
    with pytest.raises(LPVError, match=r"sweep task 4 failed after 2 attempt\(s\): ValueError: bad item 4"):
        run_tasks(_fails, [4], scheduler=cluster, retries=1)


def test_bad_arguments():
    with pytest.raises(LPVError, match="workers must be an integer >= 1, got workers=0"):
        run_tasks(_spectrum, [1], workers=0)
    with pytest.raises(LPVError, match="retries must be an integer >= 0, got retries=-1"):
        run_tasks(_spectrum, [1], retries=-1)


@pytest.mark.slow
def test_analyze_on_the_cluster_equals_serial(cluster, tmp_path, capsys):
    """``lpv-design analyze --scheduler ADDRESS`` (one task per grid point on the 2-worker
    cluster) prints the same JSON as the serial run (bar the wall time). Slow: the workers
    import the synthesis stack (20-30 s on a loaded 2-core machine)."""
    import json

    from test_analyze import pi_controller

    from lpv_design.cli import main
    from lpv_design.io import write_lft

    kf = tmp_path / "pi.yaml"
    write_lft(kf, pi_controller(), kind="controller", name="pi")
    args = ["analyze", "--controller", str(kf), "--omega-points", "12", "--t-end", "3", "--json"]
    runs = []
    for extra in ([], ["--scheduler", cluster]):
        assert main([*args, *extra]) in (0, None)
        res = json.loads(capsys.readouterr().out)
        res.pop("total_time_s")
        runs.append(res)
    assert runs[0] == runs[1]
    assert len(runs[0]["hq"]) == 25 and runs[0]["mu_peak"] > 0



def _montecarlo_die_once(arg):
    """A ``lpv-design montecarlo`` run task whose worker dies the first time run 2 starts."""
    from lpv_design.commands.montecarlo import one_run

    marker, job = arg
    if job[1] == 2 and not Path(marker).exists():
        Path(marker).write_text(str(os.getpid()))
        os._exit(1)
    return one_run(job), os.getpid()


def _montecarlo_args(tmp_path, runs):
    from test_analyze import pi_controller

    from lpv_design.io import write_lft

    kf = tmp_path / "pi.yaml"
    write_lft(kf, pi_controller(), kind="controller", name="pi")
    return ["montecarlo", "--controller", str(kf), "--runs", str(runs), "--seed", "11",
            "--t-end", "3", "--dt", "0.01", "--json"]


@pytest.mark.slow
def test_montecarlo_on_the_cluster_equals_serial(cluster, tmp_path, capsys):
    """``lpv-design montecarlo --scheduler ADDRESS`` prints the serial run's JSON (bar the wall
    time). Slow: the workers import the synthesis stack."""
    import json

    from lpv_design.cli import main

    args = _montecarlo_args(tmp_path, 8)
    runs = []
    for extra in ([], ["--scheduler", cluster]):
        assert main([*args, *extra]) == 0
        res = json.loads(capsys.readouterr().out)
        res.pop("total_time_s")
        runs.append(res)
    assert runs[0] == runs[1]
    assert runs[0]["summary"]["n_runs"] == 8 and len(runs[0]["runs"]) == 8


@pytest.mark.slow
def test_montecarlo_run_of_a_killed_worker_runs_again_elsewhere(tmp_path):
    """A worker dies while flying run 2 of a Monte Carlo sweep (``workers=2``): the run is
    flown again in another process and every run equals the serial sweep's."""
    from lpv_design.commands import montecarlo
    from lpv_design.problems.design_sources import sources_from_record
    from lpv_design.synthesis.dkd_io import read_controller

    kf = _montecarlo_args(tmp_path, 5)[2]
    cf = read_controller(kf)
    jobs = montecarlo.sweep_jobs(sources_from_record(cf.meta, kf), cf.lft, 5, 11, 3.0, 0.01)
    serial = [montecarlo.one_run(j) for j in jobs]
    marker = tmp_path / "killed"
    out = run_tasks(_montecarlo_die_once, [(str(marker), j) for j in jobs], workers=2)
    assert [r for r, _ in out] == serial
    assert out[2][1] != int(marker.read_text())                 # rerun in another process
