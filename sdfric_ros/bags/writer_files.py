"""The MCAP files of one bag on the writer thread: the open one, the closed ones, rosbag2's split rule.

:class:`sdfric_ros.bags.writer.BagWriter` owns one :class:`_Files` on its writer thread and hands it the
topics and messages its callers queued; :data:`Opener` is importable from :mod:`sdfric_ros.bags.writer` too.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, Callable

from sdfric_ros.bags.metadata import FileRecord, QosProfile, qos_yaml
from sdfric_ros.bags.records import McapFile

if TYPE_CHECKING:
    from sdfric_ros.bags.writer import _Message

__all__ = ["Opener"]


@dataclass
class _Channel:
    """One topic of the bag: its channel and schema ids, offered QoS, type hash, messages on disk."""

    id: int
    topic: str
    msgtype: str
    schema_id: int
    qos: tuple[QosProfile, ...]
    type_hash: str
    count: int = 0  # messages in flushed chunks


#: How a bag file is opened: a new binary file at ``path`` (never an existing one).
Opener = Callable[[Path], BinaryIO]


def _exclusive_open(path: Path) -> BinaryIO:
    return open(path, "xb")


class _Files:
    """The MCAP files of one bag (on the writer thread): the open one, the closed ones, splitting.

    Every file is a complete MCAP (header, schemas, channels, chunks, summary); a split closes the
    open file and starts ``<bag>_<k+1>.mcap`` with the schemas and channels written again, as
    rosbag2 does.
    """

    def __init__(self, bag: Path, compression: str, chunk_size: int, max_size: int, max_duration_ns: int,
                 first: BinaryIO, metadata_yaml: Callable[[], str], opener: "Opener") -> None:
        self.bag, self.compression, self.chunk_size, self.opener = bag, compression, chunk_size, opener
        self.max_size, self.max_duration_ns = max_size, max_duration_ns
        self.metadata_yaml = metadata_yaml  # the YAML of each file's rosbag2 metadata record, at its close
        self.closed: list[FileRecord] = []
        self.closed_counts: dict[int, int] = {}  # channel id -> messages in the closed files
        self.channels: dict[int, _Channel] = {}  # what every new file needs again
        self.definitions: dict[int, str] = {}  # schema id -> text
        self._open(first, 0)

    def _open(self, fh: BinaryIO, k: int) -> None:
        self.fh, self.name = fh, f"{self.bag.name}_{k}.mcap"
        self.file = McapFile(fh, self.compression, self.chunk_size, _library())
        self.first_time: int | None = None  # of the open file
        written: set[int] = set()
        for ch in self.channels.values():
            if ch.schema_id not in written:
                self.file.add_schema(ch.schema_id, ch.msgtype, self.definitions[ch.schema_id])
                written.add(ch.schema_id)
            self.file.add_channel(ch.id, ch.schema_id, ch.topic, qos_yaml(ch.qos), ch.type_hash)

    def add_topic(self, ch: _Channel, definition: str | None) -> None:
        if definition is not None:
            self.definitions[ch.schema_id] = definition
            self.file.add_schema(ch.schema_id, ch.msgtype, definition)
        self.channels[ch.id] = ch
        self.file.add_channel(ch.id, ch.schema_id, ch.topic, qos_yaml(ch.qos), ch.type_hash)

    def add_message(self, m: "_Message") -> bool:
        """Write one message (after a split if rosbag2's rule says so); True if the bag was split."""
        split = self.first_time is not None and self._should_split(m.log_time)
        if split:
            self.split()
        if self.first_time is None:
            self.first_time = m.log_time
        self.file.add_message(m.channel_id, m.log_time, m.publish_time, m.data)
        return split

    def _should_split(self, log_time: int) -> bool:
        """rosbag2's rule, whichever comes first: the file reached max_bag_size, or spans max_bag_duration."""
        if self.max_size and self.file.pos + self.file.pending_bytes >= self.max_size:
            return True
        return bool(self.max_duration_ns) and log_time - self.first_time > self.max_duration_ns

    def split(self) -> None:
        self.close()
        self._open(self.opener(self.bag / f"{self.bag.name}_{len(self.closed)}.mcap"), len(self.closed))

    def close(self) -> None:
        """Close the open file with its summary; it joins :attr:`closed`."""
        self.file.finish_chunk()
        self.closed.append(self.current())
        for cid, k in self.file.counts.items():
            self.closed_counts[cid] = self.closed_counts.get(cid, 0) + k
        self.file.close(self.metadata_yaml())
        self.fh.close()

    def current(self) -> FileRecord:
        f = self.file
        return FileRecord(self.name, f.t_start or 0, f.t_end, f.n_messages)

    def records(self, closed: bool) -> list[FileRecord]:
        """Every file: the closed ones, and the open one unless the bag is closed."""
        return list(self.closed) if closed else [*self.closed, self.current()]

    def counts(self, closed: bool) -> dict[int, int]:
        """Messages per channel on disk in every file of the bag."""
        total = dict(self.closed_counts)
        if not closed:
            for cid, k in self.file.counts.items():
                total[cid] = total.get(cid, 0) + k
        return total


def _library() -> str:
    try:
        from importlib.metadata import version
        return f"sdfric_ros {version('sdfric_ros')}"
    except Exception:  # noqa: BLE001 -- not installed as a distribution
        return "sdfric_ros"
