"""Read rosbag2 MCAP bags (ours or anyone's) without ROS, tolerating a truncated tail.

:func:`read_bag` takes a bag directory (its ``metadata.yaml`` lists the files
in order; without one, every ``*.mcap`` in numeric order) or a bare ``.mcap``
and returns the messages of the selected topics in file order.  A file cut
short -- a SIGKILLed recorder -- keeps every record up to its last complete
chunk and sets :attr:`BagContents.truncated`; reading stops at the first cut.

Examples
--------
>>> import tempfile
>>> from sdfric_ros.bags.trajectory_bag import write_trajectory_bag
>>> with tempfile.TemporaryDirectory() as d:
...     bag = read_bag(write_trajectory_bag(d, [0.0, 0.002], [0.4, 0.39], [0.0, -5.0]))
>>> bag.topics["/joint_states"].count, bag.truncated
(2, False)
"""

from __future__ import annotations

import os
import re
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

from sdfric_ros.bags.metadata import BagInfo, read_metadata
from sdfric_ros.bags.records import (MAGIC, OP_CHANNEL, OP_CHUNK, OP_DATA_END, OP_FOOTER, OP_HEADER, OP_MESSAGE,
                                     OP_SCHEMA, RECORD_HEADER, decompress, read_string)
from sdfric_ros.core.errors import BagError

__all__ = ["TopicInfo", "BagContents", "find_mcaps", "read_bag"]


@dataclass
class TopicInfo:
    """A topic of the bag: its type, message encoding and the messages counted in the readable part."""

    topic: str
    msgtype: str
    encoding: str
    count: int = 0


@dataclass
class BagContents:
    """What :func:`read_bag` found: the messages of the selected topics and how the files ended."""

    path: Path
    profile: str
    topics: dict[str, TopicInfo]
    messages: dict[str, list[tuple[int, bytes]]]  #: topic -> [(log_time ns, CDR bytes)] of selected topics
    truncated: bool = False
    truncation: str = ""  #: why the reading stopped early
    metadata: BagInfo | None = None  #: metadata.yaml's rosbag2_bagfile_information, if present
    files: list[Path] = field(default_factory=list)  #: the MCAP files read, in order


def _natural_key(path: Path) -> list:
    return [int(c) if c.isdigit() else c for c in re.split(r"(\d+)", path.name)]


def find_mcaps(path: str | os.PathLike) -> tuple[list[Path], BagInfo | None]:
    """The MCAP files of a bag and its metadata (None if there is none).

    Parameters
    ----------
    path : path-like
        A bag directory or a bare ``.mcap`` file.

    Returns
    -------
    (list of Path, BagInfo or None)
        ``metadata.yaml``'s ``relative_file_paths`` that exist, in its order; without them every
        ``*.mcap`` of the directory in numeric order.

    Raises
    ------
    BagError
        Missing path, a directory without ``.mcap``, a non-MCAP or file-compressed bag.
    """
    p = Path(path)
    if not p.exists():
        raise BagError(f"bag {str(p)!r} does not exist")
    if p.is_file():
        return [p], None
    meta = read_metadata(p)
    if meta is not None:
        listed = [p / str(rel) for rel in meta.get("relative_file_paths") or []]
        files = [f for f in listed if f.is_file() and f.suffix == ".mcap"]
        if files:
            return files, meta
    files = sorted(p.glob("*.mcap"), key=_natural_key)
    if not files:
        raise BagError(f"bag directory {str(p)!r} holds no .mcap file")
    return files, meta


def read_bag(path: str | os.PathLike, topics: Iterable[str] | None = None,
             types: Iterable[str] | None = None) -> BagContents:
    """Read a rosbag2 MCAP bag in file order, tolerating a truncated tail.

    Parameters
    ----------
    path : path-like
        A bag directory or a ``.mcap`` file.
    topics, types : iterable of str, optional
        Keep the messages of these topics and of every topic of these types (both None: all).

    Returns
    -------
    BagContents

    Raises
    ------
    BagError
        One line for a missing, empty or non-MCAP file, a wrong profile, or a file cut
        before any channel.
    """
    files, meta = find_mcaps(path)
    out = BagContents(files[0], "", {}, {}, metadata=meta)
    selector = _Selector(topics, types)
    for mcap in files:
        out.files.append(mcap)
        _FileReader(mcap, out, selector).read()
        if out.truncated:  # the readable part ends at the first cut
            break
    return out


class _Selector:
    """Which topics' messages are kept."""

    def __init__(self, topics: Iterable[str] | None, types: Iterable[str] | None) -> None:
        self.topics = set(topics) if topics is not None else None
        self.types = set(types) if types is not None else None

    def __call__(self, topic: str, msgtype: str) -> bool:
        if self.topics is None and self.types is None:
            return True
        return (self.topics is not None and topic in self.topics) or \
            (self.types is not None and msgtype in self.types)


class _FileReader:
    """One MCAP file's records into a :class:`BagContents` (topics continue across the files of a bag)."""

    def __init__(self, mcap: Path, out: BagContents, selected: _Selector) -> None:
        self.mcap, self.out, self.selected = mcap, out, selected
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, TopicInfo] = {}
        self.keep: dict[int, list[tuple[int, bytes]]] = {}
        self.data_end = False  # past DataEnd, the summary only repeats schemas and channels

    def read(self) -> None:
        data = self._load()
        try:
            self._records(memoryview(data), top=True)
        except BagError:
            raise  # not a damaged file: a reason to give the user (a missing decompressor)
        except EOFError as exc:
            self._cut(str(exc))
        except (struct.error, ValueError, UnicodeDecodeError) as exc:
            self._cut(f"damaged record: {exc}")
        except Exception as exc:  # noqa: BLE001 -- e.g. zstd errors on a cut chunk
            self._cut(f"damaged chunk: {type(exc).__name__}: {exc}")
        out = self.out
        if out.profile not in ("ros2", ""):
            raise BagError(f"bag {str(self.mcap)!r} has MCAP profile {out.profile!r}: only 'ros2' bags can be read")
        if not out.topics and out.truncated:
            raise BagError(f"bag {str(self.mcap)!r} is truncated before any channel: {out.truncation}")

    def _load(self) -> bytes:
        try:
            data = self.mcap.read_bytes()
        except OSError as exc:
            raise BagError(f"bag {str(self.mcap)!r} cannot be read: {exc.strerror}") from None
        if not data:
            raise BagError(f"bag {str(self.mcap)!r} is empty")
        if not data.startswith(MAGIC):
            raise BagError(f"bag {str(self.mcap)!r} is not an MCAP file (bad magic bytes)")
        return data

    def _cut(self, reason: str) -> None:
        if not self.data_end:  # a cut summary loses no message
            self.out.truncated, self.out.truncation = True, reason

    def _records(self, buf: memoryview, top: bool) -> None:
        o = len(MAGIC) if top else 0
        end = len(buf)
        unpack = RECORD_HEADER.unpack_from
        while o < end:
            if o + 9 > end:
                raise EOFError(f"record header cut at byte {o}")
            op, n = unpack(buf, o)
            if o + 9 + n > end:
                raise EOFError(f"record (opcode 0x{op:02x}) at byte {o} cut short")
            if op == OP_MESSAGE:
                self._message(buf, o, n)
            elif op == OP_CHUNK:
                self._chunk(buf[o + 9:o + 9 + n], o)
            elif op == OP_SCHEMA:
                body = buf[o + 9:o + 9 + n]
                self.schemas[struct.unpack_from("<H", body, 0)[0]] = read_string(body, 2)[0]
            elif op == OP_CHANNEL:
                self._channel(buf[o + 9:o + 9 + n])
            elif op == OP_HEADER and top:
                self.out.profile = read_string(buf[o + 9:o + 9 + n], 0)[0]
            elif op == OP_DATA_END and top:
                self.data_end = True
            elif op == OP_FOOTER and top:
                return
            o += 9 + n
        if top and not self.data_end:
            raise EOFError("the file ends without its summary (no DataEnd/Footer record)")

    def _message(self, buf: memoryview, o: int, n: int) -> None:
        cid = buf[o + 9] | (buf[o + 10] << 8)
        kept = self.keep.get(cid)
        if kept is not None:
            kept.append((struct.unpack_from("<Q", buf, o + 15)[0], bytes(buf[o + 31:o + 9 + n])))
        info = self.channels.get(cid)
        if info is not None:
            info.count += 1

    def _chunk(self, body: memoryview, at: int) -> None:
        size = struct.unpack_from("<Q", body, 16)[0]
        crc = struct.unpack_from("<I", body, 24)[0]
        compression, p = read_string(body, 28)
        length = struct.unpack_from("<Q", body, p)[0]
        raw = decompress(compression, bytes(body[p + 8:p + 8 + length]), size)
        if crc and zlib.crc32(raw) != crc:
            raise ValueError(f"chunk at byte {at} fails its CRC")
        self._records(memoryview(raw), top=False)

    def _channel(self, body: memoryview) -> None:
        cid, sid = struct.unpack_from("<HH", body, 0)
        topic, o = read_string(body, 4)
        encoding, o = read_string(body, o)
        if cid in self.channels:
            return
        info = self.out.topics.get(topic)  # the same topic in an earlier file of the bag continues
        if info is None:
            info = self.out.topics[topic] = TopicInfo(topic, self.schemas.get(sid, ""), encoding)
        self.channels[cid] = info
        if self.selected(topic, info.msgtype):
            self.keep[cid] = self.out.messages.setdefault(topic, [])
