"""``sdfric bench``: one module per suite, each measured side by side in one run (:mod:`.common`).

``sim``    exact simulator vs scipy solve_ivp with events
``chart``  the 200 x 200 simulated chart, batch vs scalar simulator
``bag``    bag record/analyze throughput vs rosbags
``ros``    the node loop vs raw rclpy, realtime timer periods
"""

from __future__ import annotations

from typing import Callable

__all__ = ["SUITES", "suite"]

#: name -> (module, function, BENCHMARKS.md section title)
SUITES: dict[str, tuple[str, str, str]] = {
    "sim": ("sim", "bench_sim", "Exact simulator vs solve_ivp with events (`sdfric bench sim`)"),
    "chart": ("chart", "bench_chart", "Simulated chart: batch vs scalar simulator (`sdfric bench chart`)"),
    "bag": ("bag", "bench_bag", "Bag record and analyze throughput vs rosbags (`sdfric bench bag`)"),
    "ros": ("ros", "bench_ros", "ROS 2 loop: lockstep vs raw rclpy, realtime timer periods (`sdfric bench ros`)"),
}


def suite(name: str) -> tuple[Callable[[int], str], str]:
    """The benchmark function of a suite (imported on demand: ``ros`` needs rclpy) and its section title."""
    import importlib
    module, function, title = SUITES[name]
    return getattr(importlib.import_module(f"sdfric_ros.bench.{module}"), function), title
