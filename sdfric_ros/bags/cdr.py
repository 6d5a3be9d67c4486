"""CDR (XCDR1, either endianness) codecs of the two message types the analysis reads and the tests write.

:func:`decode_joint_state` decodes a whole JointState; reading one joint fast (a
message, a batch, a bag) is :mod:`sdfric_ros.bags.joint_reader`'s.  Encoding (:func:`encode_joint_state`, and the template-based
:func:`joint_state_encoder`, ten times faster) is byte-identical to rclpy's.

Alignment in CDR is relative to the end of the 4-byte encapsulation header.

Examples
--------
>>> msg = JointStateSample(1.5, ("disk_joint",), (0.4,), (0.0,), (-0.2,))
>>> decode_joint_state(encode_joint_state(msg)) == msg
True
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np

if TYPE_CHECKING:  # the lazy re-exports of __getattr__ below, for linters and type checkers
    from sdfric_ros.bags.cdr_messages import (SAMPLE_STAMP_LABEL, decode_command, decode_diagnostic_array,
                                              decode_float64_array, encode_diagnostic_array, float64_array_encoder,
                                              stamped_command_encoder)

__all__ = ["JointStateSample", "JointSeries", "encode_joint_state", "joint_state_encoder",
           "decode_joint_state", "joint_names", "float64_array_encoder", "decode_float64_array", "SAMPLE_STAMP_LABEL",
           "stamped_command_encoder", "decode_command", "encode_diagnostic_array",
           "decode_diagnostic_array", "stamp_parts"]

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
    stamp_ns: int = field(default=0, compare=False)  #: the header stamp in integer nanoseconds (decoded)


@dataclass
class JointSeries:
    """One joint's samples from JointState messages, in the order given (NaN where a message has none)."""

    t: np.ndarray  #: header stamps [s]
    x: np.ndarray  #: positions [rad]
    v: np.ndarray  #: velocities [rad/s]
    effort: np.ndarray  #: efforts [N m] (the applied torque, for the plant and ros2_control drivers)
    skipped: int = 0  #: messages without this joint, or malformed
    stamps: np.ndarray | None = None  #: header stamps [ns] (int64), exact

    def relative_times(self) -> np.ndarray:
        """Seconds since the first stamp, from the integer stamps (what the monitor computes live).

        Returns
        -------
        numpy.ndarray
            ``(stamps - stamps[0]) * 1e-9`` [s]; from :attr:`t` where there are no integer stamps.
        """
        if self.stamps is None or self.stamps.size == 0:
            return self.t - (self.t[0] if self.t.size else 0.0)
        return (self.stamps - self.stamps[0]) * 1e-9


def stamp_parts(t: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a time in seconds, rounded to the nanosecond.

    Parameters
    ----------
    t : float
        The time [s] (negative too).

    Returns
    -------
    sec : int
        ``floor`` of the rounded time [s].
    nanosec : int
        The rest [ns], 0 <= nanosec < 1e9 (``builtin_interfaces/Time``).

    Examples
    --------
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


def joint_state_encoder(names: Sequence[str], frame_id: str = "", *, nanoseconds: bool = False
                        ) -> Callable[..., bytes]:
    """A fast encoder for JointStates of a fixed joint list.

    Parameters
    ----------
    names : sequence of str
        The joints, in order.
    frame_id : str
        The header's frame.
    nanoseconds : bool
        The stamp is given as integer nanoseconds (exact) instead of seconds.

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
        stamp.pack_into(buf, 4, *(divmod(t, 1_000_000_000) if nanoseconds else stamp_parts(t)))
        if n:
            block.pack_into(buf, offsets[0], *position)
            block.pack_into(buf, offsets[1], *velocity)
            block.pack_into(buf, offsets[2], *effort)
        return bytes(buf)
    return encode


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


def _float64_at(d: bytes | memoryview, o: int, e: str, index: int) -> tuple[float | None, int, int]:
    """Element ``index`` of the float64 sequence at ``o`` (None if it is shorter), its length, the offset after."""
    o = _pad(o, 4)
    k = _U32[e].unpack_from(d, o)[0]
    o += 4
    if k:
        o = _pad(o, 8)
    if o + 8 * k > len(d):
        raise struct.error("array beyond the message")
    value = _F64[e].unpack_from(d, o + 8 * index)[0] if 0 <= index < k else None
    return value, k, o + 8 * k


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
    return JointStateSample(sec + nsec * 1e-9, tuple(names or ()), position, velocity, effort, frame_id=frame,
                            stamp_ns=sec * 1_000_000_000 + nsec)


def joint_names(messages: Sequence[tuple[int, bytes]], limit: int = 50) -> list[str]:
    """The joint names seen in the first ``limit`` JointState messages (for error messages and defaults).

    Parameters
    ----------
    messages : sequence of (int, bytes)
        ``(log_time, data)`` pairs as :func:`sdfric_ros.bags.reader.read_bag` returns them.
    limit : int
        How many messages, from the first, are read.

    Returns
    -------
    list of str
        Each name once, in the order first seen; malformed messages are skipped.
    """
    names: list[str] = []
    for _, d in messages[:limit]:
        try:
            for nm in decode_joint_state(d).name:
                if nm not in names:
                    names.append(nm)
        except ValueError:
            continue
    return names


# --- the other messages' codecs: in sdfric_ros.bags.cdr_messages, reachable from here -------------------

_MESSAGES = ("float64_array_encoder", "SAMPLE_STAMP_LABEL", "stamped_command_encoder", "decode_float64_array", "decode_command", "encode_diagnostic_array", "decode_diagnostic_array")


def __getattr__(name: str):
    """``cdr.decode_command`` and the other Float64MultiArray / DiagnosticArray codecs (imported when first used)."""
    if name in _MESSAGES:
        from sdfric_ros.bags import cdr_messages
        return getattr(cdr_messages, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
