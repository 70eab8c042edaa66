"""`ros2 run` layout: ament index markers, lib/<pkg>/<exe> wrappers, params files.

Resolves each executable the way ``ros2 run`` does
(``ament_index_python.get_package_prefix`` on ``AMENT_PREFIX_PATH``, then
``<prefix>/lib/<pkg>/<exe>``), executes the file directly with
``--ros-args --params-file params/<node>.yaml`` and checks the three nodes
form a running closed loop (real time) on a private ROS domain.
"""

import os
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from _ros_fixtures import trim_table, write_pi_controller
from lpv_ros import ros_layout
from lpv_ros.demo_flight import LoopHarness, default_domain_id

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parent.parent
MARKER = Path("share/ament_index/resource_index/packages")


def test_layout_files_exist_and_wrappers_are_executable():
    for dest, files in ros_layout.DATA_FILES.items():
        for f in files:
            p = ROOT / f
            assert p.is_file(), p
            if dest.startswith("lib/"):
                assert os.access(p, os.X_OK), f"{p} must be executable"
                text = p.read_text()
                assert text.startswith("#!/usr/bin/env python3\n")
                mod = ros_layout.CONSOLE_SCRIPTS[p.name].split(":")[0]
                assert f"from {mod} import main" in text
    for pkg in ("lpv_ros", "sim_nodes"):
        xml = (ROOT / "ros" / pkg / "package.xml").read_text()
        assert f"<name>{pkg}</name>" in xml and "ament_python" in xml
        assert (ROOT / "ros" / "resource" / pkg).read_text() == ""


def test_pyproject_declares_the_layout():
    """The lead adds these (notes/requests.md); until then this fails, naming what is missing."""
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    df = data.get("tool", {}).get("setuptools", {}).get("data-files")
    assert df == ros_layout.DATA_FILES, ("pyproject.toml [tool.setuptools.data-files] must equal "
                                         f"lpv_ros.ros_layout.DATA_FILES; got {df!r}")
    scripts = data["project"]["scripts"]
    for name, target in ros_layout.CONSOLE_SCRIPTS.items():
        if name == "validator_node" and not (ROOT / "lpv_ros" / "validator_node.py").exists():
            continue
        assert scripts.get(name) == target, f"[project.scripts] {name} = {target!r} missing"


def _prefix_env(tmp_path):
    """AMENT_PREFIX_PATH: sys.prefix when the layout is installed there, else a staged copy."""
    env = dict(os.environ)
    if all((Path(sys.prefix) / MARKER / p).is_file() for p in ("lpv_ros", "sim_nodes")):
        env["AMENT_PREFIX_PATH"] = sys.prefix
        where = "sys.prefix"
    else:
        # editable installs carry no data files (PEP 660): stage the same files
        ros_layout.install(tmp_path / "prefix")
        env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(tmp_path / "prefix"), sys.prefix])
        where = "staged prefix (editable install)"
    env["PATH"] = os.pathsep.join([str(Path(sys.prefix) / "bin"), env.get("PATH", "")])
    return env, where


def test_resolution_fails_loudly_for_unknown_package(tmp_path):
    with pytest.raises(LookupError, match="not found"):
        ros_layout.resolve("no_such_pkg", "x", env={"AMENT_PREFIX_PATH": str(tmp_path)})
    (tmp_path / MARKER).mkdir(parents=True)
    (tmp_path / MARKER / "lpv_ros").write_text("")
    with pytest.raises(LookupError, match="does not exist"):
        ros_layout.resolve("lpv_ros", "scheduler_node", env={"AMENT_PREFIX_PATH": str(tmp_path)})


def test_ros2_run_style_execution_with_params_files(tmp_path):
    env, where = _prefix_env(tmp_path)
    domain = default_domain_id(31)
    env["ROS_DOMAIN_ID"] = str(domain)
    ctrl = write_pi_controller(tmp_path / "pi.yaml", trim=trim_table(), kp=2.0, ki=8.0)
    exes = {
        ("sim_nodes", "plant_node"): [],
        ("sim_nodes", "pilot_node"): [],
        ("lpv_ros", "scheduler_node"): ["-p", f"controller_file:={ctrl}"],
    }
    procs = {}
    try:
        for (pkg, exe), extra in exes.items():
            path = ros_layout.resolve(pkg, exe, env=env)
            if where == "sys.prefix":
                assert str(path).startswith(sys.prefix)
            cmd = [str(path), "--ros-args", "--params-file", str(ROOT / "params" / f"{exe}.yaml"),
                   *extra]
            procs[exe] = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.PIPE,
                                          stderr=subprocess.STDOUT, text=True)
        with LoopHarness(domain_id=domain) as h:
            h.wait_for(lambda r: len(r.data["elevator"]) > 50 and len(r.data["q"]) > 50, 60.0,
                       f"closed loop of ros2-run-style processes ({where})")

            def names(r):
                return {d[1].split(":")[0] for d in r.diagnostics}

            h.wait_for(lambda r: {"scheduler_node", "plant_node", "pilot_node"} <= names(r),
                       10.0, "diagnostics of all three nodes")
            d = h.latest_diag("scheduler_node")
            assert d[4]["state"] == "active" and d[4]["controller_file"] == str(ctrl)
        for name, p in procs.items():
            assert p.poll() is None, f"{name} exited early:\n{p.stdout.read()}"
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        outputs = {}
        for name, p in procs.items():
            try:
                out, _ = p.communicate(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                out, _ = p.communicate()
            outputs[name] = (p.returncode, out)
    for name, (rc, out) in outputs.items():
        assert rc == 0, f"{name} exit code {rc}:\n{out[-2000:]}"


@pytest.mark.slow
def test_real_wheel_keeps_executable_bits(tmp_path):
    """Build a wheel with pip (isolated build: needs the index or a cache), install it into a
    scratch prefix with ``--ignore-installed`` (never touches this environment's install), and
    resolve the executables from there."""
    wheel_dir = tmp_path / "wheel"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                    str(wheel_dir), str(ROOT)], check=True, timeout=900)
    whl = next(wheel_dir.glob("*.whl"))
    prefix = tmp_path / "prefix"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                    "--ignore-installed", "--prefix", str(prefix), str(whl)], check=True,
                   timeout=600)
    env = {"AMENT_PREFIX_PATH": str(prefix)}
    for pkg, exes in ros_layout.EXECUTABLES.items():
        assert (prefix / MARKER / pkg).is_file()
        for exe in exes:
            path = ros_layout.resolve(pkg, exe, env=env)
            assert path.stat().st_mode & 0o777 == 0o755, (path, oct(path.stat().st_mode))
