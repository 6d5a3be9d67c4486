"""``sdfric bench sim``: the exact simulator vs scipy ``solve_ivp`` with events, points A-F."""

from __future__ import annotations

import numpy as np

from sdfric_ros.bench.common import best_time, machine_line
from sdfric_ros.core.config import load_config
from sdfric_ros.core.reference import ode_interval, simulate_ode
from sdfric_ros.core.simulator import simulate

__all__ = ["bench_sim"]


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
