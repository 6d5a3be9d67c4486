"""The robust-stability chart: P(rest) of a sweep over two axes, its 50 % / 99 % contours, the nominal limits.

Takes plain arrays (the CLI reads them from the sweep's Zarr store): the two axes, P(rest) on their grid
and the nominal parameters (every random variable at its centre).  Over (sample_period, kp) the nominal
disk's analytic limits are drawn: the frictionless kp_max(tau) (Eq. 14-16, or the augmented exact map's
:func:`~sdfric_ros.core.loop_stability.loop_kp_max` with a delay or kd) and, where Eq. 24 applies, the
Coulomb limit kp_cr(tau) for the nominal |x0 - x_d|.

Examples
--------
>>> import numpy as np
>>> tau, kp = np.geomspace(3e-4, 3e-3, 5), np.linspace(0.05, 1.0, 4)
>>> nominal = {"inertia": 7.58e-5, "viscous_damping": 1e-4, "coulomb_friction": 1.05e-2, "kd": 0.0,
...            "input_delay": 0.0, "initial_position": 0.4, "setpoint": 0.0}
>>> sorted(nominal_limits(nominal, tau))
['kp_eq24_Nm_per_rad', 'kp_frictionless_Nm_per_rad', 'tau_s']
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.lines import Line2D

from sdfric_ros.charts.figure import BLUE, GREEN, RED, cell_edges, geometric, new_figure
from sdfric_ros.charts.stability import Chart
from sdfric_ros.core import stability
from sdfric_ros.core.errors import ParameterError
from sdfric_ros.core.loop_stability import loop_kp_max
from sdfric_ros.core.parameters import DiskParameters

__all__ = ["CONTOUR_LEVELS", "nominal_from_spec", "nominal_limits", "chart_robust"]

CONTOUR_LEVELS = (0.5, 0.99)
_UNITS = {"sample_period": "s", "kp": "N m/rad", "kd": "N m s/rad", "input_delay": "s", "delay_ratio": "tau",
          "coulomb_friction": "N m", "static_friction": "N m", "viscous_damping": "N m s", "inertia": "kg m^2",
          "initial_position": "rad", "initial_velocity": "rad/s", "position_quantum": "rad", "setpoint": "rad",
          "max_effort": "N m"}


def nominal_from_spec(canonical: dict) -> dict[str, float]:
    """The nominal parameters of a sweep: its fixed values, every random variable at its centre
    (normal: the mean; uniform: the midpoint; log-uniform: the geometric mean)."""
    nominal = dict(canonical["nominal"])
    for name, (dist, a, b) in canonical.get("random", {}).items():
        nominal[name] = a if dist == "normal" else ((a + b) / 2 if dist == "uniform" else math.sqrt(a * b))
    return nominal


def nominal_limits(nominal: dict[str, float], tau: np.ndarray, points: int = 48) -> dict[str, np.ndarray]:
    """kp_max(tau) of the nominal frictionless loop and, where Eq. 24 applies, its kp_cr(tau) [N m/rad]."""
    tau = np.asarray(tau, dtype=float)
    disk = DiskParameters(nominal["inertia"], nominal["viscous_damping"], nominal["coulomb_friction"])
    kd = nominal.get("kd", 0.0)
    ratio = nominal.get("delay_ratio")
    probe = np.geomspace(tau.min(), tau.max(), min(points, tau.size)) if tau.size > 1 else tau

    def delay(t: float) -> float:
        return ratio * t if ratio is not None else nominal.get("input_delay", 0.0)
    frictionless = disk.with_damping(disk.viscous_damping, 0.0)
    kp_f = np.array([loop_kp_max(frictionless, t, kd, delay(t)) for t in probe.tolist()])
    out = {"tau_s": tau, "kp_frictionless_Nm_per_rad": np.exp(np.interp(np.log(tau), np.log(probe), np.log(kp_f)))}
    x0 = abs(nominal.get("initial_position", 0.0) - nominal.get("setpoint", 0.0))
    plain = kd == 0.0 and delay(1.0) == 0.0 and nominal.get("static_friction") in (None, disk.coulomb_friction) \
        and nominal.get("initial_velocity", 0.0) == 0.0 and nominal.get("position_quantum", 0.0) == 0.0
    if plain and x0 > 0.0:
        kp_cr = [stability.kp_critical(disk, t, x0) for t in tau.tolist()]
        out["kp_eq24_Nm_per_rad"] = np.array([math.nan if k is None else k for k in kp_cr])
    return out


def _label(name: str) -> str:
    unit = _UNITS.get(name)
    return f"{name} [{unit}]" if unit else name


def chart_robust(x_name: str, x: np.ndarray, y_name: str, y: np.ndarray, p_rest: np.ndarray,
                 nominal: dict[str, float], *, draws: int, title: str = "", width: int = 1000,
                 height: int = 700) -> Chart:
    """P(rest) over ``(x, y)`` (``p_rest[i, j]`` at ``x[i], y[j]``) with its contours and the nominal limits."""
    x, y, p = np.asarray(x, float), np.asarray(y, float), np.asarray(p_rest, float)
    if p.shape != (x.size, y.size):
        raise ParameterError(f"p_rest has shape {p.shape}: expected ({x.size}, {y.size})")
    fig = new_figure(width, height)
    ax = fig.add_subplot()
    mesh = ax.pcolormesh(cell_edges(x), cell_edges(y), p.T, cmap="RdYlGn", vmin=0.0, vmax=1.0, shading="flat", rasterized=True)
    fig.colorbar(mesh, ax=ax, label=f"P(rest) over {draws} draws per cell")
    handles = []
    styles = {0.5: ("k", 1.6, "-"), 0.99: (BLUE, 1.2, "--")}
    if x.size > 1 and y.size > 1:
        for level in [lv for lv in CONTOUR_LEVELS if np.nanmin(p) < lv < np.nanmax(p)]:
            colour, lw, ls = styles[level]
            ax.contour(x, y, p.T, levels=[level], colors=[colour], linewidths=[lw], linestyles=[ls])
            handles.append(Line2D([], [], color=colour, lw=lw, ls=ls, label=f"P(rest) = {level:.0%}"))
    curves: dict[str, np.ndarray] = {}
    axes = {x_name: "x", y_name: "y"}
    if set(axes) == {"sample_period", "kp"}:
        tau = x if x_name == "sample_period" else y
        curves = nominal_limits(nominal, np.geomspace(tau.min(), tau.max(), 200))
        for key, colour, style, label in (("kp_frictionless_Nm_per_rad", RED, "-", "nominal kp_max (frictionless)"),
                                          ("kp_eq24_Nm_per_rad", GREEN, "-.", "nominal kp_cr (Eq. 24)")):
            if key in curves:
                t, k = curves["tau_s"], curves[key]
                ax.plot(*((t, k) if x_name == "sample_period" else (k, t)), color=colour, ls=style, lw=1.8)
                handles.append(Line2D([], [], color=colour, ls=style, lw=1.8, label=label))
        ax.set_xlim(cell_edges(x)[0], cell_edges(x)[-1])
        ax.set_ylim(cell_edges(y)[0], cell_edges(y)[-1])
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=9, framealpha=0.9)
    for values, scale in ((x, ax.set_xscale), (y, ax.set_yscale)):
        if geometric(values):
            scale("log")
    ax.set_xlabel(_label(x_name))
    ax.set_ylabel(_label(y_name))
    ax.set_title(title or f"Robust stability: P(rest) over {x_name} x {y_name}")
    fig.tight_layout()
    return Chart("robust", fig, curves, [], {"p_rest": p})
