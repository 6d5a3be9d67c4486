"""The keys of one run's estimate, identification and margins: ``sdfric analyze --json`` and the monitor's.

One function per block, so that ``sdfric analyze`` (its JSON: the top level is
the first run, ``runs`` holds every run) and the monitor (its /diagnostics: the
current run, nested blocks flattened as ``identified_<key>`` and
``margins_<key>``) publish the same names with the same meaning
(docs/design.md, "Envelope estimation on measured data").

Examples
--------
>>> import numpy as np
>>> from sdfric_ros.core.envelope import estimate_envelope
>>> t = np.arange(0.0, 1.0, 1e-3)
>>> keys = run_keys(estimate_envelope(t, 0.2 * np.cos(40 * t) * np.exp(-3 * t)), kp=0.5, t0_ns=10**9)
>>> keys["envelope"], keys["t_rest_stamp"], keys["run"]
('convex', None, 0)
"""

from __future__ import annotations

from sdfric_ros.core.envelope import EnvelopeEstimate
from sdfric_ros.core.identification import Identification
from sdfric_ros.core.point_analysis import finite_or_none

__all__ = ["RUN_KEYS", "run_keys", "identification_keys", "flatten"]

#: The keys of one run (``sdfric analyze --json`` top level and ``runs[]``, the monitor's status).
RUN_KEYS = ("run", "envelope", "r", "r_ci", "c", "c_ci", "q", "q_ci", "limit_cycle_amplitude", "delta",
            "fc_identified", "fc_ci", "t_start", "t_rest", "t_rest_stamp", "x_rest", "n_amplitudes",
            "n_run_samples", "noise_std", "quantum", "hysteresis", "setpoint_estimated", "warnings",
            "point_envelope", "end")


def _pair(iv: tuple[float, float] | None) -> list[float] | None:
    if iv is None:
        return None
    low, high = finite_or_none(iv[0]), finite_or_none(iv[1])
    return None if low is None or high is None else [low, high]


def run_keys(est: EnvelopeEstimate, kp: float | None, t0_ns: int | None) -> dict:
    """One run's keys; ``kp`` gives fC = kp Delta; ``t0_ns`` (the stamp the times count from) gives
    ``t_rest_stamp``, the absolute stamp of the rest [ns].

    Parameters
    ----------
    est : EnvelopeEstimate
        One run's estimate.
    kp : float or None
        The loop's gain [N m/rad] (None: ``fc_identified`` and ``fc_ci`` are None).
    t0_ns : int or None
        The stamp [ns] the estimate's ``t_start`` counts from (None: ``t_rest_stamp`` is None).

    Returns
    -------
    dict
        The :data:`RUN_KEYS`, JSON-ready (inf and NaN as None, intervals as ``[low, high]``, enums as str).
    """
    fc = est.friction(kp) if kp is not None else None
    fc_ci = est.friction_ci(kp) if kp is not None else None
    rest_stamp = None
    if est.t_rest is not None and t0_ns is not None:
        rest_stamp = int(t0_ns + round((est.t_start + est.t_rest) * 1e9))
    return {"run": est.run, "envelope": str(est.envelope), "r": finite_or_none(est.r), "r_ci": _pair(est.r_ci),
            "c": finite_or_none(est.c), "c_ci": _pair(est.c_ci), "q": finite_or_none(est.q),
            "q_ci": _pair(est.q_ci), "limit_cycle_amplitude": finite_or_none(est.limit_cycle_amplitude),
            "delta": finite_or_none(est.delta), "fc_identified": finite_or_none(fc), "fc_ci": _pair(fc_ci),
            "t_start": finite_or_none(est.t_start), "t_rest": finite_or_none(est.t_rest),
            "t_rest_stamp": rest_stamp, "x_rest": finite_or_none(est.x_rest),
            "n_amplitudes": len(est.amplitudes), "n_run_samples": est.n_samples,
            "noise_std": finite_or_none(est.noise_std), "quantum": finite_or_none(est.quantum),
            "hysteresis": finite_or_none(est.hysteresis), "setpoint_estimated": finite_or_none(est.setpoint_estimated),
            "warnings": list(est.warnings),
            "point_envelope": None if est.point_envelope is None else str(est.point_envelope), "end": est.end}


def identification_keys(ident: Identification) -> dict:
    """``identified{...}``: m, b, fC with intervals (None where not identified) and why.

    Parameters
    ----------
    ident : Identification

    Returns
    -------
    dict
        ``inertia``, ``viscous_damping``, ``coulomb_friction``, their ``_ci`` intervals, ``n_intervals`` and
        ``notes`` (a list), JSON-ready.
    """
    pair = _pair
    return {"inertia": finite_or_none(ident.inertia), "viscous_damping": finite_or_none(ident.viscous_damping),
            "coulomb_friction": finite_or_none(ident.coulomb_friction), "inertia_ci": pair(ident.inertia_ci),
            "viscous_damping_ci": pair(ident.viscous_damping_ci),
            "coulomb_friction_ci": pair(ident.coulomb_friction_ci), "n_intervals": ident.n_intervals,
            "notes": list(ident.notes)}


def flatten(prefix: str, block: dict | None) -> list[tuple[str, object]]:
    """A nested block as diagnostics pairs ``<prefix>_<key>`` (the monitor's form of ``identified``, ``margins``).

    Parameters
    ----------
    prefix : str
        E.g. ``identified``.
    block : dict or None
        The block (None: no pairs).

    Returns
    -------
    list of (str, object)
        In the block's order; a ``notes`` list joined with ``"; "``.

    Examples
    --------
    >>> flatten("identified", {"inertia": 7.6e-05, "notes": ["a", "b"]})
    [('identified_inertia', 7.6e-05), ('identified_notes', 'a; b')]
    """
    return [(f"{prefix}_{k}", "; ".join(v) if k == "notes" and isinstance(v, list) else v)
            for k, v in (block or {}).items()]
