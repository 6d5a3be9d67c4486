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
import operator
import struct
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, NamedTuple, Sequence

import numpy as np

if TYPE_CHECKING:  # the lazy re-exports of __getattr__ below, for linters and type checkers
    from sdfric_ros.bags.cdr_messages import (SAMPLE_STAMP_LABEL, decode_command, decode_diagnostic_array,
                                              decode_float64_array, encode_diagnostic_array, float64_array_encoder,
                                              stamped_command_encoder)

__all__ = ["JointStateSample", "JointSeries", "JointReading", "JointReader", "encode_joint_state", "joint_state_encoder",
           "decode_joint_state", "joint_series", "joint_names", "float64_array_encoder", "decode_float64_array", "SAMPLE_STAMP_LABEL",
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


class JointReading(NamedTuple):
    """One joint of one JointState, with the array lengths a validity check needs."""

    stamp_ns: int
    n_names: int
    index: int  #: of the joint in ``name``; -1 where it is absent
    n_position: int
    n_velocity: int
    n_effort: int
    position: float | None  #: None where the array is shorter than the index (or the joint absent)
    velocity: float | None
    effort: float | None


class JointReader:
    """Reads one joint from serialized JointStates, re-using the parsed names block while its bytes repeat.

    The nodes (one message per callback) and :func:`joint_series` (a bag) read with it: a message of a
    fixed joint set costs a few struct lookups.

    >>> r = JointReader("b")
    >>> r.read(encode_joint_state(JointStateSample(2.5, ("a", "b"), (1.0, 2.0), (), (0.5, 0.25))))
    JointReading(stamp_ns=2500000000, n_names=2, index=1, n_position=2, n_velocity=0, n_effort=2, position=2.0, \
velocity=None, effort=0.25)
    """

    def __init__(self, joint: str) -> None:
        self.joint = joint
        self._target = joint.encode()
        self._names: bytes | None = None  # the last names block, its joint index and name count
        self._index = -1
        self._n_names = 0
        self._fast: _FastLayout | None = None  # the layout of the last message

    def read(self, d: bytes | memoryview) -> JointReading:
        """The joint in one message; ValueError if the bytes are not a JointState.

        A message of the same length, frame and names block as the last one has its values at the
        same offsets: a few ``unpack_from`` (the steady state of a driver publishing one joint set).

        Parameters
        ----------
        d : bytes or memoryview
            A serialized JointState (encapsulation header first), little or big endian.

        Returns
        -------
        JointReading
            The header stamp [ns] and the joint's values (None where absent).

        Raises
        ------
        ValueError
            The bytes are not a CDR JointState (too short, bad header, sizes beyond the message).
        """
        fast = self._fast
        try:
            if fast is not None and len(d) == fast.length and d[0] == 0 and d[1] == fast.byte1:
                v = fast.unpack(d)
                if fast.checked(v) == fast.expect and d[fast.names_start:fast.names_end] == self._names:
                    return JointReading(v[0] * 1_000_000_000 + v[1], self._n_names, self._index, *fast.counts,
                                        *fast.values(v))
            e = _endianness(d)
            u32 = _U32[e]
            sec, nsec = _STAMP[e].unpack_from(d, 4)
            return self._parse(d, e, u32, sec, nsec, u32.unpack_from(d, 12)[0])
        except (struct.error, IndexError) as exc:
            self._names = self._fast = None
            raise ValueError(f"malformed JointState: {exc}") from None

    def _parse(self, d, e: str, u32: struct.Struct, sec: int, nsec: int, frame: int) -> JointReading:
        names_start = _pad(16 + frame, 4)
        n_names = u32.unpack_from(d, names_start)[0]
        _, index, end = _names_end(d, names_start, u32, self._target)
        self._names, self._index, self._n_names = bytes(d[names_start:end]), index, n_names
        offsets, values, counts, count_at = [], [], [], []
        o = end
        for _ in range(3):  # position, velocity, effort
            o = _pad(o, 4)
            count_at.append(o)
            k = u32.unpack_from(d, o)[0]
            o += 4
            if k:
                o = _pad(o, 8)
            if o + 8 * k > len(d):
                raise struct.error("array beyond the message")
            at = o + 8 * index if 0 <= index < k else -1
            offsets.append(at)
            values.append(_F64[e].unpack_from(d, at)[0] if at >= 0 else None)
            counts.append(k)
            o += 8 * k
        self._fast = _FastLayout(len(d), d[1], e, frame, names_start, end, counts, offsets, count_at)
        return JointReading(sec * 1_000_000_000 + nsec, n_names, index, *counts, *values)


class _FastLayout:
    """One message layout read with a single ``unpack_from``: the stamp, the frame length, the three array
    lengths and the joint's values at their offsets (the steady state of a driver publishing one joint set).
    A message of the same length, endianness, frame length, array lengths and names block has this layout."""

    def __init__(self, length: int, byte1: int, e: str, frame: int, names_start: int, names_end: int,
                 counts: list[int], offsets: list[int], count_at: list[int]) -> None:
        self.length, self.byte1, self.names_start, self.names_end = length, byte1, names_start, names_end
        self.counts = tuple(counts)
        fields = [(4, "i"), (8, "I"), (12, "I")]
        checked, values = [2], []
        for k in range(3):
            checked.append(len(fields))
            fields.append((count_at[k], "I"))
            if offsets[k] >= 0:
                values.append(len(fields))
                fields.append((offsets[k], "d"))
            else:
                values.append(None)
        fmt, pos = e, 0
        for offset, code in fields:  # increasing offsets: pad bytes between them
            fmt += (f"{offset - pos}x" if offset > pos else "") + code
            pos = offset + struct.calcsize("<" + code)
        self.unpack = struct.Struct(fmt).unpack_from
        self.checked = operator.itemgetter(*checked)
        self.expect = (frame, *counts)
        if None not in values:  # the joint in all three arrays: one itemgetter
            self.values = operator.itemgetter(*values)
        else:
            self.values = lambda v: tuple(None if i is None else v[i] for i in values)  # noqa: E731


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
        Messages without the joint's position (or malformed) are counted in ``skipped``.
    """
    n = len(messages)
    ts, xs, vs, es = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    ns = np.empty(n, dtype=np.int64)
    k = skipped = 0
    reader = JointReader(joint)
    read = reader.read
    nan = math.nan
    for _, d in messages:
        try:
            r = read(d)
        except ValueError:
            skipped += 1
            continue
        if r.position is None:
            skipped += 1
            continue
        sec, nsec = divmod(r.stamp_ns, 1_000_000_000)
        ts[k] = sec + nsec * 1e-9
        ns[k] = r.stamp_ns
        xs[k] = r.position
        vs[k] = nan if r.velocity is None else r.velocity
        es[k] = nan if r.effort is None else r.effort
        k += 1
    return JointSeries(ts[:k], xs[:k], vs[:k], es[:k], skipped, ns[:k])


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
