"""The loop parameters of a bag's analysis: recorded in its /diagnostics, or from a config file.

:func:`sdfric_ros.bags.analysis.analyze_bag` uses both (a config overrides the recorded values);
both are importable from :mod:`sdfric_ros.bags.analysis` too.
"""

from __future__ import annotations

from sdfric_ros.bags.cdr_messages import decode_diagnostic_array
from sdfric_ros.bags.interfaces import DIAGNOSTIC_ARRAY
from sdfric_ros.bags.reader import BagContents
from sdfric_ros.core.config import load_config
from sdfric_ros.core.diagnostics import LOOP_PARAMETERS, TEXT_PARAMETERS, from_text, parameter_key
from sdfric_ros.core.errors import UsageError

__all__ = ["diagnostics_parameters", "config_parameters"]


def diagnostics_parameters(bag: BagContents) -> dict[str, object]:
    """Loop parameters from the recorded DiagnosticArray messages (the latest value of each key wins).

    Tolerant: statuses of any name, keys matched on their last ``.``/``/`` component,
    a value's leading number is used (units after it are fine), values without one are
    ignored (``joint_name`` is kept as text).

    Parameters
    ----------
    bag : BagContents
        The bag; its ``diagnostic_msgs/msg/DiagnosticArray`` topics are read, malformed messages skipped.

    Returns
    -------
    dict of str to object
        Key (of :data:`~sdfric_ros.core.diagnostics.LOOP_PARAMETERS`) -> finite float, and
        ``joint_name`` -> str; empty if the bag records none.
    """
    found: dict[str, object] = {}
    for topic, info in bag.topics.items():
        if info.msgtype != DIAGNOSTIC_ARRAY:
            continue
        for _, d in bag.messages.get(topic, []):
            try:
                statuses = decode_diagnostic_array(d)
            except ValueError:
                continue
            for st in statuses:
                for key, value in st["values"].items():
                    k = parameter_key(key)
                    if k in TEXT_PARAMETERS and value:
                        found[k] = value
                    elif k in LOOP_PARAMETERS:
                        number = from_text(value, tolerant=True)
                        if number is not None:
                            found[k] = number
    return found


def config_parameters(path: str, point: str | None) -> dict[str, object]:
    """The loop parameters of a config file (``paper.yaml`` with ``point``, or a ROS params file).

    Parameters
    ----------
    path : str
        The config file.
    point : str, optional
        The control point giving ``kp`` and ``sample_period``; None: the file's only point (a file
        without points gives neither).

    Returns
    -------
    dict of str to object
        Keyed as :data:`~sdfric_ros.core.diagnostics.LOOP_PARAMETERS`: the disk (``inertia``,
        ``viscous_damping``, ``coulomb_friction``, ``static_friction``: -1.0 without stiction), ``setpoint``,
        ``initial_position``, ``kd``, ``input_delay``, ``position_quantum``, ``velocity_amplitude`` (when
        a number) and the point's ``kp`` and ``sample_period``.

    Raises
    ------
    InputError
        The file is unusable, the point unknown, or several points and none chosen.
    """
    cfg = load_config(path)
    out: dict[str, object] = {"inertia": cfg.disk.inertia, "viscous_damping": cfg.disk.viscous_damping,
                              "coulomb_friction": cfg.disk.coulomb_friction, "setpoint": cfg.setpoint,
                              "initial_position": cfg.initial.position,
                              "static_friction": cfg.disk.static_friction if cfg.disk.has_stiction else -1.0,
                              "kd": cfg.kd, "input_delay": cfg.input_delay, "position_quantum": cfg.position_quantum}
    if isinstance(cfg.velocity_amplitude, float):
        out["velocity_amplitude"] = cfg.velocity_amplitude
    if point is not None:
        chosen = cfg.point(point)
    elif len(cfg.points) == 1:
        chosen = next(iter(cfg.points.values()))
    elif cfg.points:
        raise UsageError(f"--config {path!r} has points {', '.join(cfg.points)}: choose one with --point")
    else:
        chosen = None
    if chosen is not None:
        out.update(kp=chosen.kp, sample_period=chosen.sample_period)
    return out
