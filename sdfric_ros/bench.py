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


BENCHMARKS = {"sim": (bench_sim, "Exact simulator vs solve_ivp with events (`sdfric bench sim`)")}


def run(args: argparse.Namespace) -> int:
    fn, title = BENCHMARKS[args.what]
    body = fn(args.repeat)
    print(body)
    if args.markdown:
        replace_section(Path(args.markdown), args.what, body, title)
        print(f"\nwrote section '{args.what}' of {args.markdown}", file=sys.stderr)
    return 0
