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

import numpy as np

from sdfric_ros.core.errors import ParameterError
from sdfric_ros.core.validation import LIMITS, Limit, check_double, check_real, describe_range, shown  # noqa: F401

__all__ = ["check_real", "check_double", "describe_range", "shown", "Limit", "LIMITS", "DiskParameters",
           "ControlParameters", "quantize", "delay_split", "delay_split_arrays", "InitialState", "Dimensionless", "dimensionless",
           "EXTENSION_DEFAULTS", "disk_from_mapping", "control_from_mapping"]


@dataclass(frozen=True)
class DiskParameters:
    """The rotating disk: inertia m [kg m^2], viscous damping b [N m s], Coulomb friction fC [N m].

    ``static_friction`` fS [N m] >= fC is the breakaway torque: at zero velocity the disk sticks while
    ``|u| <= fS`` and slips with fC once ``|u| > fS``.  None (the default) is fS = fC, the paper's disk.

    >>> DiskParameters(7.58e-5, 1e-4, 1.05e-2).static_friction
    0.0105
    >>> DiskParameters(7.58e-5, 1e-4, 1.05e-2, 0.01)  # doctest: +IGNORE_EXCEPTION_DETAIL
    Traceback (most recent call last):
    ParameterError: static_friction = 0.01 is below coulomb_friction = 0.0105: allowed static_friction >= ...
    """

    inertia: float
    viscous_damping: float
    coulomb_friction: float
    static_friction: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "inertia", check_real("inertia", self.inertia, low=0.0, low_open=True))
        object.__setattr__(self, "viscous_damping", check_real("viscous_damping", self.viscous_damping, low=0.0))
        object.__setattr__(self, "coulomb_friction",
                           check_real("coulomb_friction", self.coulomb_friction, low=0.0))
        fc = self.coulomb_friction
        fs = fc if self.static_friction is None else check_real("static_friction", self.static_friction, low=0.0)
        if fs < fc:
            raise ParameterError(f"static_friction = {fs:g} is below coulomb_friction = {fc:g}: allowed "
                                 f"static_friction >= coulomb_friction (fS >= fC; equal: the paper's disk)")
        object.__setattr__(self, "static_friction", fs)

    @property
    def has_stiction(self) -> bool:
        """fS > fC: the breakaway torque exceeds the sliding friction."""
        return self.static_friction > self.coulomb_friction

    @property
    def beta(self) -> float:
        """b/m [1/s]: the inverse of the viscous time constant."""
        return self.viscous_damping / self.inertia

    def with_damping(self, viscous_damping: float, coulomb_friction: float | None = None) -> "DiskParameters":
        """A copy with other damping (the effective-viscous-damping model uses this); fS = fC then.

        Parameters
        ----------
        viscous_damping, coulomb_friction : float
            b [N m s] and fC [N m] (None: this disk's fC).

        Returns
        -------
        DiskParameters
        """
        return DiskParameters(self.inertia, viscous_damping,
                              self.coulomb_friction if coulomb_friction is None else coulomb_friction)


@dataclass(frozen=True)
class ControlParameters:
    """The sampled controller: period tau [s], gains kp [N m/rad] and kd [N m s/rad], setpoint [rad], clamp [N m],
    the input delay d [s] and the quantum q [rad] of the position the controller sees.

    The command computed from the sample at t_j is ``u_j = clamp(-kp (x^_j - x_d) - kd (x^_j - x^_{j-1}) / tau)``
    with ``x^_j = q floor(x(t_j)/q + 1/2)`` (``x^ = x`` for q = 0, ``x^_{-1} = x^_0``); it acts from
    ``t_j + d`` until the next command acts.  The defaults (kd = d = q = 0) are the paper's P loop.
    """

    sample_period: float
    kp: float
    setpoint: float = 0.0
    max_effort: float = math.inf
    kd: float = 0.0
    input_delay: float = 0.0
    position_quantum: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "sample_period",
                           check_real("sample_period", self.sample_period, low=0.0, low_open=True))
        object.__setattr__(self, "kp", check_real("kp", self.kp, low=0.0))
        object.__setattr__(self, "setpoint", check_real("setpoint", self.setpoint))
        object.__setattr__(self, "max_effort",
                           check_real("max_effort", self.max_effort, low=0.0, low_open=True, allow_inf=True))
        for name in ("kd", "input_delay", "position_quantum"):
            object.__setattr__(self, name, LIMITS[name].check(getattr(self, name), name))

    @property
    def is_paper_loop(self) -> bool:
        """No delay, no derivative term, exact positions: the paper's loop (and its closed-form theory)."""
        return self.kd == 0.0 and self.input_delay == 0.0 and self.position_quantum == 0.0

    def measure(self, position: float) -> float:
        """The position the controller sees: :func:`quantize` with this quantum.

        Parameters
        ----------
        position : float

        Returns
        -------
        float
        """
        return quantize(position, self.position_quantum)

    def command(self, position: float, previous: float | None = None) -> float:
        """The ZOH torque for a seen position ``x^_j`` (and ``x^_{j-1}`` for kd > 0; None: the same sample).

        ``clamp(-kp (x^_j - x_d) - kd (x^_j - x^_{j-1}) / tau, +-max_effort)``; with kd = 0 exactly the P law.

        Parameters
        ----------
        position, previous : float
            x^_j and x^_{j-1} [rad] (from :meth:`measure`).

        Returns
        -------
        float
        """
        u = -self.kp * (position - self.setpoint)
        if self.kd != 0.0 and previous is not None:
            u -= self.kd * (position - previous) / self.sample_period
        if u > self.max_effort:
            return self.max_effort
        if u < -self.max_effort:
            return -self.max_effort
        return u

    def delay_split(self) -> tuple[int, float]:
        """The delay as ``(n, offset)``: d = n tau + offset with 0 <= offset < tau (within 1e-9 tau).

        Returns
        -------
        (int, float)
        """
        return delay_split(self.input_delay, self.sample_period)


def quantize(x: float, quantum: float) -> float:
    """An encoder's reading of ``x``: ``q floor(x/q + 1/2)`` (``x`` itself for q = 0).

    Parameters
    ----------
    x, quantum : float
        The position and q >= 0 [rad].

    Returns
    -------
    float

    Examples
    --------
    >>> quantize(0.0123456, 1e-3), quantize(0.0123456, 0.0)
    (0.012, 0.0123456)
    """
    return x if quantum == 0.0 else quantum * math.floor(x / quantum + 0.5)


def delay_split(input_delay: float, sample_period: float) -> tuple[int, float]:
    """``d = n tau + offset``, n whole samples and 0 <= offset < tau (an offset within 1e-9 tau of 0 or tau is 0).

    Parameters
    ----------
    input_delay, sample_period : float
        d >= 0 and tau > 0 [s] (not checked).

    Returns
    -------
    (int, float)

    Examples
    --------
    >>> delay_split(5e-4, 1e-3), delay_split(1e-3, 1e-3), delay_split(2.5e-3, 1e-3)[0]
    ((0, 0.0005), (1, 0.0), 2)
    """
    n, offset = delay_split_arrays(input_delay, sample_period)
    return int(n), float(offset)


def delay_split_arrays(input_delay, sample_period) -> tuple[np.ndarray, np.ndarray]:
    """:func:`delay_split` elementwise (the batch simulator's cells): whole samples (int64) and offsets.

    Parameters
    ----------
    input_delay, sample_period : array_like
        d and tau [s], broadcast together.

    Returns
    -------
    (ndarray, ndarray)
    """
    delay = np.asarray(input_delay, dtype=float)
    tau = np.asarray(sample_period, dtype=float)
    whole = np.floor(delay / tau + 1e-9)
    offset = delay - whole * tau
    return whole.astype(np.int64), np.where(offset <= 1e-9 * tau, 0.0, offset)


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
        sigma = m * fc / b / b  # not b**2: that raises OverflowError (or underflows to 0) at extreme b
        p = m * control.kp / b / b
    else:
        sigma = math.inf if fc > 0 else 0.0
        p = math.inf if control.kp > 0 else 0.0
    delta = fc / control.kp if control.kp > 0 else math.inf
    return Dimensionless(beta=beta, theta=beta * control.sample_period, sigma=sigma, p=p, delta=delta)


#: The extensions' keys of a parameter mapping (ROS parameters, monitor statuses, JSON) and their defaults.
EXTENSION_DEFAULTS = {"static_friction": -1.0, "kd": 0.0, "input_delay": 0.0, "position_quantum": 0.0}


def _number(mapping: dict, key: str, default: float) -> float:
    value = mapping.get(key, default)
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else default


def disk_from_mapping(mapping: dict) -> DiskParameters:
    """The disk of a parameter mapping (``inertia``, ``viscous_damping``, ``coulomb_friction``, and
    ``static_friction`` where a negative value, the nodes' default -1, is fS = fC).

    Parameters
    ----------
    mapping : dict

    Returns
    -------
    DiskParameters
    """
    fs = _number(mapping, "static_friction", -1.0)
    return DiskParameters(mapping["inertia"], mapping["viscous_damping"], mapping["coulomb_friction"],
                          None if fs < 0.0 else fs)


def control_from_mapping(mapping: dict, setpoint: float | None = None) -> ControlParameters:
    """The controller of a parameter mapping (``sample_period``, ``kp``, ``setpoint``, ``max_effort``, ``kd``,
    ``input_delay``, ``position_quantum``; missing extensions are the paper's loop).

    Parameters
    ----------
    mapping : dict
    setpoint : float, optional
        Instead of the mapping's [rad].

    Returns
    -------
    ControlParameters
    """
    return ControlParameters(mapping["sample_period"], mapping["kp"],
                             _number(mapping, "setpoint", 0.0) if setpoint is None else setpoint,
                             _number(mapping, "max_effort", math.inf), _number(mapping, "kd", 0.0),
                             _number(mapping, "input_delay", 0.0), _number(mapping, "position_quantum", 0.0))
