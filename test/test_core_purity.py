"""The pure core imports numpy/scipy only: never rclpy (nor matplotlib)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

CORE = ["parameters", "exponential", "simulator", "stability", "envelope", "analysis", "config", "reference"]


def test_core_modules_do_not_import_rclpy():
    code = ("import sys\n" + "".join(f"import sdfric_ros.{m}\n" for m in CORE)
            + "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'matplotlib', 'rosidl_runtime_py')]\n"
              "print(bad); sys.exit(1 if bad else 0)\n")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_docstring_examples_run():
    import doctest
    import importlib
    for name in CORE:
        module = importlib.import_module(f"sdfric_ros.{name}")
        failures, _ = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert failures == 0, name
