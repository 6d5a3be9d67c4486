"""The monitor <-> ``sdfric analyze`` contract: which diagnostic keys carry the loop, and the value text format.

Diagnostic values (``diagnostic_msgs/KeyValue``) are strings.  Every value
this package publishes is written by :func:`to_text` as a YAML scalar --
``true``/``false``, a float's ``repr`` (``.inf``, ``-.inf``, ``.nan`` for the
special values), ``''`` for None -- so that :func:`from_text` reads it back
exactly, and the same text is a valid ROS parameter literal
(``-p max_effort:=.inf``).  ``from_text(..., tolerant=True)`` also reads what
other drivers write (a leading number followed by a unit: ``0.5 N m/rad``).

:data:`LOOP_PARAMETERS` are the keys the monitor publishes with every status
(what its theory was computed from) and ``sdfric analyze`` reads back, so a
recorded bag can be analysed without a config.

Examples
--------
>>> [to_text(v) for v in (None, True, 0.1, float("inf"), 3, "disk_joint")]
['', 'true', '0.1', '.inf', '3', 'disk_joint']
>>> [from_text(t) for t in ("", "false", "2e-3", "-.inf", "7", "concave")]
[None, False, 0.002, -inf, 7, 'concave']
>>> from_text("0.5 N m/rad", tolerant=True), from_text("n/a", tolerant=True)
(0.5, None)
"""

from __future__ import annotations

import math
import re

__all__ = ["LOOP_PARAMETERS", "SETTING_KEYS", "TEXT_PARAMETERS", "to_text", "from_text", "parameter_key"]

#: Numeric loop parameters in every monitor status: the theory's inputs and the estimator's settings.
LOOP_PARAMETERS = ("sample_period", "kp", "setpoint", "max_effort", "inertia", "viscous_damping",
                   "coulomb_friction", "initial_position", "velocity_amplitude", "hysteresis_setting", "rest_time",
                   "noise_setting", "static_friction", "kd", "input_delay", "position_quantum")
#: Loop parameters published under another key: the estimator's ``hysteresis`` and ``noise`` parameters (the
#: status's ``hysteresis`` and ``noise_std`` keys are the values in force, estimated from the data).
SETTING_KEYS = {"hysteresis_setting": "hysteresis", "noise_setting": "noise"}
#: Text loop parameters in every monitor status.
TEXT_PARAMETERS = ("joint_name",)

_SPECIAL = {".inf": math.inf, "+.inf": math.inf, "-.inf": -math.inf, ".nan": math.nan,
            "inf": math.inf, "-inf": -math.inf, "nan": math.nan}
_LEADING_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)")


def to_text(value: object) -> str:
    """A value as a YAML scalar (the diagnostics value and ROS parameter literal format).

    Parameters
    ----------
    value : object
        None, a bool, a float, a list or tuple of these (``[a, b]``), or anything with a ``str``.

    Returns
    -------
    str
        ``''`` for None, ``true``/``false``, a float's ``repr`` or ``.inf``/``-.inf``/``.nan``, else ``str(value)``.
    """
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(to_text(v) for v in value) + "]"
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        return repr(value)
    return str(value)


def from_text(text: str, *, tolerant: bool = False) -> object:
    """Read :func:`to_text`'s format back: None, bool, int, float or the string itself.

    With ``tolerant`` the result is a finite float or None: a value's leading number
    is taken (units after it are fine); text without one, and non-finite numbers, give None.

    Parameters
    ----------
    text : str
        A diagnostic value.
    tolerant : bool
        Read a leading number of any text (another driver's value) instead of the exact format.

    Returns
    -------
    object
        None, bool, int, float, a list of these (``[...]``) or ``text`` itself; with ``tolerant`` a finite
        float or None.
    """
    if tolerant:
        match = _LEADING_NUMBER.match(text)
        if match is None:
            return None
        number = float(match.group(1))
        return number if math.isfinite(number) else None
    if text == "":
        return None
    if text.startswith("[") and text.endswith("]"):
        inner = text[1:-1].strip()
        return [from_text(part.strip()) for part in inner.split(",")] if inner else []
    if text in ("true", "false"):
        return text == "true"
    if text in _SPECIAL:
        return _SPECIAL[text]
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def parameter_key(key: str) -> str:
    """A diagnostic key reduced to its last ``.``/``/`` component (``monitor/kp`` -> ``kp``).

    Parameters
    ----------
    key : str
        A ``diagnostic_msgs/KeyValue`` key.

    Returns
    -------
    str
        Stripped of surrounding white space.

    Examples
    --------
    >>> parameter_key("monitor/kp"), parameter_key("identified.inertia")
    ('kp', 'inertia')
    """
    return key.replace("/", ".").rsplit(".", 1)[-1].strip()
