"""Boundary curves of the stability charts and the simulated grid they are checked against (no matplotlib).

The curves are the core functions of :mod:`sdfric_ros.core.stability` evaluated
at given abscissae (one array per ``--csv`` column, SI units for the
dimensional charts); :func:`simulate_grid` runs the exact batch simulator on a
(tau, kp) grid and :func:`agreement` counts how its cells agree with a limit.

Examples
--------
>>> from sdfric_ros.core.config import load_config
>>> c = dimensional_curves(load_config(), np.array([2e-3]))
>>> round(float(c["kp_eq24_Nm_per_rad"][0]), 3)
0.51
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from sdfric_ros.core import stability
from sdfric_ros.core.batch import GROWING, REST, UNDECIDED, simulate_batch
from sdfric_ros.core.config import Config, Point
from sdfric_ros.core.errors import ConfigError, ParameterError
from sdfric_ros.core.loop_limits import eq24_applies, simulated_kp_critical
from sdfric_ros.core.loop_stability import loop_kp_max

__all__ = ["dimensionless_curves", "dimensional_curves", "simulated_limit_curve", "delay_curves",
           "SIMULATED_LIMIT_POINTS", "write_curves_csv", "read_curves_csv", "nice_ceil",
           "default_ranges", "check_range", "simulate_grid", "Agreement", "agreement", "AGREEMENT_BAND"]

#: Relative half-width of the band around an analytic limit left out of the simulated-chart comparison.
AGREEMENT_BAND = 0.01


def _none_to_nan(value: float | None) -> float:
    return math.nan if value is None else float(value)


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


def dimensional_curves(config: Config, tau: np.ndarray, simulated: dict[str, np.ndarray] | None = None
                       ) -> dict[str, np.ndarray]:
    """Fig. 4 boundaries [N m/rad] of the config's disk and loop at the sampling periods ``tau`` [s].

    Columns: ``tau_s``; ``kp_frictionless_Nm_per_rad`` (:func:`stability.kp_max`, viscous damping only;
    with a delay or kd the augmented map's :func:`~sdfric_ros.core.loop_stability.loop_kp_max`);
    ``kp_describing_function_Nm_per_rad`` (the same with the describing function's damping, the config's
    V; NaN where V is ``self_consistent``, which has no single curve); ``kp_eq24_Nm_per_rad``
    (:func:`stability.kp_critical` for the config's |x0 - x_d|, NaN where none).  Where Eq. 24 does not
    carry over (delay, kd, fS > fC) that column is NaN and ``kp_cr_simulated_Nm_per_rad`` holds the
    simulated limit (:func:`~sdfric_ros.core.loop_limits.simulated_kp_critical` at up to
    :data:`SIMULATED_LIMIT_POINTS` periods, interpolated linearly between them; interpolated from
    ``simulated``, curves computed before, when given -- as are the augmented map's limits of a delayed or
    PD loop, in log-log).
    """
    tau = np.asarray(tau, dtype=float)
    disk = config.disk
    x0 = abs(config.initial.position - config.setpoint)
    v_amp = config.velocity_amplitude if isinstance(config.velocity_amplitude, float) else None
    probe = config.control(Point("curve", float(tau[0]) if tau.size else 1e-3, 1.0))
    if probe.kd == 0.0 and probe.input_delay == 0.0:
        frictionless = disk.with_damping(disk.viscous_damping, 0.0)
        kp_f = np.array([stability.kp_max(frictionless, t)[0] for t in tau.tolist()])
        kp_df = np.array([stability.kp_df_max(disk, t, v_amp)[0] if v_amp else math.nan for t in tau.tolist()])
    elif simulated is not None and "kp_frictionless_Nm_per_rad" in simulated:  # reuse: interpolate in log-log
        kp_f, kp_df = (_loglog(tau, simulated["tau_s"], simulated[key])
                       for key in ("kp_frictionless_Nm_per_rad", "kp_describing_function_Nm_per_rad"))
    else:  # the augmented map's limit: smooth in tau, computed at a few periods, interpolated in log-log
        kp_f = _smooth_limit(lambda t: loop_kp_max(disk, t, probe.kd, probe.input_delay), tau)
        effective = stability.effective_disk(disk, v_amp) if v_amp else None
        kp_df = (_smooth_limit(lambda t: loop_kp_max(effective, t, probe.kd, probe.input_delay), tau) if v_amp
                 else np.full(tau.shape, math.nan))
    out = {"tau_s": tau, "kp_frictionless_Nm_per_rad": kp_f, "kp_describing_function_Nm_per_rad": kp_df}
    if eq24_applies(probe, disk):
        out["kp_eq24_Nm_per_rad"] = np.array([_none_to_nan(stability.kp_critical(disk, t, x0)) if x0 > 0 else math.nan
                                              for t in tau.tolist()])
    else:
        out["kp_eq24_Nm_per_rad"] = np.full(tau.shape, math.nan)
        if simulated is not None and "kp_cr_simulated_Nm_per_rad" in simulated:  # reuse: interpolate
            out["kp_cr_simulated_Nm_per_rad"] = np.interp(tau, simulated["tau_s"], simulated["kp_cr_simulated_Nm_per_rad"],
                                                          left=math.nan, right=math.nan)
        else:
            out["kp_cr_simulated_Nm_per_rad"] = simulated_limit_curve(config, tau)
    return out


#: A frictionless limit of the delayed loop is computed at this many periods at most (then interpolated in
#: log-log: kp_max ~ 1/tau, the interpolation error is below 1e-4 relative on the charts' ranges).
LIMIT_POINTS = 64


def _loglog(tau: np.ndarray, known_tau: np.ndarray, known: np.ndarray) -> np.ndarray:
    """``known(known_tau)`` at ``tau`` by log-log interpolation (NaN outside, or where ``known`` is NaN)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.exp(np.interp(np.log(tau), np.log(known_tau), np.log(known), left=math.nan, right=math.nan))
    return out


def _smooth_limit(limit: Callable[[float], float], tau: np.ndarray) -> np.ndarray:
    """``limit(tau)`` at up to :data:`LIMIT_POINTS` log-spaced periods, interpolated in log-log elsewhere."""
    if tau.size <= LIMIT_POINTS or not np.all(tau > 0):
        return np.array([limit(t) for t in tau.tolist()])
    coarse = np.geomspace(float(tau.min()), float(tau.max()), LIMIT_POINTS)
    values = np.array([limit(t) for t in coarse.tolist()])
    ok = np.isfinite(values) & (values > 0)
    if ok.sum() < 2:
        return np.array([limit(t) for t in tau.tolist()])
    return np.exp(np.interp(np.log(tau), np.log(coarse[ok]), np.log(values[ok])))


#: The simulated kp_cr curve is computed at this many sampling periods at most (then interpolated).
SIMULATED_LIMIT_POINTS = 12


#: The simulated limit curves' relative tolerance (0.4 %: a line width on a chart; two rounds of 64 gains).
CURVE_RTOL = 4e-3


def simulated_limit_curve(config: Config, tau: np.ndarray, duration: float | None = None,
                          kp_top: float | None = None) -> np.ndarray:
    """The simulated Coulomb-extended limit kp_cr(tau) of the config's loop from its |x0 - x_d| [N m/rad]
    (to :data:`CURVE_RTOL`; NaN where every gain up to ``kp_top`` rests)."""
    tau = np.asarray(tau, dtype=float)
    x0 = abs(config.initial.position - config.setpoint)
    if x0 == 0.0 or tau.size == 0:
        return np.full(tau.shape, math.nan)
    # from a tenth of the range on: below it the runs cost 10x the samples and the limit is far above any chart
    coarse = tau if tau.size <= SIMULATED_LIMIT_POINTS else np.linspace(max(tau[0], 0.1 * tau[-1]), tau[-1],
                                                                           SIMULATED_LIMIT_POINTS)
    control = config.control(Point("curve", float(coarse[0]), 1.0))
    values = simulated_kp_critical(config.disk, control, x0, duration=duration or config.duration,
                                   sample_periods=coarse, rtol=CURVE_RTOL, kp_top=kp_top, scan=64)
    if coarse is tau:
        return values
    return np.interp(tau, coarse, values, left=math.nan, right=math.nan)


def delay_curves(config: Config, tau: np.ndarray, delay_ratios: Sequence[float] = (0.0, 0.25, 0.5, 1.0),
                 simulated_points: int = 16, duration: float | None = None) -> dict[str, np.ndarray]:
    """kp_max(tau) and the simulated kp_cr(tau) of the config's disk for input delays ``delta tau``.

    Columns ``tau_s``, ``kp_max_delta_<d>_Nm_per_rad`` (analytic, at every tau), ``kp_cr_delta_<d>_Nm_per_rad``
    (the exact batch simulation from the config's x0, at ``simulated_points`` periods, NaN between) and
    ``kp_eq24_Nm_per_rad`` (the paper's Eq. 24 for delta = 0 where it applies).
    """
    tau = np.asarray(tau, dtype=float)
    disk = config.disk
    x0 = abs(config.initial.position - config.setpoint)
    base = config.control(Point("curve", float(tau[0]), 1.0))
    out: dict[str, np.ndarray] = {"tau_s": tau}
    picks = np.unique(np.linspace(np.searchsorted(tau, 0.1 * tau[-1]), tau.size - 1,
                                  min(simulated_points, tau.size)).round().astype(int))
    for ratio in delay_ratios:
        label = f"{ratio:g}"
        out[f"kp_max_delta_{label}_Nm_per_rad"] = np.array(
            [loop_kp_max(disk, t, base.kd, ratio * t) for t in tau.tolist()])
        column = np.full(tau.shape, math.nan)
        if x0 > 0:  # the delay is delta tau: each period its own delay
            column[picks] = simulated_kp_critical(disk, base, x0, duration=duration or config.duration,
                                                  sample_periods=tau[picks], delay_ratio=ratio, rtol=CURVE_RTOL,
                                                  scan=64)
        out[f"kp_cr_delta_{label}_Nm_per_rad"] = column
    if eq24_applies(replace(base, input_delay=0.0), disk) and x0 > 0:
        out["kp_eq24_Nm_per_rad"] = np.array([_none_to_nan(stability.kp_critical(disk, t, x0))
                                              for t in tau.tolist()])
    return out


def write_curves_csv(curves: dict[str, np.ndarray], path: str | Path) -> None:
    """Write the curves as CSV, one column per curve (``repr`` floats; empty cell where NaN)."""
    names = list(curves)
    columns = [np.asarray(curves[k], dtype=float) for k in names]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for row in zip(*(c.tolist() for c in columns)):
        w.writerow(["" if math.isnan(v) else repr(v) for v in row])
    try:
        Path(path).write_text(buf.getvalue())
    except OSError as exc:
        raise ConfigError(f"--csv {str(path)!r} cannot be written: {exc.strerror or exc}") from None


def read_curves_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a file of :func:`write_curves_csv` back (NaN for empty cells)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    names, body = rows[0], rows[1:]
    return {n: np.array([float(r[i]) if r[i] else math.nan for r in body]) for i, n in enumerate(names)}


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


def check_range(name: str, value: float | None, default: float) -> float:
    if value is None:
        return default
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ParameterError(f"{name} = {value!r} is out of range: allowed {name} > 0 (finite)")
    return float(value)



def simulate_grid(config: Config, *, grid: int = 200, duration: float = 3.0, tau_range: tuple[float, float],
                  kp_range: tuple[float, float], progress: Callable[[float], None] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Outcome of the exact batch simulation on a ``grid`` x ``grid`` (tau, kp) grid (cell centres).

    Returns ``(tau, kp, outcome)`` with ``outcome[i_kp, i_tau]`` one of
    :data:`~sdfric_ros.core.batch.REST`, ``GROWING``, ``UNDECIDED``.
    """
    tau = np.linspace(tau_range[0], tau_range[1], grid)
    kp = np.linspace(kp_range[0], kp_range[1], grid)
    taus, kps = np.meshgrid(tau, kp)
    d = config.disk
    c = config.control(Point("grid", float(tau[0]), 1.0))
    res = simulate_batch(d.inertia, d.viscous_damping, d.coulomb_friction, taus, kps, config.initial.position,
                         config.initial.velocity, duration=duration, setpoint=config.setpoint,
                         max_effort=config.max_effort, static_friction=d.static_friction if d.has_stiction else None,
                         kd=c.kd, input_delay=c.input_delay, position_quantum=c.position_quantum, progress=progress)
    return tau, kp, res.outcome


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


