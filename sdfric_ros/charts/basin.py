"""The basin of attraction at one (tau, kp) point: which initial conditions (x0, v0) come to rest.

:func:`basin_grid` runs the exact batch simulator (:func:`~sdfric_ros.core.batch.simulate_batch`, with
every extension of the config: fS, kd, input delay, encoder quantum) on an N x N grid of initial angles and
velocities and measures, row by row, the rest boundary: the smallest ``x0 - x_d >= 0`` that does not rest.
:func:`refine_boundary` narrows that boundary by multisection, :func:`limit_cycle_orbit` is the exact run
from the Eq. 23 point ``(x_d + x0_cr, 0)`` -- the unstable limit cycle, a closed curve in (x, v) -- and
:func:`chart_basin` draws all of it.  Everything but :func:`chart_basin` is numpy only (matplotlib is
imported when a figure is drawn).

In this package the unstable limit-cycle amplitude ``c / (r - 1)`` of the half-cycle map
``A_{k+1} = r A_k - c`` (``r = rho^{pi/vartheta}``, ``c = Delta (1 + r)``) *is* Eq. 23's
``x0_cr = Delta coth(pi ln rho / 2 vartheta)``: one value, :func:`~sdfric_ros.core.stability.x0_critical`.

Examples
--------
>>> from sdfric_ros.core.config import load_config
>>> b = basin_grid(load_config(), 2e-3, 0.5, grid=21, duration=5.0, x0_max=0.6)
>>> round(b.x0_cr, 5), b.outcome.shape, round(b.step_x0, 3), round(b.rest_boundary(), 3)
(0.41369, (21, 21), 0.06, 0.42)
>>> lo, hi = refine_boundary(load_config(), 2e-3, 0.5, 0.36, 0.42, duration=12.0)
>>> round(hi, 5)
0.41369
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from sdfric_ros.core import stability
from sdfric_ros.core.batch import BATCH_OUTCOMES, REST, simulate_batch
from sdfric_ros.core.config import Config, Point
from sdfric_ros.core.errors import ParameterError
from sdfric_ros.core.loop_limits import eq24_applies
from sdfric_ros.core.parameters import InitialState, check_real
from sdfric_ros.core.simulator import simulate

__all__ = ["Basin", "basin_ranges", "basin_grid", "refine_boundary", "limit_cycle_orbit", "boundary_curves",
           "chart_basin", "REFINE_DURATION_FACTOR"]

#: :func:`chart_basin` refines the v0 = 0 boundary with runs this many times the grid's duration.
REFINE_DURATION_FACTOR = 4.0


@dataclass(frozen=True)
class Basin:
    """The outcome of every initial condition of a grid at one (tau, kp) point.

    Attributes
    ----------
    tau, kp : float
        Sampling period [s] and gain [N m/rad].
    x0, v0 : ndarray
        Cell centres: initial angles [rad] (columns) and velocities [rad/s] (rows); both grids hold
        ``x_d`` and 0 exactly.
    outcome : ndarray of int8
        ``outcome[i_v0, i_x0]``: :data:`~sdfric_ros.core.batch.REST`, ``GROWING`` or ``UNDECIDED``.
    boundary : ndarray
        Per v0 row, the smallest grid x0 with ``x0 - x_d >= 0`` that does not rest [rad] (NaN: all rest).
    setpoint, duration : float
        x_d [rad] and the simulated time per cell [s].
    x0_cr : float or None
        Eq. 23 at this point (None where rho <= 1).
    rest_band : float
        fS / kp [rad]: at v = 0 the disk stays where ``|x - x_d| <= fS/kp`` (P law).
    omega : float
        The velocity scale [rad/s]: omega_n of Eq. 19 in rad/s.
    notes : tuple of str
        How the ranges were chosen.
    """

    tau: float
    kp: float
    x0: np.ndarray
    v0: np.ndarray
    outcome: np.ndarray
    boundary: np.ndarray
    setpoint: float
    duration: float
    x0_cr: float | None
    rest_band: float
    omega: float
    notes: tuple[str, ...] = ()

    @property
    def step_x0(self) -> float:
        """The grid step in x0 [rad]."""
        return float(self.x0[1] - self.x0[0])

    def rest_boundary(self) -> float:
        """The grid's rest boundary on the v0 = 0 row [rad] (NaN when the whole positive side rests)."""
        return float(self.boundary[int(np.flatnonzero(self.v0 == 0.0)[0])])

    def counts(self) -> dict[str, int]:
        """Cells per outcome (``rest``, ``growing``, ``undecided``)."""
        return {str(o): int(np.sum(self.outcome == o.code)) for o in BATCH_OUTCOMES}


def _lattice(centre: float, half: float, n: int) -> np.ndarray:
    """n points of step ``half / (n // 2)`` holding ``centre`` exactly: symmetric for odd n, one step short
    on the positive side for even n."""
    k = np.arange(n) - n // 2
    return centre + k * (half / (n // 2))


def _velocity_scale(config: Config, tau: float, kp: float) -> float:
    """omega_n of Eq. 19 in rad/s, sqrt(ln^2 rho + vartheta^2) / tau; sqrt(kp/m) or b/m where that is 0."""
    ch = stability.characteristic_si(config.disk, config.control(Point("basin", tau, kp)))
    omega = math.hypot(ch.log_rho, ch.vartheta) / tau if math.isfinite(ch.log_rho) else math.nan
    for value in (omega, math.sqrt(kp / config.disk.inertia), config.disk.beta, 1.0):
        if math.isfinite(value) and value > 0.0:
            return value
    return 1.0  # pragma: no cover - the last candidate is 1


def basin_ranges(config: Config, tau: float, kp: float) -> tuple[float, float, str | None]:
    """Default half-ranges ``(x0_max, v0_max, note)`` about ``(x_d, 0)``.

    With an Eq. 23 amplitude: ``2 x0_cr`` and ``2 x0_cr omega_n`` (the limit cycle's velocity scale), note
    None.  Where rho <= 1 there is none: twice the larger of the config's ``|x0 - x_d|`` and ``2 fS/kp``
    (1 rad if both are 0) and that times omega_n, with a note saying so.
    """
    control = config.control(Point("basin", tau, kp))
    omega = _velocity_scale(config, tau, kp)
    x_cr = stability.x0_critical(config.disk, control)
    if x_cr is not None:
        return 2.0 * x_cr, 2.0 * x_cr * omega, None
    band = config.disk.static_friction / kp if kp > 0.0 else math.inf
    candidates = [abs(config.initial.position - config.setpoint), 2.0 * band]
    x_half = 2.0 * max([c for c in candidates if math.isfinite(c) and c > 0.0] or [0.5])
    rho = stability.characteristic_si(config.disk, control).rho
    note = (f"rho = {rho:.6g} <= 1: no unstable limit cycle (Eq. 23), the paper's loop rests from any x0; "
            f"default ranges from the config's x0 and fS/kp: x0 - x_d within ±{x_half:.4g} rad, "
            f"v0 within ±{x_half * omega:.4g} rad/s")
    return x_half, x_half * omega, note


def _outcomes(config: Config, tau: float, kp: float, x0: np.ndarray, v0: np.ndarray | float, duration: float,
              progress: Callable[[float], None] | None = None) -> np.ndarray:
    """The batch simulator's outcome of every (x0, v0) at this point, with the config's extensions."""
    d = config.disk
    c = config.control(Point("basin", tau, kp))
    return simulate_batch(d.inertia, d.viscous_damping, d.coulomb_friction, tau, kp, x0, v0, duration=duration,
                          setpoint=config.setpoint, max_effort=config.max_effort,
                          static_friction=d.static_friction if d.has_stiction else None, kd=c.kd,
                          input_delay=c.input_delay, position_quantum=c.position_quantum,
                          progress=progress).outcome


def _positive(name: str, value: float | None) -> float | None:
    return None if value is None else check_real(name, value, low=0.0, low_open=True, high=1e6)


def basin_grid(config: Config, tau: float, kp: float, *, grid: int = 200, duration: float = 3.0,
               x0_max: float | None = None, v0_max: float | None = None,
               progress: Callable[[float], None] | None = None) -> Basin:
    """The outcome of ``grid`` x ``grid`` initial conditions about ``(x_d, 0)`` and the measured boundary.

    Parameters
    ----------
    config : Config
        Disk, setpoint, torque clamp and the loop's extensions (the config's x0, v0 are not used).
    tau, kp : float
        Sampling period [s] and gain [N m/rad].
    grid : int
        Cells per axis, 2..2000.
    duration : float
        Simulated time per cell [s]; cells still moving then are ``UNDECIDED`` (not at rest).
    x0_max, v0_max : float, optional
        Half-ranges of ``x0 - x_d`` [rad] and ``v0`` [rad/s] (default :func:`basin_ranges`).
    progress : callable, optional
        Called with the fraction done.

    Returns
    -------
    Basin

    Raises
    ------
    ParameterError
        A value out of range (named).
    """
    if not (isinstance(grid, int) and 2 <= grid <= 2000):
        raise ParameterError(f"grid = {grid!r} is out of range: allowed integer 2 <= grid <= 2000")
    duration = check_real("duration", duration, low=0.0, low_open=True)
    tau = check_real("tau", tau, low=0.0, low_open=True)
    kp = check_real("kp", kp, low=0.0)
    x_half, v_half, note = basin_ranges(config, tau, kp)
    x_given, v_given = _positive("x0_max", x0_max), _positive("v0_max", v0_max)
    notes = (note,) if note and (x_given is None or v_given is None) else ()
    x_half, v_half = x_given or x_half, v_given or v_half
    x0 = _lattice(config.setpoint, x_half, grid)
    v0 = _lattice(0.0, v_half, grid)
    xs, vs = np.meshgrid(x0, v0)
    outcome = _outcomes(config, tau, kp, xs, vs, duration, progress)
    positive = x0 >= config.setpoint
    boundary = np.full(grid, np.nan)
    for i, row in enumerate(outcome[:, positive]):
        moving = np.flatnonzero(row != REST)
        if moving.size:
            boundary[i] = x0[positive][moving[0]]
    x_cr = stability.x0_critical(config.disk, config.control(Point("basin", tau, kp)))
    band = config.disk.static_friction / kp if kp > 0.0 else math.inf
    return Basin(tau, kp, x0, v0, outcome, boundary, config.setpoint, duration, x_cr, band,
                 _velocity_scale(config, tau, kp), notes)


def refine_boundary(config: Config, tau: float, kp: float, low: float, high: float, *, v0: float = 0.0,
                    duration: float, rtol: float = 1e-6, points: int = 32) -> tuple[float, float]:
    """Narrow a rest boundary bracket by multisection with the batch simulator.

    Parameters
    ----------
    config : Config
    tau, kp : float
    low, high : float
        Initial angles [rad]: ``low`` rests, ``high`` does not (both on the same side of x_d).
    v0 : float
        Initial velocity [rad/s] of every run.
    duration : float
        Simulated time per run [s] (runs still moving count as not at rest).
    rtol : float
        Stop when ``high - low <= rtol |high - x_d|``.
    points : int
        Runs per step (the bracket shrinks ``points + 1`` times per step).

    Returns
    -------
    (float, float)
        ``(low, high)``: the last angle that rests and the first that does not, on the sampled points.

    Raises
    ------
    ParameterError
        ``low`` does not rest or ``high`` does.
    """
    ends = _outcomes(config, tau, kp, np.array([low, high]), v0, duration)
    if ends[0] != REST or ends[1] == REST:
        raise ParameterError(f"refine_boundary: x0 = {low:g} rad must rest and x0 = {high:g} rad must not "
                             f"(outcome codes {ends.tolist()} after {duration:g} s)")
    for _ in range(200):
        if abs(high - low) <= rtol * abs(high - config.setpoint):
            break
        xs = np.linspace(low, high, points + 2)[1:-1]
        moving = np.flatnonzero(_outcomes(config, tau, kp, xs, v0, duration) != REST)
        if moving.size:
            i = int(moving[0])
            low, high = (float(xs[i - 1]) if i else low), float(xs[i])
        else:
            low = float(xs[-1])
    return low, high


def limit_cycle_orbit(config: Config, tau: float, kp: float, *, periods: float = 2.0,
                      per_period: int = 400) -> dict[str, np.ndarray] | None:
    """The exact run from the Eq. 23 point ``(x_d + x0_cr, 0)``: the unstable limit cycle in (x, v).

    The scalar simulator (:func:`~sdfric_ros.core.simulator.simulate`, the config's extensions included)
    runs ``periods`` periods ``2 pi tau / vartheta``; its exact state is sampled ``per_period`` times a
    period.  Returns ``{"t", "x", "v", "amplitudes"}`` (amplitudes: ``|x - x_d|`` at the velocity
    reversals), or None where there is no x0_cr or the multipliers are real.
    """
    control = config.control(Point("basin", tau, kp))
    x_cr = stability.x0_critical(config.disk, control)
    vartheta = stability.characteristic_si(config.disk, control).vartheta
    if x_cr is None or not vartheta > 0.0:
        return None
    period = 2.0 * math.pi * tau / vartheta
    # a little longer than the periods, so that the reversal ending the last one is among the events
    run = simulate(config.disk, control, InitialState(config.setpoint + x_cr, 0.0), (periods + 0.05) * period)
    t = np.linspace(0.0, min(periods * period, float(run.t[-1])), max(2, int(round(periods * per_period))))
    x, v = run.dense(t)
    amplitudes = np.array([abs(e.x - config.setpoint) for e in run.events if e.kind == "reversal"])
    return {"t": t, "x": x, "v": v, "amplitudes": amplitudes}


def boundary_curves(basin: Basin) -> dict[str, np.ndarray]:
    """The ``--csv`` columns: ``v0_rad_per_s`` and ``x0_boundary_rad`` (per row, the smallest x0 >= x_d that
    does not rest; empty where the whole positive side rests)."""
    return {"v0_rad_per_s": basin.v0.copy(), "x0_boundary_rad": basin.boundary.copy()}




def _refined(config: Config, basin: Basin, duration: float) -> tuple[float, float] | None:
    """The v0 = 0 grid boundary narrowed by :func:`refine_boundary` (None where there is no bracket)."""
    edge = basin.rest_boundary()
    if not math.isfinite(edge) or edge - basin.step_x0 < basin.setpoint:
        return None
    try:  # from the last cell at rest (rest is final) to the row's end: the first moving cell may be undecided
        return refine_boundary(config, basin.tau, basin.kp, edge - basin.step_x0, float(basin.x0[-1]),
                               duration=duration)
    except ParameterError:  # the whole row rests in the longer runs
        return None


def _notes(config: Config, basin: Basin, refined: tuple[float, float] | None, refine_duration: float,
           orbit: dict[str, np.ndarray] | None) -> list[str]:
    counts = basin.counts()
    n = basin.outcome.size
    notes = [", ".join(f"{v} {k}" for k, v in counts.items()) + f" of {n} initial conditions"]
    control = config.control(Point("basin", basin.tau, basin.kp))
    if basin.x0_cr is not None:
        ch = stability.characteristic_si(config.disk, control)
        r = stability.half_cycle_ratio(ch)
        c = config.disk.coulomb_friction / basin.kp * (1.0 + r)
        notes.append(f"Eq. 23: x0_cr = {basin.x0_cr:.6g} rad = c/(r - 1), the unstable limit-cycle amplitude "
                     f"(r = {r:.6g}, c = {c:.6g} rad)")
        if not eq24_applies(control, config.disk):
            notes.append("Eq. 23 is the paper's loop's: this loop's delay, kd or fS > fC are not in it "
                         "(the simulated boundary is this loop's)")
    edge = basin.rest_boundary()
    if not math.isfinite(edge):
        return notes + ["rest boundary at v0 = 0: every initial angle of the grid rests"] + list(basin.notes)
    line = f"rest boundary at v0 = 0: grid {edge:.6g} rad (step {basin.step_x0:.3g} rad)"
    if refined is not None:
        mid = 0.5 * (refined[0] + refined[1])
        line += f", refined {mid:.7g} rad ({refine_duration:g} s runs)"
        if basin.x0_cr is not None:
            line += f", {mid / basin.x0_cr - 1.0:+.2e} relative to Eq. 23"
    notes.append(line)
    if orbit is not None and orbit["amplitudes"].size:
        notes.append("limit-cycle run from (x_d + x0_cr, 0): half-cycle amplitudes "
                     + ", ".join(f"{a:.6g}" for a in orbit["amplitudes"].tolist()) + " rad")
    return notes + list(basin.notes)


def chart_basin(config: Config, tau: float, kp: float, *, grid: int = 200, duration: float = 3.0,
                x0_max: float | None = None, v0_max: float | None = None, width: int = 1000, height: int = 700,
                progress: Callable[[float], None] | None = None):
    """The basin of attraction at (tau, kp): rest / growing / undecided of every (x0, v0), with overlays.

    Overlays: ``x_d +- x0_cr`` (Eq. 23) as vertical lines with markers on the v0 = 0 axis, the unstable
    limit cycle (:func:`limit_cycle_orbit`), the rest band ``|x0 - x_d| <= fS/kp`` at v0 = 0 and the
    v0 = 0 boundary refined by :func:`refine_boundary` (runs :data:`REFINE_DURATION_FACTOR` x
    ``duration`` long).  Parameters as :func:`basin_grid`; ``width`` x ``height`` pixels.

    Returns
    -------
    Chart
        Kind ``basin``; ``curves`` = :func:`boundary_curves`; ``data``: ``basin``, ``refined``, ``orbit``.
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from sdfric_ros.charts.figure import BLUE, GREEN, RED, cell_edges, new_figure
    from sdfric_ros.charts.stability import SIM_COLOURS, Chart

    basin = basin_grid(config, tau, kp, grid=grid, duration=duration, x0_max=x0_max, v0_max=v0_max,
                       progress=progress)
    refine_duration = REFINE_DURATION_FACTOR * duration
    refined = _refined(config, basin, refine_duration)
    orbit = limit_cycle_orbit(config, tau, kp)
    fig = new_figure(width, height)
    ax = fig.add_subplot(1, 1, 1)
    cmap = ListedColormap([SIM_COLOURS[o] for o in BATCH_OUTCOMES])
    x_edges, v_edges = cell_edges(basin.x0), cell_edges(basin.v0)
    ax.pcolormesh(x_edges, v_edges, basin.outcome, cmap=cmap, vmin=-0.5, vmax=len(BATCH_OUTCOMES) - 0.5,
                  shading="flat", rasterized=True)
    xd = basin.setpoint
    if basin.x0_cr is not None:
        for k, sign in enumerate((1.0, -1.0)):
            ax.axvline(xd + sign * basin.x0_cr, color="k", lw=1.2, ls="--",
                       label=f"$x_d \\pm x_{{0,cr}}$, Eq. 23 ($x_{{0,cr}}$ = {basin.x0_cr:.5g} rad)" if not k else None)
        ax.plot([xd - basin.x0_cr, xd + basin.x0_cr], [0.0, 0.0], ls="none", marker="D", ms=7, mfc="white",
                mec="k", mew=1.5)
    if orbit is not None:
        paper = eq24_applies(config.control(Point("basin", tau, kp)), config.disk)
        ax.plot(orbit["x"], orbit["v"], color=BLUE, lw=1.6,
                label=("unstable limit cycle: exact run" if paper else "exact run of this loop")
                + " from $(x_d + x_{0,cr}, 0)$, 2 periods")
    if math.isfinite(basin.rest_band) and basin.rest_band < x_edges[-1] - xd:
        ax.plot([xd - basin.rest_band, xd + basin.rest_band], [0.0, 0.0], color=GREEN, lw=4, solid_capstyle="butt",
                label=f"rest band $|x_0 - x_d| \\leq f_S/k_p$ = {basin.rest_band:.3g} rad, $v_0$ = 0")
    if refined is not None:
        ax.plot([0.5 * (refined[0] + refined[1])], [0.0], ls="none", marker="x", ms=9, mew=2, color=RED,
                label=f"measured rest boundary at $v_0$ = 0: {0.5 * (refined[0] + refined[1]):.6g} rad")
    ax.set_xlim(x_edges[0], x_edges[-1])
    ax.set_ylim(v_edges[0], v_edges[-1])
    ax.set_xlabel(r"initial angle $x_0$ [rad]")
    ax.set_ylabel(r"initial angular velocity $v_0$ [rad/s]")
    d = config.disk
    ax.set_title(f"Basin of attraction at τ = {tau * 1e3:g} ms, kp = {kp:g} N m/rad: {grid} x {grid} initial "
                 f"conditions, {duration:g} s each\nm = {d.inertia:.4g} kg m², b = {d.viscous_damping:.4g} N m s, "
                 f"fC = {d.coulomb_friction:.4g} N m, x_d = {xd:g} rad", fontsize=11)
    ax.grid(True, alpha=0.3)
    counts = basin.counts()
    handles, labels = ax.get_legend_handles_labels()
    for o in BATCH_OUTCOMES:
        handles.append(Patch(color=SIM_COLOURS[o]))
        labels.append(f"simulated: {o} ({counts[str(o)]} cells)")
    ax.legend(handles, labels, loc="upper right", fontsize=8, framealpha=0.92)
    fig.tight_layout()
    chart = Chart("basin", fig, boundary_curves(basin))
    chart.data.update(basin=basin, refined=refined, orbit=orbit)
    chart.notes.extend(_notes(config, basin, refined, refine_duration, orbit))
    return chart
