"""The design toolchain is pure numerics: importing it must not pull in rclpy."""

import subprocess
import sys


def test_lpv_design_does_not_import_rclpy():
    code = ("import sys, pkgutil, importlib, lpv_design\n"
            "for m in pkgutil.walk_packages(lpv_design.__path__, 'lpv_design.'):\n"
            "    importlib.import_module(m.name)\n"
            "assert 'rclpy' not in sys.modules, 'rclpy imported'\n"
            "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")
