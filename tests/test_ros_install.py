"""`ros2 run` from any environment: the install space written by ``lpv_ros.ros_layout``.

``ros2 run`` resolves ``<prefix>/lib/<pkg>/<exe>`` through the ament index on
``AMENT_PREFIX_PATH`` and executes it with the caller's environment. The
tests do the same: the environment is what ``env -i`` + ``source
<prefix>/setup.bash`` leaves (with a ``python3`` on ``PATH`` that fails), the
lookup is ``ros_layout.resolve`` (ros2run's ``get_executable_path``), and the
arguments are the README's ``ros2 run`` lines.
"""

import os
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from _env_i import env_i_session, sourced, stop
from _ros_fixtures import trim_table, write_pi_controller
from lpv_ros import ros_layout
from sim_nodes.demo_flight import LoopHarness, default_domain_id

ROOT = Path(__file__).resolve().parent.parent
MARKER = Path("share/ament_index/resource_index/packages")


def test_static_files_exist_and_pyproject_declares_them():
    for files in ros_layout.DATA_FILES.values():
        for f in files:
            assert (ROOT / f).is_file(), f
    for pkg in ros_layout.EXECUTABLES:
        xml = (ROOT / "ros" / pkg / "package.xml").read_text()
        assert f"<name>{pkg}</name>" in xml and "ament_python" in xml
        assert (ROOT / "ros" / "resource" / pkg).read_text() == ""
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    df = data["tool"]["setuptools"]["data-files"]
    assert df == ros_layout.DATA_FILES, ("pyproject.toml [tool.setuptools.data-files] must equal "
                                         f"lpv_ros.ros_layout.DATA_FILES; got {df!r}")
    assert data["project"]["scripts"] | ros_layout.CONSOLE_SCRIPTS == data["project"]["scripts"]


def test_install_writes_absolute_shebang_wrappers_and_setup(tmp_path):
    paths = ros_layout.install(tmp_path / "p", python="/opt/some env/bin/python")
    prefix = tmp_path / "p"
    assert prefix / "setup.bash" in paths and prefix / "setup.sh" in paths
    for pkg, exes in ros_layout.EXECUTABLES.items():
        assert (prefix / MARKER / pkg).is_file()
        assert (prefix / "share" / pkg / "package.xml").is_file()
        for exe, target in exes.items():
            w = prefix / "lib" / pkg / exe
            assert w.stat().st_mode & 0o777 == 0o755
            text = w.read_text()
            assert text.splitlines()[0] == "#!/opt/some env/bin/python"
            module, func = target.split(":")
            assert f"from {module} import {func}" in text
            compile(text, str(w), "exec")
            assert ros_layout.resolve(pkg, exe, env={"AMENT_PREFIX_PATH": str(prefix)}) == w
    # default: this interpreter, not resolved through the venv symlink
    ros_layout.install(tmp_path / "q")
    first = (tmp_path / "q" / "lib" / "lpv_ros" / "scheduler_node").read_text().splitlines()[0]
    assert first == "#!" + os.path.abspath(sys.executable)


def test_install_from_a_wheel_needs_its_static_files(tmp_path):
    """Without a source tree (installed wheel) the static files must already be in the prefix."""
    with pytest.raises(FileNotFoundError, match="resource.lpv_ros is missing"):
        ros_layout.install(tmp_path / "p", root=tmp_path / "nothing")
    ros_layout.install(tmp_path / "p")                 # stands in for the wheel's data files
    (tmp_path / "p" / "lib" / "lpv_ros" / "scheduler_node").unlink()
    ros_layout.install(tmp_path / "p", root=tmp_path / "nothing")
    assert (tmp_path / "p" / "lib" / "lpv_ros" / "scheduler_node").is_file()


@pytest.mark.parametrize("shell, name", [("sh", "setup.sh"), ("bash", "setup.bash")])
def test_setup_is_idempotent_and_prepends_the_prefix(tmp_path, shell, name):
    prefix = tmp_path / "venv"
    (prefix / "bin").mkdir(parents=True)
    ros_layout.install(prefix)
    p = str(prefix)
    base = {"HOME": str(tmp_path), "PATH": "/usr/bin:/bin"}
    env = sourced(prefix / name, shell, base)
    assert env["AMENT_PREFIX_PATH"] == p
    assert env["PATH"] == f"/usr/bin:/bin:{p}/bin"
    env = sourced(prefix / name, shell, {**base, "AMENT_PREFIX_PATH": f"/opt/a:{p}:/opt/b"})
    assert env["AMENT_PREFIX_PATH"] == f"{p}:/opt/a:/opt/b"      # moved to the front, once
    env = sourced(prefix / name, shell, {**base, "PATH": f"/usr/bin:{p}/bin:/bin"})
    assert env["PATH"] == f"/usr/bin:{p}/bin:/bin"
    assert "PYTHONPATH" not in env and "LD_LIBRARY_PATH" not in env


def test_own_environment_puts_own_libraries_first_and_drops_foreign_site_packages(tmp_path):
    libs = ["/env/lib", "/env/site/ros_rcl.libs"]
    own = ros_layout.own_environment
    clean = {"LD_LIBRARY_PATH": "/env/site/ros_rcl.libs:/env/lib", "PYTHONPATH": "/src"}
    assert own(clean, libs, (3, 11)) is None
    foreign = {"LD_LIBRARY_PATH": "/other/lib:/env/lib", "_ROS_WHEELS_BOOTSTRAP_COMPLETE": "1",
               "PYTHONPATH": "/opt/ros/jazzy/lib/python3.12/site-packages:/src:"
                             "/x/lib/python3.11/site-packages"}
    env = own(foreign, libs, (3, 11))
    assert env["LD_LIBRARY_PATH"] == "/env/lib:/env/site/ros_rcl.libs:/other/lib"
    assert env["PYTHONPATH"] == "/src:/x/lib/python3.11/site-packages"
    assert env["_ROS_WHEELS_BOOTSTRAP_COMPLETE"] == "1"
    assert own(env, libs, (3, 11)) is None                  # a fixed point: one re-exec at most
    env = own({"PYTHONPATH": "/opt/ros/jazzy/lib/python3.12/site-packages"}, [], (3, 11))
    assert "PYTHONPATH" not in env and "LD_LIBRARY_PATH" not in env
    assert ros_layout.library_dirs(tmp_path, tmp_path) == []


def test_resolution_fails_loudly(tmp_path):
    with pytest.raises(LookupError, match="not found"):
        ros_layout.resolve("no_such_pkg", "x", env={"AMENT_PREFIX_PATH": str(tmp_path)})
    (tmp_path / MARKER).mkdir(parents=True)
    (tmp_path / MARKER / "lpv_ros").write_text("")
    with pytest.raises(LookupError, match="no executable"):
        ros_layout.resolve("lpv_ros", "scheduler_node", env={"AMENT_PREFIX_PATH": str(tmp_path)})
    for sub in ("a", "b"):
        d = tmp_path / "lib" / "lpv_ros" / sub
        d.mkdir(parents=True)
        (d / "x").write_text("#!/bin/sh\n")
        (d / "x").chmod(0o755)
    with pytest.raises(LookupError, match="multiple"):
        ros_layout.resolve("lpv_ros", "x", env={"AMENT_PREFIX_PATH": str(tmp_path)})


# ---------------------------------------------------------------- under env -i, over DDS
def readme_ros2_run_lines():
    """``(package, executable, args)`` of the README's ROS 2 section, after its ``source``."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## ROS 2 nodes", 1)[1].split("\n## ", 1)[0]
    block = section.split("```sh", 1)[1].split("```", 1)[0].replace("\\\n", " ")
    lines = [ln.split("#", 1)[0].strip() for ln in block.splitlines()]
    lines = [ln for ln in lines if ln]
    assert "source .venv/setup.bash" in lines, "README: source .venv/setup.bash missing"
    src = lines.index("source .venv/setup.bash")
    runs = [(i, shlex.split(ln)) for i, ln in enumerate(lines) if ln.startswith("ros2 run ")]
    assert runs and all(i > src for i, _ in runs), "ros2 run lines must follow the source"
    runs = [r for _, r in runs]
    return [(r[2], r[3], r[4:]) for r in runs]


@pytest.mark.ros
@pytest.mark.realtime
def test_readme_ros2_run_lines_under_env_i(tmp_path):
    """Each wrapper, started as ros2 run does from an ``env -i`` shell that sourced only
    ``setup.bash``, runs its node: the four close the loop and all report on /diagnostics."""
    from lpv_design.io import write_lft
    from lpv_design.problems.validation_cases import linearised_f16_model

    prefix = tmp_path / "prefix"
    ros_layout.install(prefix)
    domain = default_domain_id(31)
    env = env_i_session(tmp_path, prefix, domain)
    demo_files = {
        "build/demo/controller.yaml": write_pi_controller(tmp_path / "pi.yaml",
                                                          trim=trim_table(), kp=2.0, ki=8.0),
        "build/demo/validation_model.yaml": tmp_path / "model.yaml",
    }
    write_lft(demo_files["build/demo/validation_model.yaml"],
              linearised_f16_model(sensor_corner=100.0), kind="plant", name="f16_lin",
              bounds={"elevator_eff": 0.1})    # like the demo's: its bound is in the file
    lines = readme_ros2_run_lines()
    assert {exe for _, exe, _ in lines} == set(ros_layout.CONSOLE_SCRIPTS)
    procs = {}
    try:
        for pkg, exe, args in lines:
            for rel, path in demo_files.items():
                args = [a.replace(rel, str(path)) for a in args]
            path = ros_layout.resolve(pkg, exe, env=env)
            assert path == prefix / "lib" / pkg / exe
            procs[exe] = subprocess.Popen([str(path), *args], env=env, cwd=ROOT,
                                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                          text=True)
        with LoopHarness(domain_id=domain) as h:
            h.wait_for(lambda r: len(r.data["elevator"]) > 50 and len(r.data["q"]) > 50, 60.0,
                       "closed loop of the env -i processes")

            def names(r):
                return {d[1].split(":")[0] for d in r.diagnostics}

            h.wait_for(lambda r: set(ros_layout.CONSOLE_SCRIPTS) <= names(r), 30.0,
                       "diagnostics of all four nodes")
            d = h.latest_diag("scheduler_node")
            assert d[4]["state"] == "active"
            assert d[4]["controller_file"] == str(demo_files["build/demo/controller.yaml"])
        for name, p in procs.items():
            assert p.poll() is None, f"{name} exited early:\n{p.stdout.read()}"
    finally:
        outputs = stop(procs)
    for name, (rc, out) in outputs.items():
        assert rc == 0, f"{name} exit code {rc}:\n{out[-2000:]}"
        assert "fake python3" not in out


@pytest.mark.slow
def test_real_wheel_then_install_step(tmp_path):
    """A real wheel (pip, isolated build) installs the static files; ``install`` run without
    a source tree adds the wrappers and setup files."""
    wheel_dir = tmp_path / "wheel"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                    str(wheel_dir), str(ROOT)], check=True, timeout=900)
    whl = next(wheel_dir.glob("*.whl"))
    prefix = tmp_path / "prefix"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                    "--ignore-installed", "--prefix", str(prefix), str(whl)], check=True,
                   timeout=600)
    for dest, files in ros_layout.DATA_FILES.items():
        for f in files:
            assert (prefix / dest / Path(f).name).is_file(), (dest, f)
    ros_layout.install(prefix, root=tmp_path / "no_source_tree")
    for pkg, exes in ros_layout.EXECUTABLES.items():
        for exe in exes:
            path = ros_layout.resolve(pkg, exe, env={"AMENT_PREFIX_PATH": str(prefix)})
            assert path.read_text().startswith("#!" + os.path.abspath(sys.executable) + "\n")
