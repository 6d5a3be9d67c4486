"""``sdfric bench bag``: bag record and analyze throughput on 1,000,000 JointStates, beside rosbags."""

from __future__ import annotations

import math
import tempfile
import time

import numpy as np

from sdfric_ros.bags.analysis import analyze_bag
from sdfric_ros.bags.cdr import joint_state_encoder
from sdfric_ros.bags.interfaces import JOINT_STATE
from sdfric_ros.bags.writer import BagWriter
from sdfric_ros.bench.common import best_time, machine_line
from sdfric_ros.core.errors import RuntimeFailure

__all__ = ["bench_bag"]


def _record(tmp: str, compression: str, messages: list[bytes], stamps: list[int], repeat: int
            ) -> tuple[tuple[str, float, str], BagWriter]:
    """Best-of-``repeat`` recording of the messages: a table row and the last writer."""
    best_total = best_enqueue = math.inf
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        w = BagWriter(tmp, compression=compression)
        w.add_topic("/joint_states", JOINT_STATE)
        write = w.write
        for stamp, data in zip(stamps, messages):
            write("/joint_states", data, stamp)
        t1 = time.perf_counter()
        w.close()
        t2 = time.perf_counter()
        if w.error is not None:
            raise w.error
        best_enqueue, best_total = min(best_enqueue, t1 - t0), min(best_total, t2 - t0)
    n = len(messages)
    size = w.mcap_path.stat().st_size
    return ((f"record, {compression}: BagWriter.write ... close (summary, metadata.yaml on disk)", n / best_total,
             f"{size / 1e6:.1f} MB; the caller's write() alone: {n / best_enqueue:,.0f} msg/s"), w)


def _rosbags(path, n: int, repeat: int) -> tuple[float, float]:
    """Best times of rosbags' AnyReader on the bag: reading the raw bytes, and reading + deserializing."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise RuntimeFailure("sdfric bench bag compares with rosbags: pip install rosbags") from None
    typestore = get_typestore(Stores.ROS2_JAZZY)

    def read() -> int:
        with AnyReader([path], default_typestore=typestore) as reader:
            return sum(1 for _ in reader.messages())

    def deserialize() -> float:
        last = 0.0
        with AnyReader([path], default_typestore=typestore) as reader:
            for conn, _, raw in reader.messages():
                last = reader.deserialize(raw, conn.msgtype).position[0]
        return last

    t_read, count = best_time(read, repeat)
    if count != n:
        raise RuntimeError(f"rosbags read {count} of {n} messages")
    return t_read, best_time(deserialize, repeat)[0]


def bench_bag(repeat: int, n: int = 1_000_000) -> str:
    """Record and analyze throughput on a 1,000,000-message JointState bag, beside rosbags on the same bag."""
    # a 1 kHz joint-state stream of a disk ringing down with a constant decrement (Coulomb-like), 1000 s
    t = np.arange(n) * 1e-3
    x = np.maximum(0.4 - 5e-4 * np.floor(t / 0.05), 0.0) * np.cos(2 * np.pi * t / 0.1)
    encode = joint_state_encoder(("disk_joint",))
    messages = [encode(ti, (xi,), (0.0,), (0.0,)) for ti, xi in zip(t.tolist(), x.tolist())]
    stamps = [k * 1_000_000 for k in range(n)]
    with tempfile.TemporaryDirectory(prefix="sdfric-bench-bag-") as tmp:
        rows, bags = [], {}
        for compression in ("zstd", "none"):
            row, writer = _record(tmp, compression, messages, stamps, repeat)
            rows.append(row)
            bags[compression] = writer.path
        path = bags["zstd"]
        t_an, result = best_time(lambda: analyze_bag(path), repeat)
        if result.n_messages != n:
            raise RuntimeError(f"analyze read {result.n_messages} of {n} messages")
        rows.append(("sdfric analyze (read + CDR decode + envelope estimate + sampling stats), zstd bag",
                     n / t_an, f"verdict {result.estimate.envelope}, {len(result.estimate.amplitudes)} half-cycles"))
        t_read, t_des = _rosbags(path, n, repeat)
        rows.append(("rosbags AnyReader: read only (raw bytes)", n / t_read, "same bag"))
        rows.append(("rosbags AnyReader: read + deserialize every message", n / t_des, "same bag; no estimation"))
    lines = [
        f"Machine: {machine_line()}. {n:,} sensor_msgs/JointState messages (one joint, 1 kHz stamps, "
        f"{len(messages[0])} bytes CDR each); best of {max(1, repeat)} per row, all in one run. Targets (issue 4): "
        "record >= 50,000 msg/s; analyze at least as fast as rosbags deserialization alone.",
        "",
        "| what | messages/s | notes |",
        "|---|---|---|",
    ]
    lines += [f"| {what} | {rate:,.0f} | {note} |" for what, rate, note in rows]
    lines += ["", f"analyze / rosbags read+deserialize: {t_des / t_an:.1f}x; "
                  f"analyze / rosbags read only: {t_read / t_an:.2f}x."]
    return "\n".join(lines)
