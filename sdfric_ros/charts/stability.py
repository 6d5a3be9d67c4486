"""Stability charts: the paper's Fig. 1, 3, 4 and a brute-force simulated chart.

Every chart function returns a :class:`Chart`: the figure and the boundary
curves it draws (:mod:`sdfric_ros.charts.curves`, the ``--csv`` columns).

Chart kinds (:data:`KINDS`):

``dimensionless-frictionless``
    Fig. 1: the (theta, p) plane, log axes; stable region (0 < p < p_max) filled,
    real positive multipliers (p below the complex range) hatched grey, real
    negative multipliers inside the stable region (above the complex range, where
    the limit is a flip) hatched red; boundaries drawn.
``dimensionless-friction``
    Fig. 3: Fig. 1 plus the Coulomb-extended region of Eq. 24 (p_max < p < p_cr)
    for a given sigma/x0, hatched green.
``dimensional``
    Fig. 4: the (tau, kp) plane of a disk: frictionless region, describing-function
    region (hatched grey, velocity amplitude V of the config), Eq. 24 region for
    the config's x0, and the config's points marked and labelled.
``simulated``
    The exact batch simulator on a (tau, kp) grid from the config's x0: every cell
    coloured rest / growing / undecided after the given duration, the analytic
    boundaries overlaid.
``delay``
    kp_max(tau) of the delayed loop and the simulated kp_cr(tau) for d = 0, 0.25, 0.5, 1 tau.

``dimensional`` and ``simulated`` draw the config's loop with every extension (fS, kd, delay, quantum):
where Eq. 24 does not carry over its curve is replaced by the simulated kp_cr.

Examples
--------
>>> from sdfric_ros.core.config import load_config
>>> chart = chart_dimensional(load_config(), n=50)
>>> sorted(chart.curves)[:2], chart.curves["tau_s"].size
(['kp_describing_function_Nm_per_rad', 'kp_eq24_Nm_per_rad'], 50)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from sdfric_ros.charts import KINDS
from sdfric_ros.charts.curves import (AGREEMENT_BAND, agreement, check_range, default_ranges, delay_curves,
                                      dimensional_curves, dimensionless_curves, simulate_grid)
from sdfric_ros.charts.figure import GREEN, GREY, RED, YELLOW, cell_edges, new_figure
from sdfric_ros.core.batch import BATCH_OUTCOMES
from sdfric_ros.core.config import Config
from sdfric_ros.core.errors import ParameterError

__all__ = ["KINDS", "Chart", "chart_dimensionless", "chart_dimensional", "chart_operating_point", "chart_simulated",
           "chart_delay", "DELAY_RATIOS", "make_chart"]

SIM_COLOURS = {"rest": "#b9e4b0", "growing": "#f4a6a6", "undecided": "#c8c8c8"}


@dataclass
class Chart:
    """A drawn chart: the figure and the boundary curves it shows (one array per ``--csv`` column)."""

    kind: str
    figure: Figure
    curves: dict[str, np.ndarray] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)  # one-line facts (e.g. agreement counts) for reports
    data: dict[str, object] = field(default_factory=dict)  # e.g. the simulated grid



def chart_dimensionless(sigma_over_x0: float | None = None, *, theta_range: tuple[float, float] = (1e-2, 1e2),
                        p_range: tuple[float, float] = (1e-2, 1e3), n: int = 400, width: int = 1000,
                        height: int = 700) -> Chart:
    """Fig. 1 (``sigma_over_x0=None``) or Fig. 3 (with the Eq. 24 region for that sigma/x0).

    Log-log (theta, p) plane.  The Coulomb-extended region is ``p_max < p < p_cr``;
    where Eq. 24 has no root although the limit is Neimark-Sacker, p tanh(...) <
    sigma/x0 holds in the whole complex range, and the region is drawn up to its
    end ``p_complex_high`` (beyond, the multipliers are real and Eq. 24 does not apply).
    """
    theta = np.geomspace(theta_range[0], theta_range[1], n)
    curves = dimensionless_curves(theta, sigma_over_x0)
    fig = new_figure(width, height)
    ax = fig.add_subplot(1, 1, 1)
    floor = p_range[0]
    p_max, low, high = curves["p_max"], curves["p_complex_low"], curves["p_complex_high"]
    flip = curves["p_max_flip"] > 0.5
    ax.fill_between(theta, floor, p_max, color=YELLOW, lw=0, label="stable, $|z_{1,2}| < 1$ (unhatched: complex $z$)")
    ax.fill_between(theta, floor, np.minimum(low, p_max), facecolor="none", edgecolor=GREY, hatch="///", lw=0,
                    label="real $0 < z_{1,2} < 1$ (no vibration)")
    neg_top = np.where(high < p_max, p_max, np.nan)
    ax.fill_between(theta, np.where(high < p_max, high, np.nan), neg_top, facecolor="none", edgecolor=RED,
                    hatch="\\\\\\", lw=0, label="real, $-1 < z < 0$ (alternating)")
    title = "Fig. 1: stability chart neglecting dry friction"
    if sigma_over_x0 is not None:
        p_cr = curves["p_cr"]
        top = np.where(np.isfinite(p_cr), p_cr, np.where(~flip, high, np.nan))
        ext = np.where(~flip, top, np.nan)
        ax.fill_between(theta, p_max, ext, where=np.isfinite(ext), facecolor="none", edgecolor=GREEN,
                        hatch="xx", lw=0, label=f"stable by Coulomb friction, Eq. 24 ($\\sigma/x_0$ = {sigma_over_x0:g})")
        ax.plot(theta, p_cr, color=GREEN, lw=2, label="$p_{cr}$, Eq. 24 root")
        title = f"Fig. 3: stability chart with viscous damping and dry friction ($\\sigma/x_0$ = {sigma_over_x0:g})"
    ax.plot(theta[~flip], p_max[~flip], color="k", lw=2, label="$p_{max}$: Neimark-Sacker ($|z| = 1$)")
    ax.plot(np.where(flip, theta, np.nan), p_max, color="k", lw=2, ls="--", label="$p_{max}$: flip ($z = -1$)")
    ax.plot(theta, low, color=GREY, lw=1, ls=":", label="$\\delta = 0$ (real/complex $z$, Eq. 16)")
    ax.plot(theta, high, color=GREY, lw=1, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(*theta_range)
    ax.set_ylim(*p_range)
    ax.set_xlabel(r"dimensionless sampling time $\theta = b\tau/m$ [-]")
    ax.set_ylabel(r"dimensionless gain $p = m k_p / b^2$ [-]")
    ax.set_title(title)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(loc="upper right", fontsize=9, framealpha=0.92)
    fig.tight_layout()
    kind = KINDS[0] if sigma_over_x0 is None else KINDS[1]
    return Chart(kind, fig, curves)



def _draw_boundaries(ax, curves: dict[str, np.ndarray], config: Config, *, fill: bool) -> None:
    tau_ms = curves["tau_s"] * 1e3
    kp_f = curves["kp_frictionless_Nm_per_rad"]
    kp_df = curves["kp_describing_function_Nm_per_rad"]
    kp_cr = curves["kp_eq24_Nm_per_rad"]
    cr_label = "Eq. 24"
    if "kp_cr_simulated_Nm_per_rad" in curves:  # delay, kd or fS > fC: Eq. 24 does not carry over
        kp_cr, cr_label = curves["kp_cr_simulated_Nm_per_rad"], "simulated"
    x0 = abs(config.initial.position - config.setpoint)
    v = config.velocity_amplitude
    v_text = f"V = {v:g} rad/s" if isinstance(v, float) else "V self-consistent"
    if fill:
        ax.fill_between(tau_ms, 0.0, kp_f, color=YELLOW, lw=0, label="stable without dry friction")
        ax.fill_between(tau_ms, kp_f, kp_cr, where=np.isfinite(kp_cr), color=GREEN, alpha=0.45, lw=0,
                        label=f"stable by Coulomb friction ({cr_label}, $x_0$ = {x0:g} rad)")
        if np.isfinite(kp_df).any():
            ax.fill_between(tau_ms, 0.0, kp_df, facecolor="none", edgecolor=GREY, hatch="//", lw=0,
                            label=f"stable, describing function ({v_text})")
    ax.plot(tau_ms, kp_f, color="k", lw=1.8, label="frictionless limit $k_{p,max}$")
    ax.plot(tau_ms, kp_cr, color=GREEN, lw=2.2, label=f"{cr_label} limit $k_{{p,cr}}$")
    if np.isfinite(kp_df).any():
        ax.plot(tau_ms, kp_df, color=GREY, lw=1.8, ls="--", label="describing-function limit")


def _draw_points(ax, config: Config, colour: str = "k") -> None:
    for p in config.points.values():
        ax.plot(p.sample_period * 1e3, p.kp, marker="o", ms=7, mfc="white", mec=colour, mew=1.8, ls="none")
        ax.annotate(p.name, (p.sample_period * 1e3, p.kp), xytext=(6, 5), textcoords="offset points",
                    fontsize=12, fontweight="bold", color=colour)


def _dimensional_axes(ax, disk_text: str, tau_hi: float, kp_hi: float, title: str) -> None:
    ax.set_xlim(0.0, tau_hi * 1e3)
    ax.set_ylim(0.0, kp_hi)
    ax.set_xlabel(r"sampling time $\tau$ [ms]")
    ax.set_ylabel(r"proportional gain $k_p$ [N m/rad]")
    ax.set_title(f"{title}\n{disk_text}", fontsize=11)
    ax.grid(True, alpha=0.3)


def _disk_text(config: Config) -> str:
    d = config.disk
    text = (f"m = {d.inertia:.4g} kg m², b = {d.viscous_damping:.4g} N m s, fC = {d.coulomb_friction:.4g} N m, "
            f"x0 = {config.initial.position:g} rad, v0 = {config.initial.velocity:g} rad/s")
    extra = [f"fS = {d.static_friction:.4g} N m"] if d.has_stiction else []
    extra += [f"{label} = {value:.4g} {unit}" for label, value, unit in
              (("kd", config.kd, "N m s/rad"), ("d", config.input_delay, "s"), ("q", config.position_quantum, "rad"))
              if value]
    return text + ("\n" + ", ".join(extra) if extra else "")


def chart_dimensional(config: Config, *, tau_max: float | None = None, kp_max: float | None = None,
                      n: int = 400, width: int = 1000, height: int = 700) -> Chart:
    """Fig. 4: stable regions in the (tau, kp) plane of the config's disk, its points marked and labelled."""
    d_tau, d_kp = default_ranges(config)
    tau_hi = check_range("tau_max", tau_max, d_tau)
    kp_hi = check_range("kp_max", kp_max, d_kp)
    tau = np.linspace(tau_hi / n, tau_hi, n)
    curves = dimensional_curves(config, tau)
    fig = new_figure(width, height)
    ax = fig.add_subplot(1, 1, 1)
    _draw_boundaries(ax, curves, config, fill=True)
    _draw_points(ax, config)
    _dimensional_axes(ax, _disk_text(config), tau_hi, kp_hi,
                      "Fig. 4: stability chart with viscous damping and dry friction")
    ax.legend(loc="upper right", fontsize=9, framealpha=0.92)
    fig.tight_layout()
    return Chart(KINDS[2], fig, curves)


def chart_operating_point(config: Config, alternatives: Sequence[Config] = (), *, title: str,
                          width: int = 1000, height: int = 700, n: int = 300) -> Chart:
    """Fig. 4 of one disk with its operating point(s) (the config's points) and the uncertainty of the disk.

    ``alternatives`` are the same chart's disk at the ends of its 95 % intervals (an identified disk):
    their frictionless and Eq. 24 limits are drawn thin and dashed around the central ones.
    """
    tau_hi, kp_hi = default_ranges(config)
    tau = np.linspace(tau_hi / n, tau_hi, n)
    curves = dimensional_curves(config, tau)
    fig = new_figure(width, height)
    ax = fig.add_subplot(1, 1, 1)
    _draw_boundaries(ax, curves, config, fill=True)
    for k, alt in enumerate(alternatives):
        c = dimensional_curves(alt, tau)
        label = "limits at the ends of the disk's 95 % intervals" if k == 0 else None
        ax.plot(tau * 1e3, c["kp_frictionless_Nm_per_rad"], color="k", lw=0.8, ls=":", label=label)
        ax.plot(tau * 1e3, c["kp_eq24_Nm_per_rad"], color=GREEN, lw=0.8, ls=":")
    _draw_points(ax, config, colour="C3")
    _dimensional_axes(ax, _disk_text(config), tau_hi, kp_hi, title)
    ax.legend(loc="upper right", fontsize=9, framealpha=0.92)
    fig.tight_layout()
    return Chart(KINDS[2], fig, curves)




def chart_simulated(config: Config, *, grid: int = 200, duration: float = 3.0, tau_max: float | None = None,
                    kp_max: float | None = None, width: int = 1000, height: int = 700,
                    progress: Callable[[float], None] | None = None) -> Chart:
    """Brute force: rest / growing / undecided of every cell after ``duration`` s, analytic limits overlaid.

    The grid starts at tau_max/50 (tau -> 0 costs duration/tau steps and is
    frictionless-stable anyway) and at kp_max/grid.
    """
    if not (isinstance(grid, int) and 2 <= grid <= 2000):
        raise ParameterError(f"grid = {grid!r} is out of range: allowed integer 2 <= grid <= 2000")
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ParameterError(f"duration = {duration!r} is out of range: allowed duration > 0 (finite)")
    d_tau, d_kp = default_ranges(config)
    tau_hi = check_range("tau_max", tau_max, d_tau)
    kp_hi = check_range("kp_max", kp_max, d_kp)
    tau_range = (tau_hi / 50.0, tau_hi)
    kp_range = (kp_hi / grid, kp_hi)
    tau, kp, outcome = simulate_grid(config, grid=grid, duration=duration, tau_range=tau_range,
                                     kp_range=kp_range, progress=progress)
    curves = dimensional_curves(config, np.linspace(tau_hi / 400, tau_hi, 400))
    fig = new_figure(width, height)
    ax = fig.add_subplot(1, 1, 1)
    counts = _draw_simulated(ax, tau, kp, outcome, curves, config)
    _dimensional_axes(ax, _disk_text(config), tau_hi, kp_hi,
                      f"Exact simulation on a {grid} x {grid} grid, {duration:g} s per cell, vs analytic limits")
    fig.tight_layout()
    chart = Chart(KINDS[3], fig, curves)
    chart.data.update(tau=tau, kp=kp, outcome=outcome, duration=duration, counts=counts)
    chart.notes.append(", ".join(f"{v} {k}" for k, v in counts.items()) + f" of {grid * grid} cells")
    limits = dimensional_curves(config, tau, simulated=curves)
    for key, label in (("kp_eq24_Nm_per_rad", "Eq. 24"), ("kp_cr_simulated_Nm_per_rad", "simulated kp_cr"),
                       ("kp_describing_function_Nm_per_rad",
                                                          "describing function"),
                       ("kp_frictionless_Nm_per_rad", "frictionless limit")):
        if key in limits and np.isfinite(limits[key]).any():
            a = agreement(tau, kp, outcome, limits[key], band=AGREEMENT_BAND, name=label)
            chart.data[f"agreement {label}"] = a
            chart.notes.append(a.line())
    return chart


def _draw_simulated(ax, tau: np.ndarray, kp: np.ndarray, outcome: np.ndarray, curves: dict[str, np.ndarray],
                    config: Config) -> dict[str, int]:
    """The outcome cells, the analytic limits and the points; returns the cell count per outcome."""
    cmap = ListedColormap([SIM_COLOURS[o] for o in BATCH_OUTCOMES])
    ax.pcolormesh(cell_edges(tau) * 1e3, cell_edges(kp), outcome, cmap=cmap, vmin=-0.5, vmax=len(BATCH_OUTCOMES) - 0.5,
                  shading="flat", rasterized=True)
    _draw_boundaries(ax, curves, config, fill=False)
    _draw_points(ax, config)
    counts = {str(o): int(np.sum(outcome == o.code)) for o in BATCH_OUTCOMES}
    handles, labels = ax.get_legend_handles_labels()
    for o in BATCH_OUTCOMES:
        handles.append(Patch(color=SIM_COLOURS[o]))
        labels.append(f"simulated: {o} ({counts[o]} cells)")
    ax.legend(handles, labels, loc="upper right", fontsize=9, framealpha=0.92)
    return counts


DELAY_RATIOS = (0.0, 0.25, 0.5, 1.0)


def chart_delay(config: Config, *, tau_max: float | None = None, kp_max: float | None = None,
                duration: float = 3.0, n: int = 200, simulated_points: int = 12, width: int = 1000,
                height: int = 700, progress: Callable[[float], None] | None = None) -> Chart:
    """The stability region shrinking with the input delay d = delta tau, delta in :data:`DELAY_RATIOS`.

    Solid: the frictionless limit kp_max(tau) of the augmented exact map; markers and dotted lines: the
    Coulomb-extended limit kp_cr(tau) found by exact simulation from the config's x0 (``duration`` s per
    run); dashed: the paper's Eq. 24 without delay.
    """
    d_tau, d_kp = default_ranges(config)
    tau_hi = check_range("tau_max", tau_max, d_tau)
    kp_hi = check_range("kp_max", kp_max, d_kp)
    tau = np.linspace(tau_hi / n, tau_hi, n)
    curves = delay_curves(config, tau, DELAY_RATIOS, simulated_points=simulated_points, duration=duration)
    if progress is not None:
        progress(1.0)
    fig = new_figure(width, height)
    ax = fig.add_subplot(1, 1, 1)
    tau_ms = tau * 1e3
    colours = ("k", "C0", "C1", "C3")
    ax.fill_between(tau_ms, 0.0, curves["kp_max_delta_0_Nm_per_rad"], color=YELLOW, lw=0,
                    label="stable without dry friction, d = 0")
    for ratio, colour in zip(DELAY_RATIOS, colours):
        label = f"{ratio:g}"
        ax.plot(tau_ms, curves[f"kp_max_delta_{label}_Nm_per_rad"], color=colour, lw=1.8,
                label=f"frictionless $k_{{p,max}}$, d = {label} τ")
        cr = curves[f"kp_cr_delta_{label}_Nm_per_rad"]
        ok = np.isfinite(cr)
        if ok.any():
            ax.plot(tau_ms[ok], cr[ok], color=colour, lw=1.2, ls=":", marker="o", ms=4,
                    label=f"simulated $k_{{p,cr}}$, d = {label} τ")
    if "kp_eq24_Nm_per_rad" in curves:
        ax.plot(tau_ms, curves["kp_eq24_Nm_per_rad"], color=GREEN, lw=1.4, ls="--", label="Eq. 24 (d = 0)")
    _draw_points(ax, config)
    _dimensional_axes(ax, _disk_text(config), tau_hi, kp_hi, "Stability limits with an input delay d = δ τ")
    ax.legend(loc="upper right", fontsize=8, framealpha=0.92, ncol=2)
    fig.tight_layout()
    chart = Chart(KINDS[4], fig, curves)
    a = tau.size // 2
    chart.notes.append("kp_max at tau = {:.3g} ms: ".format(tau[a] * 1e3) + ", ".join(
        f"d = {r:g} tau: {curves[f'kp_max_delta_{r:g}_Nm_per_rad'][a]:.4g}" for r in DELAY_RATIOS) + " N m/rad")
    return chart


def make_chart(kind: str, config: Config, *, sigma_over_x0: float = 1.0, grid: int = 200, duration: float = 3.0,
               tau_max: float | None = None, kp_max: float | None = None, width: int = 1000, height: int = 700,
               progress: Callable[[float], None] | None = None) -> Chart:
    """Dispatch on ``kind`` (one of :data:`KINDS`)."""
    if kind == KINDS[0]:
        return chart_dimensionless(None, width=width, height=height)
    if kind == KINDS[1]:
        return chart_dimensionless(sigma_over_x0, width=width, height=height)
    if kind == KINDS[2]:
        return chart_dimensional(config, tau_max=tau_max, kp_max=kp_max, width=width, height=height)
    if kind == KINDS[3]:
        return chart_simulated(config, grid=grid, duration=duration, tau_max=tau_max, kp_max=kp_max,
                               width=width, height=height, progress=progress)
    if kind == KINDS[4]:
        return chart_delay(config, tau_max=tau_max, kp_max=kp_max, duration=duration, width=width, height=height,
                           progress=progress)
    raise ParameterError(f"kind = {kind!r} is not known: allowed {', '.join(KINDS)}")
