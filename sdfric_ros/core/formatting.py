"""Values as text for people: the CLI tables, ``sdfric loop``, ``sdfric analyze`` and the report.

(Values as text for machines -- diagnostics and ROS parameter literals -- are
:mod:`sdfric_ros.core.diagnostics`.)

Examples
--------
>>> format_value(None), format_value(True), format_value(0.0442507, 3, "rad"), format_value("concave")
('-', 'yes', '0.0443 rad', 'concave')
>>> format_value(False, true="stable", false="unstable"), format_value(1.0000123, fixed=6)
('unstable', '1.000012')
"""

from __future__ import annotations

__all__ = ["format_value"]


def format_value(value: object, digits: int = 4, unit: str = "", *, none: str = "-", true: str = "yes",
                 false: str = "no", fixed: int | None = None) -> str:
    """A value for people.

    Parameters
    ----------
    value : object
        None, a bool, a float, or anything with a ``str`` (ints, enums, strings).
    digits : int
        Significant digits of a float.
    unit : str
        Appended to a float after a space.
    none, true, false : str
        The text of None, True and False.
    fixed : int, optional
        Digits after the point instead of significant digits (e.g. rho, which is 1 +- 1e-3).

    Returns
    -------
    str
    """
    if value is None:
        return none
    if isinstance(value, bool):
        return true if value else false
    if isinstance(value, float):
        text = f"{value:.{fixed}f}" if fixed is not None else f"{value:.{digits}g}"
        return text + (f" {unit}" if unit else "")
    return str(value)
