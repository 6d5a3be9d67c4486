"""``sdfric bench chart``: the 200 x 200 simulated chart, batch vs scalar simulator."""

from __future__ import annotations

import time

import numpy as np

from sdfric_ros.bench.common import best_time, machine_line
from sdfric_ros.charts.curves import default_ranges
from sdfric_ros.charts.stability import chart_simulated
from sdfric_ros.core.batch import REST, simulate_batch
from sdfric_ros.core.config import load_config
from sdfric_ros.core.parameters import ControlParameters
from sdfric_ros.core.progress import Progress
from sdfric_ros.core.simulator import simulate

__all__ = ["bench_chart"]


def _scalar_subsample(config, tau: np.ndarray, kp: np.ndarray, outcome: np.ndarray, duration: float,
                      n_scalar: int, bar: Progress) -> tuple[np.ndarray, float, int]:
    """The scalar simulator on ``n_scalar`` random cells: the cells, the time taken, the rest-verdict mismatches."""
    grid = tau.size
    cells = np.random.default_rng(0).choice(grid * grid, size=min(n_scalar, grid * grid), replace=False)
    t0 = time.perf_counter()
    mismatch = 0
    for k, c in enumerate(cells.tolist()):
        bar(k / cells.size)
        i, j = divmod(c, grid)
        run = simulate(config.disk, ControlParameters(float(tau[j]), float(kp[i])), config.initial, duration)
        mismatch += run.at_rest != (outcome[i, j] == REST)
    return cells, time.perf_counter() - t0, mismatch


def bench_chart(repeat: int, *, grid: int = 200, duration: float = 3.0, n_scalar: int = 400) -> str:
    """The simulated chart (200 x 200 cells, 3 s each) vs the scalar simulator's loop over the same cells.

    The batch simulator is timed on the whole grid, once as the chart runs it
    (growing cells stop when detected) and once without that stop (the same work
    as the scalar loop); the scalar loop runs a uniform random subsample of
    ``n_scalar`` cells and is extrapolated to the grid.
    """
    config = load_config()
    d = config.disk
    tau_hi, kp_hi = default_ranges(config)
    tau = np.linspace(tau_hi / 50.0, tau_hi, grid)
    kp = np.linspace(kp_hi / grid, kp_hi, grid)
    taus, kps = np.meshgrid(tau, kp)
    x0, v0 = config.initial.position, config.initial.velocity

    bar = Progress("bench chart")  # drawn on a terminal only

    def batch(stop: bool):
        bar.stage("bench chart: batch" + ("" if stop else " (no growth stop)"))
        return simulate_batch(d.inertia, d.viscous_damping, d.coulomb_friction, taus, kps, x0, v0,
                              duration=duration, stop_growing=stop, progress=bar)

    t_chart, res = best_time(lambda: batch(True), repeat)
    t_full, res_full = best_time(lambda: batch(False), 1)
    t_draw, chart = best_time(lambda: chart_simulated(config, grid=grid, duration=duration), 1)
    bar.stage("bench chart: scalar loop")
    cells, t_sub, mismatch = _scalar_subsample(config, tau, kp, res_full.outcome, duration, n_scalar, bar)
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
