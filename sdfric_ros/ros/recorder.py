"""Record topics of a running rclpy node into a rosbag2 MCAP bag (raw CDR, no deserialization).

:class:`BagRecorder` attaches *raw* subscriptions (``raw=True``: the callback gets
the serialized CDR bytes) to any node and hands the bytes with their receive
time (the node's clock: sim time under ``use_sim_time``) and source timestamp to
a :class:`sdfric_ros.bags.writer.BagWriter`, which writes on its own thread -- a
slow disk never stalls the node's callbacks.

The monitor records this way (its parameters ``record``, ``bag_dir``,
``record_topics``, ``compression``, ``chunk_size``, ``flush_period`` are in the
one spec table, :mod:`sdfric_ros.ros.params`); :meth:`BagRecorder.close` after
the spin loop ends finalizes the bag.  A bag that cannot be written
(unwritable ``bag_dir``, disk full) is logged once as an error and reported by
:meth:`BagRecorder.status` (``bag_error``); the node keeps running.

Run standalone (tests, or recording any graph)::

    python -m sdfric_ros.ros.recorder --ros-args -p bag_dir:=/tmp/bags -p record_topics:="['/joint_states']"
"""

from __future__ import annotations

import importlib
import sys
import threading
import time
from typing import Callable, Sequence

from rclpy.node import Node

from sdfric_ros.bags.interfaces import TOPIC_TYPES
from sdfric_ros.bags.metadata import RELIABLE as RELIABLE_OFFER
from sdfric_ros.bags.metadata import QosProfile
from sdfric_ros.bags.writer import DEFAULT_CACHE_SIZE, BagWriter, Opener
from sdfric_ros.core.errors import BagError, BagWriteError, SdfricError
from sdfric_ros.ros.node import ParameterizedNode, startup_checks
from sdfric_ros.ros.params import DEFAULT_RECORD_TOPICS, RECORDER
from sdfric_ros.ros.runtime import RELIABLE_ALL, run

__all__ = ["BagRecorder", "message_class", "RecorderNode", "main"]

_INFINITE_NS = 2147483647 * 10**9  # what DDS reports for an infinite duration (2^31 - 1 s and more)


def _offered_qos(node: Node, topic: str) -> tuple[QosProfile, ...]:
    """The QoS the topic's current publishers offer (rosbag2 records them), or reliable by default."""
    out = []
    try:
        infos = node.get_publishers_info_by_topic(topic)
    except Exception:  # noqa: BLE001 -- graph queries can fail during shutdown; the default is fine
        infos = []
    for info in infos:
        q = info.qos_profile

        def dur(d) -> tuple[int, int]:
            ns = int(d.nanoseconds)
            if ns <= 0 or ns >= _INFINITE_NS:
                return RELIABLE_OFFER.deadline
            return ns // 10**9, ns % 10**9

        out.append(QosProfile(history=q.history.name.lower(), depth=int(q.depth),
                              reliability=q.reliability.name.lower(), durability=q.durability.name.lower(),
                              deadline=dur(q.deadline), lifespan=dur(q.lifespan),
                              liveliness=q.liveliness.name.lower(),
                              liveliness_lease_duration=dur(q.liveliness_lease_duration),
                              avoid_ros_namespace_conventions=bool(q.avoid_ros_namespace_conventions)))
    return tuple(out) or (RELIABLE_OFFER,)


def message_class(msgtype: str) -> type:
    """The rclpy message class of ``pkg/msg/Type``."""
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class BagRecorder:
    """Raw subscriptions on ``node`` for ``topics``, written by a :class:`BagWriter` on its own thread.

    Topic types come from ``topic_types`` / :data:`sdfric_ros.bags.interfaces.TOPIC_TYPES`; a topic of
    unknown type is subscribed as soon as the graph shows a publisher for it (checked every
    ``discovery_period`` s).  Construction never raises for I/O problems: see :attr:`error`.
    """

    def __init__(self, node: Node, bag_dir: str, topics: Sequence[str] = DEFAULT_RECORD_TOPICS, *,
                 compression: str = "zstd", chunk_size: int = 1024 * 1024, flush_period: float = 1.0,
                 max_bag_size: int = 0, max_bag_duration: float = 0.0, max_cache_size: int = DEFAULT_CACHE_SIZE,
                 topic_types: dict[str, str] | None = None, discovery_period: float = 0.5,
                 on_error: Callable[[SdfricError], None] | None = None, opener: Opener | None = None) -> None:
        self.node = node
        self.on_error = on_error
        self.error: SdfricError | None = None
        self._reported = False
        self._lock = threading.Lock()
        self._types = {**TOPIC_TYPES, **(topic_types or {})}
        self._pending = [t for t in dict.fromkeys(topics)]
        self._subs: dict[str, object] = {}
        self.received: dict[str, int] = {}
        self.writer: BagWriter | None = None
        self._timer = None
        try:
            self.writer = BagWriter(bag_dir, compression=compression, chunk_size=chunk_size,
                                    flush_period=flush_period, max_bag_size=max_bag_size,
                                    max_bag_duration=max_bag_duration, max_cache_size=max_cache_size,
                                    on_error=self._writer_failed, opener=opener)
        except BagError as exc:
            self._report(exc)
            return
        node.get_logger().info(f"recording {', '.join(self._pending)} into {self.writer.path}")
        self._subscribe_known()
        if self._pending:
            self._timer = node.create_timer(discovery_period, self._subscribe_known)

    @classmethod
    def from_parameters(cls, node: Node, *, always: bool = False, **kwargs) -> "BagRecorder | None":
        """A recorder configured by the node's recording parameters (:data:`sdfric_ros.ros.params.RECORDING`),
        or None when ``record`` is false (``always``: the standalone recorder, which has no ``record``)."""
        if not always and not node.get_parameter("record").value:
            return None
        p = {name: node.get_parameter(name).value for name in RECORDER}
        return cls(node, str(p["bag_dir"]), list(p["record_topics"]), compression=p["compression"],
                   chunk_size=int(p["chunk_size"]), flush_period=float(p["flush_period"]),
                   max_bag_size=int(p["max_bag_size"]), max_bag_duration=float(p["max_bag_duration"]),
                   max_cache_size=int(p["max_cache_size"]), **kwargs)

    # -- subscriptions --------------------------------------------------------------------------------
    def _subscribe_known(self) -> None:
        if self.writer is None or self.error is not None:
            return
        graph = None
        for topic in list(self._pending):
            msgtype = self._types.get(topic)
            if msgtype is None:
                if graph is None:
                    graph = dict(self.node.get_topic_names_and_types())
                found = graph.get(topic)
                if not found:
                    continue
                msgtype = found[0]
            try:
                cls = message_class(msgtype)
                self.writer.add_topic(topic, msgtype, _offered_qos(self.node, topic))
            except (BagError, ImportError, AttributeError, ValueError) as exc:
                self.node.get_logger().error(f"cannot record {topic} ({msgtype}): {exc}")
                self._pending.remove(topic)
                continue
            self.received[topic] = 0
            self._subs[topic] = self.node.create_subscription(cls, topic, self._callback(topic), RELIABLE_ALL,
                                                              raw=True)
            self._pending.remove(topic)
        if not self._pending and self._timer is not None:
            self._timer.cancel()

    def _callback(self, topic: str) -> Callable[[bytes], None]:
        """The raw callback of one topic: receive time (the node's clock) as log and publish time.

        The bytes only, no message info: the wheel's EventsExecutor takes raw callbacks of one
        argument, and receives about 15x faster than the SingleThreadedExecutor (BENCHMARKS.md, disk).
        """
        writer = self.writer
        clock = self.node.get_clock()
        # the node's clock: sim time under use_sim_time (set before the recorder is made), else the
        # system clock, which is what rclpy's ROS clock reads then (without a Time object per message)
        now_ns = (lambda: clock.now().nanoseconds) if clock.ros_time_is_active else time.time_ns
        received = self.received

        def on_message(data: bytes) -> None:
            now = now_ns()
            received[topic] += 1
            writer.write(topic, data, now, now)
        return on_message

    def record(self, topic: str, msg: object) -> bool:
        """Write a message the node itself made (serialized here), e.g. a last status after spinning stopped."""
        if self.writer is None or self.error is not None or topic not in self.received:
            return False
        from rclpy.serialization import serialize_message
        now = self.node.get_clock().now().nanoseconds
        self.received[topic] += 1
        return self.writer.write(topic, serialize_message(msg), now, now)

    # -- errors and status ----------------------------------------------------------------------------
    def _writer_failed(self, exc: BagWriteError) -> None:  # on the writer thread
        self._report(exc)

    def _report(self, exc: SdfricError) -> None:
        with self._lock:
            self.error = exc
            if self._reported:
                return
            self._reported = True
        self.node.get_logger().error(f"recording stopped: {exc}")
        if self.on_error is not None:
            self.on_error(exc)

    def subscribed(self, topic: str) -> bool:
        """Whether ``topic`` is recorded (its subscription exists)."""
        return topic in self._subs

    def matched_publishers(self, topic: str) -> int:
        """The publishers matched to the recording subscription of ``topic`` (0 if not subscribed)."""
        sub = self._subs.get(topic)
        return sub.get_publisher_count() if sub is not None else 0

    @property
    def bag_path(self) -> str | None:
        return str(self.writer.path) if self.writer is not None else None

    def status(self) -> dict[str, str]:
        """Key/values for the node's diagnostics: bag path, messages received/written, error."""
        out = {"recording": "false" if self.error is not None or self.writer is None else "true",
               "bag": self.bag_path or ""}
        if self.writer is not None:
            out["bag_messages_received"] = str(sum(self.received.values()))
            out["bag_messages_written"] = str(sum(self.writer.message_counts.values()))
            out["bag_messages_dropped"] = str(self.writer.dropped)
            out["messages_lost"] = str(sum(self.writer.messages_lost.values()))  # the cache was full
            out["bag_files"] = str(len(self.writer.mcap_paths))
        if self.error is not None:
            out["bag_error"] = str(self.error)
        return out

    def close(self) -> None:
        """Stop subscribing, write the queued messages, the MCAP summary and metadata.yaml."""
        for sub in self._subs.values():
            self.node.destroy_subscription(sub)
        self._subs.clear()
        if self._timer is not None:
            self.node.destroy_timer(self._timer)
            self._timer = None
        if self.writer is not None:
            self.writer.close()
            if self.writer.error is not None:
                self._report(self.writer.error)


class RecorderNode(ParameterizedNode):
    """The standalone recorder: a node that records ``record_topics`` (always) into a new bag under ``bag_dir``."""

    def __init__(self, opener: Opener | None = None) -> None:
        super().__init__("bag_recorder", RECORDER)
        self.recorder = BagRecorder.from_parameters(self, always=True, opener=opener)
        if self.recorder.error is not None:
            raise self.recorder.error
        print(f"bag: {self.recorder.bag_path}", flush=True)

    def close(self) -> None:
        self.recorder.close()
        if self.recorder.error is not None:
            raise self.recorder.error


def main(argv: Sequence[str] | None = None) -> int:
    """The standalone recorder; SIGINT/SIGTERM finalize the bag.  2: bag_dir unusable; 1: writing failed."""
    return run("bag_recorder", lambda args: RecorderNode(), argv, prepare=startup_checks("bag_recorder", RECORDER))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
