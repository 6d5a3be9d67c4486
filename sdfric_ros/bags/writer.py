"""Write rosbag2 MCAP bags on a thread of their own: what ``ros2 bag record -s mcap`` writes in Jazzy.

Format (docs/design.md, "Bag contract"): a new directory
``<bag_dir>/rosbag2_YYYY_MM_DD-HH_MM_SS[_N]`` (never an existing one) holding
``<name>_0.mcap`` and ``metadata.yaml`` (version 9, per-topic counts,
``offered_qos_profiles`` and ``type_description_hash``); MCAP profile
``ros2``, one ``ros2msg`` schema per type with the full concatenated
definition (:mod:`sdfric_ros.bags.interfaces`), ``cdr`` channels with
``offered_qos_profiles`` and ``topic_type_hash`` metadata, zstd or plain
chunks with message indexes, statistics and the ``rosbag2`` metadata record.

Durability: the writer thread finishes the open chunk at least every
``flush_period`` seconds (and whenever it reaches ``chunk_size``) and flushes
it to the OS with a ``metadata.yaml`` describing exactly the flushed part.  A
SIGKILL therefore loses at most the last ``flush_period`` of messages; the MCAP
reads up to its last complete chunk.  :meth:`BagWriter.close` writes the
summary and the final metadata.  I/O errors (disk full) never propagate into
:meth:`BagWriter.write`: they are stored in :attr:`BagWriter.error` and passed
to ``on_error``.

Examples
--------
>>> import tempfile
>>> from sdfric_ros.bags.cdr import JointStateSample, encode_joint_state
>>> from sdfric_ros.bags.interfaces import JOINT_STATE
>>> from sdfric_ros.bags.reader import read_bag
>>> with tempfile.TemporaryDirectory() as d:
...     with BagWriter(d, compression="none") as w:
...         w.add_topic("/joint_states", JOINT_STATE)
...         for k in range(3):
...             cdr = encode_joint_state(JointStateSample(k * 0.002, ("disk_joint",), (0.4,), (0.0,), (0.0,)))
...             _ = w.write("/joint_states", cdr, k * 2_000_000)
...     bag = read_bag(w.path)
...     [t.count for t in bag.topics.values()], bag.truncated
([3], False)
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import queue
import threading
import time
from enum import Enum
from pathlib import Path
from typing import Callable, NamedTuple, Sequence

import yaml

from sdfric_ros.bags.interfaces import message_definition, type_description_hash
from sdfric_ros.bags.metadata import RELIABLE, BagInfo, FileRecord, QosProfile, TopicRecord, bag_info, write_metadata
from sdfric_ros.bags.records import COMPRESSIONS
from sdfric_ros.bags.writer_files import Opener, _Channel, _exclusive_open, _Files
from sdfric_ros.core.errors import BagError, BagWriteError

__all__ = ["BagWriter", "new_bag_dir", "MIN_SPLIT_SIZE", "DEFAULT_CACHE_SIZE",
           "MESSAGES_LOST", "Opener"]


def new_bag_dir(parent: Path, name: str | None) -> Path:
    """Create a bag directory under ``parent`` that did not exist before.

    Parameters
    ----------
    parent : Path
    name : str, optional
        The name; default ``rosbag2_YYYY_MM_DD-HH_MM_SS``.  ``_1``, ``_2``... are appended on clashes.

    Returns
    -------
    Path

    Raises
    ------
    BagError
        No free name.
    """
    base = name or _dt.datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
    for k in range(10000):
        candidate = parent / (base if k == 0 else f"{base}_{k}")
        try:
            candidate.mkdir()
            return candidate
        except FileExistsError:
            continue
    raise BagError(f"bag_dir {str(parent)!r}: no free bag name {base}_N")


# --- what the caller's thread hands to the writer thread ------------------------------------------

class _NewTopic(NamedTuple):
    channel: _Channel
    definition: str | None  # the schema text, if this topic's type is new to the bag


class _Message(NamedTuple):  # a tuple: cheap to make on the caller's hot path
    channel_id: int
    log_time: int
    publish_time: int
    data: bytes


class _Control(Enum):
    FLUSH = "flush"
    STOP = "stop"


_Item = _NewTopic | _Message | _Control


#: rosbag2's smallest split size [bytes] (``--max-bag-size``).
MIN_SPLIT_SIZE = 86016
#: rosbag2's default cache [bytes] (``--max-cache-size``).
DEFAULT_CACHE_SIZE = 100 * 1024 * 1024


class BagWriter:
    """Record serialized (CDR) messages into a new rosbag2 MCAP bag under ``bag_dir``.

    Parameters
    ----------
    bag_dir : path-like
        The parent folder; created if missing.  Each writer makes a new, timestamped bag
        directory in it and never reuses an existing one.
    name : str, optional
        The bag directory's name instead of the timestamp (still never overwritten).
    compression : {"zstd", "none"}
        Chunk compression.
    chunk_size : int
        Uncompressed bytes per chunk before it is written.
    flush_period : float
        The open chunk is written and flushed at least this often [s]; after a SIGKILL at most
        this much data is lost.
    max_bag_size : int
        Split into a new file once the open one reached this many bytes (0: never; else at least
        :data:`MIN_SPLIT_SIZE`, rosbag2's rule).
    max_bag_duration : float
        Split once the open file spans more than this much receive time [s] (0: never).
    max_cache_size : int
        At most this many message bytes wait for the writer thread; beyond, a message is dropped
        and counted in :attr:`messages_lost` (a slow disk never grows memory without bound).
    on_error : callable, optional
        Called once, from the writer thread, with the :class:`BagWriteError` when writing fails
        (disk full...); later writes are dropped and counted in :attr:`dropped`.
    opener : callable, optional
        ``opener(path) -> binary file`` for each new MCAP file (default: ``open(path, "xb")``); e.g.
        a rate-limited file standing in for a slow disk (``sdfric bench disk``).

    Raises
    ------
    BagError
        ``bag_dir`` cannot be created or written, or a setting is out of range.

    Notes
    -----
    :meth:`write` only enqueues, so a slow disk never blocks the caller.
    """

    def __init__(self, bag_dir: str | os.PathLike, *, name: str | None = None, compression: str = "zstd",
                 chunk_size: int = 1024 * 1024, flush_period: float = 1.0, max_bag_size: int = 0,
                 max_bag_duration: float = 0.0, max_cache_size: int = DEFAULT_CACHE_SIZE,
                 on_error: Callable[[BagWriteError], None] | None = None, opener: "Opener | None" = None) -> None:
        opener = opener or _exclusive_open
        _check_settings(compression, chunk_size, flush_period, max_bag_size, max_bag_duration, max_cache_size)
        parent = Path(bag_dir)
        if parent.exists() and not parent.is_dir():
            raise BagError(f"bag_dir {str(parent)!r} cannot be written: it is a file, not a directory")
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self.path: Path = new_bag_dir(parent, name)
            fh = opener(self.path / f"{self.path.name}_0.mcap")
        except OSError as exc:
            raise BagError(f"bag_dir {str(parent)!r} cannot be written: {exc.strerror or exc}") from None
        self.compression = compression
        self.chunk_size = chunk_size
        self.flush_period = float(flush_period)
        self.max_cache_size = int(max_cache_size)
        self.on_error = on_error
        self.error: BagWriteError | None = None
        self.dropped = 0  #: writes refused after a failure or close (or left over by a racing close)
        self.messages_lost: dict[str, int] = {}  #: per topic: dropped because the cache was full
        self._cached = 0  # message bytes queued, not yet taken by the writer thread
        self._channels: dict[str, _Channel] = {}
        self._schemas: dict[str, int] = {}
        self._lock = threading.Lock()
        self._queue: queue.SimpleQueue[_Item] = queue.SimpleQueue()
        self._closed = False
        self._files = _Files(self.path, compression, chunk_size, int(max_bag_size),
                             int(round(float(max_bag_duration) * 1e9)), fh, self._record_metadata, opener)
        self._thread = threading.Thread(target=self._run, name=f"bag-writer:{self.path.name}", daemon=True)
        self._thread.start()

    @property
    def mcap_path(self) -> Path:
        """The first MCAP file of the bag (``<bag>_0.mcap``)."""
        return self.path / f"{self.path.name}_0.mcap"

    @property
    def mcap_paths(self) -> list[Path]:
        """Every MCAP file of the bag so far, in order."""
        return [self.path / r.path for r in self._files.records(closed=False)]

    # -- public API -----------------------------------------------------------------------------------
    def add_topic(self, topic: str, msgtype: str, qos: Sequence[QosProfile] = (RELIABLE,), *,
                  definition: str | None = None) -> None:
        """Register a topic (once); its type's definition comes from the installed .msg files.

        Adding a topic again with the same type does nothing (the first ``qos`` stays).

        Parameters
        ----------
        topic : str
        msgtype : str
            ``pkg/msg/Type``.
        qos : sequence of QosProfile
            The offered QoS profiles (the channel's metadata and metadata.yaml).
        definition : str, optional
            The ``ros2msg`` schema text instead of :func:`~sdfric_ros.bags.interfaces.message_definition`'s.

        Raises
        ------
        BagError
            ``topic`` is already recorded as another type, or the type is not installed (no ``definition``).
        """
        with self._lock:
            if topic in self._channels:
                if self._channels[topic].msgtype != msgtype:
                    raise BagError(f"topic {topic!r} is already recorded as {self._channels[topic].msgtype}")
                return
            sid = self._schemas.get(msgtype)
            text = None
            if sid is None:  # a new type: its schema once (a type already written needs no .msg lookup)
                text = definition if definition is not None else message_definition(msgtype)
                sid = self._schemas[msgtype] = len(self._schemas) + 1
            ch = _Channel(len(self._channels) + 1, topic, msgtype, sid, tuple(qos), type_description_hash(msgtype))
            self._channels[topic] = ch
            self._queue.put(_NewTopic(ch, text))

    def write(self, topic: str, data: bytes, log_time: int, publish_time: int | None = None) -> bool:
        """Enqueue one serialized message (times in ns).

        Returns False -- the message is not recorded -- if the writer has failed or closed (counted in
        :attr:`dropped`) or the cache is full (counted per topic in :attr:`messages_lost`).  A write racing a
        :meth:`close` in another thread may return True and still miss the bag; :meth:`close` counts it in
        :attr:`dropped`.

        Parameters
        ----------
        topic : str
            A topic added with :meth:`add_topic`.
        data : bytes
            The serialized (CDR) message.
        log_time : int
            The receive time [ns] (MCAP ``log_time``; the duration split uses it).
        publish_time : int, optional
            [ns]; default ``log_time``.

        Returns
        -------
        bool
            True if queued for the writer thread.

        Raises
        ------
        BagError
            ``topic`` was not added (checked only while the writer is open and has not failed).
        """
        if self.error is not None or self._closed:
            self.dropped += 1
            return False
        ch = self._channels.get(topic)
        if ch is None:
            raise BagError(f"topic {topic!r} was not added to the bag (add_topic first)")
        size = len(data)
        with self._lock:
            if self._closed:
                self.dropped += 1
                return False
            if self._cached + size > self.max_cache_size:
                self.messages_lost[topic] = self.messages_lost.get(topic, 0) + 1
                return False
            self._cached += size
        # queued outside the lock (inside, the writer thread's per-message accounting waits on it: -40 % msg/s);
        # a close() from another thread between the check and this put finds the message left over: counted
        self._queue.put(_Message(ch.id, log_time, log_time if publish_time is None else publish_time, data))
        return True

    def flush(self) -> None:
        """Ask the writer thread to write the open chunk now (returns immediately)."""
        self._queue.put(_Control.FLUSH)

    def close(self, timeout: float | None = None) -> None:
        """Write everything queued, the MCAP summary and the final metadata.yaml; idempotent.

        Parameters
        ----------
        timeout : float, optional
            Wait at most this long [s] for the writer thread (None: until it has finished); after a
            timeout the bag is still being finished.
        """
        with self._lock:
            first = not self._closed
            self._closed = True
        if first:
            self._queue.put(_Control.STOP)
        self._thread.join(timeout)
        if not self._thread.is_alive() and self.error is None:  # written by another thread while this one closed
            for item in self._queued_items():
                if isinstance(item, _Message):
                    self.dropped += 1
                    self._cached -= len(item.data)

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages per topic written to disk so far (flushed chunks)."""
        return {t: c.count for t, c in self._channels.items()}

    @property
    def cached_bytes(self) -> int:
        """Message bytes waiting for the writer thread."""
        return self._cached

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- writer thread ---------------------------------------------------------------------------------
    def _run(self) -> None:
        deadline = time.monotonic() + self.flush_period
        try:
            while True:
                try:
                    item = self._queue.get(timeout=max(0.0, deadline - time.monotonic()))
                except queue.Empty:
                    item = _Control.FLUSH
                if item is _Control.STOP:
                    break
                self._handle(item)
                if item is _Control.FLUSH or time.monotonic() >= deadline:
                    self._flush_to_disk()
                    deadline = time.monotonic() + self.flush_period
            self._drain()
            self._finish()
        except Exception as exc:  # noqa: BLE001 -- any failure is reported, never raised into the caller
            self._fail(exc)

    def _handle(self, item: _Item) -> None:
        if isinstance(item, _Message):
            split = self._files.add_message(item)
            with self._lock:
                self._cached -= len(item.data)
            if split:  # metadata.yaml lists the new file from now on
                write_metadata(self.path, self._metadata_info(closed=False))
        elif isinstance(item, _NewTopic):
            self._files.add_topic(item.channel, item.definition)

    def _queued_items(self):
        """Take what is in the queue now, without waiting."""
        while True:
            try:
                yield self._queue.get_nowait()
            except queue.Empty:
                return

    def _drain(self) -> None:
        """Write what was queued before close()."""
        for item in self._queued_items():
            if not isinstance(item, _Control):
                self._handle(item)

    def _finish(self) -> None:
        self._files.close()
        write_metadata(self.path, self._metadata_info(closed=True))

    def _record_metadata(self) -> str:
        """The ``rosbag2`` metadata record of a file being closed: the bag as far as it is known then."""
        f = self._files
        closed = [*f.closed]  # the file being closed is already among them
        counts = f.counts(closed=True)
        return yaml.safe_dump(self._info(closed, counts), sort_keys=False)

    def _sync_counts(self, closed: bool) -> dict[int, int]:
        counts = self._files.counts(closed)
        for ch in self._channels.values():
            ch.count = counts.get(ch.id, 0)
        return counts

    def _flush_to_disk(self) -> None:
        f = self._files.file
        before = f.n_messages
        f.finish_chunk()
        self._files.fh.flush()
        if f.n_messages != before or not (self.path / "metadata.yaml").exists():
            write_metadata(self.path, self._metadata_info(closed=False))

    def _fail(self, exc: BaseException) -> None:
        reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        err = exc if isinstance(exc, BagWriteError) else BagWriteError(
            f"bag {str(self.path)!r} cannot be written: {reason}")
        self.error = err
        try:
            self._files.fh.close()
        except OSError:
            pass
        if self.on_error is not None:
            try:
                self.on_error(err)
            except Exception:  # noqa: BLE001 -- the callback's own failure must not kill the thread silently
                pass

    def _metadata_info(self, closed: bool) -> BagInfo:
        """metadata.yaml: every file (the open one too unless ``closed``) and the counts on disk."""
        return self._info(self._files.records(closed), self._sync_counts(closed))

    def _info(self, files: list[FileRecord], counts: dict[int, int]) -> BagInfo:
        topics = [TopicRecord(ch.topic, ch.msgtype, ch.qos, ch.type_hash, counts.get(ch.id, 0))
                  for ch in self._channels.values()]
        info = bag_info(topics, files)
        lost = dict(self.messages_lost)
        if lost:
            info["custom_data"] = {MESSAGES_LOST: json.dumps(lost, sort_keys=True)}
        return info


#: ``custom_data`` key of metadata.yaml: the messages dropped because the cache was full, per topic (JSON).
MESSAGES_LOST = "sdfric_ros.messages_lost"


def _check_settings(compression: str, chunk_size: int, flush_period: float, max_bag_size: int,
                    max_bag_duration: float, max_cache_size: int) -> None:
    if compression not in COMPRESSIONS:
        raise BagError(f"compression = {compression!r} is not allowed: allowed {', '.join(COMPRESSIONS)}")
    if not (isinstance(chunk_size, int) and chunk_size > 0):
        raise BagError(f"chunk_size = {chunk_size!r} must be a positive integer [bytes]")
    if not (isinstance(flush_period, (int, float)) and math.isfinite(flush_period) and flush_period > 0):
        raise BagError(f"flush_period = {flush_period!r} must be a positive number of seconds")
    if not (isinstance(max_bag_size, int) and (max_bag_size == 0 or max_bag_size >= MIN_SPLIT_SIZE)):
        raise BagError(f"max_bag_size = {max_bag_size!r} is not allowed: allowed 0 (no splitting) or an integer "
                       f">= {MIN_SPLIT_SIZE} [bytes]")
    if not (isinstance(max_bag_duration, (int, float)) and math.isfinite(max_bag_duration)
            and max_bag_duration >= 0):
        raise BagError(f"max_bag_duration = {max_bag_duration!r} is not allowed: allowed 0 (no splitting) or a "
                       "positive number of seconds")
    if not (isinstance(max_cache_size, int) and max_cache_size >= 1):
        raise BagError(f"max_cache_size = {max_cache_size!r} must be a positive integer [bytes]")
