"""The describing-function approximation of Sec. 3.2: Coulomb friction as an effective viscous damping.

``b_c = N(V) = 4 fC / (pi V)`` (Eq. 10) for a velocity amplitude V; the frictionless limits with
``b + b_c`` are the describing function's verdicts.  Re-exported by :mod:`sdfric_ros.core.stability`.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from sdfric_ros.core.parameters import ControlParameters, DiskParameters, check_real
from sdfric_ros.core.stability import frictionless_stable, kp_max

__all__ = ["describing_function_damping", "effective_disk", "self_consistent_velocity_amplitude", "df_stable",
           "kp_df_max"]


def describing_function_damping(coulomb_friction: float, velocity_amplitude: float) -> float:
    """b_c = N(V) = 4 fC / (pi V) of Eq. 10 [N m s] for the Coulomb friction fC [N m] and velocity amplitude V [rad/s].

    Parameters
    ----------
    coulomb_friction : float
        fC [N m].
    velocity_amplitude : float
        V [rad/s] (not checked here: see :func:`effective_disk`).

    Returns
    -------
    float
        b_c [N m s].
    """
    return 4.0 * coulomb_friction / (math.pi * velocity_amplitude)


def effective_disk(disk: DiskParameters, velocity_amplitude: float) -> DiskParameters:
    """The effective-viscous-damping disk of Table 1 (right): b = b_v + b_c, no Coulomb friction.

    Parameters
    ----------
    disk : DiskParameters
    velocity_amplitude : float
        V [rad/s] > 0.

    Returns
    -------
    DiskParameters

    Raises
    ------
    ParameterError
        V not positive and finite.
    """
    velocity_amplitude = check_real("velocity_amplitude", velocity_amplitude, low=0.0, low_open=True)
    return disk.with_damping(disk.viscous_damping
                             + describing_function_damping(disk.coulomb_friction, velocity_amplitude), 0.0)


def self_consistent_velocity_amplitude(disk: DiskParameters, kp: float, x0: float) -> float | None:
    """V = x0 omega_d with omega_d = sqrt(kp/m - (b_eff / 2m)^2) of the describing-function model itself.

    At Table 1 with kp = 0.5 N m/rad this gives 32.459 rad/s, Table 1's v0.

    Parameters
    ----------
    disk : DiskParameters
    kp : float
        Gain [N m/rad].
    x0 : float
        Initial amplitude [rad].

    Returns
    -------
    float or None
        None where the effective model is overdamped, or x0 = 0, or kp = 0.
    """
    m = disk.inertia
    if x0 == 0.0 or kp <= 0.0:
        return None
    x0 = abs(x0)

    def omega_d(v: float) -> float:
        b_eff = disk.viscous_damping + describing_function_damping(disk.coulomb_friction, v)
        arg = kp / m - (b_eff / (2.0 * m)) ** 2
        return math.sqrt(arg) if arg > 0 else 0.0

    high = x0 * math.sqrt(kp / m)
    if disk.coulomb_friction == 0.0:
        return x0 * omega_d(high)
    # fixed point from above; V - x0 omega_d(V) changes sign between the fixed point and ~0
    f = lambda v: v - x0 * omega_d(v)  # noqa: E731
    if f(high) <= 0.0:
        return high
    grid = np.geomspace(high * 1e-6, high, 400)[::-1]
    upper = high
    for v in grid[1:]:
        if f(float(v)) <= 0.0:
            return brentq(f, float(v), upper, xtol=1e-13, rtol=1e-15)
        upper = float(v)
    return None


def df_stable(disk: DiskParameters, control: ControlParameters, velocity_amplitude: float) -> bool:
    """The describing-function verdict: the frictionless test with b = b_v + 4 fC/(pi V).

    Parameters
    ----------
    disk, control : DiskParameters, ControlParameters
    velocity_amplitude : float
        V [rad/s].

    Returns
    -------
    bool
    """
    return frictionless_stable(effective_disk(disk, velocity_amplitude), control)


def kp_df_max(disk: DiskParameters, sample_period: float, velocity_amplitude: float) -> tuple[float, str]:
    """The describing-function stability limit in kp at this period for the velocity amplitude V.

    Parameters
    ----------
    disk : DiskParameters
    sample_period : float
        tau [s].
    velocity_amplitude : float
        V [rad/s].

    Returns
    -------
    (float, str)
        The limit [N m/rad] and its kind.
    """
    return kp_max(effective_disk(disk, velocity_amplitude), sample_period)
