"""MCAP records: the subset this package writes and reads (spec: https://mcap.dev/spec).

:class:`McapFile` writes one chunked MCAP file (header, schemas, channels,
chunks with message indexes, and at :meth:`McapFile.close` the summary:
statistics, chunk indexes, the ``rosbag2`` metadata record and the summary
offsets).  It is single-threaded: :class:`sdfric_ros.bags.writer.BagWriter`
owns it on its writer thread.  The reading side (:mod:`sdfric_ros.bags.reader`)
uses the opcodes, :func:`read_string` and :func:`decompress` from here.

Examples
--------
>>> import io
>>> f = McapFile(io.BytesIO(), "none", 1 << 20, "doctest")
>>> f.add_schema(1, "std_msgs/msg/Empty", "")
>>> f.add_channel(1, 1, "/e", "[]", "")
>>> f.add_message(1, 5, 5, b"\\x00\\x01\\x00\\x00\\x00")
>>> f.close("{}")
>>> f.n_messages, f.fh.getvalue()[:8] == MAGIC, f.fh.getvalue()[-8:] == MAGIC
(1, True, True)
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from typing import BinaryIO

from sdfric_ros.core.errors import BagError

__all__ = ["MAGIC", "OP_HEADER", "OP_FOOTER", "OP_SCHEMA", "OP_CHANNEL", "OP_MESSAGE", "OP_CHUNK",
           "OP_MESSAGE_INDEX", "OP_CHUNK_INDEX", "OP_STATISTICS", "OP_METADATA", "OP_METADATA_INDEX",
           "OP_SUMMARY_OFFSET", "OP_DATA_END", "RECORD_HEADER", "MESSAGE_HEADER", "COMPRESSIONS", "McapFile",
           "read_string", "decompress"]

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
OP_CHUNK, OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS = 0x06, 0x07, 0x08, 0x0B
OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0C, 0x0D, 0x0E, 0x0F
#: opcode (u8), record length (u64)
RECORD_HEADER = struct.Struct("<BQ")
#: opcode, length, channel id, sequence, log_time, publish_time
MESSAGE_HEADER = struct.Struct("<BQHIQQ")
#: Chunk compressions written: zstd (rosbag2's MCAP default) or none.
COMPRESSIONS = ("zstd", "none")


def _s(text: str | bytes) -> bytes:
    b = text.encode() if isinstance(text, str) else text
    return struct.pack("<I", len(b)) + b


def _record(op: int, body: bytes) -> bytes:
    return RECORD_HEADER.pack(op, len(body)) + body


def _string_map(d: dict[str, str]) -> bytes:
    body = b"".join(_s(k) + _s(v) for k, v in d.items())
    return struct.pack("<I", len(body)) + body


def read_string(buf: bytes | memoryview, o: int) -> tuple[str, int]:
    """The MCAP string (u32 length + UTF-8) at offset ``o`` of ``buf`` and the offset after it; struct.error if cut.

    Parameters
    ----------
    buf : bytes or memoryview
        A record's body.
    o : int
        The offset of the string's length prefix.

    Returns
    -------
    text : str
    end : int
        The offset after the string.

    Raises
    ------
    struct.error
        The string runs beyond ``buf``.
    """
    n = struct.unpack_from("<I", buf, o)[0]
    if o + 4 + n > len(buf):
        raise struct.error("string beyond record")
    return bytes(buf[o + 4:o + 4 + n]).decode(), o + 4 + n


def decompress(name: str, data: bytes, size: int) -> bytes:
    """A chunk's records.

    Parameters
    ----------
    name : str
        The chunk's compression: ``''`` (none), ``zstd`` or ``lz4``.
    data : bytes
        The compressed records.
    size : int
        Their uncompressed size.

    Returns
    -------
    bytes

    Raises
    ------
    ValueError
        Another compression.
    """
    if name == "":
        return data
    if name == "zstd":
        return _zstandard().ZstdDecompressor().decompress(data, max_output_size=size)
    if name == "lz4":
        try:
            import lz4.frame
        except ImportError:
            raise BagError("this bag's chunks are lz4-compressed: install the Python package lz4 to read it") \
                from None
        return lz4.frame.decompress(data)
    raise ValueError(f"unsupported chunk compression {name!r}")


def _zstandard():
    """The zstandard module (zstd chunks: rosbag2's MCAP default); a one-line BagError where it is missing."""
    try:
        import zstandard
    except ImportError:
        raise BagError("zstd chunk compression needs the Python package zstandard (sudo apt install "
                       "python3-zstandard, or pip install zstandard); or record with compression none") from None
    return zstandard


@dataclass
class _Chunk:
    buf: bytearray = field(default_factory=bytearray)
    start: int = 0
    end: int = 0
    n: int = 0
    index: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)


class McapFile:
    """A chunked MCAP file being written.

    Parameters
    ----------
    fh : binary file
        Where the bytes go (the caller opens and closes it).
    compression : {"zstd", "none"}
        Chunk compression.
    chunk_size : int
        A chunk is written once its uncompressed records reach this many bytes.
    library : str
        The header's library field.
    """

    def __init__(self, fh: BinaryIO, compression: str, chunk_size: int, library: str) -> None:
        self.fh = fh
        self.compression = compression
        self.chunk_size = chunk_size
        if compression == "zstd":
            self._compress = _zstandard().ZstdCompressor(level=1).compress  # rosbag2's mcap default: fastest
        self.schemas: list[bytes] = []
        self.channels: list[bytes] = []
        self.chunk_indexes: list[bytes] = []
        self.chunk = _Chunk()
        self.pos = 0
        self.n_messages = 0  # in written chunks
        self.t_start: int | None = None
        self.t_end = 0
        self.counts: dict[int, int] = {}  # channel id -> messages in written chunks
        self._w(MAGIC + _record(OP_HEADER, _s("ros2") + _s(library)))

    def _w(self, data: bytes | bytearray) -> None:
        self.fh.write(data)
        self.pos += len(data)

    @property
    def pending_bytes(self) -> int:
        """Uncompressed bytes of the open chunk."""
        return len(self.chunk.buf)

    def add_schema(self, sid: int, name: str, text: str) -> None:
        """Write a Schema record (encoding ``ros2msg``) into the open chunk; it goes into the summary too.

        Parameters
        ----------
        sid : int
            The schema id (> 0).
        name, text : str
            The message type (``pkg/msg/Type``) and its full definition.
        """
        rec = _record(OP_SCHEMA, struct.pack("<H", sid) + _s(name) + _s("ros2msg") + _s(text.encode()))
        self.schemas.append(rec)
        self.chunk.buf += rec

    def add_channel(self, cid: int, sid: int, topic: str, qos_yaml: str, type_hash: str) -> None:
        """Write a Channel record (encoding ``cdr``) into the open chunk; it goes into the summary too.

        Parameters
        ----------
        cid, sid : int
            The channel id and its schema's id.
        topic : str
        qos_yaml : str
            The ``offered_qos_profiles`` metadata (:func:`sdfric_ros.bags.metadata.qos_yaml`).
        type_hash : str
            The ``topic_type_hash`` metadata; '' leaves it out.
        """
        meta = {"offered_qos_profiles": qos_yaml}
        if type_hash:
            meta["topic_type_hash"] = type_hash  # as rosbag2_storage_mcap writes it (Iron and later)
        rec = _record(OP_CHANNEL, struct.pack("<HH", cid, sid) + _s(topic) + _s("cdr") + _string_map(meta))
        self.channels.append(rec)
        self.chunk.buf += rec
        self.counts.setdefault(cid, 0)

    def add_message(self, cid: int, log_time: int, publish_time: int, data: bytes) -> None:
        """Append a Message record (sequence 0) to the open chunk, written once it reaches ``chunk_size``.

        Parameters
        ----------
        cid : int
            The channel id.
        log_time, publish_time : int
            [ns].
        data : bytes
            The serialized message.
        """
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
        c.buf += MESSAGE_HEADER.pack(OP_MESSAGE, 22 + len(data), cid, 0, log_time, publish_time)
        c.buf += data
        c.n += 1
        c.counts[cid] = c.counts.get(cid, 0) + 1
        if len(c.buf) >= self.chunk_size:
            self.finish_chunk()

    def finish_chunk(self) -> dict[int, int]:
        """Write the open chunk and its message indexes; returns the per-channel counts it held.

        Returns
        -------
        dict of int to int
            Channel id -> messages in the chunk written; empty (and nothing written) if it held none.
        """
        c = self.chunk
        if c.n == 0:
            return {}
        raw = bytes(c.buf)
        data = self._compress(raw) if self.compression == "zstd" else raw
        name = "zstd" if self.compression == "zstd" else ""
        chunk_start = self.pos
        body = struct.pack("<QQQI", c.start, c.end, len(raw), zlib.crc32(raw)) + _s(name) \
            + struct.pack("<Q", len(data))
        self._w(RECORD_HEADER.pack(OP_CHUNK, len(body) + len(data)) + body)
        self._w(data)
        chunk_len = self.pos - chunk_start
        offsets = []
        index_start = self.pos
        for cid, entries in sorted(c.index.items()):
            offsets.append(struct.pack("<HQ", cid, self.pos))
            payload = b"".join(struct.pack("<QQ", t, o) for t, o in entries)
            self._w(_record(OP_MESSAGE_INDEX, struct.pack("<HI", cid, len(payload)) + payload))
        off = b"".join(offsets)
        self.chunk_indexes.append(_record(OP_CHUNK_INDEX, struct.pack("<QQQQ", c.start, c.end, chunk_start,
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
        """Finish the open chunk, write the ``rosbag2`` metadata record, DataEnd and the summary; flush.

        Parameters
        ----------
        metadata_yaml : str
            The ``serialized_metadata`` of the ``rosbag2`` metadata record (``metadata.yaml`` text).
        """
        self.finish_chunk()
        meta_start = self.pos
        self._w(_record(OP_METADATA, _s("rosbag2") + _string_map({"serialized_metadata": metadata_yaml})))
        meta_len = self.pos - meta_start
        self._w(_record(OP_DATA_END, struct.pack("<I", 0)))
        summary_start = self.pos
        groups = self._write_summary_groups(meta_start, meta_len)
        offsets_start = self.pos
        for op, start, length in groups:
            self._w(_record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, start, length)))
        self._w(_record(OP_FOOTER, struct.pack("<QQI", summary_start, offsets_start, 0)) + MAGIC)
        self.fh.flush()

    def _write_summary_groups(self, meta_start: int, meta_len: int) -> list[tuple[int, int, int]]:
        """Schemas, channels, statistics, chunk indexes, metadata index; returns (opcode, start, length)."""
        groups: list[tuple[int, int, int]] = []

        def group(op: int, records: list[bytes]) -> None:
            start = self.pos
            for r in records:
                self._w(r)
            if records:
                groups.append((op, start, self.pos - start))

        group(OP_SCHEMA, self.schemas)
        group(OP_CHANNEL, self.channels)
        stats = struct.pack("<QHIIII", self.n_messages, len(self.schemas), len(self.channels), 0, 1,
                            len(self.chunk_indexes))
        counts = b"".join(struct.pack("<HQ", cid, k) for cid, k in sorted(self.counts.items()))
        stats += struct.pack("<QQ", self.t_start or 0, self.t_end) + struct.pack("<I", len(counts)) + counts
        group(OP_STATISTICS, [_record(OP_STATISTICS, stats)])
        group(OP_CHUNK_INDEX, self.chunk_indexes)
        group(OP_METADATA_INDEX, [_record(OP_METADATA_INDEX, struct.pack("<QQ", meta_start, meta_len)
                                          + _s("rosbag2"))])
        return groups
