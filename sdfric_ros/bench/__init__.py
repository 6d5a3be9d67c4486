"""``sdfric bench``: one module per suite, each measured side by side in one run (:mod:`.common`).

``sim``    exact simulator vs scipy solve_ivp with events
``chart``  the 200 x 200 simulated chart, batch vs scalar simulator
``bag``    bag record/analyze throughput vs rosbags
``ros``    the node loop vs raw rclpy, realtime timer periods
``signals``  20 SIGINT + 20 SIGTERM to each node under load
``soak``   1,000,000 lockstep samples: memory and rate of the three nodes
``realtime``  10 minutes in realtime at tau = 1 ms
``disk``   the recorder at 10x the loop's rate onto a throttled disk
``extensions``  delay, PD, static friction, quantum: exact vs solve_ivp, the chart with all vs none
``sweep``  the compiled kernel vs numpy vs scalar; Dask on 1 and 2 workers; the 1000 x 1000 grid
``estimator``  accuracy of class, r, fC, t_rest and of the identified m, b, fC against noise and encoders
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
    "signals": ("signals", "bench_signals", "Signals: 20 SIGINT and 20 SIGTERM per node under load "
                "(`sdfric bench signals`)"),
    "soak": ("soak", "bench_soak", "Soak: 1,000,000 lockstep samples (`sdfric bench soak`)"),
    "realtime": ("realtime", "bench_realtime", "Realtime: 10 minutes at tau = 1 ms (`sdfric bench realtime`)"),
    "disk": ("disk", "bench_disk", "Recorder onto a throttled disk (`sdfric bench disk`)"),
    "extensions": ("extensions", "bench_extensions", "Loop extensions: exact vs solve_ivp, chart with all vs none "
                   "(`sdfric bench extensions`)"),
    "sweep": ("sweep", "bench_sweep", "Sweeps: compiled kernel vs numpy vs scalar, Dask on 1 and 2 workers "
              "(`sdfric bench sweep`)"),
    "estimator": ("estimator", "bench_estimator", "Envelope estimator and identification on drive-like data "
                  "(`sdfric bench estimator`)"),
}


def suite(name: str) -> tuple[Callable[[int], str], str]:
    """The benchmark function of a suite (imported on demand: ``ros`` needs rclpy) and its section title."""
    import importlib
    module, function, title = SUITES[name]
    return getattr(importlib.import_module(f"sdfric_ros.bench.{module}"), function), title
