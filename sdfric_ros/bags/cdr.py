"""CDR (XCDR1, either endianness) codecs of the two message types the analysis reads and the tests write.

One JointState parser serves both readers: :func:`decode_joint_state` decodes a
whole message; :func:`joint_series` extracts one joint from many messages
(the ``sdfric analyze`` hot path), re-using the parsed names block while its
bytes repeat.  Encoding (:func:`encode_joint_state`, and the template-based
:func:`joint_state_encoder`, ten times faster) is byte-identical to rclpy's.

Alignment in CDR is relative to the end of the 4-byte encapsulation header.

Examples
--------
>>> msg = JointStateSample(1.5, ("disk_joint",), (0.4,), (0.0,), (-0.2,))
>>> decode_joint_state(encode_joint_state(msg)) == msg
True
>>> s = joint_series([(0, encode_joint_state(msg))], "disk_joint")
>>> s.t.tolist(), s.x.tolist(), s.effort.tolist()
([1.5], [0.4], [-0.2])
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

__all__ = ["JointStateSample", "JointSeries", "encode_joint_state", "joint_state_encoder", "decode_joint_state",
           "joint_series", "joint_names", "encode_diagnostic_array", "decode_diagnostic_array", "stamp_parts"]

_U32 = {"<": struct.Struct("<I"), ">": struct.Struct(">I")}
_STAMP = {"<": struct.Struct("<iI"), ">": struct.Struct(">iI")}
_F64 = {"<": struct.Struct("<d"), ">": struct.Struct(">d")}


@dataclass(frozen=True)
class JointStateSample:
    """One decoded sensor_msgs/JointState: header stamp [s] and the per-joint arrays."""

    stamp: float
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]
    frame_id: str = ""


@dataclass
class JointSeries:
    """One joint's samples from JointState messages, in the order given (NaN where a message has none)."""

    t: np.ndarray  #: header stamps [s]
    x: np.ndarray  #: positions [rad]
    v: np.ndarray  #: velocities [rad/s]
    effort: np.ndarray  #: efforts [N m] (the applied torque, for the plant and ros2_control drivers)
    skipped: int = 0  #: messages without this joint, or malformed


def stamp_parts(t: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a time in seconds, rounded to the nanosecond.

    >>> stamp_parts(1.9999999999), stamp_parts(-0.5)
    ((2, 0), (-1, 500000000))
    """
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return int(sec), nsec


# --- encoding ------------------------------------------------------------------------------------

def _align(buf: bytearray, n: int) -> None:
    buf += b"\0" * ((-(len(buf) - 4)) % n)


def _put_string(buf: bytearray, s: str) -> None:
    _align(buf, 4)
    b = s.encode() + b"\0"
    buf += struct.pack("<I", len(b)) + b


def encode_joint_state(msg: JointStateSample) -> bytes:
    """CDR (little endian) serialization of a JointState, byte-identical to rclpy's.

    Parameters
    ----------
    msg : JointStateSample

    Returns
    -------
    bytes
        The serialized message, encapsulation header first.
    """
    buf = bytearray(b"\x00\x01\x00\x00")
    buf += struct.pack("<iI", *stamp_parts(msg.stamp))
    _put_string(buf, msg.frame_id)
    _align(buf, 4)
    buf += struct.pack("<I", len(msg.name))
    for n in msg.name:
        _put_string(buf, n)
    for arr in (msg.position, msg.velocity, msg.effort):
        _align(buf, 4)
        buf += struct.pack("<I", len(arr))
        if arr:
            _align(buf, 8)
            buf += struct.pack(f"<{len(arr)}d", *arr)
    return bytes(buf)


def joint_state_encoder(names: Sequence[str], frame_id: str = "") -> Callable[..., bytes]:
    """A fast encoder for JointStates of a fixed joint list.

    Parameters
    ----------
    names : sequence of str
        The joints, in order.
    frame_id : str
        The header's frame.

    Returns
    -------
    callable
        ``f(stamp, position, velocity, effort) -> bytes``, each array a sequence of ``len(names)``
        floats; the bytes equal :func:`encode_joint_state`'s, about ten times faster (a template
        plus ``pack_into``).
    """
    n = len(names)
    sentinels = [(1.0 + k) * 1e300 for k in range(3 * n)]
    template = encode_joint_state(JointStateSample(0.0, tuple(names), tuple(sentinels[:n]),
                                                   tuple(sentinels[n:2 * n]), tuple(sentinels[2 * n:]), frame_id))
    offsets = [template.index(struct.pack("<d", sentinels[k * n])) for k in range(3)] if n else []
    block = struct.Struct(f"<{n}d")
    stamp = _STAMP["<"]

    def encode(t: float, position: Sequence[float], velocity: Sequence[float], effort: Sequence[float]) -> bytes:
        buf = bytearray(template)
        stamp.pack_into(buf, 4, *stamp_parts(t))
        if n:
            block.pack_into(buf, offsets[0], *position)
            block.pack_into(buf, offsets[1], *velocity)
            block.pack_into(buf, offsets[2], *effort)
        return bytes(buf)
    return encode


def encode_diagnostic_array(stamp: float, statuses: Sequence[dict]) -> bytes:
    """CDR (little endian) serialization of a diagnostic_msgs/DiagnosticArray.

    Parameters
    ----------
    stamp : float
        The header stamp [s].
    statuses : sequence of dict
        ``{level, name, message, hardware_id, values}``, ``values`` a mapping of strings.

    Returns
    -------
    bytes
    """
    buf = bytearray(b"\x00\x01\x00\x00")
    sec, nsec = stamp_parts(stamp)
    buf += struct.pack("<iI", sec, min(999_999_999, nsec))
    _put_string(buf, "")
    _align(buf, 4)
    buf += struct.pack("<I", len(statuses))
    for st in statuses:
        buf += struct.pack("<B", int(st.get("level", 0)))
        _put_string(buf, str(st.get("name", "")))
        _put_string(buf, str(st.get("message", "")))
        _put_string(buf, str(st.get("hardware_id", "")))
        values = st.get("values", {})
        _align(buf, 4)
        buf += struct.pack("<I", len(values))
        for k, v in values.items():
            _put_string(buf, str(k))
            _put_string(buf, str(v))
    return bytes(buf)


# --- decoding ------------------------------------------------------------------------------------

def _endianness(data: bytes | memoryview) -> str:
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError("not a CDR payload (bad encapsulation header)")
    return "<" if data[1] == 1 else ">"


def _pad(o: int, n: int) -> int:
    return o + ((-(o - 4)) % n)


def _get_string(d: bytes | memoryview, o: int, u32: struct.Struct, errors: str = "strict") -> tuple[str, int]:
    o = _pad(o, 4)
    n = u32.unpack_from(d, o)[0]
    if o + 4 + n > len(d):
        raise struct.error("string beyond the message")
    return bytes(d[o + 4:o + 3 + n]).decode(errors=errors), o + 4 + n


def _names_end(d: bytes | memoryview, o: int, u32: struct.Struct, target: bytes | None
               ) -> tuple[list[str] | None, int, int]:
    """Parse the ``name`` sequence at ``o``: (names if ``target`` is None, index of ``target`` or -1, end)."""
    o = _pad(o, 4)
    count = u32.unpack_from(d, o)[0]
    o += 4
    names: list[str] | None = [] if target is None else None
    index = -1
    for i in range(count):
        o = _pad(o, 4)
        n = u32.unpack_from(d, o)[0]
        if o + 4 + n > len(d):
            raise struct.error("name beyond the message")
        raw = d[o + 4:o + 3 + n]
        if names is not None:
            names.append(bytes(raw).decode())
        elif index < 0 and raw == target:
            index = i
        o += 4 + n
    return names, index, o


def _float64s(d: bytes | memoryview, o: int, e: str) -> tuple[tuple[float, ...], int]:
    """A float64 sequence at ``o`` (after alignment) and the offset after it."""
    o = _pad(o, 4)
    k = _U32[e].unpack_from(d, o)[0]
    o += 4
    if not k:
        return (), o
    o = _pad(o, 8)
    return struct.unpack_from(f"{e}{k}d", d, o), o + 8 * k


def _float64_at(d: bytes | memoryview, o: int, e: str, index: int) -> tuple[float | None, int]:
    """Element ``index`` of the float64 sequence at ``o`` (None if it is shorter) and the offset after it."""
    o = _pad(o, 4)
    k = _U32[e].unpack_from(d, o)[0]
    o += 4
    if k:
        o = _pad(o, 8)
    value = _F64[e].unpack_from(d, o + 8 * index)[0] if index < k else None
    return value, o + 8 * k


def decode_joint_state(data: bytes | memoryview) -> JointStateSample:
    """Decode a CDR sensor_msgs/JointState; ValueError if malformed.

    Parameters
    ----------
    data : bytes
        The serialized message (encapsulation header first), little or big endian.

    Returns
    -------
    JointStateSample
    """
    e = _endianness(data)
    u32 = _U32[e]
    try:
        sec, nsec = _STAMP[e].unpack_from(data, 4)
        frame, o = _get_string(data, 12, u32)
        names, _, o = _names_end(data, o, u32, None)
        position, o = _float64s(data, o, e)
        velocity, o = _float64s(data, o, e)
        effort, o = _float64s(data, o, e)
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f"malformed JointState: {exc}") from None
    return JointStateSample(sec + nsec * 1e-9, tuple(names or ()), position, velocity, effort, frame_id=frame)


def joint_series(messages: Sequence[tuple[int, bytes]], joint: str) -> JointSeries:
    """Header stamps, positions, velocities and efforts of ``joint`` from CDR JointState messages.

    Parameters
    ----------
    messages : sequence of (int, bytes)
        ``(log_time, data)`` pairs as :func:`sdfric_ros.bags.reader.read_bag` returns them.
    joint : str
        The joint's name.

    Returns
    -------
    JointSeries
        Messages without the joint (or malformed) are counted in ``skipped``.
    """
    n = len(messages)
    ts, xs, vs, es = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    k = skipped = 0
    cached: bytes | None = None  # the last names block and the joint's index in it
    cached_index = -1
    target = joint.encode()
    nan = math.nan
    for _, d in messages:
        try:
            e = "<" if d[1] == 1 else ">"
            u32 = _U32[e]
            sec, nsec = _STAMP[e].unpack_from(d, 4)
            o = _pad(16 + u32.unpack_from(d, 12)[0], 4)
            if cached is not None and d[o:o + len(cached)] == cached:
                index, o = cached_index, o + len(cached)
            else:
                _, index, end = _names_end(d, o, u32, target)
                cached, cached_index, o = bytes(d[o:end]), index, end
            if index < 0:
                skipped += 1
                continue
            x, o = _float64_at(d, o, e, index)
            if x is None:
                skipped += 1
                continue
            v, o = _float64_at(d, o, e, index)
            effort, o = _float64_at(d, o, e, index)
        except (struct.error, IndexError):
            skipped += 1
            cached = None
            continue
        ts[k] = sec + nsec * 1e-9
        xs[k] = x
        vs[k] = nan if v is None else v
        es[k] = nan if effort is None else effort
        k += 1
    return JointSeries(ts[:k], xs[:k], vs[:k], es[:k], skipped)


def joint_names(messages: Sequence[tuple[int, bytes]], limit: int = 50) -> list[str]:
    """The joint names seen in the first ``limit`` JointState messages (for error messages and defaults)."""
    names: list[str] = []
    for _, d in messages[:limit]:
        try:
            for nm in decode_joint_state(d).name:
                if nm not in names:
                    names.append(nm)
        except ValueError:
            continue
    return names


def decode_diagnostic_array(data: bytes | memoryview) -> list[dict]:
    """Decode a CDR diagnostic_msgs/DiagnosticArray (either endianness).

    Parameters
    ----------
    data : bytes

    Returns
    -------
    list of dict
        ``[{level, name, message, hardware_id, values}]`` (undecodable text replaced, not raised).

    Raises
    ------
    ValueError
        The payload is not a DiagnosticArray.
    """
    e = _endianness(data)
    u32 = _U32[e]
    try:
        _, o = _get_string(data, 12, u32, "replace")  # frame_id
        o = _pad(o, 4)
        count = u32.unpack_from(data, o)[0]
        o += 4
        out = []
        for _ in range(count):
            level = data[o]
            o += 1
            name, o = _get_string(data, o, u32, "replace")
            message, o = _get_string(data, o, u32, "replace")
            hardware_id, o = _get_string(data, o, u32, "replace")
            o = _pad(o, 4)
            nv = u32.unpack_from(data, o)[0]
            o += 4
            values = {}
            for _ in range(nv):
                key, o = _get_string(data, o, u32, "replace")
                values[key], o = _get_string(data, o, u32, "replace")
            out.append({"level": int(level), "name": name, "message": message, "hardware_id": hardware_id,
                        "values": values})
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise ValueError(f"malformed DiagnosticArray: {exc}") from None
    return out
