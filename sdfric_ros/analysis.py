"""One point analysed every way the paper does: frictionless, describing function, Eq. 23-24, simulation.

The dictionaries built here are the JSON contract of ``sdfric points`` and
``sdfric stability`` (DESIGN.md section 5); the monitor node reports the same
theory keys.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sdfric_ros import stability
from sdfric_ros.config import SELF_CONSISTENT, Config, Point
from sdfric_ros.envelope import EnvelopeEstimate, estimate_envelope
from sdfric_ros.parameters import ControlParameters, DiskParameters, InitialState, dimensionless
from sdfric_ros.simulator import SimulationResult, simulate

ANALYTIC_KEYS = ("name", "tau", "kp", "theta", "p", "sigma", "delta", "rho", "vartheta", "region",
                 "frictionless_stable", "df_stable", "coulomb_stable", "x0_cr", "kp_cr")
SIMULATION_KEYS = ("outcome", "t_rest", "x_rest", "envelope", "r", "c")


def finite_or_none(value: float | None) -> float | None:
    """JSON has no inf/nan: those become null."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def format_value(value: object, digits: int = 4, unit: str = "") -> str:
    """A value for people: '-' for None, yes/no, ``digits`` significant digits and an optional unit.

    >>> format_value(None), format_value(True), format_value(0.0442507, 3, "rad"), format_value("concave")
    ('-', 'yes', '0.0443 rad', 'concave')
    """
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}g}" + (f" {unit}" if unit else "")
    return str(value)


def velocity_amplitude(disk: DiskParameters, kp: float, x0: float, setting: float | str) -> float | None:
    """The DF velocity amplitude V for this point: the configured value or V = x0 omega_d."""
    if setting == SELF_CONSISTENT:
        return stability.self_consistent_velocity_amplitude(disk, kp, x0)
    return float(setting)


def analytic(name: str, disk: DiskParameters, control: ControlParameters, x0: float,
             v_setting: float | str) -> dict:
    """The analytic keys of DESIGN.md section 5 for one point (x0 is the initial amplitude about x_d)."""
    g = dimensionless(disk, control)
    ch = stability.characteristic_si(disk, control)
    v_amp = velocity_amplitude(disk, control.kp, x0, v_setting)
    df = stability.df_stable(disk, control, v_amp) if v_amp else None
    return {
        "name": name,
        "tau": control.sample_period,
        "kp": control.kp,
        "theta": finite_or_none(g.theta),
        "p": finite_or_none(g.p),
        "sigma": finite_or_none(g.sigma),
        "delta": finite_or_none(g.delta),
        "rho": finite_or_none(ch.rho),
        "vartheta": finite_or_none(ch.vartheta),
        "region": ch.region,
        "frictionless_stable": stability.frictionless_stable(disk, control),
        "df_stable": df,
        "coulomb_stable": stability.coulomb_stable(disk, control, x0),
        "x0_cr": finite_or_none(stability.x0_critical(disk, control)),
        "kp_cr": finite_or_none(stability.kp_critical(disk, control.sample_period, abs(x0)) if x0 else None),
    }


@dataclass(frozen=True)
class RunSummary:
    run: SimulationResult
    envelope: EnvelopeEstimate

    def as_dict(self) -> dict:
        e = self.envelope
        return {"outcome": self.run.outcome, "t_rest": finite_or_none(self.run.t_rest),
                "x_rest": finite_or_none(self.run.x_rest), "envelope": e.envelope,
                "r": finite_or_none(e.r), "c": finite_or_none(e.c)}


def run_point(disk: DiskParameters, control: ControlParameters, initial: InitialState,
              duration: float) -> RunSummary:
    """Exact simulation and the envelope of its sampled trajectory (the monitor's estimator)."""
    run = simulate(disk, control, initial, duration)
    env = estimate_envelope(run.t, run.x, setpoint=control.setpoint)
    return RunSummary(run, env)


def analyse_point(config: Config, point: Point) -> dict:
    """All keys of ``sdfric points --json`` for one point of a configuration."""
    control = config.control(point)
    x0 = config.initial.position - config.setpoint
    out = analytic(point.name, config.disk, control, x0, config.velocity_amplitude)
    out.update(run_point(config.disk, control, config.initial, config.duration).as_dict())
    return out
