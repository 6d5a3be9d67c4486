"""Time histories: the paper's Fig. 5/6 panels (exact and effective model) and a recorded bag's history.

Each drawing function takes arrays or results (never a bag or a file): the
CLI reads, the core computes, these draw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from matplotlib.figure import Figure

from sdfric_ros.charts.figure import BLUE, GREEN, RED, new_figure
from sdfric_ros.core import stability
from sdfric_ros.core.loop_limits import rest_band
from sdfric_ros.core.config import Config, Point
from sdfric_ros.core.contracts import Outcome
from sdfric_ros.core.envelope import EnvelopeEstimate, estimate_envelope
from sdfric_ros.core.point_analysis import velocity_amplitude
from sdfric_ros.core.simulator import SimulationResult, simulate

__all__ = ["History", "history", "fitted_envelope", "draw_envelope", "draw_history", "figure_histories",
           "figure_history", "figure_bag_history"]


@dataclass
class History:
    """The two simulations of one point drawn in a history panel."""

    point: Point
    nonlinear: SimulationResult
    effective: SimulationResult | None
    envelope: EnvelopeEstimate
    effective_envelope: EnvelopeEstimate | None
    velocity_amplitude: float | None
    delta: float


def history(config: Config, point: Point, *, duration: float | None = None) -> History:
    """Simulate one point with Coulomb friction and with the effective viscous damping of Sec. 3.2."""
    control = config.control(point)
    duration = config.duration if duration is None else duration
    run = simulate(config.disk, control, config.initial, duration)
    env = estimate_envelope(run.t, run.x, setpoint=config.setpoint, noise=0.0)
    x0 = config.initial.position - config.setpoint
    v_amp = velocity_amplitude(config.disk, point.kp, x0, config.velocity_amplitude)
    eff_run = eff_env = None
    if v_amp:
        eff_run = simulate(stability.effective_disk(config.disk, v_amp), control, config.initial, duration)
        eff_env = estimate_envelope(eff_run.t, eff_run.x, setpoint=config.setpoint, noise=0.0)
    delta = rest_band(config.disk, control)  # fC/kp, or fS/kp + q/2 with static friction and an encoder
    return History(point, run, eff_run, env, eff_env, v_amp, delta)


def fitted_envelope(env: EnvelopeEstimate) -> tuple[np.ndarray, np.ndarray] | None:
    """(times, |A_k|) of the fitted half-cycle map ``A_{k+1} = r A_k - c`` from the first amplitude."""
    if env.r is None or env.c is None or len(env.amplitudes) < 3:
        return None
    a = [env.amplitudes[0]]
    for _ in env.amplitudes[1:]:
        a.append(env.r * a[-1] - env.c)
    return np.asarray(env.amplitude_times) + env.t_start, np.asarray(a)


def _dense(run: SimulationResult, n: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    t_end = float(run.t[-1])
    step = min(run.control.sample_period / 2.0, t_end / n) if t_end > 0 else 1.0
    t = np.arange(0.0, t_end + step / 2, step)
    return t, run.dense(t)[0]


def _model(run: SimulationResult) -> str:
    """What the exact run includes: Coulomb friction and the loop's extensions."""
    parts = ["Coulomb friction"]
    if run.disk.has_stiction:
        parts.append(f"static friction fS = {run.disk.static_friction * 1e3:.3g} mN m")
    c = run.control
    if c.kd:
        parts.append(f"kd = {c.kd:.3g} N m s/rad")
    if c.input_delay:
        parts.append(f"delay {c.input_delay * 1e3:.3g} ms")
    if c.position_quantum:
        parts.append(f"encoder q = {c.position_quantum * 1e3:.3g} mrad")
    return ", ".join(parts)


def _describe(run: SimulationResult, env: EnvelopeEstimate) -> str:
    outcome = run.outcome
    text = f"rest at {run.t_rest:.3g} s" if outcome == Outcome.REST else str(outcome)
    return f"{text}, envelope {env.envelope}"


def draw_envelope(ax, t: np.ndarray, x: np.ndarray, env: EnvelopeEstimate, setpoint: float) -> None:
    """The half-cycle amplitudes of ``env`` as markers and the fitted map as a dashed +-envelope.

    ``t, x`` is the trajectory the amplitudes came from (the sign of the first extremum
    gives the alternation: A_0 > 0 by definition).
    """
    fit = fitted_envelope(env)
    if fit is None:
        return
    setpoint = env.setpoint  # the centre the amplitudes were measured about (the data's, on a mismatch)
    tk, ak = fit
    first_x = float(np.interp(tk[0], t, x)) - setpoint
    signs = (1.0 if first_x >= 0 else -1.0) * (-1.0) ** np.arange(tk.size)
    measured = np.asarray(env.amplitudes) * signs + setpoint
    ax.plot(tk, measured, ls="none", marker="o", ms=3.5, color=RED, label="half-cycle amplitudes $A_k$")
    ok = ak > 0
    ax.plot(tk[ok], setpoint + ak[ok], color=RED, lw=1.4, ls="--",
            label=f"fit $A_{{k+1}} = rA_k - c$: {env.envelope} (r = {env.r:.4g}, c = {env.c * 1e3:.3g} mrad)")
    ax.plot(tk[ok], setpoint - ak[ok], color=RED, lw=1.4, ls="--")


def draw_history(ax, h: History, config: Config) -> None:
    """One Fig. 5/6 panel: nonlinear (blue) and effective-damping (green) angle, stick band, fitted envelope."""
    xd = config.setpoint
    if math.isfinite(h.delta):
        disk, control = h.nonlinear.disk, h.nonlinear.control
        name = "rest band ±(fS/kp + q/2)" if disk.has_stiction or control.position_quantum else "stick band ±Δ"
        ax.axhspan(xd - h.delta, xd + h.delta, color="0.85", lw=0, label=f"{name} = ±{h.delta * 1e3:.3g} mrad")
    if h.effective is not None:
        t, x = _dense(h.effective)
        b_eff = h.effective.disk.viscous_damping
        ax.plot(t, x, color=GREEN, lw=1.0, alpha=0.9,
                label=f"effective viscous damping b = {b_eff * 1e3:.4g} mN m s: "
                      f"{_describe(h.effective, h.effective_envelope)}")
    t, x = _dense(h.nonlinear)
    ax.plot(t, x, color=BLUE, lw=1.0, label=f"{_model(h.nonlinear)} (exact): {_describe(h.nonlinear, h.envelope)}")
    if h.nonlinear.measured is not None:  # what the controller saw: the encoder's counts
        q = h.nonlinear.control.position_quantum
        ax.step(h.nonlinear.t, h.nonlinear.measured, where="post", color="k", lw=0.6, alpha=0.7,
                label=f"position the controller sees (q = {q * 1e3:.3g} mrad)")
    draw_envelope(ax, h.nonlinear.t, h.nonlinear.x, h.envelope, xd)
    # a growing run would squash everything else: the axis follows the effective model and x0
    x0 = abs(float(h.nonlinear.x[0]) - xd)
    scale = max(x0, h.delta if math.isfinite(h.delta) else 0.0)
    if h.effective is not None:
        scale = max(scale, float(np.max(np.abs(h.effective.x - xd))))
    nl_max = float(np.max(np.abs(h.nonlinear.x - xd)))
    if nl_max > 1.5 * scale:
        ax.set_ylim(xd - 1.5 * scale, xd + 1.5 * scale)
        ax.text(0.01, 0.03, f"Coulomb-friction run leaves the axis: |x| reaches {nl_max:.3g} rad",
                transform=ax.transAxes, fontsize=8, color=BLUE)
    p = h.point
    ax.set_title(f"point {p.name}: τ = {p.sample_period * 1e3:g} ms, kp = {p.kp:g} N m/rad", fontsize=11,
                 loc="left")
    ax.set_ylabel("angle x [rad]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, framealpha=0.9, borderaxespad=0.0)


def figure_histories(config: Config, names: Sequence[str], *, duration: float | None = None,
                     width: int = 1400, height: int | None = None,
                     progress: Callable[[float], None] | None = None) -> Figure:
    """Fig. 5 / Fig. 6 style: one panel per named point, stacked, shared time axis."""
    points = [config.point(n) for n in names]
    height = height if height is not None else 330 * len(points) + 60
    fig = new_figure(width, height)
    axes = fig.subplots(len(points), 1, sharex=True, squeeze=False)[:, 0]
    for i, (ax, p) in enumerate(zip(axes, points)):
        draw_history(ax, history(config, p, duration=duration), config)
        if progress is not None:
            progress((i + 1) / len(points))
    axes[-1].set_xlabel("time t [s]")
    fig.tight_layout()
    return fig


def figure_history(config: Config, point: Point, *, duration: float | None = None, width: int = 1400,
                   height: int = 450) -> Figure:
    """One point's history (``sdfric simulate --plot``); the point need not be named in the config."""
    fig = new_figure(width, height)
    ax = fig.add_subplot(1, 1, 1)
    draw_history(ax, history(config, point, duration=duration), config)
    ax.set_xlabel("time t [s]")
    fig.tight_layout()
    return fig


def figure_bag_history(t: np.ndarray, x: np.ndarray, env: EnvelopeEstimate, setpoint: float, *, title: str,
                       label: str = "position", width: int = 800, height: int = 450) -> Figure:
    """A recorded joint angle over its header stamps with its half-cycle amplitudes and fitted envelope."""
    fig = new_figure(width, height)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(t, x, lw=0.8, color=BLUE, label=label)
    draw_envelope(ax, t, x, env, setpoint)
    ax.axhline(setpoint, color="0.6", lw=0.5)
    ax.set_xlabel("time since the first header stamp [s]")
    ax.set_ylabel("angle [rad]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig
