"""Test helpers: the environment of an ``env -i`` shell that sourced an install space's setup.

A shell started with ``env -i`` and ``PATH=<fake>:/usr/bin:/bin`` (a ``python3`` and
``python`` that print "fake python3 on PATH was used" and exit 97) sources
``<prefix>/setup.bash``; its environment is what ``ros2 run`` hands to the executable.
"""

import os
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FAKE_PYTHON = "#!/bin/sh\necho \"fake python3 on PATH was used: $0 $*\" >&2\nexit 97\n"
#: what a ros2 from another ROS-wheels environment, or a sourced /opt/ros, leaves behind
FOREIGN = {"_ROS_WHEELS_BOOTSTRAP_COMPLETE": "1", "LD_LIBRARY_PATH": "/nonexistent/lib"}


def sourced(setup, shell, env, twice=True):
    """The environment after sourcing ``setup`` (twice) in ``env -i`` + ``env``."""
    src = f'. "{setup}"; ' * (2 if twice else 1)
    out = subprocess.run(["env", "-i", *(f"{k}={v}" for k, v in env.items()), shell, "-c",
                          src + "env -0"], capture_output=True, check=True, timeout=30)
    return dict(kv.split("=", 1) for kv in out.stdout.decode().split("\0") if kv)


def env_i_session(tmp_path, prefix, domain):
    """What a shell started with ``env -i`` has after ``source <prefix>/setup.bash``.

    ``PATH`` starts with a ``python3``/``python`` that fails (exit 97), so a wrapper
    using PATH's interpreter cannot start. When this tree is not the one the venv's
    editable install points at (a development worktree), ``PYTHONPATH`` selects it.
    """
    fake = tmp_path / "fakebin"
    fake.mkdir(exist_ok=True)
    for name in ("python3", "python"):
        (fake / name).write_text(FAKE_PYTHON)
        (fake / name).chmod(0o755)
    home = tmp_path / "home"
    home.mkdir(exist_ok=True)
    env = sourced(prefix / "setup.bash", "bash", {"HOME": home, "PATH": f"{fake}:/usr/bin:/bin"},
                  twice=False)
    assert env["AMENT_PREFIX_PATH"] == str(prefix)
    assert "/.venv" not in env["PATH"].split(":")[0]
    env["ROS_DOMAIN_ID"] = str(domain)
    if not _venv_imports_this_tree():
        env["PYTHONPATH"] = str(ROOT)
    return env


def _venv_imports_this_tree():
    out = subprocess.run([sys.executable, "-c", "import lpv_ros; print(lpv_ros.__file__)"],
                         capture_output=True, text=True, cwd="/",
                         env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    return out.returncode == 0 and Path(out.stdout.strip()).is_relative_to(ROOT)


def poison_pythonpath(env, tmp_path):
    """Prepend a ``python3.99`` site-packages whose ``rclpy`` raises on import (a foreign
    interpreter's packages on ``PYTHONPATH``) and the :data:`FOREIGN` variables."""
    site = tmp_path / "foreign" / "lib" / "python3.99" / "site-packages"
    (site / "rclpy").mkdir(parents=True, exist_ok=True)
    (site / "rclpy" / "__init__.py").write_text("raise ImportError('foreign rclpy imported')\n")
    env = {**env, **FOREIGN}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(site), env.get("PYTHONPATH")) if p)
    return env


def stop(procs):
    """SIGINT every process (as Ctrl-C under ros2 run); ``{name: (returncode, output)}``."""
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    out = {}
    for name, p in procs.items():
        try:
            text, _ = p.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            text, _ = p.communicate()
        out[name] = (p.returncode, text)
    return out
