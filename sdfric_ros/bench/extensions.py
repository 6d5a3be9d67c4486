"""``sdfric bench extensions``: the loop's extensions (delay, PD, static friction, quantum) in the exact simulators.

Two measurements side by side in one run: the exact scalar simulator against scipy ``solve_ivp`` with
events on the same trajectories, each extension alone and all together; and the 200 x 200 simulated
chart's batch simulation with all extensions against the plain loop's on the same grid.
"""

from __future__ import annotations

import math

import numpy as np

from sdfric_ros.bench.common import best_time, machine_line
from sdfric_ros.charts.curves import default_ranges, simulate_grid
from sdfric_ros.charts.stability import chart_simulated
from sdfric_ros.core.config import load_config
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState
from sdfric_ros.core.reference import ode_interval, simulate_ode
from sdfric_ros.core.simulator import simulate

__all__ = ["bench_extensions", "VARIANTS"]

_Q = 2 * math.pi / 2**14
#: The loops timed: (name, static friction [N m] or None, control overrides), all at point A (tau = 2 ms,
#: kp = 0.5 N m/rad) from 0.4 rad.
VARIANTS = (
    ("point A (the paper's loop)", None, {}),
    ("A, input delay 0.1 tau", None, {"input_delay": 2e-4}),
    ("A, PD kd = 0.5 b", None, {"kd": 5e-5}),
    ("A, static friction 1.2 fC", 1.26e-2, {}),
    ("A, encoder 2^14 counts/rev", None, {"position_quantum": _Q}),
    ("A, all four", 1.26e-2, {"input_delay": 2e-4, "kd": 5e-5, "position_quantum": _Q}),
)
#: The chart's extended loop: every extension at once.
CHART_EXTENSIONS = {"static_friction": 1.4e-2, "kd": 2e-5, "input_delay": 2e-4, "position_quantum": _Q}


def _same_trajectory_error(run, disk: DiskParameters) -> tuple[float, float]:
    """Max |dx| of the ODE solver restarted from the exact state at every sample, with the same torques; the same
    relative to max(1 rad, |x|)."""
    worst = relative = 0.0
    tau = run.control.sample_period
    for j in range(run.n_samples - 1):
        before, after, offset = run.torque_schedule(j)
        x, v = float(run.x[j]), float(run.v[j])
        if offset > 0.0:
            x, v = ode_interval(x, v, before, offset, disk)
        x, v = ode_interval(x, v, after, tau - offset, disk)
        dx = abs(x - float(run.x[j + 1]))
        worst = max(worst, dx)
        relative = max(relative, dx / max(1.0, abs(float(run.x[j + 1]))))
    return worst, relative


def _simulator_rows(base: DiskParameters, duration: float, repeat: int) -> list[tuple]:
    """Per loop variant: samples integrated, reversals, max |x|, both times and the three deviations."""
    rows = []
    for name, fs, over in VARIANTS:
        disk = DiskParameters(base.inertia, base.viscous_damping, base.coulomb_friction, fs)
        control = ControlParameters(2e-3, 0.5, **over)
        initial = InitialState(0.4)
        t_exact, run = best_time(lambda: simulate(disk, control, initial, duration), repeat)
        t_ode, (_, xs, _) = best_time(lambda: simulate_ode(disk, control, initial, duration), 1)
        local, local_rel = _same_trajectory_error(run, disk)
        moving = (len(run.events) and int(run.events[-1].t / control.sample_period) + 2) or 1
        rows.append((name, min(moving, run.n_samples), run.n_reversals, float(np.max(np.abs(run.x))), t_exact, t_ode,
                     local, local_rel, float(np.max(np.abs(run.x - xs)))))
    return rows


def bench_extensions(repeat: int, *, duration: float = 5.0, grid: int = 200, chart_duration: float = 3.0) -> str:
    """Exact vs solve_ivp per extension; the simulated chart's batch work with all extensions vs without."""
    config = load_config()
    rows = _simulator_rows(config.disk, duration, repeat)
    tau_hi, kp_hi = default_ranges(config)
    extended = config.with_overrides(**CHART_EXTENSIONS)

    def chart(c):
        return simulate_grid(c, grid=grid, duration=chart_duration, tau_range=(tau_hi / 50.0, tau_hi),
                             kp_range=(kp_hi / grid, kp_hi))
    t_plain, (_, _, out_plain) = best_time(lambda: chart(config), repeat)
    t_ext, (_, _, out_ext) = best_time(lambda: chart(extended), repeat)
    whole_plain, _ = best_time(lambda: chart_simulated(config, grid=grid, duration=chart_duration), 1)
    whole_ext, _ = best_time(lambda: chart_simulated(extended, grid=grid, duration=chart_duration), 1)
    lines = [
        f"Machine: {machine_line()}. Table 1 disk at point A (tau = 2 ms, kp = 0.5 N m/rad), {duration:g} s from "
        f"x0 = 0.4 rad; both simulators stop once the disk sticks for ever; exact: best of {repeat}; solve_ivp: "
        "DOP853, rtol 1e-12, atol 1e-15, direction-aware terminal velocity-zero events, the interval cut at the "
        "delayed switch.",
        "",
        "| loop | samples integrated | reversals | max abs x [rad] | exact [ms] | solve_ivp [ms] | speed-up | "
        "max abs dx, same trajectory [rad] | same, / max(1 rad, abs x) | max abs dx, free runs [rad] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, n, rev, xmax, te, to, local, rel, free in rows:
        lines.append(f"| {name} | {n} | {rev} | {xmax:.3g} | {te * 1e3:.1f} | {to * 1e3:.0f} | {to / te:.0f}x | "
                     f"{local:.1e} | {rel:.1e} | {free:.1e} |")
    ext_text = ", ".join(f"{k} = {v:.3g}" for k, v in CHART_EXTENSIONS.items())
    lines += [
        "",
        "*Same trajectory*: the ODE solver restarted at every sampling instant from the exact state with the same "
        "torques. *Free runs*: both on their own from x0; a delay of 0.1 tau makes point A grow (rho > 1), which "
        "amplifies the ODE solver's own error, so there the free-run deviation measures the instability (and with a "
        "quantum a sample within rounding of a count boundary may read one count apart).",
        "",
        f"Simulated chart: {grid} x {grid} cells, {chart_duration:g} s each, the batch simulator as "
        f"`sdfric chart --kind simulated` runs it (best of {repeat}); all extensions: {ext_text}.",
        "",
        "| loop | batch simulation [s] | vs the plain loop | rest / growing / undecided cells |",
        "|---|---|---|---|",
    ]
    for name, t, out in (("plain (the paper's)", t_plain, out_plain), ("all four extensions", t_ext, out_ext)):
        counts = " / ".join(str(int(np.sum(out == k))) for k in (0, 1, 2))
        lines.append(f"| {name} | {t:.2f} | {t / t_plain:.2f}x | {counts} |")
    lines += [
        "",
        f"The whole chart (`chart_simulated`: the batch work, the limit curves, the drawing; once each): plain "
        f"{whole_plain:.2f} s, all four extensions {whole_ext:.2f} s ({whole_ext / whole_plain:.2f}x) -- the extended "
        "chart also computes its Coulomb-extended limit by simulation (Eq. 24 does not carry over) and the "
        "frictionless limit from the augmented map's eigenvalues at every period.",
        "",
        "With a delay every sampling interval is two closed-form pieces (the command switches inside it) and the "
        "delay slows the decay, so more intervals are integrated. Target: the batch simulation of the chart with "
        f"all four extensions within 2x the plain one: {'met' if t_ext <= 2 * t_plain else 'NOT met'} "
        f"({t_ext / t_plain:.2f}x, the compiled kernel; `sdfric bench sweep` has the numpy reference's ratio).",
    ]
    return "\n".join(lines)
