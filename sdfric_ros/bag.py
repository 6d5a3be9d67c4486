"""rosbag2 MCAP bags without ROS: a threaded writer and a fast reader (DESIGN.md section 7).

Nothing here imports rclpy, so ``sdfric analyze`` runs on any machine; the
ROS side (raw subscriptions feeding :class:`BagWriter`) is
:mod:`sdfric_ros.recorder`.

Format written (what ``ros2 bag record -s mcap`` writes in Jazzy):

* a bag directory ``<bag_dir>/rosbag2_YYYY_MM_DD-HH_MM_SS[_N]`` (never an
  existing one), holding ``<name>_0.mcap`` and ``metadata.yaml``
  (``rosbag2_bagfile_information`` version 9, ``storage_identifier: mcap``,
  per-topic counts with ``offered_qos_profiles`` as a list of QoS mappings and
  the ``type_description_hash`` RIHS01 of the installed interface);
* MCAP profile ``ros2``; one schema per type, encoding ``ros2msg``, the full
  concatenated ``.msg`` text of the installed interface packages (dependencies
  after a line of 80 ``=`` and ``MSG: pkg/msg/Type``, depth first, sorted, each
  once -- rosbag2's ``LocalMessageDefinitionSource``); channels with message
  encoding ``cdr`` and metadata ``offered_qos_profiles`` (the YAML text) and
  ``topic_type_hash``;
  chunked, zstd or uncompressed, with message indexes, statistics and the
  ``rosbag2`` metadata record.

Durability: the writer thread finishes the open chunk at least every
``flush_period`` seconds (and whenever it exceeds ``chunk_size``) and
flushes it to the OS together with a ``metadata.yaml`` describing exactly
the flushed part.  A SIGKILL therefore loses at most the last
``flush_period`` of messages; the MCAP is readable up to its last complete
chunk (:func:`read_bag` reports ``truncated``).  :meth:`BagWriter.close`
(called from SIGINT/SIGTERM handlers) writes the summary and the final
metadata.  I/O errors (disk full, unwritable directory) never propagate
into :meth:`BagWriter.write`: they are stored in :attr:`BagWriter.error` and
passed to ``on_error``.

Example
-------
>>> import tempfile
>>> from sdfric_ros.bag import BagWriter, JointStateSample, encode_joint_state, read_bag
>>> with tempfile.TemporaryDirectory() as d:
...     with BagWriter(d, compression="none") as w:
...         w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
...         for k in range(3):
...             cdr = encode_joint_state(JointStateSample(k * 0.002, ("disk_joint",), (0.4,), (0.0,), (0.0,)))
...             _ = w.write("/joint_states", cdr, k * 2_000_000)
...     bag = read_bag(w.path)
...     [t.count for t in bag.topics.values()], bag.truncated
([3], False)
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import math
import os
import queue
import re
import struct
import sys
import threading
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import yaml

__all__ = [
    "DEFAULT_RECORD_TOPICS", "TOPIC_TYPES", "BagError", "QosProfile", "RELIABLE", "BagWriter",
    "TopicInfo", "BagContents", "JointStateSample", "message_definition", "type_description_hash",
    "encode_joint_state", "joint_state_encoder", "decode_joint_state", "encode_diagnostic_array",
    "decode_diagnostic_array",
    "write_trajectory_bag", "read_bag", "find_mcaps",
]

#: The topics the monitor records by default, and their types (DESIGN.md section 6).
DEFAULT_RECORD_TOPICS: tuple[str, ...] = ("/joint_states", "/effort_controller/commands", "/diagnostics")
TOPIC_TYPES: dict[str, str] = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/effort_controller/commands": "std_msgs/msg/Float64MultiArray",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/clock": "rosgraph_msgs/msg/Clock",
}
JOINT_STATE = "sensor_msgs/msg/JointState"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
ROSBAG2_VERSION = 9
DELIMITER = "=" * 80
COMPRESSIONS = ("zstd", "none")
_INFINITE_SEC, _INFINITE_NSEC = 9223372036, 854775807  # RMW_DURATION_INFINITE as rosbag2 writes it


class BagError(Exception):
    """A bag cannot be written or read; the message is one line naming the file and the reason."""


# --- QoS -------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class QosProfile:
    """An offered QoS profile as rosbag2 (metadata version 9) stores it; durations as (sec, nsec)."""

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline: tuple[int, int] = (_INFINITE_SEC, _INFINITE_NSEC)
    lifespan: tuple[int, int] = (_INFINITE_SEC, _INFINITE_NSEC)
    liveliness: str = "automatic"
    liveliness_lease_duration: tuple[int, int] = (_INFINITE_SEC, _INFINITE_NSEC)
    avoid_ros_namespace_conventions: bool = False

    def as_dict(self) -> dict:
        def dur(d: tuple[int, int]) -> dict:
            return {"sec": int(d[0]), "nsec": int(d[1])}
        return {"history": self.history, "depth": int(self.depth), "reliability": self.reliability,
                "durability": self.durability, "deadline": dur(self.deadline), "lifespan": dur(self.lifespan),
                "liveliness": self.liveliness, "liveliness_lease_duration": dur(self.liveliness_lease_duration),
                "avoid_ros_namespace_conventions": bool(self.avoid_ros_namespace_conventions)}


#: Reliable, keep-last 10, volatile: what the nodes publish (DESIGN.md section 6).
RELIABLE = QosProfile()


def _qos_yaml(profiles: Sequence[QosProfile]) -> str:
    return yaml.safe_dump([p.as_dict() for p in profiles], default_flow_style=False, sort_keys=False).strip()


# --- message definitions from the installed interface packages --------------------------------------

_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
               "uint32", "int64", "uint64", "string"}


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
    pkg, _, name = _split_type(msgtype)
    for share in _share_dirs():
        f = share / pkg / "msg" / f"{name}{suffix}"
        if f.is_file():
            return f
    raise BagError(f"message type {msgtype!r}: {pkg}/msg/{name}{suffix} is not installed "
                   f"(searched AMENT_PREFIX_PATH, VIRTUAL_ENV, {sys.prefix})")


def _split_type(msgtype: str) -> tuple[str, str, str]:
    parts = msgtype.split("/")
    if len(parts) == 2:
        return parts[0], "msg", parts[1]
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], "msg", parts[2]
    raise BagError(f"message type {msgtype!r} is not of the form pkg/msg/Type")


_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")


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

    Read from the installed ``share/<pkg>/msg/*.msg`` files; dependencies are appended
    depth first in sorted order, each once, after ``====...`` and ``MSG: pkg/Type``
    (the name as the field writes it, the way rosbag2 does).
    """
    _split_type(msgtype)  # validates the name
    seen: set[str] = set()

    def text_of(t: str) -> str:
        p = _split_type(t)[0]
        own = _interface_file(t, ".msg").read_text(encoding="utf-8")
        result = own
        for dep in sorted(_dependencies(own, p)):
            if dep not in seen:
                seen.add(dep)
                result += f"\n{DELIMITER}\nMSG: {dep}\n" + text_of(dep)
        return result

    return text_of(msgtype)


def type_description_hash(msgtype: str) -> str:
    """The RIHS01 hash of the installed interface (``share/<pkg>/msg/<Type>.json``), or '' if absent."""
    pkg, _, name = _split_type(msgtype)
    try:
        data = json.loads(_interface_file(msgtype, ".json").read_text(encoding="utf-8"))
    except (BagError, OSError, ValueError):
        return ""
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == f"{pkg}/msg/{name}":
            return str(entry.get("hash_string", ""))
    return ""


# --- MCAP records (the subset we write; spec: mcap.dev/spec) -----------------------------------------

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_CHUNK_INDEX, _OP_STATISTICS = 0x06, 0x07, 0x08, 0x0B
_OP_METADATA, _OP_METADATA_INDEX, _OP_SUMMARY_OFFSET, _OP_DATA_END = 0x0C, 0x0D, 0x0E, 0x0F
_REC = struct.Struct("<BQ")
_MSG_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log_time, publish_time


def _s(text: str | bytes) -> bytes:
    b = text.encode() if isinstance(text, str) else text
    return struct.pack("<I", len(b)) + b


def _record(op: int, body: bytes) -> bytes:
    return _REC.pack(op, len(body)) + body


def _string_map(d: dict[str, str]) -> bytes:
    body = b"".join(_s(k) + _s(v) for k, v in d.items())
    return struct.pack("<I", len(body)) + body


@dataclass
class _Channel:
    id: int
    topic: str
    msgtype: str
    schema_id: int
    qos: tuple[QosProfile, ...]
    digest: str
    count: int = 0  # messages in flushed chunks


@dataclass
class _Chunk:
    buf: bytearray = field(default_factory=bytearray)
    start: int = 0
    end: int = 0
    n: int = 0
    index: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)


class _McapFile:
    """Chunked MCAP writer (single-threaded; :class:`BagWriter` owns it on its thread)."""

    def __init__(self, fh: io.BufferedWriter, compression: str, chunk_size: int, library: str) -> None:
        self.fh = fh
        self.compression = compression
        self.chunk_size = chunk_size
        if compression == "zstd":
            import zstandard
            self._compress = zstandard.ZstdCompressor(level=1).compress  # rosbag2's mcap default: fastest
        self.schemas: list[bytes] = []
        self.channels: list[bytes] = []
        self.chunk_indexes: list[bytes] = []
        self.chunk = _Chunk()
        self.pos = 0
        self.n_messages = 0
        self.t_start: int | None = None
        self.t_end = 0
        self.counts: dict[int, int] = {}
        self._w(MAGIC + _record(_OP_HEADER, _s("ros2") + _s(library)))

    def _w(self, data: bytes | bytearray) -> None:
        self.fh.write(data)
        self.pos += len(data)

    def add_schema(self, sid: int, name: str, text: str) -> None:
        rec = _record(_OP_SCHEMA, struct.pack("<H", sid) + _s(name) + _s("ros2msg") + _s(text.encode()))
        self.schemas.append(rec)
        self.chunk.buf += rec

    def add_channel(self, cid: int, sid: int, topic: str, qos_yaml: str, type_hash: str) -> None:
        meta = {"offered_qos_profiles": qos_yaml}
        if type_hash:
            meta["topic_type_hash"] = type_hash  # as rosbag2_storage_mcap writes it (Iron and later)
        rec = _record(_OP_CHANNEL, struct.pack("<HH", cid, sid) + _s(topic) + _s("cdr") + _string_map(meta))
        self.channels.append(rec)
        self.chunk.buf += rec
        self.counts.setdefault(cid, 0)

    def add_message(self, cid: int, log_time: int, publish_time: int, data: bytes) -> None:
        c = self.chunk
        if c.n == 0:
            c.start = c.end = log_time
        elif log_time < c.start:
            c.start = log_time
        elif log_time > c.end:
            c.end = log_time
        idx = c.index.get(cid)
        if idx is None:
            idx = c.index[cid] = []
        idx.append((log_time, len(c.buf)))
        c.buf += _MSG_HEAD.pack(_OP_MESSAGE, 22 + len(data), cid, 0, log_time, publish_time)
        c.buf += data
        c.n += 1
        c.counts[cid] = c.counts.get(cid, 0) + 1
        if len(c.buf) >= self.chunk_size:
            self.finish_chunk()

    def finish_chunk(self) -> dict[int, int]:
        """Write the open chunk and its message indexes; returns the per-channel counts it held."""
        c = self.chunk
        if c.n == 0:
            return {}
        raw = bytes(c.buf)
        data = self._compress(raw) if self.compression == "zstd" else raw
        name = "zstd" if self.compression == "zstd" else ""
        chunk_start = self.pos
        body = struct.pack("<QQQI", c.start, c.end, len(raw), zlib.crc32(raw)) + _s(name) \
            + struct.pack("<Q", len(data))
        self._w(_REC.pack(_OP_CHUNK, len(body) + len(data)) + body)
        self._w(data)
        chunk_len = self.pos - chunk_start
        offsets = []
        index_start = self.pos
        for cid, entries in sorted(c.index.items()):
            offsets.append(struct.pack("<HQ", cid, self.pos))
            payload = b"".join(struct.pack("<QQ", t, o) for t, o in entries)
            self._w(_record(_OP_MESSAGE_INDEX, struct.pack("<HI", cid, len(payload)) + payload))
        off = b"".join(offsets)
        self.chunk_indexes.append(_record(_OP_CHUNK_INDEX, struct.pack("<QQQQ", c.start, c.end, chunk_start,
                                                                       chunk_len)
                                          + struct.pack("<I", len(off)) + off
                                          + struct.pack("<Q", self.pos - index_start) + _s(name)
                                          + struct.pack("<QQ", len(data), len(raw))))
        self.n_messages += c.n
        self.t_start = c.start if self.t_start is None else min(self.t_start, c.start)
        self.t_end = max(self.t_end, c.end)
        for cid, k in c.counts.items():
            self.counts[cid] = self.counts.get(cid, 0) + k
        held = c.counts
        self.chunk = _Chunk()
        return held

    def close(self, metadata_yaml: str) -> None:
        self.finish_chunk()
        records = []
        meta_start = self.pos
        self._w(_record(_OP_METADATA, _s("rosbag2") + _string_map({"serialized_metadata": metadata_yaml})))
        meta_len = self.pos - meta_start
        self._w(_record(_OP_DATA_END, struct.pack("<I", 0)))
        summary_start = self.pos
        groups: list[tuple[int, int, int]] = []
        for op, recs in ((_OP_SCHEMA, self.schemas), (_OP_CHANNEL, self.channels)):
            start = self.pos
            for r in recs:
                self._w(r)
            if recs:
                groups.append((op, start, self.pos - start))
        start = self.pos
        stats = struct.pack("<QHIIII", self.n_messages, len(self.schemas), len(self.channels), 0, 1,
                            len(self.chunk_indexes))
        counts = b"".join(struct.pack("<HQ", cid, k) for cid, k in sorted(self.counts.items()))
        stats += struct.pack("<QQ", self.t_start or 0, self.t_end) + struct.pack("<I", len(counts)) + counts
        self._w(_record(_OP_STATISTICS, stats))
        groups.append((_OP_STATISTICS, start, self.pos - start))
        if self.chunk_indexes:
            start = self.pos
            for r in self.chunk_indexes:
                self._w(r)
            groups.append((_OP_CHUNK_INDEX, start, self.pos - start))
        start = self.pos
        self._w(_record(_OP_METADATA_INDEX, struct.pack("<QQ", meta_start, meta_len) + _s("rosbag2")))
        groups.append((_OP_METADATA_INDEX, start, self.pos - start))
        offsets_start = self.pos
        for op, s, n in groups:
            records.append(_record(_OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, s, n)))
        for r in records:
            self._w(r)
        self._w(_record(_OP_FOOTER, struct.pack("<QQI", summary_start, offsets_start, 0)) + MAGIC)
        self.fh.flush()


# --- the bag writer ---------------------------------------------------------------------------------

def _new_bag_dir(parent: Path, name: str | None) -> Path:
    """Create a bag directory that did not exist before (timestamped; ``_1``, ``_2``... on clashes)."""
    base = name or _dt.datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
    for k in range(10000):
        cand = parent / (base if k == 0 else f"{base}_{k}")
        try:
            cand.mkdir()
            return cand
        except FileExistsError:
            continue
    raise BagError(f"bag_dir {str(parent)!r}: no free bag name {base}_N")


_STOP = object()
_FLUSH = object()


class BagWriter:
    """Record serialized (CDR) messages into a new rosbag2 MCAP bag under ``bag_dir``.

    :param bag_dir: the parent folder; created if missing.  Each writer makes a new,
        timestamped bag directory in it and never reuses an existing one.
    :param name: the bag directory's name instead of the timestamp (still never overwritten).
    :param compression: ``"zstd"`` (default) or ``"none"`` (chunk compression).
    :param chunk_size: uncompressed bytes per chunk before it is written [bytes].
    :param flush_period: the open chunk is written and flushed at least this often [s];
        after a SIGKILL at most this much data is lost.
    :param on_error: called once, from the writer thread, with the :class:`BagError` when
        writing fails (disk full...); later writes are dropped and counted in :attr:`dropped`.

    :meth:`write` only enqueues, so a slow disk never blocks the caller.  Raises
    :class:`BagError` at construction if ``bag_dir`` cannot be created or written.
    """

    def __init__(self, bag_dir: str | os.PathLike, *, name: str | None = None, compression: str = "zstd",
                 chunk_size: int = 1024 * 1024, flush_period: float = 1.0,
                 on_error: Callable[[BagError], None] | None = None) -> None:
        if compression not in COMPRESSIONS:
            raise BagError(f"compression = {compression!r} is not allowed: allowed {', '.join(COMPRESSIONS)}")
        if not (isinstance(chunk_size, int) and chunk_size > 0):
            raise BagError(f"chunk_size = {chunk_size!r} must be a positive integer [bytes]")
        if not (isinstance(flush_period, (int, float)) and math.isfinite(flush_period) and flush_period > 0):
            raise BagError(f"flush_period = {flush_period!r} must be a positive number of seconds")
        parent = Path(bag_dir)
        if parent.exists() and not parent.is_dir():
            raise BagError(f"bag_dir {str(parent)!r} cannot be written: it is a file, not a directory")
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self.path: Path = _new_bag_dir(parent, name)
            self.mcap_path: Path = self.path / f"{self.path.name}_0.mcap"
            self._fh = open(self.mcap_path, "xb")
        except OSError as exc:
            raise BagError(f"bag_dir {str(parent)!r} cannot be written: {exc.strerror or exc}") from None
        self.compression = compression
        self.chunk_size = chunk_size
        self.flush_period = float(flush_period)
        self.on_error = on_error
        self.error: BagError | None = None
        self.dropped = 0
        self._channels: dict[str, _Channel] = {}
        self._schemas: dict[str, int] = {}
        self._lock = threading.Lock()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._closed = False
        self._file = _McapFile(self._fh, compression, chunk_size, _library())
        self._thread = threading.Thread(target=self._run, name=f"bag-writer:{self.path.name}", daemon=True)
        self._thread.start()

    # -- public API -----------------------------------------------------------------------------------
    def add_topic(self, topic: str, msgtype: str, qos: Sequence[QosProfile] = (RELIABLE,), *,
                  definition: str | None = None) -> None:
        """Register a topic (once); its type's definition comes from the installed .msg files."""
        with self._lock:
            if topic in self._channels:
                if self._channels[topic].msgtype != msgtype:
                    raise BagError(f"topic {topic!r} is already recorded as {self._channels[topic].msgtype}")
                return
            text = definition if definition is not None else message_definition(msgtype)
            sid = self._schemas.get(msgtype)
            new_schema = sid is None
            if new_schema:
                sid = self._schemas[msgtype] = len(self._schemas) + 1
            ch = _Channel(len(self._channels) + 1, topic, msgtype, sid, tuple(qos), type_description_hash(msgtype))
            self._channels[topic] = ch
            self._queue.put(("topic", ch, text if new_schema else None))

    def write(self, topic: str, data: bytes, log_time: int, publish_time: int | None = None) -> bool:
        """Enqueue one serialized message (times in ns); False if the writer has failed or closed."""
        if self.error is not None or self._closed:
            self.dropped += 1
            return False
        ch = self._channels.get(topic)
        if ch is None:
            raise BagError(f"topic {topic!r} was not added to the bag (add_topic first)")
        self._queue.put((ch.id, log_time, log_time if publish_time is None else publish_time, data))
        return True

    def flush(self) -> None:
        """Ask the writer thread to write the open chunk now (returns immediately)."""
        self._queue.put(_FLUSH)

    def close(self, timeout: float | None = None) -> None:
        """Write everything queued, the MCAP summary and the final metadata.yaml; idempotent."""
        if not self._closed:
            self._closed = True
            self._queue.put(_STOP)
        self._thread.join(timeout)

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages per topic written to disk so far (flushed chunks)."""
        return {t: c.count for t, c in self._channels.items()}

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- writer thread ---------------------------------------------------------------------------------
    def _run(self) -> None:
        f = self._file
        get = self._queue.get
        by_id: dict[int, _Channel] = {}
        deadline = time.monotonic() + self.flush_period
        stop = False
        try:
            while not stop:
                try:
                    item = get(timeout=max(0.0, deadline - time.monotonic()))
                except queue.Empty:
                    item = _FLUSH
                if type(item) is tuple and type(item[0]) is int:
                    f.add_message(item[0], item[1], item[2], item[3])
                elif item is _FLUSH:
                    pass
                elif item is _STOP:
                    stop = True
                    continue
                else:
                    _, ch, text = item
                    by_id[ch.id] = ch
                    if text is not None:
                        f.add_schema(ch.schema_id, ch.msgtype, text)
                    f.add_channel(ch.id, ch.schema_id, ch.topic, _qos_yaml(ch.qos), ch.digest)
                if item is _FLUSH or time.monotonic() >= deadline:
                    self._flush_to_disk(by_id)
                    deadline = time.monotonic() + self.flush_period
            # drain what was queued before close()
            while True:
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    break
                if type(item) is tuple and type(item[0]) is int:
                    f.add_message(item[0], item[1], item[2], item[3])
            f.finish_chunk()
            self._sync_counts(by_id)
            info = self._metadata_info()
            f.close(yaml.safe_dump(info, sort_keys=False))
            self._fh.close()
            self._write_metadata(info)
        except Exception as exc:  # noqa: BLE001 -- any failure is reported, never raised into the caller
            self._fail(exc)

    def _sync_counts(self, by_id: dict[int, _Channel]) -> None:
        for cid, k in self._file.counts.items():
            if cid in by_id:
                by_id[cid].count = k

    def _flush_to_disk(self, by_id: dict[int, _Channel]) -> None:
        before = self._file.n_messages
        self._file.finish_chunk()
        self._fh.flush()
        if self._file.n_messages != before or not (self.path / "metadata.yaml").exists():
            self._sync_counts(by_id)
            self._write_metadata(self._metadata_info())

    def _fail(self, exc: BaseException) -> None:
        reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        err = exc if isinstance(exc, BagError) else BagError(f"bag {str(self.path)!r} cannot be written: {reason}")
        self.error = err
        try:
            self._fh.close()
        except OSError:
            pass
        if self.on_error is not None:
            try:
                self.on_error(err)
            except Exception:  # noqa: BLE001 -- the callback's own failure must not kill the thread silently
                pass

    def _metadata_info(self) -> dict:
        f = self._file
        start = f.t_start or 0
        duration = max(0, f.t_end - start) if f.n_messages else 0
        name = self.mcap_path.name
        topics = [{"topic_metadata": {"name": ch.topic, "type": ch.msgtype, "serialization_format": "cdr",
                                      "offered_qos_profiles": [q.as_dict() for q in ch.qos],
                                      "type_description_hash": ch.digest},
                   "message_count": ch.count} for ch in self._channels.values()]
        info = {"version": ROSBAG2_VERSION, "storage_identifier": "mcap", "duration": {"nanoseconds": duration},
                "starting_time": {"nanoseconds_since_epoch": start}, "message_count": f.n_messages,
                "topics_with_message_count": topics, "compression_format": "", "compression_mode": "",
                "relative_file_paths": [name],
                "files": [{"path": name, "starting_time": {"nanoseconds_since_epoch": start},
                           "duration": {"nanoseconds": duration}, "message_count": f.n_messages}],
                "custom_data": {}, "ros_distro": os.environ.get("ROS_DISTRO", "jazzy")}
        return info

    def _write_metadata(self, info: dict) -> None:
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False), encoding="utf-8")
        os.replace(tmp, self.path / "metadata.yaml")


def _library() -> str:
    try:
        from importlib.metadata import version
        return f"sdfric_ros {version('sdfric_ros')}"
    except Exception:  # noqa: BLE001 -- not installed as a distribution
        return "sdfric_ros"


# --- CDR: JointState and DiagnosticArray -------------------------------------------------------------

@dataclass(frozen=True)
class JointStateSample:
    """One decoded sensor_msgs/JointState: header stamp [s] and the per-joint arrays."""

    stamp: float
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]
    frame_id: str = ""


def _align(buf: bytearray, n: int) -> None:
    pad = (-(len(buf) - 4)) % n
    buf += b"\0" * pad


def encode_joint_state(msg: JointStateSample) -> bytes:
    """CDR (little endian) serialization of a JointState, byte-identical to rclpy's."""
    buf = bytearray(b"\x00\x01\x00\x00")
    sec = math.floor(msg.stamp)
    nsec = int(round((msg.stamp - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    buf += struct.pack("<iI", int(sec), nsec)

    def string(s: str) -> None:
        _align(buf, 4)
        b = s.encode() + b"\0"
        buf.extend(struct.pack("<I", len(b)) + b)

    string(msg.frame_id)
    _align(buf, 4)
    buf += struct.pack("<I", len(msg.name))
    for n in msg.name:
        string(n)
    for arr in (msg.position, msg.velocity, msg.effort):
        _align(buf, 4)
        buf += struct.pack("<I", len(arr))
        if arr:
            _align(buf, 8)
            buf += struct.pack(f"<{len(arr)}d", *arr)
    return bytes(buf)


def joint_state_encoder(names: Sequence[str], frame_id: str = "") -> Callable[..., bytes]:
    """A fast encoder for JointStates of a fixed joint list: ``f(stamp, position, velocity, effort) -> CDR``.

    Each argument after the stamp is a sequence of ``len(names)`` floats; the bytes equal
    :func:`encode_joint_state`'s.  About ten times faster (a template plus ``pack_into``).
    """
    n = len(names)
    sentinels = [(1.0 + k) * 1e300 for k in range(3 * n)]
    template = encode_joint_state(JointStateSample(0.0, tuple(names), tuple(sentinels[:n]),
                                                   tuple(sentinels[n:2 * n]), tuple(sentinels[2 * n:]), frame_id))
    offsets = [template.index(struct.pack("<d", sentinels[k * n])) for k in range(3)] if n else []
    block = struct.Struct(f"<{n}d")
    stamp = struct.Struct("<iI")

    def encode(t: float, position: Sequence[float], velocity: Sequence[float], effort: Sequence[float]) -> bytes:
        buf = bytearray(template)
        sec = math.floor(t)
        nsec = int(round((t - sec) * 1e9))
        if nsec >= 1_000_000_000:
            sec, nsec = sec + 1, nsec - 1_000_000_000
        stamp.pack_into(buf, 4, int(sec), nsec)
        if n:
            block.pack_into(buf, offsets[0], *position)
            block.pack_into(buf, offsets[1], *velocity)
            block.pack_into(buf, offsets[2], *effort)
        return bytes(buf)
    return encode


def encode_diagnostic_array(stamp: float, statuses: Sequence[dict]) -> bytes:
    """CDR (little endian) DiagnosticArray; ``statuses``: ``{level, name, message, hardware_id, values}``."""
    buf = bytearray(b"\x00\x01\x00\x00")
    sec = math.floor(stamp)
    buf += struct.pack("<iI", int(sec), min(999_999_999, int(round((stamp - sec) * 1e9))))

    def string(s: str) -> None:
        _align(buf, 4)
        b = s.encode() + b"\0"
        buf.extend(struct.pack("<I", len(b)) + b)

    string("")
    _align(buf, 4)
    buf += struct.pack("<I", len(statuses))
    for st in statuses:
        buf += struct.pack("<B", int(st.get("level", 0)))
        string(str(st.get("name", "")))
        string(str(st.get("message", "")))
        string(str(st.get("hardware_id", "")))
        values = st.get("values", {})
        _align(buf, 4)
        buf += struct.pack("<I", len(values))
        for k, v in values.items():
            string(str(k))
            string(str(v))
    return bytes(buf)


def write_trajectory_bag(bag_dir: str | os.PathLike, t: Sequence[float], x: Sequence[float],
                         v: Sequence[float], u: Sequence[float] | None = None, *, joint: str = "disk_joint",
                         parameters: dict[str, object] | None = None, compression: str = "zstd",
                         name: str | None = None, t0_ns: int = 0, chunk_size: int = 1024 * 1024) -> Path:
    """Write a sampled trajectory as /joint_states (+ one /diagnostics with ``parameters``); returns the bag.

    What a recording of the plant looks like: header stamps ``t`` [s], receive time
    ``t0_ns + t``; ``u`` goes into ``effort`` (the applied torque).  For tests, demos, benchmarks.
    """
    with BagWriter(bag_dir, compression=compression, name=name, chunk_size=chunk_size) as w:
        w.add_topic("/joint_states", JOINT_STATE)
        if parameters:
            w.add_topic("/diagnostics", DIAGNOSTIC_ARRAY)
            values = {k: (repr(float(val)) if isinstance(val, (int, float)) else str(val))
                      for k, val in parameters.items()}
            w.write("/diagnostics", encode_diagnostic_array(float(t[0]), [
                {"level": 0, "name": "monitor: envelope", "message": "parameters", "values": values}]), t0_ns)
        encode = joint_state_encoder((joint,))
        us = u if u is not None else [0.0] * len(t)
        for ti, xi, vi, ui in zip(t, x, v, us):
            ti = float(ti)
            w.write("/joint_states", encode(ti, (float(xi),), (float(vi),), (float(ui),)), t0_ns + int(round(ti * 1e9)))
    if w.error is not None:
        raise w.error
    return w.path


_U32 = {b"\x01": struct.Struct("<I"), b"\x00": struct.Struct(">I")}


def _endianness(data: bytes | memoryview) -> str:
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError("not a CDR payload (bad encapsulation header)")
    return "<" if data[1] == 1 else ">"


def decode_joint_state(data: bytes | memoryview) -> JointStateSample:
    """Decode a CDR sensor_msgs/JointState (either endianness); raises ValueError if malformed."""
    e = _endianness(data)
    u32 = struct.Struct(e + "I")
    try:
        sec, nsec = struct.unpack_from(e + "iI", data, 4)
        o = 12
        n = u32.unpack_from(data, o)[0]
        frame = bytes(data[o + 4:o + 3 + n]).decode()
        o += 4 + n
        o += (-(o - 4)) % 4
        count = u32.unpack_from(data, o)[0]
        o += 4
        names = []
        for _ in range(count):
            o += (-(o - 4)) % 4
            n = u32.unpack_from(data, o)[0]
            names.append(bytes(data[o + 4:o + 3 + n]).decode())
            o += 4 + n
        arrays = []
        for _ in range(3):
            o += (-(o - 4)) % 4
            k = u32.unpack_from(data, o)[0]
            o += 4
            if k:
                o += (-(o - 4)) % 8
                arrays.append(struct.unpack_from(f"{e}{k}d", data, o))
                o += 8 * k
            else:
                arrays.append(())
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f"malformed JointState: {exc}") from None
    return JointStateSample(sec + nsec * 1e-9, tuple(names), *arrays, frame_id=frame)


def decode_diagnostic_array(data: bytes | memoryview) -> list[dict]:
    """Decode a CDR diagnostic_msgs/DiagnosticArray into ``[{level, name, message, hardware_id, values}]``."""
    e = _endianness(data)
    u32 = struct.Struct(e + "I")
    o = 4 + 8

    def string() -> str:
        nonlocal o
        o += (-(o - 4)) % 4
        n = u32.unpack_from(data, o)[0]
        s = bytes(data[o + 4:o + 3 + n]).decode(errors="replace")
        o += 4 + n
        return s

    try:
        string()  # frame_id
        o += (-(o - 4)) % 4
        count = u32.unpack_from(data, o)[0]
        o += 4
        out = []
        for _ in range(count):
            level = data[o]
            o += 1
            name, message, hw = string(), string(), string()
            o += (-(o - 4)) % 4
            nv = u32.unpack_from(data, o)[0]
            o += 4
            values = {}
            for _ in range(nv):
                k = string()
                values[k] = string()
            out.append({"level": int(level), "name": name, "message": message, "hardware_id": hw,
                        "values": values})
    except (struct.error, IndexError) as exc:
        raise ValueError(f"malformed DiagnosticArray: {exc}") from None
    return out


# --- reading ---------------------------------------------------------------------------------------------

@dataclass
class TopicInfo:
    topic: str
    msgtype: str
    encoding: str
    count: int = 0


@dataclass
class BagContents:
    """What :func:`read_bag` found: the messages of the selected topics and how the file ended."""

    path: Path
    profile: str
    topics: dict[str, TopicInfo]
    messages: dict[str, list[tuple[int, bytes]]]  # topic -> [(log_time ns, CDR bytes)] of selected topics
    truncated: bool = False
    truncation: str = ""  # why the reading stopped early
    metadata: dict | None = None  # metadata.yaml's rosbag2_bagfile_information, if present


def find_mcaps(path: str | os.PathLike) -> tuple[list[Path], dict | None]:
    """The MCAP files of a bag directory in order (metadata.yaml's ``relative_file_paths`` if
    present, else every ``*.mcap`` sorted) or a bare .mcap path; and the metadata, if any."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"bag {str(p)!r} does not exist")
    if p.is_file():
        return [p], None
    meta = None
    mfile = p / "metadata.yaml"
    if mfile.is_file():
        try:
            doc = yaml.safe_load(mfile.read_text(encoding="utf-8"))
            meta = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
        except (yaml.YAMLError, OSError, UnicodeDecodeError):
            meta = None
        if isinstance(meta, dict):
            storage = meta.get("storage_identifier")
            if storage not in (None, "mcap"):
                raise BagError(f"bag {str(p)!r} uses storage {storage!r}: only mcap bags can be read")
            if meta.get("compression_mode") == "file":
                raise BagError(f"bag {str(p)!r} is file-compressed ({meta.get('compression_format')}): "
                               "decompress it first (ros2 bag decompress)")
            listed = [p / str(rel) for rel in meta.get("relative_file_paths") or []]
            files = [f for f in listed if f.is_file() and f.suffix == ".mcap"]
            if files:
                return files, meta
        else:
            meta = None
    files = sorted(p.glob("*.mcap"), key=lambda f: [int(c) if c.isdigit() else c for c in re.split(r"(\d+)", f.name)])
    if not files:
        raise BagError(f"bag directory {str(p)!r} holds no .mcap file")
    return files, meta


def _decompress(name: str, data: bytes, size: int) -> bytes:
    if name == "":
        return data
    if name == "zstd":
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if name == "lz4":
        import lz4.frame
        return lz4.frame.decompress(data)
    raise ValueError(f"unsupported chunk compression {name!r}")


def _str(buf: bytes | memoryview, o: int) -> tuple[str, int]:
    n = struct.unpack_from("<I", buf, o)[0]
    if o + 4 + n > len(buf):
        raise struct.error("string beyond record")
    return bytes(buf[o + 4:o + 4 + n]).decode(), o + 4 + n


def read_bag(path: str | os.PathLike, topics: Iterable[str] | None = None,
             types: Iterable[str] | None = None) -> BagContents:
    """Read a rosbag2 MCAP bag (directory or .mcap) in file order, tolerating a truncated tail.

    Messages are kept for the topics in ``topics`` and for every topic whose type is in
    ``types`` (both None: all topics).  Raises :class:`BagError` (one line) for a missing,
    empty or non-MCAP file; a file cut short keeps what was complete and sets ``truncated``.
    """
    files, meta = find_mcaps(path)
    out = BagContents(files[0], "", {}, {}, metadata=meta)
    want_topics = set(topics) if topics is not None else None
    want_types = set(types) if types is not None else None
    for mcap in files:
        _read_file(mcap, out, want_topics, want_types)
        if out.truncated:  # the readable part ends at the first cut
            break
    return out


def _read_file(mcap: Path, out: BagContents, want_topics: set[str] | None, want_types: set[str] | None) -> None:
    try:
        data = mcap.read_bytes()
    except OSError as exc:
        raise BagError(f"bag {str(mcap)!r} cannot be read: {exc.strerror}") from None
    if not data:
        raise BagError(f"bag {str(mcap)!r} is empty")
    if not data.startswith(MAGIC):
        raise BagError(f"bag {str(mcap)!r} is not an MCAP file (bad magic bytes)")
    schemas: dict[int, str] = {}
    channels: dict[int, TopicInfo] = {}
    keep: dict[int, list] = {}
    view = memoryview(data)

    def channel(body: memoryview) -> None:
        cid, sid = struct.unpack_from("<HH", body, 0)
        topic, o = _str(body, 4)
        enc, o = _str(body, o)
        if cid in channels:
            return
        info = out.topics.get(topic)  # the same topic in an earlier file of the bag continues
        if info is None:
            info = out.topics[topic] = TopicInfo(topic, schemas.get(sid, ""), enc)
        channels[cid] = info
        selected = (want_topics is None and want_types is None) or \
            (want_topics is not None and topic in want_topics) or \
            (want_types is not None and info.msgtype in want_types)
        if selected:
            keep[cid] = out.messages.setdefault(topic, [])

    def records(buf: memoryview, top: bool) -> None:
        o = len(MAGIC) if top else 0
        end = len(buf)
        unpack = _REC.unpack_from
        while o < end:
            if o + 9 > end:
                raise EOFError(f"record header cut at byte {o}")
            op, n = unpack(buf, o)
            if o + 9 + n > end:
                raise EOFError(f"record (opcode 0x{op:02x}) at byte {o} cut short")
            if op == _OP_MESSAGE:
                cid = buf[o + 9] | (buf[o + 10] << 8)
                lst = keep.get(cid)
                if lst is not None:
                    lst.append((struct.unpack_from("<Q", buf, o + 15)[0], bytes(buf[o + 31:o + 9 + n])))
                info = channels.get(cid)
                if info is not None:
                    info.count += 1
            elif op == _OP_CHUNK:
                body = buf[o + 9:o + 9 + n]
                size = struct.unpack_from("<Q", body, 16)[0]
                crc = struct.unpack_from("<I", body, 24)[0]
                comp, p = _str(body, 28)
                clen = struct.unpack_from("<Q", body, p)[0]
                raw = _decompress(comp, bytes(body[p + 8:p + 8 + clen]), size)
                if crc and zlib.crc32(raw) != crc:
                    raise ValueError(f"chunk at byte {o} fails its CRC")
                records(memoryview(raw), False)
            elif op == _OP_SCHEMA:
                body = buf[o + 9:o + 9 + n]
                sid = struct.unpack_from("<H", body, 0)[0]
                schemas[sid] = _str(body, 2)[0]
            elif op == _OP_CHANNEL:
                channel(buf[o + 9:o + 9 + n])
            elif op == _OP_HEADER and top:
                out.profile = _str(buf[o + 9:o + 9 + n], 0)[0]
            elif op == _OP_DATA_END and top:
                data_end[0] = True  # the summary that follows repeats schemas and channels
            elif op == _OP_FOOTER and top:
                return
            o += 9 + n
        if top and not data_end[0]:
            raise EOFError("the file ends without its summary (no DataEnd/Footer record)")

    data_end = [False]
    try:
        records(view, True)
    except EOFError as exc:
        if not data_end[0]:  # a cut summary loses no message
            out.truncated, out.truncation = True, str(exc)
    except (struct.error, ValueError, UnicodeDecodeError) as exc:
        if not data_end[0]:
            out.truncated, out.truncation = True, f"damaged record: {exc}"
    except Exception as exc:  # noqa: BLE001 -- e.g. zstd errors on a cut chunk
        out.truncated, out.truncation = True, f"damaged chunk: {type(exc).__name__}: {exc}"
    if out.profile not in ("ros2", ""):
        raise BagError(f"bag {str(mcap)!r} has MCAP profile {out.profile!r}: only 'ros2' bags can be read")
    if not out.topics and out.truncated:
        raise BagError(f"bag {str(mcap)!r} is truncated before any channel: {out.truncation}")
