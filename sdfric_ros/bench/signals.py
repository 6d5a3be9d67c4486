"""``sdfric bench signals``: 20 SIGINT and 20 SIGTERM to each node while the loop runs, under CPU load.

Each stop is one :func:`sdfric_ros.ros.harness.signal_stops` trial: the three
nodes run, two busy processes load the two cores, one node gets the signal,
its exit (time, status, log) is checked, and it is started again.  Half the
rounds run in sim mode, half in realtime.  What ``make test`` checks on 12 + 6
stops, here on 240.
"""

from __future__ import annotations

import statistics
import tempfile
from pathlib import Path

from sdfric_ros.bench.common import machine_line, package_version
from sdfric_ros.core.config import package_config_dir

__all__ = ["bench_signals"]

ROUNDS = 20  # per node and signal, split over the two time modes


def bench_signals(repeat: int) -> str:
    """Stop every node 20 times with each signal (``repeat`` is not used: one long run)."""
    from sdfric_ros.ros import harness
    params = [package_config_dir() / "sdfric.yaml"]
    stops: list = []
    with tempfile.TemporaryDirectory(prefix="sdfric_bench_") as tmp, harness.CpuLoad(2):
        for mode in ("sim", "realtime"):
            stops += harness.signal_stops(params, ROUNDS // 2, log_dir=Path(tmp) / mode, time_mode=mode)
    lines = [f"Machine: {machine_line()}; rclpy {package_version('ros-jazzy-rclpy')}. Two busy processes load "
             "the 2 cores throughout. Each stop: the loop runs (plant, controller, monitor; point A), one node "
             f"gets the signal, then it is started again. {ROUNDS // 2} rounds in sim mode and {ROUNDS // 2} in "
             "realtime mode; a stop is *ok* when the process was gone within 1 s with status 0 and its log has "
             "no traceback and no FATAL. Times from the signal until the process was gone (a pidfd); *own end*: "
             "until its main thread had ended (exit called, its code done; the kernel then still tears the "
             "address space down).",
             "",
             "| node | signal | stops | ok | exit status 0 | clean log | median [s] | max [s] | own end max [s] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for node in ("plant", "controller", "monitor"):
        for sig in ("SIGINT", "SIGTERM"):
            rows = [s for s in stops if s.node == node and s.signal == sig]
            secs = [s.seconds for s in rows]
            lines.append(f"| {node} | {sig} | {len(rows)} | {sum(s.ok for s in rows)} | "
                         f"{sum(s.returncode == 0 for s in rows)} | {sum(s.clean for s in rows)} | "
                         f"{statistics.median(secs):.3f} | {max(secs):.3f} | "
                         f"{max(s.exit_seconds for s in rows):.3f} |")
    bad = [s for s in stops if not s.ok]
    lines += ["", f"Total: {len(stops) - len(bad)} of {len(stops)} stops ok."]
    for s in bad[:5]:
        lines.append(f"- not ok: {s.node} {s.signal} ({s.time_mode}): gone after {s.seconds:.3f} s, own end "
                     f"{s.exit_seconds:.3f} s, status {s.returncode}, clean log {s.clean}")
    return "\n".join(lines)
