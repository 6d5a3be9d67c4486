"""``sdfric bench sweep``: the compiled kernel vs the numpy batch vs the scalar loop; Dask on 1 and 2 workers.

Measured side by side in one run on the paper's (tau, kp) chart ranges:

* the 1000 x 1000 x 3 s grid through the compiled kernel (1 thread and all cores), the numpy reference
  and the scalar simulator (extrapolated from random cells); the 200 x 200 chart grid, plain and with all
  four loop extensions; numba's compile time (a fresh cache) and load time (a warm one), separately;
* ``config/sweep_robust.yaml`` in this process and on a LocalCluster of 1 and 2 workers: speed-up, the
  share of the workers' time not spent in blocks, cell-draw throughput against the in-process run;
* the 1000 x 1000 x 3 s grid as a sweep on 2 workers: its time and each worker's peak memory.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sdfric_ros.bench.common import best_time, machine_line
from sdfric_ros.charts.curves import default_ranges
from sdfric_ros.core.batch import simulate_batch
from sdfric_ros.core.config import load_config, package_config_dir
from sdfric_ros.core.parameters import ControlParameters
from sdfric_ros.core.simulator import simulate

__all__ = ["bench_sweep"]

_FIRST_CALL = """
import time
t0 = time.perf_counter()
from sdfric_ros.core.batch import simulate_batch
simulate_batch(7.58e-5, 1e-4, 1.05e-2, 1e-3, 0.1, 0.4, duration=0.01, threads=1)
print(time.perf_counter() - t0)
"""


def _first_call_seconds(cache: str) -> float:
    """Seconds of a new process's first batch call (import, then compile or load the kernel) with ``cache``."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    out = subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def _grid(config, n: int) -> tuple[np.ndarray, np.ndarray]:
    tau_hi, kp_hi = default_ranges(config)
    tau = np.linspace(tau_hi / 50.0, tau_hi, n)
    kp = np.linspace(kp_hi / n, kp_hi, n)
    return np.meshgrid(tau, kp)


def _scalar_seconds_per_interval(config) -> float:
    """The scalar loop on 60 random cells of the 1000 x 1000 grid: seconds per sampling interval."""
    d = config.disk
    taus, kps = _grid(config, 1000)
    cells = np.random.default_rng(1).choice(taus.size, 60, replace=False)
    t0, scalar_steps = time.perf_counter(), 0
    for c in cells.tolist():
        scalar_steps += simulate(d, ControlParameters(float(taus.flat[c]), float(kps.flat[c])), config.initial,
                                 3.0).n_samples
    return (time.perf_counter() - t0) / scalar_steps


def _extension_times(config, repeat: int) -> tuple[float, float]:
    """The 200 x 200 chart grid with all four extensions: compiled (1 thread) and numpy seconds."""
    d = config.disk
    taus, kps = _grid(config, 200)
    loop = dict(static_friction=1.3 * d.coulomb_friction, kd=2e-5, input_delay=taus * 0.5,
                position_quantum=2 * np.pi / 4096)

    def ext(kernel: str):
        extra = {"threads": 1} if kernel == "compiled" else {}
        return simulate_batch(d.inertia, d.viscous_damping, d.coulomb_friction, taus, kps, config.initial.position,
                              duration=3.0, kernel=kernel, **extra, **loop)
    te1, _ = best_time(lambda: ext("compiled"), repeat)
    ten, _ = best_time(lambda: ext("numpy"), 1)
    return te1, ten


def _kernels(config, repeat: int) -> list[str]:
    d = config.disk
    with tempfile.TemporaryDirectory() as cache:
        cold = _first_call_seconds(cache)
        warm = min(_first_call_seconds(cache) for _ in range(2))
    threads = os.cpu_count() or 1
    rows, rates = [], {}
    for n in (1000, 200):
        taus, kps = _grid(config, n)

        def run(kernel: str, k: int = 1, **loop):
            extra = {"threads": k} if kernel == "compiled" else {}
            return simulate_batch(d.inertia, d.viscous_damping, d.coulomb_friction, taus, kps,
                                  config.initial.position, duration=3.0, kernel=kernel, **extra, **loop)
        t1, res = best_time(lambda: run("compiled", 1), repeat)
        tk, _ = best_time(lambda: run("compiled", threads), repeat)
        tn, _ = best_time(lambda: run("numpy"), 1 if n == 1000 else repeat)
        steps = int(res.n_samples.sum())
        rates[n] = (t1, tk, tn, steps)
        rows.append(f"| {n} x {n} x 3 s, {steps:,} intervals | {tn:.2f} ({tn / steps * 1e9:.0f} ns) | "
                    f"{t1:.2f} ({t1 / steps * 1e9:.1f} ns), **{tn / t1:.1f}x** | "
                    f"{tk:.2f} ({tk / steps * 1e9:.1f} ns), **{tn / tk:.1f}x** |")
    scalar_rate = _scalar_seconds_per_interval(config)
    te1, ten = _extension_times(config, repeat)
    t1_200, _, tn_200, _ = rates[200]
    t1_1000, tk_1000, tn_1000, steps_1000 = rates[1000]
    return [
        "| grid (paper chart ranges) | numpy reference [s] (per interval) | compiled, 1 thread [s] (per interval), "
        f"vs numpy | compiled, {threads} threads [s], vs numpy |",
        "|---|---|---|---|",
        *rows,
        f"| scalar `simulate()` loop (60 random cells of the 1000 x 1000 grid, extrapolated) | "
        f"{scalar_rate * steps_1000:.0f} s ({scalar_rate * 1e9:.0f} ns per interval) | "
        f"compiled 1 thread: {scalar_rate * steps_1000 / t1_1000:.0f}x faster | |",
        "",
        f"Target: >= 10x the numpy batch on the 1000 x 1000 x 3 s grid: "
        f"{'met' if tn_1000 / tk_1000 >= 10 else 'NOT met'} with {threads} threads ({tn_1000 / tk_1000:.1f}x), "
        f"{'met' if tn_1000 / t1_1000 >= 10 else 'not met'} on one thread ({tn_1000 / t1_1000:.1f}x). "
        f"Trajectories: the scalar simulator's bit for bit (test/test_batch_compiled.py).",
        "",
        f"Compile time (numba, `cache=True`): a new process's first batch call takes {cold:.1f} s with an empty "
        f"cache (import + compile) and {warm:.2f} s once the cache holds the kernel (import + load) -- "
        "what every Dask worker and every rerun pays.",
        "",
        f"The 200 x 200 chart grid with all four extensions (fS = 1.3 fC, kd = 2e-5, delay tau/2, 4096 counts/rev) "
        f"vs none, one thread: compiled {te1:.2f} s vs {t1_200:.2f} s = **{te1 / t1_200:.2f}x** the plain loop "
        f"(numpy reference: {ten:.2f} s vs {tn_200:.2f} s = {ten / tn_200:.2f}x).",
    ]


def _spec_path() -> Path:
    return package_config_dir() / "sweep_robust.yaml"


def _dask(tmp: Path) -> list[str]:
    from sdfric_ros.sweep import load_spec, spec_from_mapping
    from sdfric_ros.sweep.engine import run_in_process, run_sweep
    spec = load_spec(_spec_path())
    runs = spec.shape[0] * spec.shape[1] * spec.draws
    local = run_in_process(spec, tmp / "in_process.zarr")
    one = run_sweep(spec, tmp / "one.zarr", workers=1)
    two = run_sweep(spec, tmp / "two.zarr", workers=2)
    tau_hi, kp_hi = default_ranges(load_config())
    big = spec_from_mapping({"point": "A", "duration": 3.0, "axes": {
        "sample_period": {"linear": [tau_hi / 50, tau_hi], "n": 1000},
        "kp": {"linear": [kp_hi / 1000, kp_hi], "n": 1000}}})
    grid = run_sweep(big, tmp / "grid.zarr", workers=2)
    mib = [p / 2**20 for p in grid.peak_rss_bytes]
    rows = ["| run | blocks | wall [s] | of it start-up [s] | in blocks [s] | not in blocks after start-up | "
            "runs per second | vs in-process |", "|---|---|---|---|---|---|---|---|"]
    for name, r in (("in this process (`--in-process`)", local), ("LocalCluster, 1 worker", one),
                    ("LocalCluster, 2 workers", two)):
        rows.append(f"| {name} | {r.computed} | {r.seconds:.2f} | {r.startup_seconds:.2f} | {r.work_seconds:.2f} | "
                    f"{r.overhead_share:.1%} | {runs / r.seconds:,.0f} | {local.seconds / r.seconds:.2f}x |")
    return [
        f"`config/sweep_robust.yaml`: {spec.shape[0]} x {spec.shape[1]} cells x {spec.draws} draws x "
        f"{spec.duration:g} s = {runs:,} runs in {local.blocks} blocks of {' x '.join(map(str, local.chunks))} cells "
        "(wall time includes starting the cluster and the workers' first kernel load).",
        "",
        *rows,
        "",
        f"2 workers vs 1: **{one.seconds / two.seconds:.2f}x** (block time {one.work_seconds:.1f} s vs "
        f"{two.work_seconds:.1f} s: this machine's 2 vCPUs share one core's execution units, so 2 workers do not "
        "double). 'not in blocks' is 1 - (seconds in blocks) / ((wall - start-up) x workers): Dask's per-task "
        "scheduling, each worker's first kernel load (~0.6 s), idle workers at the end.",
        "",
        f"The 1000 x 1000 x 3 s grid as a sweep on 2 workers ({grid.computed} blocks of "
        f"{' x '.join(map(str, grid.chunks))}): **{grid.seconds:.1f} s** wall ({grid.startup_seconds:.1f} s start-up), "
        f"{grid.work_seconds:.1f} s in blocks ({grid.overhead_share:.1%} of the workers' time elsewhere); "
        f"peak memory per worker {', '.join(f'{m:.0f}' for m in mib)} MiB (resident set, the interpreter, numpy, "
        "numba and Dask included).",
    ]


def bench_sweep(repeat: int) -> str:
    config = load_config()
    head = [f"Machine: {machine_line()} (shared: other jobs may run concurrently; the ratios are measured side by "
            "side in this run).", ""]
    kernels = _kernels(config, max(1, min(repeat, 2)))
    with tempfile.TemporaryDirectory() as tmp:
        dask = _dask(Path(tmp))
    return "\n".join(head + ["### Kernels", ""] + kernels + ["", "### Dask", ""] + dask)

