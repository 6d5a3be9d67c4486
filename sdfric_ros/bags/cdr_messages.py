"""CDR codecs of the loop's other messages: std_msgs/Float64MultiArray (the commands, with the realtime
sample stamp) and diagnostic_msgs/DiagnosticArray.  Re-exported by :mod:`sdfric_ros.bags.cdr`, which holds
the JointState codec and the CDR primitives these use.
"""

from __future__ import annotations

import struct
from typing import Callable, Sequence

from sdfric_ros.bags.cdr import _U32, _align, _endianness, _float64s, _get_string, _pad, _put_string, stamp_parts

__all__ = ["float64_array_encoder", "SAMPLE_STAMP_LABEL", "stamped_command_encoder", "decode_float64_array", "decode_command", "encode_diagnostic_array", "decode_diagnostic_array"]


def float64_array_encoder(n: int = 1) -> Callable[..., bytes]:
    """A fast encoder of std_msgs/Float64MultiArray with an empty layout and ``n`` values: ``f(*values) -> bytes``.

    The bytes are what rclpy serializes for ``Float64MultiArray(data=[...])`` (the alignment padding
    zeroed, where rclpy leaves whatever was in its buffer).

    Parameters
    ----------
    n : int
        The number of values of every message.

    Returns
    -------
    callable
        ``f(*values) -> bytes``, exactly ``n`` floats (little endian CDR).

    Examples
    --------
    >>> len(float64_array_encoder()(1.5)), decode_float64_array(float64_array_encoder()(1.5))
    (28, (1.5,))
    """
    # encapsulation, layout.dim = [] (u32 0), layout.data_offset (u32 0), data: u32 n, then n doubles at 8
    head = b"\x00\x01\x00\x00" + struct.pack("<III", 0, 0, n)
    pad = b"\x00" * ((-(len(head) - 4)) % 8)
    values = struct.Struct(f"<{n}d")
    prefix = head + pad

    def encode(*data: float) -> bytes:
        return prefix + values.pack(*data)
    return encode


#: The label of the one layout dimension of a realtime command: ``sample_stamp_ns=<stamp of the state it is
#: computed from>`` (size 1, stride 1 -- a consumer reading the layout sees a 1-element array).  The plant
#: measures the loop's delay from it; ros2_control's forward command controllers ignore the layout.
SAMPLE_STAMP_LABEL = "sample_stamp_ns="


def stamped_command_encoder() -> Callable[[float, int], bytes]:
    """``f(u, stamp_ns) -> bytes``: Float64MultiArray ``data=[u]`` whose layout names the state sample's stamp.

    Returns
    -------
    callable
        ``u`` the command (effort), ``stamp_ns`` the header stamp [ns] of the state it is computed from,
        written as the layout's one label ``sample_stamp_ns=<stamp_ns>`` (little endian CDR).

    Examples
    --------
    >>> decode_command(stamped_command_encoder()(0.25, 1_700_000_000_123_456_789))
    ((0.25,), 1700000000123456789)
    """
    def encode(u: float, stamp_ns: int) -> bytes:
        label = f"{SAMPLE_STAMP_LABEL}{int(stamp_ns)}".encode() + b"\x00"
        buf = bytearray(b"\x00\x01\x00\x00")
        buf += struct.pack("<II", 1, len(label)) + label
        _align(buf, 4)
        buf += struct.pack("<III", 1, 1, 0)  # size, stride, data_offset
        buf += struct.pack("<I", 1)
        _align(buf, 8)
        buf += struct.pack("<d", u)
        return bytes(buf)
    return encode


def decode_float64_array(data: bytes | memoryview) -> tuple[float, ...]:
    """The ``data`` of a CDR std_msgs/Float64MultiArray (either endianness; the layout is skipped).

    Parameters
    ----------
    data : bytes or memoryview
        The serialized message, encapsulation header first.

    Returns
    -------
    tuple of float

    Raises
    ------
    ValueError
        The payload is not a Float64MultiArray.

    Examples
    --------
    >>> decode_float64_array(float64_array_encoder(2)(1.0, -2.5))
    (1.0, -2.5)
    """
    return decode_command(data)[0]


def decode_command(data: bytes | memoryview) -> tuple[tuple[float, ...], int | None]:
    """``(data, sample stamp [ns] or None)`` of a CDR Float64MultiArray command (:data:`SAMPLE_STAMP_LABEL`).

    Parameters
    ----------
    data : bytes or memoryview
        The serialized message (encapsulation header first), little or big endian.

    Returns
    -------
    values : tuple of float
        The message's ``data``.
    stamp_ns : int or None
        The state sample's stamp [ns] from a layout label ``sample_stamp_ns=<digits>``; None without one.

    Raises
    ------
    ValueError
        The payload is not a Float64MultiArray.
    """
    e = _endianness(data)
    u32 = _U32[e]
    stamp = None
    try:
        dims = u32.unpack_from(data, 4)[0]
        o = 8
        for _ in range(dims):  # MultiArrayDimension: string label, u32 size, u32 stride
            label, o = _get_string(data, o, u32, "replace")
            digits = label[len(SAMPLE_STAMP_LABEL):]
            if label.startswith(SAMPLE_STAMP_LABEL) and digits.isascii() and digits.isdigit():
                stamp = int(digits)
            o = _pad(o, 4) + 8
        o = _pad(o, 4) + 4  # data_offset
        values, _ = _float64s(data, o, e)
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f"malformed Float64MultiArray: {exc}") from None
    return values, stamp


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
