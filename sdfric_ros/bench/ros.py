"""``sdfric bench ros``: the three-process lockstep vs raw rclpy round trips; realtime timer periods."""

from __future__ import annotations

import statistics
import tempfile

from sdfric_ros.bench.common import machine_line, package_version
from sdfric_ros.core.config import package_config_dir
from sdfric_ros.ros import harness
from sdfric_ros.ros.echo import raw_round_trips

__all__ = ["bench_ros"]


def bench_ros(repeat: int) -> str:
    """Three-process lockstep rate vs raw rclpy round trips (same run); realtime timer periods at 1 and 4 ms."""
    params = [package_config_dir() / "sdfric.yaml"]
    duration = 6.0  # point A: 3001 samples
    raw, loop = [], []
    with tempfile.TemporaryDirectory(prefix="sdfric_bench_") as tmp:
        for _ in range(max(1, repeat)):
            raw.append(raw_round_trips(3000, log_dir=tmp))
            run = harness.run_loop(params, duration, log_dir=tmp, collect_states=False)
            plant = next(v for k, v in run.status.items() if k.startswith("plant:"))
            if not run.completed or run.monitor.get("n_samples") != plant["sample"] + 1:
                raise RuntimeError("the lockstep run did not complete")
            loop.append(float(plant["samples_per_second"]))
        realtime = []
        for tau in (1e-3, 4e-3):
            st = harness.run_realtime(params, 3.0, overrides={"sample_period": tau}, log_dir=tmp)
            realtime.append((tau, next(v for k, v in st.items() if k.startswith("controller:"))))
    best_raw, best_loop = max(raw), max(loop)
    lines = [
        f"Machine: {machine_line()}; rclpy {package_version('ros-jazzy-rclpy')} + Fast DDS, EventsExecutor driven by spin_once, "
        "reliable QoS, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST. Shared 2-core VM: other jobs run at the same "
        "time, so the rates vary from run to run by a factor up to ~2; both rates of a row are measured "
        "back to back.",
        "",
        f"Lockstep: plant + controller + monitor as three processes (sim mode, point A, {duration:g} s "
        f"simulated = {int(duration / 2e-3) + 1} samples; the plant's samples/s over steady-clock time from "
        "sample 0 to the last sample; the monitor saw every sample). Raw: one process publishes a "
        "Float64MultiArray, an echo process answers it, 3000 round trips (the floor of one lockstep step).",
        "",
        "| run | lockstep [samples/s] | raw round trips [1/s] | lockstep / raw |",
        "|---|---|---|---|",
    ]
    for i, (lr, rr) in enumerate(zip(loop, raw), 1):
        lines.append(f"| {i} | {lr:.0f} | {rr:.0f} | {100 * lr / rr:.0f} % |")
    lines += [f"| median | {statistics.median(loop):.0f} | {statistics.median(raw):.0f} | "
              f"{100 * statistics.median(loop) / statistics.median(raw):.0f} % |",
              f"| best of each | {best_loop:.0f} | {best_raw:.0f} | {100 * best_loop / best_raw:.0f} % |",
              "",
              "Realtime mode (plant + controller + monitor; the controller's last status after 3 s of wall time "
              "from its first command, counted from the controller's start; wall-clock timer at tau; plant "
              "publish_period 0.5 ms; late = period > 1.5 tau; missed = ticks that should have happened in "
              "late periods; stale = the state used was older than tau):",
              "",
              "| tau [ms] | ticks | period mean [ms] | p99 [ms] | max [ms] | late ticks | missed ticks | "
              "stale states |",
              "|---|---|---|---|---|---|---|---|"]
    for tau, c in realtime:
        def ms(key: str) -> str:
            value = c.get(key)
            return "-" if value is None else f"{1e3 * float(value):.3f}"
        lines.append(f"| {tau * 1e3:g} | {c.get('ticks')} | {ms('period_mean')} | {ms('period_p99')} | "
                     f"{ms('period_max')} | {c.get('late_ticks')} | {c.get('missed_ticks')} | "
                     f"{c.get('stale_states')} |")
    return "\n".join(lines)
