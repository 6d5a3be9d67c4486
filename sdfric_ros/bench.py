"""``sdfric bench``: measured side by side in one run, written as Markdown tables into BENCHMARKS.md.

Timing on shared machines is noisy, so every benchmark reports a ratio of two
things timed in the same run (best of ``--repeat``), never an absolute target.
"""

from __future__ import annotations

import argparse
import math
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


def bench_bag(repeat: int, n: int = 1_000_000) -> str:
    """Record and analyze throughput on a 1,000,000-message JointState bag, beside rosbags on the same bag."""
    import tempfile

    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from sdfric_ros.analyze import analyze_bag
    from sdfric_ros.bag import JOINT_STATE, BagWriter, joint_state_encoder

    # a 1 kHz joint-state stream of a disk ringing down with a constant decrement (Coulomb-like), 1000 s
    t = np.arange(n) * 1e-3
    x = np.maximum(0.4 - 5e-4 * np.floor(t / 0.05), 0.0) * np.cos(2 * np.pi * t / 0.1)
    encode = joint_state_encoder(("disk_joint",))
    messages = [encode(ti, (xi,), (0.0,), (0.0,)) for ti, xi in zip(t.tolist(), x.tolist())]
    stamps = [k * 1_000_000 for k in range(n)]
    rows = []
    with tempfile.TemporaryDirectory(prefix="sdfric-bench-bag-") as tmp:
        bags = {}
        for compression in ("zstd", "none"):
            best_total = best_enqueue = math.inf
            for _ in range(max(1, repeat)):
                t0 = time.perf_counter()
                w = BagWriter(tmp, compression=compression)
                w.add_topic("/joint_states", JOINT_STATE)
                write = w.write
                for stamp, data in zip(stamps, messages):
                    write("/joint_states", data, stamp)
                t1 = time.perf_counter()
                w.close()
                t2 = time.perf_counter()
                if w.error is not None:
                    raise w.error
                best_enqueue, best_total = min(best_enqueue, t1 - t0), min(best_total, t2 - t0)
                bags[compression] = w.path
            size = w.mcap_path.stat().st_size
            rows.append((f"record, {compression}: BagWriter.write ... close (summary, metadata.yaml on disk)",
                         n / best_total, f"{size / 1e6:.1f} MB; the caller's write() alone: "
                                         f"{n / best_enqueue:,.0f} msg/s"))
        path = bags["zstd"]
        t_an, result = best_time(lambda: analyze_bag(path), repeat)
        assert result.n_messages == n
        rows.append(("sdfric analyze (read + CDR decode + envelope estimate + sampling stats), zstd bag",
                     n / t_an, f"verdict {result.estimate.envelope}, {len(result.estimate.amplitudes)} half-cycles"))
        typestore = get_typestore(Stores.ROS2_JAZZY)

        def rosbags_read() -> int:
            with AnyReader([path], default_typestore=typestore) as reader:
                return sum(1 for _ in reader.messages())

        def rosbags_deserialize() -> float:
            last = 0.0
            with AnyReader([path], default_typestore=typestore) as reader:
                for conn, _, raw in reader.messages():
                    last = reader.deserialize(raw, conn.msgtype).position[0]
            return last

        t_read, count = best_time(rosbags_read, repeat)
        assert count == n
        t_des, _ = best_time(rosbags_deserialize, repeat)
        rows.append(("rosbags AnyReader: read only (raw bytes)", n / t_read, "same bag"))
        rows.append(("rosbags AnyReader: read + deserialize every message", n / t_des, "same bag; no estimation"))
    lines = [
        f"Machine: {machine_line()}. {n:,} sensor_msgs/JointState messages (one joint, 1 kHz stamps, "
        f"{len(messages[0])} bytes CDR each); best of {max(1, repeat)} per row, all in one run. Targets (issue 4): record "
        ">= 50,000 msg/s; analyze at least as fast as rosbags deserialization alone.",
        "",
        "| what | messages/s | notes |",
        "|---|---|---|",
    ]
    lines += [f"| {what} | {rate:,.0f} | {note} |" for what, rate, note in rows]
    lines += ["", f"analyze / rosbags read+deserialize: {t_des / t_an:.1f}x; "
                  f"analyze / rosbags read only: {t_read / t_an:.2f}x."]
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


BENCHMARKS = {"sim": (bench_sim, "Exact simulator vs solve_ivp with events (`sdfric bench sim`)"),
              "bag": (bench_bag, "Bag record and analyze throughput vs rosbags (`sdfric bench bag`)")}


def run(args: argparse.Namespace) -> int:
    fn, title = BENCHMARKS[args.what]
    body = fn(args.repeat)
    print(body)
    if args.markdown:
        replace_section(Path(args.markdown), args.what, body, title)
        print(f"\nwrote section '{args.what}' of {args.markdown}", file=sys.stderr)
    return 0
