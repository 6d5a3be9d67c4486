"""Stability charts (the paper's Fig. 1, 3, 4 and a brute-force simulated chart) and time histories (Fig. 5, 6).

matplotlib is used through its object-oriented API with the Agg canvas only
(``matplotlib.figure.Figure``; pyplot is never imported), so nothing needs a
display and nothing global is changed.  Every chart function returns a
:class:`Chart`: the figure and the boundary curves it draws (the ``--csv``
columns, SI units for the dimensional charts), computed by the core functions
of :mod:`sdfric_ros.stability` at the abscissae listed in the first column.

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

Examples
--------
>>> from sdfric_ros.config import load_config
>>> chart = chart_dimensional(load_config(), n=50)
>>> sorted(chart.curves)[:2], chart.curves["tau_s"].size
(['kp_describing_function_Nm_per_rad', 'kp_eq24_Nm_per_rad'], 50)
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from sdfric_ros import stability
from sdfric_ros.analysis import velocity_amplitude
from sdfric_ros.batch import GROWING, OUTCOME_NAMES, REST, UNDECIDED, simulate_batch
from sdfric_ros.config import Config, ConfigError, Point
from sdfric_ros.envelope import EnvelopeEstimate, estimate_envelope
from sdfric_ros.parameters import ParameterError
from sdfric_ros.simulator import SimulationResult, simulate

KINDS = ("dimensionless-frictionless", "dimensionless-friction", "dimensional", "simulated")
FORMATS = (".png", ".svg")
#: Pixels per inch of every figure: a W x H pixel request is a (W/DPI, H/DPI) inch figure.
DPI = 100

# colours close to the paper's: yellow stable region, green Coulomb extension, grey/red hatching
YELLOW = "#ffe27a"
GREEN = "#2ca02c"
GREY = "0.35"
RED = "#d62728"
BLUE = "#1f77b4"
SIM_COLOURS = {REST: "#b9e4b0", GROWING: "#f4a6a6", UNDECIDED: "#c8c8c8"}


@dataclass
class Chart:
    """A drawn chart: the figure and the boundary curves it shows (one array per ``--csv`` column)."""

    kind: str
    figure: Figure
    curves: dict[str, np.ndarray] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)  # one-line facts (e.g. agreement counts) for reports
    data: dict[str, object] = field(default_factory=dict)  # e.g. the simulated grid


def new_figure(width: int = 1000, height: int = 700) -> Figure:
    """A ``width`` x ``height`` pixel figure on the Agg canvas (no display, no pyplot).

    >>> new_figure(640, 480).get_size_inches().tolist()
    [6.4, 4.8]
    """
    fig = Figure(figsize=(width / DPI, height / DPI), dpi=DPI)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    FigureCanvasAgg(fig)
    return fig


def _none_to_nan(value: float | None) -> float:
    return math.nan if value is None else float(value)


# --- boundary curves (pure: core functions evaluated on a grid) ------------------------------

def dimensionless_curves(theta: np.ndarray, sigma_over_x0: float | None = None) -> dict[str, np.ndarray]:
    """Fig. 1 / Fig. 3 boundaries at the abscissae ``theta``.

    Columns: ``theta``; ``p_max`` (:func:`stability.p_max`) and ``p_max_flip``
    (1 where the limit is a flip, 0 where Neimark-Sacker); ``p_complex_low`` and
    ``p_complex_high`` (:func:`stability.kappa_complex_range` / theta^2: the
    multipliers are complex between them); with ``sigma_over_x0`` also ``p_cr``
    (:func:`stability.p_critical`, NaN where Eq. 24 has no root).

    >>> c = dimensionless_curves(np.array([0.1, 10.0]), 1.0)
    >>> np.round(c["p_max"], 3).tolist(), c["p_max_flip"].tolist(), np.round(c["p_cr"][:1], 2).tolist()
    ([20.339, 0.25], [0.0, 1.0], [25.67])
    """
    theta = np.asarray(theta, dtype=float)
    p_max = np.empty_like(theta)
    flip = np.empty_like(theta)
    low = np.empty_like(theta)
    high = np.empty_like(theta)
    for i, th in enumerate(theta.tolist()):
        p_max[i], kind = stability.p_max(th)
        flip[i] = 1.0 if kind == "flip" else 0.0
        lo, hi = stability.kappa_complex_range(th)
        low[i], high[i] = lo / th**2, hi / th**2
    out = {"theta": theta, "p_max": p_max, "p_max_flip": flip, "p_complex_low": low, "p_complex_high": high}
    if sigma_over_x0 is not None:
        out["p_cr"] = np.array([_none_to_nan(stability.p_critical(th, sigma_over_x0)) for th in theta.tolist()])
    return out


def dimensional_curves(config: Config, tau: np.ndarray) -> dict[str, np.ndarray]:
    """Fig. 4 boundaries [N m/rad] of the config's disk at the sampling periods ``tau`` [s].

    Columns: ``tau_s``; ``kp_frictionless_Nm_per_rad`` (:func:`stability.kp_max`,
    viscous damping only); ``kp_describing_function_Nm_per_rad``
    (:func:`stability.kp_df_max` with the config's V; NaN where V is
    ``self_consistent``, which has no single curve); ``kp_eq24_Nm_per_rad``
    (:func:`stability.kp_critical` for the config's |x0 - x_d|, NaN where none).
    """
    tau = np.asarray(tau, dtype=float)
    disk = config.disk
    frictionless = disk.with_damping(disk.viscous_damping, 0.0)
    x0 = abs(config.initial.position - config.setpoint)
    v_amp = config.velocity_amplitude if isinstance(config.velocity_amplitude, float) else None
    kp_f = np.array([stability.kp_max(frictionless, t)[0] for t in tau.tolist()])
    kp_df = np.array([stability.kp_df_max(disk, t, v_amp)[0] if v_amp else math.nan for t in tau.tolist()])
    kp_cr = np.array([_none_to_nan(stability.kp_critical(disk, t, x0)) if x0 > 0 else math.nan
                      for t in tau.tolist()])
    return {"tau_s": tau, "kp_frictionless_Nm_per_rad": kp_f, "kp_describing_function_Nm_per_rad": kp_df,
            "kp_eq24_Nm_per_rad": kp_cr}


def write_curves_csv(curves: dict[str, np.ndarray], path: str | Path) -> None:
    """Write the curves as CSV, one column per curve (``repr`` floats; empty cell where NaN)."""
    names = list(curves)
    columns = [np.asarray(curves[k], dtype=float) for k in names]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for row in zip(*(c.tolist() for c in columns)):
        w.writerow(["" if math.isnan(v) else repr(v) for v in row])
    _write_text(path, buf.getvalue(), "--csv")


def read_curves_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a file of :func:`write_curves_csv` back (NaN for empty cells)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    names, body = rows[0], rows[1:]
    return {n: np.array([float(r[i]) if r[i] else math.nan for r in body]) for i, n in enumerate(names)}


def _write_text(path: str | Path, text: str, option: str) -> None:
    try:
        Path(path).write_text(text)
    except OSError as exc:
        raise ConfigError(f"{option} {str(path)!r} cannot be written: {exc.strerror or exc}") from None


# --- Fig. 1 and Fig. 3 -------------------------------------------------------------------------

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


# --- Fig. 4 and the simulated chart -------------------------------------------------------------

def nice_ceil(x: float) -> float:
    """Round up to 1, 1.5, 2, 2.5, ... times a power of ten.

    >>> nice_ceil(0.975), nice_ceil(5e-3), nice_ceil(0.011)
    (1.0, 0.005, 0.015)
    """
    e = math.floor(math.log10(x))
    scale = 10.0**e
    return float(round(math.ceil(round(x / scale * 2, 9)) / 2 * scale, 12))


def default_ranges(config: Config) -> tuple[float, float]:
    """(tau_max [s], kp_max [N m/rad]) of the dimensional charts: 1.25 and 1.3 times the config's points.

    Without points: theta = 0.01 and twice the frictionless limit there.
    """
    if config.points:
        tau_hi = nice_ceil(1.25 * max(p.sample_period for p in config.points.values()))
        kp_hi = nice_ceil(1.3 * max(p.kp for p in config.points.values()))
        return tau_hi, kp_hi
    beta = config.disk.beta
    tau_hi = nice_ceil(0.01 / beta) if beta > 0 else 5e-3
    return tau_hi, nice_ceil(2.0 * stability.kp_max(config.disk, tau_hi)[0])


def _check_range(name: str, value: float | None, default: float) -> float:
    if value is None:
        return default
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ParameterError(f"{name} = {value!r} is out of range: allowed {name} > 0 (finite)")
    return float(value)


def _draw_boundaries(ax, curves: dict[str, np.ndarray], config: Config, *, fill: bool) -> None:
    tau_ms = curves["tau_s"] * 1e3
    kp_f = curves["kp_frictionless_Nm_per_rad"]
    kp_df = curves["kp_describing_function_Nm_per_rad"]
    kp_cr = curves["kp_eq24_Nm_per_rad"]
    x0 = abs(config.initial.position - config.setpoint)
    v = config.velocity_amplitude
    v_text = f"V = {v:g} rad/s" if isinstance(v, float) else "V self-consistent"
    if fill:
        ax.fill_between(tau_ms, 0.0, kp_f, color=YELLOW, lw=0, label="stable without dry friction")
        ax.fill_between(tau_ms, kp_f, kp_cr, where=np.isfinite(kp_cr), color=GREEN, alpha=0.45, lw=0,
                        label=f"stable by Coulomb friction (Eq. 24, $x_0$ = {x0:g} rad)")
        if np.isfinite(kp_df).any():
            ax.fill_between(tau_ms, 0.0, kp_df, facecolor="none", edgecolor=GREY, hatch="//", lw=0,
                            label=f"stable, describing function ({v_text})")
    ax.plot(tau_ms, kp_f, color="k", lw=1.8, label="frictionless limit $k_{p,max}$")
    ax.plot(tau_ms, kp_cr, color=GREEN, lw=2.2, label="Eq. 24 limit $k_{p,cr}$")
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
    return (f"m = {d.inertia:.4g} kg m², b = {d.viscous_damping:.4g} N m s, fC = {d.coulomb_friction:.4g} N m, "
            f"x0 = {config.initial.position:g} rad, v0 = {config.initial.velocity:g} rad/s")


def chart_dimensional(config: Config, *, tau_max: float | None = None, kp_max: float | None = None,
                      n: int = 400, width: int = 1000, height: int = 700) -> Chart:
    """Fig. 4: stable regions in the (tau, kp) plane of the config's disk, its points marked and labelled."""
    d_tau, d_kp = default_ranges(config)
    tau_hi = _check_range("tau_max", tau_max, d_tau)
    kp_hi = _check_range("kp_max", kp_max, d_kp)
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


def simulate_grid(config: Config, *, grid: int = 200, duration: float = 3.0, tau_range: tuple[float, float],
                  kp_range: tuple[float, float], progress: Callable[[float], None] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Outcome of the exact batch simulation on a ``grid`` x ``grid`` (tau, kp) grid (cell centres).

    Returns ``(tau, kp, outcome)`` with ``outcome[i_kp, i_tau]`` one of
    :data:`~sdfric_ros.batch.REST`, ``GROWING``, ``UNDECIDED``.
    """
    tau = np.linspace(tau_range[0], tau_range[1], grid)
    kp = np.linspace(kp_range[0], kp_range[1], grid)
    taus, kps = np.meshgrid(tau, kp)
    d = config.disk
    res = simulate_batch(d.inertia, d.viscous_damping, d.coulomb_friction, taus, kps, config.initial.position,
                         config.initial.velocity, duration=duration, setpoint=config.setpoint,
                         max_effort=config.max_effort, progress=progress)
    return tau, kp, res.outcome


def _edges(centres: np.ndarray) -> np.ndarray:
    step = centres[1] - centres[0] if centres.size > 1 else 1.0
    return np.concatenate([centres - step / 2, centres[-1:] + step / 2])


@dataclass(frozen=True)
class Agreement:
    """How a simulated grid agrees with an analytic limit ``kp_limit(tau)`` outside a relative band.

    ``compared`` cells have ``|kp / kp_limit - 1| > band``; of these ``agree``
    have the simulated outcome the limit predicts (rest below it, growing above),
    ``undecided`` are still moving; ``disagree = compared - agree - undecided``.
    """

    limit: str
    band: float
    compared: int
    agree: int
    undecided: int

    @property
    def disagree(self) -> int:
        return self.compared - self.agree - self.undecided

    @property
    def fraction(self) -> float:
        return self.agree / self.compared if self.compared else math.nan

    def line(self) -> str:
        return (f"{self.limit}: {self.agree} of {self.compared} cells agree ({100 * self.fraction:.2f} %), "
                f"{self.disagree} disagree, {self.undecided} undecided (cells within ±{100 * self.band:g} % "
                "of the limit excluded)")


def agreement(tau: np.ndarray, kp: np.ndarray, outcome: np.ndarray, kp_limit: np.ndarray, *, band: float,
              name: str, mask: np.ndarray | None = None) -> Agreement:
    """Compare the grid ``outcome[i_kp, i_tau]`` with ``kp_limit[i_tau]`` (stable below) outside ``band``.

    Columns where the limit is NaN are skipped; ``mask`` (same shape as
    ``outcome``) restricts the comparison further.

    >>> tau, kp = np.array([1.0, 2.0]), np.array([0.5, 1.0, 1.5])
    >>> out = np.array([[0, 1], [0, 1], [1, 1]])          # rows: kp, columns: tau
    >>> agreement(tau, kp, out, np.array([1.2, 0.8]), band=0.1, name="x").line()
    'x: 5 of 6 cells agree (83.33 %), 1 disagree, 0 undecided (cells within ±10 % of the limit excluded)'
    """
    with np.errstate(divide="ignore", invalid="ignore"):  # kp_limit = 0 (undamped disk): ratio inf
        ratio = kp[:, None] / kp_limit[None, :]
    use = np.isfinite(ratio) & (np.abs(ratio - 1.0) > band)
    if mask is not None:
        use &= mask
    predicted = np.where(ratio < 1.0, REST, GROWING)
    agree = int(np.sum(use & (outcome == predicted)))
    undecided = int(np.sum(use & (outcome == UNDECIDED)))
    return Agreement(name, band, int(np.sum(use)), agree, undecided)


#: Relative half-width of the band around an analytic limit left out of the simulated-chart comparison.
AGREEMENT_BAND = 0.01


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
    tau_hi = _check_range("tau_max", tau_max, d_tau)
    kp_hi = _check_range("kp_max", kp_max, d_kp)
    tau_range = (tau_hi / 50.0, tau_hi)
    kp_range = (kp_hi / grid, kp_hi)
    tau, kp, outcome = simulate_grid(config, grid=grid, duration=duration, tau_range=tau_range,
                                     kp_range=kp_range, progress=progress)
    curves = dimensional_curves(config, np.linspace(tau_hi / 400, tau_hi, 400))
    fig = new_figure(width, height)
    ax = fig.add_subplot(1, 1, 1)
    cmap = ListedColormap([SIM_COLOURS[REST], SIM_COLOURS[GROWING], SIM_COLOURS[UNDECIDED]])
    ax.pcolormesh(_edges(tau) * 1e3, _edges(kp), outcome, cmap=cmap, vmin=-0.5, vmax=2.5, shading="flat",
                  rasterized=True)
    _draw_boundaries(ax, curves, config, fill=False)
    _draw_points(ax, config)
    counts = {name: int(np.sum(outcome == code)) for code, name in enumerate(OUTCOME_NAMES)}
    handles, labels = ax.get_legend_handles_labels()
    for code, name in enumerate(OUTCOME_NAMES):
        handles.append(Patch(color=SIM_COLOURS[code]))
        labels.append(f"simulated: {name} ({counts[name]} cells)")
    ax.legend(handles, labels, loc="upper right", fontsize=9, framealpha=0.92)
    _dimensional_axes(ax, _disk_text(config), tau_hi, kp_hi,
                      f"Exact simulation on a {grid} x {grid} grid, {duration:g} s per cell, vs analytic limits")
    fig.tight_layout()
    chart = Chart(KINDS[3], fig, curves)
    chart.data.update(tau=tau, kp=kp, outcome=outcome, duration=duration, counts=counts)
    chart.notes.append(", ".join(f"{v} {k}" for k, v in counts.items()) + f" of {grid * grid} cells")
    limits = dimensional_curves(config, tau)
    for key, label in (("kp_eq24_Nm_per_rad", "Eq. 24"), ("kp_describing_function_Nm_per_rad",
                                                          "describing function"),
                       ("kp_frictionless_Nm_per_rad", "frictionless limit")):
        if np.isfinite(limits[key]).any():
            a = agreement(tau, kp, outcome, limits[key], band=AGREEMENT_BAND, name=label)
            chart.data[f"agreement {label}"] = a
            chart.notes.append(a.line())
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
    raise ParameterError(f"kind = {kind!r} is not known: allowed {', '.join(KINDS)}")


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG or SVG (by the extension) at its own pixel size; errors name the path."""
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise ParameterError(f"--out {str(path)!r}: the extension must be one of {', '.join(FORMATS)}")
    if path.is_dir():
        raise ConfigError(f"--out {str(path)!r} is a directory, not a file")
    if not path.parent.is_dir():
        raise ConfigError(f"--out {str(path)!r} cannot be written: the directory {str(path.parent)!r} does not exist")
    try:
        fig.savefig(path, dpi=DPI, format=path.suffix.lower()[1:], metadata=_metadata(path))
    except OSError as exc:
        raise ConfigError(f"--out {str(path)!r} cannot be written: {exc.strerror or exc}") from None
    return path


def _metadata(path: Path) -> dict:
    # reproducible files: no creation date in the PNG/SVG
    return {"Software": "sdfric_ros"} if path.suffix.lower() == ".png" else {"Date": None}


def figure_bytes(fig: Figure, fmt: str = "png") -> bytes:
    """The figure encoded as PNG or SVG in memory (the report embeds these)."""
    buf = io.BytesIO()
    fig.savefig(buf, dpi=DPI, format=fmt, metadata={"Software": "sdfric_ros"} if fmt == "png" else {"Date": None})
    return buf.getvalue()


# --- time histories (Fig. 5 and 6) ---------------------------------------------------------------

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
    env = estimate_envelope(run.t, run.x, setpoint=config.setpoint)
    x0 = config.initial.position - config.setpoint
    v_amp = velocity_amplitude(config.disk, point.kp, x0, config.velocity_amplitude)
    eff_run = eff_env = None
    if v_amp:
        eff_run = simulate(stability.effective_disk(config.disk, v_amp), control, config.initial, duration)
        eff_env = estimate_envelope(eff_run.t, eff_run.x, setpoint=config.setpoint)
    delta = config.disk.coulomb_friction / point.kp if point.kp > 0 else math.inf
    return History(point, run, eff_run, env, eff_env, v_amp, delta)


def fitted_envelope(env: EnvelopeEstimate) -> tuple[np.ndarray, np.ndarray] | None:
    """(times, |A_k|) of the fitted half-cycle map ``A_{k+1} = r A_k - c`` from the first amplitude."""
    if env.r is None or env.c is None or len(env.amplitudes) < 3:
        return None
    a = [env.amplitudes[0]]
    for _ in env.amplitudes[1:]:
        a.append(env.r * a[-1] - env.c)
    return np.asarray(env.amplitude_times), np.asarray(a)


def _dense(run: SimulationResult, n: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    t_end = float(run.t[-1])
    step = min(run.control.sample_period / 2.0, t_end / n) if t_end > 0 else 1.0
    t = np.arange(0.0, t_end + step / 2, step)
    return t, run.dense(t)[0]


def _describe(run: SimulationResult, env: EnvelopeEstimate) -> str:
    outcome = run.outcome
    text = f"rest at {run.t_rest:.3g} s" if outcome == "rest" else outcome
    return f"{text}, envelope {env.envelope}"


def draw_history(ax, h: History, config: Config) -> None:
    """One Fig. 5/6 panel: nonlinear (blue) and effective-damping (green) angle, stick band, fitted envelope."""
    xd = config.setpoint
    if math.isfinite(h.delta):
        ax.axhspan(xd - h.delta, xd + h.delta, color="0.85", lw=0, label=f"stick band ±Δ = ±{h.delta * 1e3:.3g} mrad")
    if h.effective is not None:
        t, x = _dense(h.effective)
        b_eff = h.effective.disk.viscous_damping
        ax.plot(t, x, color=GREEN, lw=1.0, alpha=0.9,
                label=f"effective viscous damping b = {b_eff * 1e3:.4g} mN m s: "
                      f"{_describe(h.effective, h.effective_envelope)}")
    t, x = _dense(h.nonlinear)
    ax.plot(t, x, color=BLUE, lw=1.0, label=f"Coulomb friction (exact): {_describe(h.nonlinear, h.envelope)}")
    fit = fitted_envelope(h.envelope)
    if fit is not None:
        tk, ak = fit
        # A_0 > 0 by definition: the sign of the first extremum's angle gives the alternation
        first_x = float(np.interp(tk[0], h.nonlinear.t, h.nonlinear.x)) - xd
        signs = (1.0 if first_x >= 0 else -1.0) * (-1.0) ** np.arange(tk.size)
        measured = np.asarray(h.envelope.amplitudes) * signs + xd
        ax.plot(tk, measured, ls="none", marker="o", ms=3.5, color=RED, label="half-cycle amplitudes $A_k$")
        ok = ak > 0
        ax.plot(tk[ok], xd + ak[ok], color=RED, lw=1.4, ls="--",
                label=f"fit $A_{{k+1}} = rA_k - c$: {h.envelope.envelope} (r = {h.envelope.r:.4g}, "
                      f"c = {h.envelope.c * 1e3:.3g} mrad)")
        ax.plot(tk[ok], xd - ak[ok], color=RED, lw=1.4, ls="--")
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
