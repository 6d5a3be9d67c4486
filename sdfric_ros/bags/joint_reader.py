"""Reading one joint out of serialized JointStates: one message, a batch of one layout, a whole bag.

:class:`JointReader` re-uses the parsed names block while its bytes repeat, so a
message of a fixed joint set costs a few ``unpack_from`` (the nodes' callbacks);
:meth:`JointReader.read_many` reads a batch of such messages in one numpy pass (the
composed monitor); :func:`joint_series` a bag's messages (the ``sdfric analyze`` hot
path).  The codecs are :mod:`sdfric_ros.bags.cdr`'s.

Examples
--------
>>> from sdfric_ros.bags.cdr import JointStateSample, encode_joint_state
>>> msg = JointStateSample(1.5, ("disk_joint",), (0.4,), (0.0,), (-0.2,))
>>> s = joint_series([(0, encode_joint_state(msg))], "disk_joint")
>>> s.t.tolist(), s.x.tolist(), s.effort.tolist()
([1.5], [0.4], [-0.2])
"""

from __future__ import annotations

import math
import operator
import struct
from typing import NamedTuple, Sequence

import numpy as np

from sdfric_ros.bags.cdr import _F64, _STAMP, _U32, JointSeries, _endianness, _names_end, _pad

__all__ = ["JointReading", "JointBatch", "JointReader", "joint_series"]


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


class JointBatch(NamedTuple):
    """One joint of a batch of JointStates of one layout (:meth:`JointReader.read_many`)."""

    stamps_ns: list[int]
    position: list[float] | None  #: None where the layout has no such value for the joint
    velocity: list[float] | None
    effort: list[float] | None


class JointReader:
    """Reads one joint from serialized JointStates, re-using the parsed names block while its bytes repeat.

    The nodes (one message per callback) and :func:`joint_series` (a bag) read with it: a message of a
    fixed joint set costs a few struct lookups.

    >>> from sdfric_ros.bags.cdr import JointStateSample, encode_joint_state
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

    def read_many(self, batch: Sequence[bytes]) -> "JointBatch | None":
        """The joint in a batch of messages that all have the last message's layout, in one numpy pass.

        Parameters
        ----------
        batch : sequence of bytes
            Serialized JointStates (a composed process's queue), in order.

        Returns
        -------
        JointBatch or None
            Stamps [ns] and values as lists (None for an array the layout lacks); None when a message
            differs from the layout of the last one :meth:`read` parsed (then read them one by one).
        """
        fast = self._fast
        if fast is None or not batch or self._index < 0:
            return None
        length = fast.length
        if any(len(d) != length for d in batch):
            return None
        joined = b"".join(batch)
        raw = np.frombuffer(joined, dtype=np.uint8).reshape(len(batch), length)
        if (raw[:, 0] != 0).any() or (raw[:, 1] != fast.byte1).any() \
                or (raw[:, fast.names_start:fast.names_end] != np.frombuffer(self._names, np.uint8)).any():
            return None
        rec = np.frombuffer(joined, dtype=fast.record)
        if any((rec[name] != want).any() for name, want in zip(fast.record_checked, fast.expect)):
            return None
        sec, nsec = rec[fast.record.names[0]].astype(np.int64), rec[fast.record.names[1]].astype(np.int64)
        values = [None if name is None else rec[name].tolist() for name in fast.record_values]
        return JointBatch((sec * 1_000_000_000 + nsec).tolist(), *values)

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
        # the same fields as one numpy record of the message's length: a batch of messages in one frombuffer
        names = [f"f{i}" for i in range(len(fields))]
        self.record = np.dtype({"names": names, "formats": [e + ("f8" if c == "d" else "i4" if c == "i" else "u4")
                                                           for _, c in fields],
                                "offsets": [o for o, _ in fields], "itemsize": length})
        self.record_checked = [names[i] for i in checked]
        self.record_values = [None if i is None else names[i] for i in values]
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
