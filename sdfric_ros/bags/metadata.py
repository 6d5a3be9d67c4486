"""rosbag2 bag metadata: offered QoS profiles and ``metadata.yaml`` (``rosbag2_bagfile_information``, version 9).

The ``TypedDict`` s describe what :func:`bag_info` writes and what
:func:`read_metadata` returns; the field names are rosbag2's.

Examples
--------
>>> RELIABLE.as_dict()["reliability"], qos_yaml([RELIABLE]).splitlines()[0]
('reliable', '- history: keep_last')
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence, TypedDict

import yaml

from sdfric_ros.core.errors import BagError

__all__ = ["ROSBAG2_VERSION", "METADATA_FILE", "QosProfile", "RELIABLE", "qos_yaml", "Nanoseconds",
           "TopicMetadata", "TopicInformation", "FileInformation", "BagInfo", "TopicRecord", "FileRecord",
           "bag_info", "write_metadata", "read_metadata"]

ROSBAG2_VERSION = 9
METADATA_FILE = "metadata.yaml"
_INFINITE_SEC, _INFINITE_NSEC = 9223372036, 854775807  # RMW_DURATION_INFINITE as rosbag2 writes it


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
        """The profile as one entry of ``offered_qos_profiles``.

        Returns
        -------
        dict
            rosbag2's keys; each duration as ``{"sec": int, "nsec": int}``.
        """
        def dur(d: tuple[int, int]) -> dict:
            return {"sec": int(d[0]), "nsec": int(d[1])}
        return {"history": self.history, "depth": int(self.depth), "reliability": self.reliability,
                "durability": self.durability, "deadline": dur(self.deadline), "lifespan": dur(self.lifespan),
                "liveliness": self.liveliness, "liveliness_lease_duration": dur(self.liveliness_lease_duration),
                "avoid_ros_namespace_conventions": bool(self.avoid_ros_namespace_conventions)}


#: Reliable, keep-last 10, volatile: what the nodes publish (docs/design.md, "ROS 2 contract").
RELIABLE = QosProfile()


def qos_yaml(profiles: Sequence[QosProfile]) -> str:
    """The ``offered_qos_profiles`` YAML text of an MCAP channel.

    Parameters
    ----------
    profiles : sequence of QosProfile

    Returns
    -------
    str
        A YAML block list of :meth:`QosProfile.as_dict`, without the trailing newline.
    """
    return yaml.safe_dump([p.as_dict() for p in profiles], default_flow_style=False, sort_keys=False).strip()


class Nanoseconds(TypedDict):
    nanoseconds: int


class TopicMetadata(TypedDict):
    name: str
    type: str
    serialization_format: str
    offered_qos_profiles: list[dict]
    type_description_hash: str


class TopicInformation(TypedDict):
    topic_metadata: TopicMetadata
    message_count: int


class FileInformation(TypedDict):
    path: str
    starting_time: dict
    duration: Nanoseconds
    message_count: int


class BagInfo(TypedDict):
    """``rosbag2_bagfile_information`` of ``metadata.yaml``."""

    version: int
    storage_identifier: str
    duration: Nanoseconds
    starting_time: dict
    message_count: int
    topics_with_message_count: list[TopicInformation]
    compression_format: str
    compression_mode: str
    relative_file_paths: list[str]
    files: list[FileInformation]
    custom_data: dict
    ros_distro: str


@dataclass(frozen=True)
class TopicRecord:
    """One topic of a bag as the writer knows it: for ``topics_with_message_count``."""

    topic: str
    msgtype: str
    qos: tuple[QosProfile, ...]
    type_hash: str
    count: int


@dataclass(frozen=True)
class FileRecord:
    """One MCAP file of a bag: its name, first/last log time [ns] and message count."""

    path: str
    start: int
    end: int
    count: int


def bag_info(topics: Sequence[TopicRecord], files: Sequence[FileRecord]) -> BagInfo:
    """The ``rosbag2_bagfile_information`` of a bag.

    Parameters
    ----------
    topics : sequence of TopicRecord
        Every topic with its type, offered QoS, type hash and message count.
    files : sequence of FileRecord
        The MCAP files in order, with their first/last log time [ns] and message count.

    Returns
    -------
    BagInfo
    """
    used = [f for f in files if f.count]
    start = min((f.start for f in used), default=0)
    end = max((f.end for f in used), default=0)
    total = sum(f.count for f in files)
    return {
        "version": ROSBAG2_VERSION, "storage_identifier": "mcap",
        "duration": {"nanoseconds": max(0, end - start) if total else 0},
        "starting_time": {"nanoseconds_since_epoch": start}, "message_count": total,
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.topic, "type": t.msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": [q.as_dict() for q in t.qos],
                                "type_description_hash": t.type_hash},
             "message_count": t.count} for t in topics],
        "compression_format": "", "compression_mode": "",
        "relative_file_paths": [f.path for f in files],
        "files": [{"path": f.path, "starting_time": {"nanoseconds_since_epoch": f.start if f.count else 0},
                   "duration": {"nanoseconds": max(0, f.end - f.start) if f.count else 0},
                   "message_count": f.count} for f in files],
        "custom_data": {}, "ros_distro": os.environ.get("ROS_DISTRO", "jazzy"),
    }


def write_metadata(bag_dir: Path, info: BagInfo) -> None:
    """Write ``metadata.yaml`` into ``bag_dir`` atomically (a reader never sees half a file).

    Parameters
    ----------
    bag_dir : Path
        The bag directory; ``metadata.yaml.tmp`` is written there, then renamed.
    info : BagInfo
        Written under ``rosbag2_bagfile_information``.

    Raises
    ------
    OSError
        The file cannot be written.
    """
    tmp = bag_dir / (METADATA_FILE + ".tmp")
    tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False), encoding="utf-8")
    os.replace(tmp, bag_dir / METADATA_FILE)


def read_metadata(bag_dir: Path) -> BagInfo | None:
    """The ``rosbag2_bagfile_information`` of a bag directory; None if absent or unreadable.

    Parameters
    ----------
    bag_dir : Path
        The bag directory.

    Returns
    -------
    BagInfo or None
        As stored (not validated beyond storage and compression).

    Raises
    ------
    BagError
        The bag is not MCAP, or is file-compressed (both cannot be read here).
    """
    path = bag_dir / METADATA_FILE
    if not path.is_file():
        return None
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, OSError, UnicodeDecodeError):
        return None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        return None
    storage = info.get("storage_identifier")
    if storage not in (None, "mcap"):
        raise BagError(f"bag {str(bag_dir)!r} uses storage {storage!r}: only mcap bags can be read")
    if info.get("compression_mode") == "file":
        raise BagError(f"bag {str(bag_dir)!r} is file-compressed ({info.get('compression_format')}): "
                       "decompress it first (ros2 bag decompress)")
    return info  # type: ignore[return-value]
