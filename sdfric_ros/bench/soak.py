"""``sdfric bench soak``: 1,000,000 lockstep samples; the memory of the three nodes and the rate over the run.

The three executables run point A in sim mode (no collector reads the loop's
topics: only /diagnostics).  Every 5 s the resident set size of each process
(``/proc``) and the plant's sample count are taken.  The first 100,000 samples
are the warm-up; growth is the last RSS minus the RSS at the end of the warm-up.
The rate is compared between the first and the last tenth of the run after the
warm-up, and the rate of every tenth is listed.
"""

from __future__ import annotations

import tempfile
import time
from typing import Sequence

from sdfric_ros.bench.common import machine_line, package_version
from sdfric_ros.core.config import package_config_dir

__all__ = ["bench_soak", "Watcher"]

SAMPLES = 1_000_000
WARM_UP = 100_000
SAMPLE_PERIOD = 2e-3  # point A
EVERY = 2.0  # s between memory samples


class Watcher:
    """Samples (time, plant sample, RSS of each process) every ``every`` seconds (a ``watch`` of the harness)."""

    def __init__(self, every: float = EVERY) -> None:
        self.every = every
        self.rows: list[tuple[float, int | None, dict[str, int | None]]] = []
        self._next = 0.0

    def __call__(self, procs: Sequence, collector) -> None:
        from sdfric_ros.ros.harness import rss_bytes
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + self.every
        plant = next((v for k, v in collector.status.items() if k.startswith("plant:")), {})
        self.rows.append((now, plant.get("sample"), {p.name: rss_bytes(p.popen.pid) for p in procs}))


def _rate(rows: list, lo: int, hi: int) -> float:
    """Samples per second between the rows whose sample count is nearest ``lo`` and ``hi``."""
    with_sample = [r for r in rows if r[1] is not None]
    a = min(with_sample, key=lambda r: abs(r[1] - lo))
    b = min(with_sample, key=lambda r: abs(r[1] - hi))
    return (b[1] - a[1]) / (b[0] - a[0]) if b[0] > a[0] else float("nan")


def bench_soak(repeat: int, samples: int = SAMPLES, warm_up: int = WARM_UP) -> str:
    """One run of ``samples`` samples (``repeat`` is not used)."""
    from sdfric_ros.ros import harness
    watcher = Watcher()
    duration = (samples - 1) * SAMPLE_PERIOD
    with tempfile.TemporaryDirectory(prefix="sdfric_bench_") as tmp:
        t0 = time.monotonic()
        run = harness.run_loop([package_config_dir() / "sdfric.yaml"], duration, log_dir=tmp,
                               collect_states=False, timeout=6 * 3600, watch=watcher)
        wall = time.monotonic() - t0
    plant = next((v for k, v in run.status.items() if k.startswith("plant:")), {})
    if not run.completed or run.monitor.get("n_samples") != samples:
        raise RuntimeError(f"the soak run did not complete: {plant} {run.monitor.get('n_samples')}")
    rows = [r for r in watcher.rows if r[1] is not None]
    warm = min(rows, key=lambda r: abs(r[1] - warm_up))
    last = rows[-1]
    span = last[1] - warm[1]
    tenths = [_rate(rows, warm[1] + k * span // 10, warm[1] + (k + 1) * span // 10) for k in range(10)]
    first_rate, last_rate = tenths[0], tenths[-1]
    lines = [f"Machine: {machine_line()}; rclpy {package_version('ros-jazzy-rclpy')}. Plant, controller and "
             f"monitor (three processes) in sim mode at point A: {samples:,} samples "
             f"({duration:,.0f} s simulated) in {wall:.0f} s of wall time; the monitor saw every sample "
             f"(n_samples = {run.monitor.get('n_samples'):,}). RSS from /proc every {EVERY:g} s; warm-up = the "
             f"first {warm_up:,} samples.",
             "",
             "| process | RSS after warm-up [MB] | RSS at the end [MB] | max [MB] | growth after warm-up [MB] |",
             "|---|---|---|---|---|"]
    for name in ("plant", "controller", "monitor"):
        series = [r[2].get(name) for r in rows if r[1] >= warm[1] and r[2].get(name)]
        start, end = warm[2].get(name) or series[0], series[-1]
        lines.append(f"| {name} | {start / 1e6:.1f} | {end / 1e6:.1f} | {max(series) / 1e6:.1f} | "
                     f"{(end - start) / 1e6:+.2f} |")
    lines += ["",
              f"Rate after warm-up: first tenth {first_rate:.0f} samples/s, last tenth {last_rate:.0f} samples/s "
              f"({100 * (last_rate / first_rate - 1):+.1f} %); whole run {plant.get('samples_per_second', 0):.0f} "
              "samples/s (the plant's count).",
              "",
              "Rate of each tenth after warm-up [samples/s] (a drift would rise or fall steadily; the shared host "
              "moves by itself): " + ", ".join(f"{r:.0f}" for r in tenths) + "."]
    return "\n".join(lines)
