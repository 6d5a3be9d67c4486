"""Validation of the numbers users give: one rule for every input path (CLI flags, config files, node parameters).

:func:`check_real` refuses NaN, booleans, strings and values out of range with one line that names the value
and what is allowed; :data:`LIMITS` holds the range of every quantity users give (SI units), wide enough for
a 1 mm disk or a flywheel and narrow enough that every derived quantity stays finite.
:mod:`sdfric_ros.core.parameters` re-exports these names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sdfric_ros.core.errors import ParameterError

__all__ = ["check_real", "check_double", "describe_range", "shown", "Limit", "LIMITS"]


def shown(value: object, limit: int = 60) -> str:
    """``repr(value)`` for a message, cut to ``limit`` characters (a 100,000-character value is not echoed).

    Parameters
    ----------
    value, limit : object, int

    Returns
    -------
    str

    Examples
    --------
    >>> shown("x" * 1000)[:8], len(shown("x" * 1000))
    ("'xxxxxxx", 66)
    """
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + " [...]"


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
    # the common case, checked without building the message (parameters are built in loops: a root search)
    if type(value) is float and math.isfinite(value) \
            and (low is None or value > low or (value == low and not low_open)) \
            and (high is None or value < high or (value == high and not high_open)):
        return value
    allowed = describe_range(name, low=low, high=high, low_open=low_open, high_open=high_open,
                             allow_inf=allow_inf)
    if isinstance(value, bool):
        raise ParameterError(f"{name} = {value!r} is a boolean, not a number: allowed {allowed}")
    if not isinstance(value, (int, float)):
        try:
            value = float(value)  # numpy scalars, numeric strings from the command line
        except (TypeError, ValueError, OverflowError):
            raise ParameterError(f"{name} = {shown(value)} is not a number: allowed {allowed}") from None
    try:
        value = float(value)
    except OverflowError:  # an integer beyond the float range
        raise ParameterError(f"{name} = {shown(value)} is out of range: allowed {allowed}") from None
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise ParameterError(f"{name} = {value} is not finite: allowed {allowed}")
    bad = ((low is not None and (value < low or (low_open and value == low)))
           or (high is not None and (value > high or (high_open and value == high))))
    if bad:
        raise ParameterError(f"{name} = {value:g} is out of range: allowed {allowed}")
    return value


def check_double(name: str, value: object, limit: "Limit") -> float:
    """A double of a ROS parameter or a ROS params file: the same rule for the nodes and the CLI.

    An integer is refused (rcl would make it an integer parameter: ``write 1.0``), a boolean or
    a string too; the value must be within ``limit``.

    Parameters
    ----------
    name, value, limit : str, object, Limit
        As in :func:`check_real`; ``limit`` is the range (an entry of :data:`LIMITS`).

    Returns
    -------
    float

    Examples
    --------
    >>> check_double("kp", 0.5, LIMITS["kp"])
    0.5
    >>> check_double("kp", 1, LIMITS["kp"])  # doctest: +IGNORE_EXCEPTION_DETAIL
    Traceback (most recent call last):
    ParameterError: kp = 1 has the wrong type (integer): write 1.0; allowed 0 <= kp <= 1e+06 (finite)
    """
    if isinstance(value, int) and not isinstance(value, bool):
        raise ParameterError(f"{name} = {value} has the wrong type (integer): write {value}.0; allowed "
                             f"{limit.describe(name)}")
    if not isinstance(value, float):
        raise ParameterError(f"{name} = {shown(value)} has the wrong type: expected a floating-point number; "
                             f"allowed {limit.describe(name)}")
    return limit.check(value, name)


def describe_range(name: str, *, low: float | None = None, high: float | None = None,
                   low_open: bool = False, high_open: bool = False, allow_inf: bool = False) -> str:
    """Human-readable allowed range, e.g. ``'0 <= x <= 1 (finite)'``.

    Parameters
    ----------
    name, low, high, low_open, high_open, allow_inf
        As in :func:`check_real`.

    Returns
    -------
    str
    """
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
class Limit:
    """The range a user may give a quantity: every input path (CLI flags, config files, node parameters) uses it.

    The ranges are wide (a 1 mm disk to a flywheel, 0.1 us to 10 s samples) and keep every derived
    quantity finite: without them a value like ``--m 5e-324`` or ``--tau 1e308`` overflows.
    """

    low: float | None
    high: float | None
    low_open: bool = False
    allow_inf: bool = False

    def check(self, value: object, name: str) -> float:
        """The value as a float, or a ParameterError naming it and this range.

        Parameters
        ----------
        value : object
            What the user gave.
        name : str
            Its name in the message.

        Returns
        -------
        float

        Raises
        ------
        ParameterError
            Not a real number, NaN, or out of the range.
        """
        return check_real(name, value, low=self.low, high=self.high, low_open=self.low_open,
                          allow_inf=self.allow_inf)

    def describe(self, name: str) -> str:
        """The range as text, e.g. ``0 <= kp <= 1e+06 (finite)``.

        Parameters
        ----------
        name : str
            The quantity's name.

        Returns
        -------
        str
        """
        return describe_range(name, low=self.low, high=self.high, low_open=self.low_open, allow_inf=self.allow_inf)


#: The allowed ranges of the quantities users give (SI units), by parameter name.
LIMITS: dict[str, Limit] = {
    "inertia": Limit(1e-12, 1e3),
    "viscous_damping": Limit(0.0, 1e3),
    "coulomb_friction": Limit(0.0, 1e3),
    "initial_position": Limit(-1e6, 1e6),
    "initial_velocity": Limit(-1e6, 1e6),
    "sample_period": Limit(1e-7, 10.0),
    "kp": Limit(0.0, 1e6),
    "setpoint": Limit(-1e6, 1e6),
    "max_effort": Limit(0.0, math.inf, low_open=True, allow_inf=True),
    "static_friction": Limit(0.0, 1e3),
    "kd": Limit(0.0, 1e3),
    "input_delay": Limit(0.0, 10.0),
    "position_quantum": Limit(0.0, 1.0),
    "position_noise": Limit(0.0, 1.0),
    "velocity_amplitude": Limit(1e-9, 1e9),
    "duration": Limit(0.0, 1e6, low_open=True),
    "theta": Limit(1e-9, 1e4),
    "sigma_over_x0": Limit(1e-100, 1e100),
}
