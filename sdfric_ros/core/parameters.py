"""Physical parameters of the disk and the controller, in SI units, with validation.

The model is Eq. 1 of the paper::

    m x'' + b x' + fC sgn(x') = u_j = -kp (x(t_j) - x_d),   t in [t_j, t_j + tau)

Dimensionless groups (only time is scaled, x' = v / beta):
``beta = b/m``, ``theta = beta*tau``, ``sigma = m fC / b**2``, ``p = m kp / b**2``,
``delta = fC / kp`` (the half-width of the stick band, in rad).

Examples
--------
>>> disk = DiskParameters(inertia=7.58e-5, viscous_damping=1e-4, coulomb_friction=1.05e-2)
>>> ctrl = ControlParameters(sample_period=2e-3, kp=0.5)
>>> g = dimensionless(disk, ctrl)
>>> round(g.theta, 6), round(g.p, 1), round(g.sigma, 3), round(g.delta, 4)
(0.002639, 3790.0, 79.59, 0.021)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sdfric_ros.core.errors import ParameterError

__all__ = ["check_real", "describe_range", "DiskParameters", "ControlParameters", "InitialState", "Dimensionless",
           "dimensionless"]


def check_real(name: str, value: object, *, low: float | None = None, high: float | None = None,
               low_open: bool = False, high_open: bool = False, allow_inf: bool = False) -> float:
    """``value`` as a float, or a :class:`ParameterError` naming it and the allowed range.

    Parameters
    ----------
    name : str
        The name in the message.
    value : object
        A number, or a numeric string (command line); bools are refused.
    low, high : float, optional
        Bounds (inclusive unless ``low_open``/``high_open``).
    allow_inf : bool
        Whether +-inf is allowed.

    Returns
    -------
    float

    Raises
    ------
    ParameterError

    Examples
    --------
    >>> check_real("tau", 0.001, low=0.0, low_open=True)
    0.001
    >>> check_real("tau", 0.0, low=0.0, low_open=True)  # doctest: +IGNORE_EXCEPTION_DETAIL
    Traceback (most recent call last):
    ParameterError: tau = 0 is out of range: allowed tau > 0 (finite)
    """
    allowed = describe_range(name, low=low, high=high, low_open=low_open, high_open=high_open,
                             allow_inf=allow_inf)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            value = float(value)  # numpy scalars, numeric strings from the command line
        except (TypeError, ValueError):
            raise ParameterError(f"{name} = {value!r} is not a number: allowed {allowed}") from None
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise ParameterError(f"{name} = {value} is not finite: allowed {allowed}")
    bad = ((low is not None and (value < low or (low_open and value == low)))
           or (high is not None and (value > high or (high_open and value == high))))
    if bad:
        raise ParameterError(f"{name} = {value:g} is out of range: allowed {allowed}")
    return value


def describe_range(name: str, *, low: float | None = None, high: float | None = None,
                   low_open: bool = False, high_open: bool = False, allow_inf: bool = False) -> str:
    """Human-readable allowed range, e.g. ``'0 <= x <= 1 (finite)'``."""
    parts = []
    if low is not None:
        parts.append(f"{low:g} {'<' if low_open else '<='} ")
    parts.append(name)
    if high is not None:
        parts.append(f" {'<' if high_open else '<='} {high:g}")
    text = "".join(parts)
    if low is not None and high is None:
        text = f"{name} {'>' if low_open else '>='} {low:g}"
    return text + ("" if allow_inf else " (finite)")


@dataclass(frozen=True)
class DiskParameters:
    """The rotating disk: inertia m [kg m^2], viscous damping b [N m s], Coulomb friction fC [N m]."""

    inertia: float
    viscous_damping: float
    coulomb_friction: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "inertia", check_real("inertia", self.inertia, low=0.0, low_open=True))
        object.__setattr__(self, "viscous_damping", check_real("viscous_damping", self.viscous_damping, low=0.0))
        object.__setattr__(self, "coulomb_friction",
                           check_real("coulomb_friction", self.coulomb_friction, low=0.0))

    @property
    def beta(self) -> float:
        """b/m [1/s]: the inverse of the viscous time constant."""
        return self.viscous_damping / self.inertia

    def with_damping(self, viscous_damping: float, coulomb_friction: float | None = None) -> "DiskParameters":
        """A copy with other damping (the effective-viscous-damping model uses this)."""
        return DiskParameters(self.inertia, viscous_damping,
                              self.coulomb_friction if coulomb_friction is None else coulomb_friction)


@dataclass(frozen=True)
class ControlParameters:
    """The sampled P controller: period tau [s], gain kp [N m/rad], setpoint [rad], clamp [N m]."""

    sample_period: float
    kp: float
    setpoint: float = 0.0
    max_effort: float = math.inf

    def __post_init__(self) -> None:
        object.__setattr__(self, "sample_period",
                           check_real("sample_period", self.sample_period, low=0.0, low_open=True))
        object.__setattr__(self, "kp", check_real("kp", self.kp, low=0.0))
        object.__setattr__(self, "setpoint", check_real("setpoint", self.setpoint))
        object.__setattr__(self, "max_effort",
                           check_real("max_effort", self.max_effort, low=0.0, low_open=True, allow_inf=True))

    def command(self, position: float) -> float:
        """The ZOH torque for a sampled position: ``clamp(-kp (x - x_d), +-max_effort)``."""
        u = -self.kp * (position - self.setpoint)
        if u > self.max_effort:
            return self.max_effort
        if u < -self.max_effort:
            return -self.max_effort
        return u


@dataclass(frozen=True)
class InitialState:
    """Initial angle [rad] and angular velocity [rad/s] (the paper: x0 = 0.4 rad, v0 = 0)."""

    position: float = 0.0
    velocity: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", check_real("initial_position", self.position))
        object.__setattr__(self, "velocity", check_real("initial_velocity", self.velocity))


@dataclass(frozen=True)
class Dimensionless:
    """The paper's dimensionless groups; ``theta``/``p``/``sigma`` are inf where b = 0."""

    beta: float
    theta: float
    sigma: float
    p: float
    delta: float


def dimensionless(disk: DiskParameters, control: ControlParameters) -> Dimensionless:
    """The paper's dimensionless groups of a disk and a controller.

    Parameters
    ----------
    disk, control : DiskParameters, ControlParameters

    Returns
    -------
    Dimensionless
        beta = b/m, theta = beta tau, sigma = m fC/b^2, p = m kp/b^2, delta = fC/kp (inf where b = 0
        or kp = 0, as the limits are).
    """
    m, b, fc = disk.inertia, disk.viscous_damping, disk.coulomb_friction
    beta = b / m
    if b > 0:
        sigma = m * fc / b**2
        p = m * control.kp / b**2
    else:
        sigma = math.inf if fc > 0 else 0.0
        p = math.inf if control.kp > 0 else 0.0
    delta = fc / control.kp if control.kp > 0 else math.inf
    return Dimensionless(beta=beta, theta=beta * control.sample_period, sigma=sigma, p=p, delta=delta)
