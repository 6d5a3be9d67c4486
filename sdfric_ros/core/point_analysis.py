"""One point analysed every way the paper does: frictionless, describing function, Eq. 23-24, simulation.

The dictionaries built here are the JSON contract of ``sdfric points`` and
``sdfric stability`` (docs/design.md, "CLI"); the monitor node and ``sdfric
analyze`` report the same theory keys.  :func:`predicted_envelope` is the one
place where the envelope the theory predicts is computed (``r =
rho^{pi/vartheta}``, ``c = Delta (1 + r)``, classified from the first
half-cycle amplitude): the monitor, ``sdfric analyze`` and the reports call it.

Examples
--------
>>> from sdfric_ros.core.config import load_config
>>> paper = load_config()
>>> row = analyse_point(paper, paper.point("A"))
>>> row["region"], row["coulomb_stable"], str(row["envelope"]), round(row["x0_cr"], 4)
('complex', True, 'concave', 0.4137)
>>> th = predicted_envelope(paper.disk, paper.control(paper.point("D")), 0.4)
>>> str(th.envelope), round(th.r, 3)
('linear', 1.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sdfric_ros.core import stability
from sdfric_ros.core.config import SELF_CONSISTENT, Config, Point
from sdfric_ros.core.contracts import AnalyticRow, Envelope, PointRow, SimulationRow
from sdfric_ros.core.envelope import EnvelopeEstimate, classify, estimate_envelope
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState, dimensionless
from sdfric_ros.core.simulator import SimulationResult, simulate

__all__ = ["ANALYTIC_KEYS", "SIMULATION_KEYS", "finite_or_none", "velocity_amplitude", "analytic",
           "PredictedEnvelope", "predicted_envelope", "Margins", "margins", "RunSummary", "run_point",
           "analyse_point"]

ANALYTIC_KEYS = tuple(AnalyticRow.__annotations__)
SIMULATION_KEYS = tuple(SimulationRow.__annotations__)


def finite_or_none(value: float | None) -> float | None:
    """JSON has no inf/nan: those become null.

    >>> finite_or_none(float("inf")), finite_or_none(2), finite_or_none(None)
    (None, 2.0, None)
    """
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def velocity_amplitude(disk: DiskParameters, kp: float, x0: float, setting: float | str) -> float | None:
    """The describing function's velocity amplitude V [rad/s] for this point.

    Parameters
    ----------
    disk : DiskParameters
    kp : float
        Gain [N m/rad].
    x0 : float
        Initial amplitude about the setpoint [rad].
    setting : float or ``"self_consistent"``
        The configured V, or ``self_consistent``: V = x0 omega_d of the DF model itself.

    Returns
    -------
    float or None
        None where no self-consistent V exists (the effective model is overdamped).
    """
    if setting == SELF_CONSISTENT:
        return stability.self_consistent_velocity_amplitude(disk, kp, x0)
    return float(setting)


def analytic(name: str, disk: DiskParameters, control: ControlParameters, x0: float,
             v_setting: float | str) -> AnalyticRow:
    """The analytic keys of one point (``sdfric stability --json``).

    Parameters
    ----------
    name : str
        The point's name (the ``name`` key).
    disk, control : DiskParameters, ControlParameters
    x0 : float
        The initial amplitude about the setpoint [rad] (Eq. 23-24 use ``|x0|``).
    v_setting : float or ``"self_consistent"``
        The describing function's V (see :func:`velocity_amplitude`).

    Returns
    -------
    AnalyticRow
        JSON-ready: inf and NaN are None.
    """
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
class PredictedEnvelope:
    """The envelope the theory predicts: ``A_{k+1} = r A_k - c`` with ``r = rho^{pi/vartheta}``,
    ``c = Delta (1 + r)``, ``Delta = fC/kp``, classified from ``first_amplitude``."""

    envelope: Envelope
    r: float
    c: float
    q: float | None
    delta: float
    first_amplitude: float


def predicted_envelope(disk: DiskParameters, control: ControlParameters, first_amplitude: float
                       ) -> PredictedEnvelope:
    """The theory's envelope for a run whose first half-cycle amplitude is ``first_amplitude``.

    Parameters
    ----------
    disk, control : DiskParameters, ControlParameters
    first_amplitude : float
        A_0 [rad]: the measured first amplitude where there is one, else ``|x0 - x_d|``.

    Returns
    -------
    PredictedEnvelope
        Where r or Delta is not finite (real multipliers, kp = 0) the class is ``growing``
        for r > 1 and ``convex`` otherwise, and ``c`` is NaN.
    """
    r = stability.half_cycle_ratio(stability.characteristic_si(disk, control))
    delta = disk.coulomb_friction / control.kp if control.kp > 0 else math.inf
    first = abs(float(first_amplitude))
    if math.isfinite(r) and math.isfinite(delta):
        c = delta * (1.0 + r)
        envelope, q = classify(r, c, first)
        return PredictedEnvelope(envelope, r, c, q, delta, first)
    return PredictedEnvelope(Envelope.GROWING if r > 1 else Envelope.CONVEX, r, math.nan, None, delta, first)


class Margins(dict):
    """The stability margins of a disk at an operating point (a ``dict`` of JSON-ready values).

    Keys: ``kp_over_kp_max`` (frictionless limit), ``kp_over_kp_cr`` (Eq. 24 at the first amplitude;
    None where Eq. 24 has no root), ``df_stable`` (describing function), ``kp_safe`` (the largest
    stable kp at this tau: kp_cr where Eq. 24 extends the frictionless region, else kp_max),
    ``tau_safe`` (the largest stable tau at this kp from the first amplitude), ``envelope`` (predicted).
    """


def margins(disk: DiskParameters, control: ControlParameters, first_amplitude: float,
            velocity_amplitude: float | None = None) -> Margins:
    """How far the operating point ``(tau, kp)`` is from the limits of this disk (see :class:`Margins`).

    Examples
    --------
    >>> from sdfric_ros.core.config import load_config
    >>> paper = load_config()
    >>> m = margins(paper.disk, paper.control(paper.point("A")), 0.4, 32.4593)
    >>> round(m["kp_over_kp_max"], 3), round(m["kp_over_kp_cr"], 3), m["df_stable"], str(m["envelope"])
    (4.998, 0.981, True, 'concave')
    """
    tau, kp = control.sample_period, control.kp
    amplitude = abs(float(first_amplitude))
    limit, _ = stability.kp_max(disk, tau)
    critical = stability.kp_critical(disk, tau, amplitude) if amplitude > 0.0 else None
    safe = critical if critical is not None and critical > limit else limit
    out = Margins(kp_over_kp_max=finite_or_none(kp / limit) if limit > 0 else None,
                  kp_over_kp_cr=finite_or_none(kp / critical) if critical else None,
                  df_stable=(stability.df_stable(disk, control, velocity_amplitude)
                             if velocity_amplitude else None),
                  kp_safe=finite_or_none(safe), tau_safe=_tau_safe(disk, control, amplitude),
                  envelope=predicted_envelope(disk, control, amplitude).envelope if kp > 0 else None)
    return out


def _tau_safe(disk: DiskParameters, control: ControlParameters, amplitude: float) -> float | None:
    """The largest tau at this kp that the Eq. 24 verdict calls stable (None if none in 1e-6..1e3 tau)."""
    if control.kp <= 0.0 or amplitude <= 0.0:
        return None

    def stable(tau: float) -> bool:
        return stability.coulomb_stable(disk, ControlParameters(tau, control.kp, control.setpoint), amplitude)
    taus = control.sample_period * np.geomspace(1e-6, 1e3, 91)
    flags = [stable(float(t)) for t in taus]
    if not flags[0]:
        return None
    last = max(k for k, f in enumerate(flags) if f and all(flags[:k + 1]))
    if last == len(taus) - 1:
        return None  # stable over the whole range: no limit found
    lo, hi = float(taus[last]), float(taus[last + 1])
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


@dataclass(frozen=True)
class RunSummary:
    """An exact simulation and the envelope of its sampled trajectory."""

    run: SimulationResult
    envelope: EnvelopeEstimate

    def as_dict(self) -> SimulationRow:
        e = self.envelope
        return {"outcome": self.run.outcome, "t_rest": finite_or_none(self.run.t_rest),
                "x_rest": finite_or_none(self.run.x_rest), "envelope": e.envelope,
                "r": finite_or_none(e.r), "c": finite_or_none(e.c)}


def run_point(disk: DiskParameters, control: ControlParameters, initial: InitialState,
              duration: float) -> RunSummary:
    """The exact simulation of one point and the envelope of its sampled trajectory (the monitor's estimator).

    Parameters
    ----------
    disk, control, initial : DiskParameters, ControlParameters, InitialState
    duration : float
        Simulated time [s].

    Returns
    -------
    RunSummary
    """
    run = simulate(disk, control, initial, duration)
    env = estimate_envelope(run.t, run.x, setpoint=control.setpoint, noise=0.0)  # exact: no noise
    return RunSummary(run, env)


def analyse_point(config: Config, point: Point) -> PointRow:
    """All keys of ``sdfric points --json`` for one point of a configuration.

    Parameters
    ----------
    config : Config
    point : Point

    Returns
    -------
    PointRow
    """
    control = config.control(point)
    x0 = config.initial.position - config.setpoint
    out = analytic(point.name, config.disk, control, x0, config.velocity_amplitude)
    out.update(run_point(config.disk, control, config.initial, config.duration).as_dict())
    return out
