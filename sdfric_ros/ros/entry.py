"""The console-script entry points: the signal handler first, then the (slow) imports of rclpy and the node.

``plant = sdfric_ros.ros.entry:plant`` etc.  Importing rclpy and the messages takes most of a second; a
SIGINT or SIGTERM in that second is recorded by :data:`sdfric_ros.ros.signals.STOP` and ends the process
cleanly right after start-up instead of with a KeyboardInterrupt traceback.
"""

from __future__ import annotations

import importlib
import os
import sys

from sdfric_ros.ros.signals import STOP

__all__ = ["plant", "controller", "monitor", "replay", "recorder", "composed"]


def _main(module: str) -> int:
    STOP.install()
    code = importlib.import_module(f"sdfric_ros.ros.{module}").main()
    # rclpy is shut down, the bag closed, the logs written: skip the interpreter's slow teardown
    # (garbage-collecting numpy, scipy and rclpy takes a few hundred ms on a loaded machine)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def plant() -> int:
    return _main("plant")


def controller() -> int:
    return _main("controller")


def monitor() -> int:
    return _main("monitor")


def replay() -> int:
    return _main("replay")


def recorder() -> int:
    return _main("recorder")


def composed() -> int:
    return _main("composed")


if __name__ == "__main__":  # pragma: no cover  (python -m sdfric_ros.ros.entry plant ...)
    name = sys.argv.pop(1)
    sys.exit(_main(name))
