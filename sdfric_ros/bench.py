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
        local_dx = local_rel = 0.0
        for j in range(run.n_samples - 1):
            if run.v[j] == 0.0 and abs(run.u[j]) <= config.disk.coulomb_friction:
                break
            x1, _ = ode_interval(float(run.x[j]), float(run.v[j]), float(run.u[j]), control.sample_period,
                                 config.disk)
            dx = abs(x1 - float(run.x[j + 1]))
            local_dx = max(local_dx, dx)
            local_rel = max(local_rel, dx / max(1.0, abs(float(run.x[j + 1]))))
        rows.append((point.name, point.sample_period, point.kp, run.n_samples, run.n_reversals,
                     float(np.max(np.abs(run.x))), t_exact, t_ode, t_ode / t_exact, local_dx, local_rel,
                     global_dx))
    lines = [
        f"Machine: {machine_line()}. Each point: {config.duration:g} s from x0 = {config.initial.position:g} rad "
        "(config/paper.yaml); both simulators stop integrating once the disk sticks for ever. "
        f"Exact: best of {repeat}; solve_ivp: DOP853, rtol 1e-12, atol 1e-15, terminal direction-aware "
        "velocity-zero events, one solve per sampling interval and slip phase.",
        "",
        "| point | tau [s] | kp [N m/rad] | samples | reversals | max abs x [rad] | exact [ms] | "
        "solve_ivp [ms] | speed-up | max abs dx, same trajectory [rad] | same, / max(1 rad, abs x) | "
        "max abs dx, free runs [rad] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, tau, kp, n, nrev, xmax, te, to, ratio, ldx, lrel, gdx in rows:
        lines.append(f"| {name} | {tau:g} | {kp:g} | {n} | {nrev} | {xmax:.3g} | {te * 1e3:.2f} | "
                     f"{to * 1e3:.0f} | {ratio:.0f}x | {ldx:.1e} | {lrel:.1e} | {gdx:.1e} |")
    lines += [
        "",
        "*Same trajectory*: the ODE solver restarted at every sampling instant from the exact state "
        "(the per-interval error of the two methods). *Free runs*: both integrated on their own from "
        "x0; where the loop is unstable (point B, rho > 1 per sample) the ODE solver's own error is "
        "amplified by rho^n, so the free-run deviation there measures the instability, not the simulator. "
        "At B the angle grows past 6,000 rad in 5 s; the spacing of doubles there is ~1e-12 rad, so the "
        "absolute 1e-12 rad target is met relative to max(1 rad, |x|) (the next column), not absolutely.",
    ]
    return "\n".join(lines)


def bench_chart(repeat: int, *, grid: int = 200, duration: float = 3.0, n_scalar: int = 400) -> str:
    """The simulated chart (200 x 200 cells, 3 s each) vs the scalar simulator's loop over the same cells.

    The batch simulator is timed on the whole grid, once as the chart runs it
    (growing cells stop when detected) and once without that stop (the same work
    as the scalar loop); the scalar loop runs a uniform random subsample of
    ``n_scalar`` cells and is extrapolated to the grid.
    """
    from sdfric_ros import plots
    from sdfric_ros.batch import REST, simulate_batch
    from sdfric_ros.parameters import ControlParameters

    config = load_config()
    d = config.disk
    tau_hi, kp_hi = plots.default_ranges(config)
    tau = np.linspace(tau_hi / 50.0, tau_hi, grid)
    kp = np.linspace(kp_hi / grid, kp_hi, grid)
    taus, kps = np.meshgrid(tau, kp)
    x0, v0 = config.initial.position, config.initial.velocity

    from sdfric_ros.progress import Progress
    bar = Progress("bench chart")  # drawn on a terminal only

    def batch(stop: bool):
        bar.stage("bench chart: batch" + ("" if stop else " (no growth stop)"))
        return simulate_batch(d.inertia, d.viscous_damping, d.coulomb_friction, taus, kps, x0, v0,
                              duration=duration, stop_growing=stop, progress=bar)

    t_chart, res = best_time(lambda: batch(True), repeat)
    t_full, res_full = best_time(lambda: batch(False), 1)
    t_draw, chart = best_time(lambda: plots.chart_simulated(config, grid=grid, duration=duration), 1)
    rng = np.random.default_rng(0)
    cells = rng.choice(grid * grid, size=min(n_scalar, grid * grid), replace=False)
    t0 = time.perf_counter()
    mismatch = 0
    bar.stage("bench chart: scalar loop")
    for k, c in enumerate(cells.tolist()):
        bar(k / cells.size)
        i, j = divmod(c, grid)
        run = simulate(d, ControlParameters(float(tau[j]), float(kp[i])), config.initial, duration)
        mismatch += run.at_rest != (res_full.outcome[i, j] == REST)
    t_sub = time.perf_counter() - t0
    bar.close()
    t_scalar = t_sub * grid * grid / cells.size
    steps = int(np.sum(res_full.n_samples))
    counts = chart.data["counts"]
    lines = [
        f"Machine: {machine_line()} (shared: other jobs ran concurrently, so only the ratios are meaningful). "
        f"Grid {grid} x {grid} = {grid * grid} cells, tau in [{tau[0] * 1e3:g}, {tau[-1] * 1e3:g}] ms, "
        f"kp in [{kp[0]:.3g}, {kp[-1]:.3g}] N m/rad, {duration:g} s per cell from x0 = {x0:g} rad "
        f"(config/paper.yaml); {steps:,} sampling intervals in all without the growth stop.",
        "",
        "| what | wall time [s] | vs scalar loop |",
        "|---|---|---|",
        f"| batch simulator, as the chart runs it (growing cells stop when detected), best of {repeat} | "
        f"{t_chart:.2f} | {t_scalar / t_chart:.0f}x faster |",
        f"| batch simulator, every cell the full {duration:g} s (same work as the scalar loop) | {t_full:.2f} | "
        f"{t_scalar / t_full:.0f}x faster |",
        f"| `sdfric chart --kind simulated` work: batch + analytic limits + drawing | {t_draw:.2f} | "
        f"{t_scalar / t_draw:.0f}x faster |",
        f"| scalar `simulate()` loop, extrapolated from {cells.size} random cells ({t_sub:.2f} s) | "
        f"{t_scalar:.1f} | 1x |",
        "",
        f"Target: the chart in <= 30 s on this 2-core machine: {'met' if t_draw <= 30 else 'NOT met'} "
        f"({t_draw:.1f} s). Outcomes: {counts['rest']} rest, {counts['growing']} growing, "
        f"{counts['undecided']} undecided; the scalar simulator's rest verdict differed from the batch's in "
        f"{mismatch} of {cells.size} sampled cells.",
        "",
        *[f"- {n}" for n in chart.notes[1:]],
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
              "chart": (bench_chart, "Simulated chart: batch vs scalar simulator (`sdfric bench chart`)"),
              "bag": (bench_bag, "Bag record and analyze throughput vs rosbags (`sdfric bench bag`)"),
              "ros": (bench_ros, "ROS 2 loop: lockstep vs raw rclpy, realtime timer periods (`sdfric bench ros`)")}


def run(args: argparse.Namespace) -> int:
    fn, title = BENCHMARKS[args.what]
    body = fn(args.repeat)
    print(body)
    if args.markdown:
        replace_section(Path(args.markdown), args.what, body, title)
        print(f"\nwrote section '{args.what}' of {args.markdown}", file=sys.stderr)
    return 0
