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
from functools import lru_cache

import numpy as np

from sdfric_ros.core import loop_limits, loop_stability, stability
from sdfric_ros.core.config import SELF_CONSISTENT, Config, Point
from sdfric_ros.core.contracts import AnalyticRow, Envelope, PointRow, Region, SimulationRow
from sdfric_ros.core.envelope import EnvelopeEstimate, classify, estimate_envelope
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState, dimensionless
from sdfric_ros.core.simulator import SimulationResult, simulate

__all__ = ["ANALYTIC_KEYS", "SIMULATION_KEYS", "finite_or_none", "velocity_amplitude", "analytic",
           "PredictedEnvelope", "predicted_envelope", "simulated_envelope", "MARGIN_KEYS", "Margins", "margins", "RunSummary", "run_point",
           "analyse_point"]

ANALYTIC_KEYS = tuple(AnalyticRow.__annotations__)
SIMULATION_KEYS = tuple(SimulationRow.__annotations__)


def finite_or_none(value: float | None) -> float | None:
    """JSON has no inf/nan: those become null.

    Parameters
    ----------
    value : float or None
        Anything ``float`` takes (an int, a numpy scalar).

    Returns
    -------
    float or None
        ``float(value)``, or None for None, inf and NaN.

    Examples
    --------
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
    v_amp = velocity_amplitude(disk, control.kp, x0, v_setting)
    tau = control.sample_period
    if control.kd == 0.0 and control.input_delay == 0.0:
        kp_max = stability.kp_max(disk, tau)[0]  # the closed form (Eq. 16)
    else:
        kp_max = loop_stability.loop_kp_max(disk, tau, control.kd, control.input_delay)
    method = loop_limits.kp_cr_method(control, disk)
    if control.kd == 0.0 and control.input_delay == 0.0:  # the paper's two multipliers (Eq. 14-16)
        ch = stability.characteristic_si(disk, control)
        rho, vartheta, region = ch.rho, ch.vartheta, ch.region
        frictionless = stability.frictionless_stable(disk, control)
        df = stability.df_stable(disk, control, v_amp) if v_amp else None
    else:  # the augmented map of the delayed PD loop
        rho, vartheta, region = _dominant(disk, control)
        frictionless = rho < 1.0
        df = (loop_stability.loop_spectral_radius(stability.effective_disk(disk, v_amp), tau, control.kp,
                                                  control.kd, control.input_delay) < 1.0) if v_amp else None
    if method == "eq24":
        coulomb = stability.coulomb_stable(disk, control, x0)
        x0_cr = stability.x0_critical(disk, control)
        kp_cr = stability.kp_critical(disk, tau, abs(x0)) if x0 else None
    else:
        coulomb = loop_limits.simulated_coulomb_stable(disk, control, x0)
        x0_cr = None  # Eq. 23 does not carry over
        kp_cr = loop_limits.simulated_kp_critical(disk, control, x0) if x0 else None
    return {
        "name": name,
        "tau": tau,
        "kp": control.kp,
        "theta": finite_or_none(g.theta),
        "p": finite_or_none(g.p),
        "sigma": finite_or_none(g.sigma),
        "delta": finite_or_none(g.delta),
        "rho": finite_or_none(rho),
        "vartheta": finite_or_none(vartheta),
        "region": region,
        "frictionless_stable": frictionless,
        "df_stable": df,
        "coulomb_stable": coulomb,
        "x0_cr": finite_or_none(x0_cr),
        "kp_cr": finite_or_none(kp_cr),
        "kp_max": finite_or_none(kp_max),
        "kp_cr_method": method,
        "kp_passivity": finite_or_none(loop_limits.passivity_kp(disk, control)),
        "rest_band": finite_or_none(loop_limits.rest_band(disk, control)),
    }


def _dominant(disk: DiskParameters, control: ControlParameters) -> tuple[float, float, Region]:
    """Spectral radius, argument of the dominant multiplier and its region for the augmented map."""
    z = np.linalg.eigvals(loop_stability.loop_matrix(disk, control.sample_period, control.kp, control.kd,
                                                     control.input_delay))
    top = z[np.argmax(np.abs(z))]
    rho = float(abs(top))
    if abs(top.imag) > 1e-12 * max(rho, 1e-300):
        return rho, abs(float(np.angle(top))), "complex"
    return rho, 0.0 if top.real >= 0 else math.pi, "real_positive" if top.real >= 0 else "real_negative"


@dataclass(frozen=True)
class PredictedEnvelope:
    """The envelope the theory predicts: ``A_{k+1} = r A_k - c`` with ``r = rho^{pi/vartheta}``,
    ``c = Delta (1 + r)``, ``Delta = fC/kp`` (where the prediction is simulated: ``fS/kp``, the stick band),
    classified from ``first_amplitude``."""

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
        for r > 1 and ``convex`` otherwise, and ``c`` is NaN.  Where Eq. 23/24 do not carry over
        (input delay, kd > 0, fS > fC: :func:`~sdfric_ros.core.loop_limits.eq24_applies`) the envelope is
        that of the exact simulation from ``A_0`` at rest (:func:`simulated_envelope`).
    """
    if not loop_limits.eq24_applies(control, disk):
        return simulated_envelope(disk, control, first_amplitude)
    r = stability.half_cycle_ratio(stability.characteristic_si(disk, control))
    delta = disk.coulomb_friction / control.kp if control.kp > 0 else math.inf
    first = abs(float(first_amplitude))
    if math.isfinite(r) and math.isfinite(delta):
        c = delta * (1.0 + r)
        envelope, q = classify(r, c, first)
        return PredictedEnvelope(envelope, r, c, q, delta, first)
    return PredictedEnvelope(Envelope.GROWING if r > 1 else Envelope.CONVEX, r, math.nan, None, delta, first)


@lru_cache(maxsize=64)
def simulated_envelope(disk: DiskParameters, control: ControlParameters, first_amplitude: float,
                       duration: float = 5.0) -> PredictedEnvelope:
    """The envelope of the exact run from ``x_d + |A_0|`` at rest, estimated as the monitor does (noise-free).

    Cached (the arguments are hashable).

    Parameters
    ----------
    disk, control : DiskParameters, ControlParameters
        Every extension included.
    first_amplitude : float
        A_0 [rad] (its sign is ignored).
    duration : float
        Simulated time [s].

    Returns
    -------
    PredictedEnvelope
        The estimated class (``growing`` where the run grows or diverges), r and c (NaN where not
        estimated), q, and ``delta = fS / kp`` (inf for kp = 0).
    """
    first = abs(float(first_amplitude))
    run = simulate(disk, control, InitialState(control.setpoint + first, 0.0), duration)
    env = estimate_envelope(run.t, run.x, setpoint=control.setpoint, noise=0.0)
    delta = disk.static_friction / control.kp if control.kp > 0 else math.inf
    envelope = env.envelope
    if run.outcome == "growing" or run.diverged:
        envelope = Envelope.GROWING
    return PredictedEnvelope(envelope, env.r if env.r is not None else math.nan,
                             env.c if env.c is not None else math.nan, env.q, delta, first)


#: The keys of :class:`Margins`.
MARGIN_KEYS = ("kp_over_kp_max", "kp_over_kp_cr", "df_stable", "kp_safe", "tau_safe", "envelope")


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

    Parameters
    ----------
    disk, control : DiskParameters, ControlParameters
    first_amplitude : float
        A_0 [rad] (its sign is ignored).  It and the disk's parameters are rounded to 4 significant digits, the
        results being cached: an identified disk that changes only beyond them (every diagnostics period of a
        monitor) is not worked out again.
    velocity_amplitude : float, optional
        The describing function's V [rad/s]; None or 0: ``df_stable`` is None.

    Returns
    -------
    Margins
        A new dict each call; ``kp_over_kp_max`` None where kp_max = 0, ``kp_over_kp_cr`` None without
        kp_cr, ``envelope`` None for kp = 0.

    Examples
    --------
    >>> from sdfric_ros.core.config import load_config
    >>> paper = load_config()
    >>> m = margins(paper.disk, paper.control(paper.point("A")), 0.4, 32.4593)
    >>> round(m["kp_over_kp_max"], 3), round(m["kp_over_kp_cr"], 3), m["df_stable"], str(m["envelope"])
    (4.998, 0.981, True, 'concave')
    """
    rounded = DiskParameters(_significant(disk.inertia), _significant(disk.viscous_damping),
                             _significant(disk.coulomb_friction),
                             _significant(disk.static_friction) if disk.has_stiction else None)
    return Margins(_margins(rounded, control, _significant(abs(float(first_amplitude))), velocity_amplitude))


def _significant(value: float) -> float:
    return float(f"{value:.4g}")


@lru_cache(maxsize=32)
def _margins(disk: DiskParameters, control: ControlParameters, amplitude: float,
             velocity_amplitude: float | None) -> Margins:
    """:func:`margins` (cached: the monitor asks every diagnostics period; simulated limits cost a few runs)."""
    tau, kp = control.sample_period, control.kp
    limit = loop_stability.loop_kp_max(disk, tau, control.kd, control.input_delay)
    eq24 = loop_limits.eq24_applies(control, disk)
    if amplitude <= 0.0:
        critical = None
    elif eq24:
        critical = stability.kp_critical(disk, tau, amplitude)
    else:
        critical = loop_limits.simulated_kp_critical(disk, control, amplitude)
    safe = critical if critical is not None and critical > limit else limit
    df = None
    if velocity_amplitude:
        effective = stability.effective_disk(disk, velocity_amplitude)
        df = loop_stability.loop_spectral_radius(effective, tau, kp, control.kd, control.input_delay) < 1.0
    out = Margins(kp_over_kp_max=finite_or_none(kp / limit) if limit > 0 else None,
                  kp_over_kp_cr=finite_or_none(kp / critical) if critical else None,
                  df_stable=df, kp_safe=finite_or_none(safe), tau_safe=_tau_safe(disk, control, amplitude),
                  envelope=predicted_envelope(disk, control, amplitude).envelope if kp > 0 else None)
    return out


def _tau_safe(disk: DiskParameters, control: ControlParameters, amplitude: float) -> float | None:
    """The largest tau at this kp that is stable from ``amplitude`` (the Eq. 24 verdict, or the exact simulation
    where Eq. 24 does not carry over); None if none in 1e-6..1e3 tau."""
    if control.kp <= 0.0 or amplitude <= 0.0:
        return None
    if not loop_limits.eq24_applies(control, disk):
        return loop_limits.simulated_tau_safe(disk, control, amplitude)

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
        """The simulation keys of ``sdfric points --json``.

        Returns
        -------
        SimulationRow
            ``outcome``, ``t_rest``, ``x_rest`` of the run and ``envelope``, ``r``, ``c`` of the estimate
            (inf and NaN as None).
        """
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
