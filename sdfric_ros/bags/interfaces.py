"""Message types of the loop's topics and their installed definitions (``.msg`` text, RIHS01 hashes).

A bag stores, per type, the full ``ros2msg`` definition (the type's ``.msg``
and every message type it uses, rosbag2's ``LocalMessageDefinitionSource``
layout) and the type description hash of the installed interface.  Both are
read from ``share/<pkg>/msg/`` of the prefixes in ``AMENT_PREFIX_PATH``,
``VIRTUAL_ENV`` and ``sys.prefix`` -- no rclpy needed.

Examples
--------
>>> text = message_definition(JOINT_STATE)
>>> text.splitlines()[0].startswith("#") or "header" in text, "MSG: std_msgs/Header" in text
(True, True)
>>> type_description_hash(JOINT_STATE).startswith("RIHS01_")
True
"""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path

from sdfric_ros.core.errors import BagError

__all__ = ["JOINT_STATE", "DIAGNOSTIC_ARRAY", "FLOAT64_MULTI_ARRAY", "CLOCK", "TOPIC_TYPES", "DELIMITER",
           "split_type", "message_definition", "type_description_hash"]

JOINT_STATE = "sensor_msgs/msg/JointState"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
CLOCK = "rosgraph_msgs/msg/Clock"
#: The loop's topics and their types (docs/design.md, "ROS 2 contract").
TOPIC_TYPES: dict[str, str] = {
    "/joint_states": JOINT_STATE,
    "/effort_controller/commands": FLOAT64_MULTI_ARRAY,
    "/diagnostics": DIAGNOSTIC_ARRAY,
    "/clock": CLOCK,
}
#: Separates the definitions of the dependencies in a ``ros2msg`` schema.
DELIMITER = "=" * 80
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
               "uint32", "int64", "uint64", "string"}
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")


def split_type(msgtype: str) -> tuple[str, str]:
    """``(package, Type)`` of ``pkg/msg/Type`` or ``pkg/Type``.

    Parameters
    ----------
    msgtype : str
        A message type name.

    Returns
    -------
    package, name : str

    Raises
    ------
    BagError
        The name is not of that form.
    """
    parts = msgtype.split("/")
    if len(parts) == 2:
        return parts[0], parts[1]
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    raise BagError(f"message type {msgtype!r} is not of the form pkg/msg/Type")


def _share_dirs() -> list[Path]:
    dirs: list[Path] = []
    for prefix in [*os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep), os.environ.get("VIRTUAL_ENV"),
                   sys.prefix]:
        if prefix:
            d = Path(prefix) / "share"
            if d.is_dir() and d not in dirs:
                dirs.append(d)
    return dirs


def _interface_file(msgtype: str, suffix: str) -> Path:
    pkg, name = split_type(msgtype)
    for share in _share_dirs():
        f = share / pkg / "msg" / f"{name}{suffix}"
        if f.is_file():
            return f
    raise BagError(f"message type {msgtype!r}: {pkg}/msg/{name}{suffix} is not installed "
                   f"(searched AMENT_PREFIX_PATH, VIRTUAL_ENV, {sys.prefix})")


def _dependencies(text: str, package: str) -> set[str]:
    """Field types of a .msg text that are messages, as rosbag2 finds them: ``pkg/Type`` as written,
    a bare ``Type`` prefixed with the package (rosbag2_cpp ``parse_msg_dependencies``)."""
    deps = set()
    for m in _FIELD_TYPE.finditer(text):
        ftype = m.group(1)
        if ftype in _PRIMITIVES:
            continue
        deps.add(ftype if "/" in ftype else f"{package}/{ftype}")
    return deps


def message_definition(msgtype: str) -> str:
    """The complete ``ros2msg`` definition of ``msgtype`` (e.g. ``sensor_msgs/msg/JointState``).

    Parameters
    ----------
    msgtype : str
        ``pkg/msg/Type``.

    Returns
    -------
    str
        The installed ``.msg`` text, then each dependency depth first in sorted order, once,
        after a line of 80 ``=`` and ``MSG: pkg/Type`` (the name as the field writes it).

    Raises
    ------
    BagError
        The type (or a dependency) is not installed.
    """
    split_type(msgtype)  # validates the name
    seen: set[str] = set()

    def text_of(t: str) -> str:
        package = split_type(t)[0]
        own = _interface_file(t, ".msg").read_text(encoding="utf-8")
        result = own
        for dep in sorted(_dependencies(own, package)):
            if dep not in seen:
                seen.add(dep)
                result += f"\n{DELIMITER}\nMSG: {dep}\n" + text_of(dep)
        return result

    return text_of(msgtype)


def type_description_hash(msgtype: str) -> str:
    """The RIHS01 hash of the installed interface (``share/<pkg>/msg/<Type>.json``), or '' if absent.

    Parameters
    ----------
    msgtype : str
        ``pkg/msg/Type`` or ``pkg/Type``.

    Returns
    -------
    str
        ``RIHS01_<hex>``; '' where the ``.json`` is missing, unreadable or lists no hash of the type.

    Raises
    ------
    BagError
        ``msgtype`` is not a message type name (:func:`split_type`).
    """
    pkg, name = split_type(msgtype)
    try:
        data = json.loads(_interface_file(msgtype, ".json").read_text(encoding="utf-8"))
    except (BagError, OSError, ValueError):
        return ""
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == f"{pkg}/msg/{name}":
            return str(entry.get("hash_string", ""))
    return ""
