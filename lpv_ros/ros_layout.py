"""The ROS 2 install space of this project: ament index, package.xml, params, executables, setup.

``ros2 run <pkg> <exe>`` finds ``<prefix>`` with
``ament_index_python.get_package_prefix(pkg)`` (a marker file
``<prefix>/share/ament_index/resource_index/packages/<pkg>`` on
``AMENT_PREFIX_PATH``) and executes the executable file named ``<exe>``
under ``<prefix>/lib/<pkg>/``. This module writes that layout::

    python -m lpv_ros.ros_layout install [--prefix PREFIX]     # default: sys.prefix

* the static files of :data:`DATA_FILES` (markers, package.xml, params),
  copied from the source tree (a ``pip install .`` wheel also installs them
  as ``[tool.setuptools.data-files]``; an editable install does not, PEP 660);
* one wrapper per node in ``<prefix>/lib/<pkg>/`` whose shebang is the
  absolute path of the interpreter running ``install`` -- the environment
  the project is installed in, as colcon and setuptools console scripts
  do -- so ``ros2 run`` works from any shell, whatever ``python3`` is first
  on ``PATH``;
* ``<prefix>/setup.sh`` and ``<prefix>/setup.bash``: source one to put the
  prefix on ``AMENT_PREFIX_PATH`` (prepended once, like a ROS install
  space's setup) and ``<prefix>/bin`` on ``PATH`` (appended once, so the
  environment's ``python3`` never shadows the shell's). Sourcing twice
  changes nothing.

A wrapper calls :func:`use_own_environment` before it imports rclpy: a
``ros2`` started from *another* ROS-wheels environment leaves that
environment's ``LD_LIBRARY_PATH`` (and the wheels' bootstrap guard) in the
child's environment, and a sourced ``/opt/ros`` leaves its
``pythonX.Y/site-packages`` on ``PYTHONPATH``; the wrapper re-executes
itself once with its own libraries first and foreign-version
site-packages removed.

``resolve``/``run`` do what ``ros2 run`` does, for tests and users without
ros2cli.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

#: install directory (relative to the prefix) -> static source files (relative to the repository)
DATA_FILES = {
    "share/ament_index/resource_index/packages": ["ros/resource/lpv_ros",
                                                  "ros/resource/sim_nodes"],
    "share/lpv_ros": ["ros/lpv_ros/package.xml", "params/scheduler_node.yaml",
                      "params/validator_node.yaml"],
    "share/sim_nodes": ["ros/sim_nodes/package.xml", "params/plant_node.yaml",
                        "params/pilot_node.yaml"],
}
#: ROS package -> executable -> entry point (also the ``[project.scripts]`` console scripts)
EXECUTABLES = {
    "lpv_ros": {"scheduler_node": "lpv_ros.scheduler_node:main",
                "validator_node": "lpv_ros.validator_node:main"},
    "sim_nodes": {"plant_node": "sim_nodes.plant_node:main",
                  "pilot_node": "sim_nodes.pilot_node:main"},
}
CONSOLE_SCRIPTS = {exe: target for exes in EXECUTABLES.values() for exe, target in exes.items()}

WRAPPER = '''#!{python}
"""`ros2 run {package} {executable}`: {target} in the environment of this interpreter
(written by `python -m lpv_ros.ros_layout install`)."""
import sys

from lpv_ros.ros_layout import use_own_environment

use_own_environment()
from {module} import {function}  # noqa: E402

sys.exit({function}())
'''

SETUP_SH = '''# ROS 2 install space of lpv-flight-control (written by `python -m lpv_ros.ros_layout install`).
# `. {prefix}/setup.sh` makes `ros2 run lpv_ros ...` / `ros2 run sim_nodes ...` find this prefix:
# it is moved to the front of AMENT_PREFIX_PATH, and {prefix}/bin (if any) is appended to
# PATH (appended: the environment's python3 never shadows yours). Sourcing it again changes nothing.
_lpv_prefix="{prefix}"
_lpv_rest=""
_lpv_left="${{AMENT_PREFIX_PATH:-}}:"
while [ -n "$_lpv_left" ]; do
  _lpv_part="${{_lpv_left%%:*}}"
  _lpv_left="${{_lpv_left#*:}}"
  if [ -n "$_lpv_part" ] && [ "$_lpv_part" != "$_lpv_prefix" ]; then
    _lpv_rest="${{_lpv_rest:+$_lpv_rest:}}$_lpv_part"
  fi
done
AMENT_PREFIX_PATH="$_lpv_prefix${{_lpv_rest:+:$_lpv_rest}}"
export AMENT_PREFIX_PATH
if [ -d "$_lpv_prefix/bin" ]; then
  case ":${{PATH:-}}:" in
    *":$_lpv_prefix/bin:"*) ;;
    *) PATH="${{PATH:+$PATH:}}$_lpv_prefix/bin"; export PATH ;;
  esac
fi
unset _lpv_prefix _lpv_rest _lpv_left _lpv_part
'''

SETUP_BASH = '''# ROS 2 install space of lpv-flight-control (bash): see setup.sh next to this file.
. "{prefix}/setup.sh"
'''

#: set by :func:`use_own_environment` to the pid it re-executed (one re-exec per process)
_REEXEC_VAR = "LPV_ROS_ENV_REEXEC"
#: the ROS wheels' ``.pth`` bootstrapper re-executes python with LD_LIBRARY_PATH unless set
_BOOTSTRAP_VAR = "_ROS_WHEELS_BOOTSTRAP_COMPLETE"
_SITE_RE = re.compile(r"python(\d+)\.(\d+)[/\\](?:site|dist)-packages[/\\]?$")


def repo_root():
    """The source tree holding ``ros/`` (this file's grandparent)."""
    return Path(__file__).resolve().parent.parent


def install(prefix, root=None, python=None):
    """Write the install space into ``prefix``; returns the written paths.

    Parameters
    ----------
    prefix : path
        Install prefix (made absolute; a venv: its directory).
    root : path, optional
        Source tree of the static files (default :func:`repo_root`). A file
        missing there is accepted when ``prefix`` already has it (a wheel
        installed it).
    python : path, optional
        Interpreter of the wrapper shebangs (default ``sys.executable``, not
        resolved: a venv's ``bin/python`` is a symlink to its base).
    """
    root = Path(root) if root is not None else repo_root()
    prefix = Path(os.path.abspath(prefix))
    python = os.path.abspath(python or sys.executable)
    done = []
    for dest, files in DATA_FILES.items():
        d = prefix / dest
        d.mkdir(parents=True, exist_ok=True)
        for f in files:
            src, target = root / f, d / Path(f).name
            if src.is_file():
                shutil.copy2(src, target)
            elif not target.is_file():
                raise FileNotFoundError(f"ros layout: {src} is missing (and {target} is not "
                                        "installed): run from a source checkout or pip install .")
            done.append(target)
    for package, exes in EXECUTABLES.items():
        d = prefix / "lib" / package
        d.mkdir(parents=True, exist_ok=True)
        for exe, target in exes.items():
            module, function = target.split(":")
            path = d / exe
            path.write_text(WRAPPER.format(python=python, package=package, executable=exe,
                                           target=target, module=module, function=function))
            path.chmod(0o755)
            done.append(path)
    for name, template in (("setup.sh", SETUP_SH), ("setup.bash", SETUP_BASH)):
        path = prefix / name
        path.write_text(template.format(prefix=prefix))
        path.chmod(0o644)
        done.append(path)
    return done


def resolve(package, executable, env=None):
    """``ros2 run``'s lookup (ros2run ``get_executable_path``).

    The prefix is ``ament_index_python.get_package_prefix(package)`` with
    ``AMENT_PREFIX_PATH`` from ``env`` (default ``os.environ``); the result
    is the one executable file named ``executable`` anywhere under
    ``<prefix>/lib/<package>/`` (folders starting with ``.`` skipped).

    Raises
    ------
    LookupError
        Package not in the ament index, no such executable, or several
        (names the paths).
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    env = os.environ if env is None else env
    saved = os.environ.get("AMENT_PREFIX_PATH")
    os.environ["AMENT_PREFIX_PATH"] = env.get("AMENT_PREFIX_PATH", "")
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError as exc:
        raise LookupError(f"package {package!r} not found on AMENT_PREFIX_PATH="
                          f"{os.environ['AMENT_PREFIX_PATH']!r}: {exc}") from None
    finally:
        if saved is None:
            os.environ.pop("AMENT_PREFIX_PATH", None)
        else:
            os.environ["AMENT_PREFIX_PATH"] = saved
    base = Path(prefix) / "lib" / package
    found = []
    for dirpath, dirnames, filenames in os.walk(base):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        found += [Path(dirpath) / f for f in sorted(filenames)
                  if f == executable and os.access(Path(dirpath) / f, os.X_OK)]
    if not found:
        raise LookupError(f"no executable {executable!r} under {base} (package prefix {prefix})")
    if len(found) > 1:
        raise LookupError(f"multiple executables {executable!r}: {[str(p) for p in found]}")
    return found[0]


def run(package, executable, argv=(), env=None):
    """``ros2 run``: start the resolved executable with ``argv``, wait, return its exit code.

    Ctrl-C reaches the child too (same process group); as ros2run, keep
    waiting until it has exited.
    """
    proc = subprocess.Popen([str(resolve(package, executable, env)), *argv], env=env)
    while proc.returncode is None:
        try:
            proc.communicate()
        except KeyboardInterrupt:
            pass
    return proc.returncode


def library_dirs(prefix=None, site_dir=None):
    """Shared-library folders of a ROS-wheels environment: ``<prefix>/lib`` and the
    ``ros_*.libs`` folders of its site-packages (``[]`` when there are none)."""
    prefix = Path(sys.prefix if prefix is None else prefix)
    site_dir = Path(sysconfig.get_paths()["platlib"] if site_dir is None else site_dir)
    libs = sorted(str(p) for p in site_dir.glob("ros_*.libs") if p.is_dir())
    return [str(prefix / "lib"), *libs] if libs else []


def own_environment(environ, libs=None, version=None):
    """The environment this interpreter's ROS libraries need, or ``None`` if ``environ`` is it.

    * ``libs`` (default :func:`library_dirs`) must lead ``LD_LIBRARY_PATH``
      (in any order): otherwise they are put first (other entries kept
      after them) and the wheels' bootstrap guard is set;
    * ``PYTHONPATH`` entries that are another Python version's
      ``pythonX.Y/site-packages`` (``version`` default: this one) are dropped.
    """
    libs = library_dirs() if libs is None else list(libs)
    version = tuple(sys.version_info[:2]) if version is None else tuple(version)
    env = dict(environ)
    changed = False
    if libs:
        parts = [p for p in env.get("LD_LIBRARY_PATH", "").split(os.pathsep) if p]
        if set(parts[:len(libs)]) != set(libs):
            env["LD_LIBRARY_PATH"] = os.pathsep.join(libs + [p for p in parts if p not in libs])
            env[_BOOTSTRAP_VAR] = "1"
            changed = True
    pp = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    keep = [p for p in pp if not ((m := _SITE_RE.search(p))
                                  and (int(m[1]), int(m[2])) != version)]
    if keep != pp:
        if keep:
            env["PYTHONPATH"] = os.pathsep.join(keep)
        else:
            env.pop("PYTHONPATH", None)
        changed = True
    return env if changed else None


def use_own_environment():
    """Re-execute this process once under :func:`own_environment` when it differs (wrappers)."""
    env = own_environment(os.environ)
    if env is None or os.environ.get(_REEXEC_VAR) == str(os.getpid()):
        return
    env[_REEXEC_VAR] = str(os.getpid())
    os.execve(sys.executable, [sys.executable, *sys.orig_argv[1:]], env)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("install", help="markers, package.xml, params, wrappers, setup.sh/.bash")
    a.add_argument("--prefix", default=sys.prefix)
    for name, text in (("resolve", "print the executable ros2 run would start"),
                       ("run", "what ros2 run does: resolve and start it")):
        r = sub.add_parser(name, help=text)
        r.add_argument("package")
        r.add_argument("executable")
        if name == "run":
            r.add_argument("argv", nargs=argparse.REMAINDER)
    args = ap.parse_args(argv)
    try:
        if args.cmd == "install":
            for p in install(args.prefix):
                print(p)
            print(f"source {Path(os.path.abspath(args.prefix)) / 'setup.bash'} before ros2 run")
            return 0
        if args.cmd == "resolve":
            print(resolve(args.package, args.executable))
            return 0
        return run(args.package, args.executable, args.argv)
    except (LookupError, FileNotFoundError) as exc:
        sys.stderr.write(f"ros_layout {args.cmd}: {exc}\n")
        return 1


if __name__ == "__main__":
    sys.exit(main())
