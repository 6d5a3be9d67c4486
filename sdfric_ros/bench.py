"""``sdfric bench``: measured side by side in one run, written as Markdown tables into BENCHMARKS.md.

Timing on shared machines is noisy, so every benchmark reports a ratio of two
things timed in the same run (best of ``--repeat``), never an absolute target.
"""

from __future__ import annotations

import argparse
import platform
import re
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

from sdfric_ros.config import load_config
from sdfric_ros.reference import ode_interval, simulate_ode
from sdfric_ros.simulator import simulate


def best_time(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    """Best wall time of ``repeat`` calls and the last result."""
    best, result = float("inf"), None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def machine_line() -> str:
    import os
    return (f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"numpy {np.__version__}, {time.strftime('%Y-%m-%d')}")


def bench_sim(repeat: int) -> str:
    """Exact simulator vs scipy solve_ivp (DOP853, rtol 1e-12, atol 1e-15, velocity-zero events)."""
    config = load_config()
    rows = []
    for point in config.points.values():
        control = config.control(point)
        t_exact, run = best_time(lambda: simulate(config.disk, control, config.initial, config.duration), repeat)
        t_ode, (ts, xs, vs) = best_time(
            lambda: simulate_ode(config.disk, control, config.initial, config.duration), 1)
        global_dx = float(np.max(np.abs(run.x - xs)))
        # same trajectory: every interval of the ODE started from the exact sampled state
        local_dx = 0.0
        for j in range(run.n_samples - 1):
            if run.v[j] == 0.0 and abs(run.u[j]) <= config.disk.coulomb_friction:
                break
            x1, _ = ode_interval(float(run.x[j]), float(run.v[j]), float(run.u[j]), control.sample_period,
                                 config.disk)
            local_dx = max(local_dx, abs(x1 - float(run.x[j + 1])))
        rows.append((point.name, point.sample_period, point.kp, run.n_samples, run.n_reversals,
                     t_exact, t_ode, t_ode / t_exact, local_dx, global_dx))
    lines = [
        f"Machine: {machine_line()}. Each point: {config.duration:g} s from x0 = {config.initial.position:g} rad "
        "(config/paper.yaml); both simulators stop integrating once the disk sticks for ever. "
        f"Exact: best of {repeat}; solve_ivp: DOP853, rtol 1e-12, atol 1e-15, terminal direction-aware "
        "velocity-zero events, one solve per sampling interval and slip phase.",
        "",
        "| point | tau [s] | kp [N m/rad] | samples | reversals | exact [ms] | solve_ivp [ms] | speed-up | "
        "max abs dx, same trajectory [rad] | max abs dx, free runs [rad] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, tau, kp, n, nrev, te, to, ratio, ldx, gdx in rows:
        lines.append(f"| {name} | {tau:g} | {kp:g} | {n} | {nrev} | {te * 1e3:.2f} | {to * 1e3:.0f} | "
                     f"{ratio:.0f}x | {ldx:.1e} | {gdx:.1e} |")
    lines += [
        "",
        "*Same trajectory*: the ODE solver restarted at every sampling instant from the exact state "
        "(the per-interval error of the two methods). *Free runs*: both integrated on their own from "
        "x0; where the loop is unstable (point B, rho > 1 per sample) the ODE solver's own error is "
        "amplified by rho^n, so the free-run deviation there measures the instability, not the simulator.",
    ]
    return "\n".join(lines)


def replace_section(path: Path, name: str, body: str, title: str) -> None:
    """Replace (or append) the ``<!-- bench:name -->`` section of a Markdown file."""
    start, end = f"<!-- bench:{name} -->", f"<!-- /bench:{name} -->"
    block = f"{start}\n{body}\n{end}"
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    if start in text and end in text:
        text = re.sub(re.escape(start) + r".*?" + re.escape(end), lambda _m: block, text, flags=re.S)
    else:
        text = text.rstrip("\n") + f"\n\n## {title}\n\n{block}\n"
    path.write_text(text)


def bench_ros(repeat: int) -> str:
    """Three-process lockstep rate vs raw rclpy round trips (same run); realtime timer periods at 1 and 4 ms."""
    import statistics
    import tempfile

    from sdfric_ros import harness
    from sdfric_ros.config import package_config_dir
    params = [package_config_dir() / "sdfric.yaml"]
    duration = 6.0  # point A: 3001 samples
    raw, loop = [], []
    with tempfile.TemporaryDirectory(prefix="sdfric_bench_") as tmp:
        for _ in range(max(1, repeat)):
            raw.append(harness.raw_round_trips(3000, log_dir=tmp))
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
        f"Machine: {machine_line()}; rclpy {_rclpy_version()} + Fast DDS, EventsExecutor driven by spin_once, "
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


def _rclpy_version() -> str:
    try:
        from importlib.metadata import version
        return version("ros-jazzy-rclpy")
    except Exception:
        return "?"


BENCHMARKS = {"sim": (bench_sim, "Exact simulator vs solve_ivp with events (`sdfric bench sim`)"),
              "ros": (bench_ros, "ROS 2 node loop: lockstep rate vs raw rclpy, realtime jitter (`sdfric bench ros`)")}


def run(args: argparse.Namespace) -> int:
    fn, title = BENCHMARKS[args.what]
    body = fn(args.repeat)
    print(body)
    if args.markdown:
        replace_section(Path(args.markdown), args.what, body, title)
        print(f"\nwrote section '{args.what}' of {args.markdown}", file=sys.stderr)
    return 0
