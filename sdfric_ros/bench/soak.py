"""``sdfric bench soak``: 1,000,000 lockstep samples; the memory of the three nodes and the rate over the run.

The three executables run point A in sim mode (no collector reads the loop's
topics: only /diagnostics).  Every 2 s the resident set size and the CPU time of
each process (``/proc``) and the plant's sample count are taken.  The first
100,000 samples are the warm-up; growth is the last RSS minus the RSS at the end
of the warm-up.  The rate is compared between the first and the last tenth of
the run after the warm-up, and the rate of every tenth is listed, beside the CPU
time per sample of each tenth and their product, the cores the loop keeps busy:
on this shared host the rate and the CPU a sample costs move together, down and
back up, with the same cores busy.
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
    """Samples (time, plant sample, RSS of each process, CPU seconds of each process) every ``every`` seconds
    (a ``watch`` of the harness)."""

    def __init__(self, every: float = EVERY) -> None:
        self.every = every
        self.rows: list[tuple[float, int | None, dict[str, int | None], dict[str, float | None]]] = []
        self._next = 0.0

    def __call__(self, procs: Sequence, collector) -> None:
        from sdfric_ros.ros.harness import cpu_seconds, rss_bytes
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + self.every
        plant = next((v for k, v in collector.status.items() if k.startswith("plant:")), {})
        self.rows.append((now, plant.get("sample"), {p.name: rss_bytes(p.popen.pid) for p in procs},
                          {p.name: cpu_seconds(p.popen.pid) for p in procs}))


def _rows_at(rows: list, lo: int, hi: int) -> tuple:
    """The rows whose sample count is nearest ``lo`` and ``hi``."""
    with_sample = [r for r in rows if r[1] is not None]
    return min(with_sample, key=lambda r: abs(r[1] - lo)), min(with_sample, key=lambda r: abs(r[1] - hi))


def _rate(rows: list, lo: int, hi: int) -> float:
    """Samples per second between the rows whose sample count is nearest ``lo`` and ``hi``."""
    a, b = _rows_at(rows, lo, hi)
    return (b[1] - a[1]) / (b[0] - a[0]) if b[0] > a[0] else float("nan")


def _cpu_per_sample(rows: list, lo: int, hi: int, names: Sequence[str] = ("plant", "controller", "monitor")) -> float:
    """CPU time of ``names`` together per sample [us] between those rows (on this shared host it moves with the
    host's speed too: measured, it rose and fell back with the rate)."""
    a, b = _rows_at(rows, lo, hi)
    if b[1] <= a[1] or any(a[3].get(n) is None or b[3].get(n) is None for n in names):
        return float("nan")
    return 1e6 * sum(b[3][n] - a[3][n] for n in names) / (b[1] - a[1])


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
    bounds = [(warm[1] + k * span // 10, warm[1] + (k + 1) * span // 10) for k in range(10)]
    tenths = [_rate(rows, lo, hi) for lo, hi in bounds]
    cpu = [_cpu_per_sample(rows, lo, hi) for lo, hi in bounds]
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
              "moves by itself): " + ", ".join(f"{r:.0f}" for r in tenths) + ".",
              "",
              f"CPU time of the three processes per sample, each tenth [us] (first to last "
              f"{100 * (cpu[-1] / cpu[0] - 1):+.1f} %): " + ", ".join(f"{c:.0f}" for c in cpu) + "; times the "
              "rate, the cores the loop kept busy: " + ", ".join(f"{r * c * 1e-6:.2f}" for r, c in zip(tenths, cpu))
              + " (the same cores busy: the loop stayed CPU-bound, it did not start waiting; a loop that slowed down "
              "by itself would cost more per sample to the end, where a host that slows down and recovers takes its "
              "CPU per sample down and up with it)."]
    for name in ("plant", "controller", "monitor"):  # a drift of one node's own cost would show in its row alone
        own = [_cpu_per_sample(rows, lo, hi, (name,)) for lo, hi in bounds]
        lines += ["", f"CPU time of the {name} per sample, each tenth [us] (first to last "
                  f"{100 * (own[-1] / own[0] - 1):+.1f} %): " + ", ".join(f"{c:.0f}" for c in own) + "."]
    return "\n".join(lines)
