"""The ROS 2 install layout (ament index markers, ``lib/<pkg>/`` executables, package.xml).

``ros2 run <pkg> <exe>`` finds ``<prefix>`` with
``ament_index_python.get_package_prefix(pkg)`` (a marker file
``<prefix>/share/ament_index/resource_index/packages/<pkg>`` on
``AMENT_PREFIX_PATH``) and executes ``<prefix>/lib/<pkg>/<exe>``.
A regular ``pip install .`` puts these files there from the
``[tool.setuptools.data-files]`` table of pyproject.toml (see
:data:`DATA_FILES`; pip keeps the executable bit of the wrappers). An
*editable* install (``pip install -e .``, PEP 660) does not install data
files, so for development trees run::

    python -m lpv_ros.ros_layout install --prefix "$VIRTUAL_ENV"

which copies exactly the same files (modes preserved). ``resolve`` does what
``ros2 run`` does, for tests and users without ros2cli.
"""

from __future__ import annotations

import argparse
import os
import shutil
import stat
import sys
from pathlib import Path

#: install directory (relative to the prefix) -> source files (relative to the repository)
DATA_FILES = {
    "share/ament_index/resource_index/packages": ["ros/resource/lpv_ros",
                                                  "ros/resource/sim_nodes"],
    "share/lpv_ros": ["ros/lpv_ros/package.xml", "params/scheduler_node.yaml",
                      "params/validator_node.yaml"],
    "share/sim_nodes": ["ros/sim_nodes/package.xml", "params/plant_node.yaml",
                        "params/pilot_node.yaml"],
    "lib/lpv_ros": ["ros/lib/lpv_ros/scheduler_node", "ros/lib/lpv_ros/validator_node"],
    "lib/sim_nodes": ["ros/lib/sim_nodes/plant_node", "ros/lib/sim_nodes/pilot_node"],
}
#: console scripts (``[project.scripts]``)
CONSOLE_SCRIPTS = {
    "scheduler_node": "lpv_ros.scheduler_node:main",
    "validator_node": "lpv_ros.validator_node:main",
    "plant_node": "sim_nodes.plant_node:main",
    "pilot_node": "sim_nodes.pilot_node:main",
}
EXECUTABLES = {"lpv_ros": ("scheduler_node", "validator_node"),
               "sim_nodes": ("plant_node", "pilot_node")}


def repo_root():
    """The source tree holding ``ros/`` (this file's grandparent)."""
    return Path(__file__).resolve().parent.parent


def install(prefix, root=None):
    """Copy the layout into ``prefix`` (modes preserved); returns the installed paths."""
    root = Path(root) if root is not None else repo_root()
    prefix = Path(prefix)
    done = []
    for dest, files in DATA_FILES.items():
        d = prefix / dest
        d.mkdir(parents=True, exist_ok=True)
        for f in files:
            src = root / f
            if not src.is_file():
                raise FileNotFoundError(f"ros layout: source file {src} is missing")
            target = d / src.name
            shutil.copy2(src, target)
            done.append(target)
    return done


def resolve(package, executable, env=None):
    """``ros2 run``'s lookup: ``<get_package_prefix(package)>/lib/<package>/<executable>``.

    Uses ``AMENT_PREFIX_PATH`` from ``env`` (default ``os.environ``).

    Raises
    ------
    LookupError
        Package not in the ament index, or the executable missing / not
        executable (names the path).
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
    path = Path(prefix) / "lib" / package / executable
    if not path.is_file():
        raise LookupError(f"{path} does not exist (package prefix {prefix})")
    if not os.access(path, os.X_OK) or not path.stat().st_mode & stat.S_IXUSR:
        raise LookupError(f"{path} is not executable (mode {oct(path.stat().st_mode)})")
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("install", help="copy markers, package.xml, params and wrappers")
    a.add_argument("--prefix", default=sys.prefix)
    r = sub.add_parser("resolve", help="print the executable ros2 run would start")
    r.add_argument("package")
    r.add_argument("executable")
    args = ap.parse_args(argv)
    if args.cmd == "install":
        for p in install(args.prefix):
            print(p)
    else:
        print(resolve(args.package, args.executable))
    return 0


if __name__ == "__main__":
    sys.exit(main())
