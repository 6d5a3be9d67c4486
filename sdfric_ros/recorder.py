"""Record topics of a running rclpy node into a rosbag2 MCAP bag (raw CDR, no deserialization).

:class:`BagRecorder` attaches *raw* subscriptions (``raw=True``: the callback gets
the serialized CDR bytes) to any node and hands the bytes with their receive
time (the node's clock: sim time under ``use_sim_time``) and source timestamp to
a :class:`sdfric_ros.bag.BagWriter`, which writes on its own thread -- a slow disk
never stalls the node's callbacks.

Integration into the monitor node (the five lines)::

    from sdfric_ros.recorder import BagRecorder, declare_recording_parameters
    declare_recording_parameters(self)                              # __init__, with the other parameters
    self.recorder = BagRecorder.from_parameters(self)                # None unless record:=true
    values.update(self.recorder.status() if self.recorder else {})   # into the /diagnostics status values
    if self.recorder: self.recorder.close()                          # after the spin loop ends (SIGINT/SIGTERM)

Parameters (all read-only at run time; :func:`declare_recording_parameters`):
``record`` (bool, false), ``bag_dir`` (string, ``bags``: parent folder, one new
timestamped bag per run), ``record_topics`` (string array, ``/joint_states,
/effort_controller/commands, /diagnostics``), ``compression`` (``zstd`` | ``none``),
``chunk_size`` (bytes, 1 MiB), ``flush_period`` (s, 1.0: at most this much is
lost on SIGKILL).  A bag that cannot be written (unwritable ``bag_dir``, disk
full) is logged once as an error and reported by :meth:`BagRecorder.status`
(``bag_error``); the node keeps running.

Run standalone (tests, or recording any graph)::

    python -m sdfric_ros.recorder --ros-args -p bag_dir:=/tmp/bags -p record_topics:="['/joint_states']"
"""

from __future__ import annotations

import importlib
import signal
import sys
import threading
from typing import Callable, Sequence

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from sdfric_ros.bag import (COMPRESSIONS, DEFAULT_RECORD_TOPICS, RELIABLE, TOPIC_TYPES, BagError, BagWriter,
                            QosProfile)

__all__ = ["RECORDING_PARAMETERS", "declare_recording_parameters", "BagRecorder", "main"]

#: name -> (default, description)
RECORDING_PARAMETERS: dict[str, tuple[object, str]] = {
    "record": (False, "record record_topics into a new rosbag2 MCAP bag under bag_dir"),
    "bag_dir": ("bags", "parent folder of the bags; each run makes a new timestamped bag, never overwritten"),
    "record_topics": (list(DEFAULT_RECORD_TOPICS), "topics to record (serialized, as received)"),
    "compression": ("zstd", "MCAP chunk compression: zstd or none"),
    "chunk_size": (1024 * 1024, "uncompressed bytes per MCAP chunk [bytes]"),
    "flush_period": (1.0, "the open chunk is written at least this often [s]; at most this much is lost on SIGKILL"),
}
# keep-all + reliable: a burst faster than the callbacks is held back by the middleware, never overwritten
_SUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
_INFINITE_NS = 2147483647 * 10**9  # what DDS reports for an infinite duration (2^31 - 1 s and more)


def declare_recording_parameters(node: Node) -> None:
    """Declare the recording parameters on ``node`` (skips any already declared)."""
    from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                    ParameterType)
    types = {bool: ParameterType.PARAMETER_BOOL, str: ParameterType.PARAMETER_STRING,
             list: ParameterType.PARAMETER_STRING_ARRAY, int: ParameterType.PARAMETER_INTEGER,
             float: ParameterType.PARAMETER_DOUBLE}
    for name, (default, description) in RECORDING_PARAMETERS.items():
        if node.has_parameter(name):
            continue
        d = ParameterDescriptor(name=name, type=types[type(default)], description=description, read_only=True)
        if name == "compression":
            d.additional_constraints = "one of: " + ", ".join(COMPRESSIONS)
        elif name == "chunk_size":
            d.integer_range = [IntegerRange(from_value=1024, to_value=1 << 30, step=1)]
        elif name == "flush_period":
            d.floating_point_range = [FloatingPointRange(from_value=0.01, to_value=3600.0, step=0.0)]
        node.declare_parameter(name, default, d)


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
                return RELIABLE.deadline
            return ns // 10**9, ns % 10**9

        out.append(QosProfile(history=q.history.name.lower(), depth=int(q.depth),
                              reliability=q.reliability.name.lower(), durability=q.durability.name.lower(),
                              deadline=dur(q.deadline), lifespan=dur(q.lifespan),
                              liveliness=q.liveliness.name.lower(),
                              liveliness_lease_duration=dur(q.liveliness_lease_duration),
                              avoid_ros_namespace_conventions=bool(q.avoid_ros_namespace_conventions)))
    return tuple(out) or (RELIABLE,)


def message_class(msgtype: str) -> type:
    """The rclpy message class of ``pkg/msg/Type``."""
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class BagRecorder:
    """Raw subscriptions on ``node`` for ``topics``, written by a :class:`BagWriter` on its own thread.

    Topic types come from ``topic_types`` / :data:`sdfric_ros.bag.TOPIC_TYPES`; a topic of
    unknown type is subscribed as soon as the graph shows a publisher for it (checked every
    ``discovery_period`` s).  Construction never raises for I/O problems: see :attr:`error`.
    """

    def __init__(self, node: Node, bag_dir: str, topics: Sequence[str] = DEFAULT_RECORD_TOPICS, *,
                 compression: str = "zstd", chunk_size: int = 1024 * 1024, flush_period: float = 1.0,
                 topic_types: dict[str, str] | None = None, discovery_period: float = 0.5,
                 on_error: Callable[[BagError], None] | None = None) -> None:
        self.node = node
        self.on_error = on_error
        self.error: BagError | None = None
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
                                    flush_period=flush_period, on_error=self._writer_failed)
        except BagError as exc:
            self._report(exc)
            return
        node.get_logger().info(f"recording {', '.join(self._pending)} into {self.writer.path}")
        self._subscribe_known()
        if self._pending:
            self._timer = node.create_timer(discovery_period, self._subscribe_known)

    @classmethod
    def from_parameters(cls, node: Node, **kwargs) -> "BagRecorder | None":
        """A recorder configured by the node's recording parameters, or None when ``record`` is false."""
        declare_recording_parameters(node)
        p = {name: node.get_parameter(name).value for name in RECORDING_PARAMETERS}
        if not p["record"]:
            return None
        return cls(node, str(p["bag_dir"]), list(p["record_topics"]), compression=p["compression"],
                   chunk_size=int(p["chunk_size"]), flush_period=float(p["flush_period"]), **kwargs)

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
            self._subs[topic] = self.node.create_subscription(cls, topic, self._callback(topic), _SUB_QOS,
                                                              raw=True)
            self._pending.remove(topic)
        if not self._pending and self._timer is not None:
            self._timer.cancel()

    def _callback(self, topic: str) -> Callable[[bytes, dict], None]:
        writer = self.writer
        clock = self.node.get_clock()
        received = self.received

        def on_message(data: bytes, info: dict) -> None:
            now = clock.now().nanoseconds
            received[topic] += 1
            writer.write(topic, data, now, info.get("source_timestamp") or now)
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
    def _writer_failed(self, exc: BagError) -> None:  # on the writer thread
        self._report(exc)

    def _report(self, exc: BagError) -> None:
        with self._lock:
            self.error = exc
            if self._reported:
                return
            self._reported = True
        self.node.get_logger().error(f"recording stopped: {exc}")
        if self.on_error is not None:
            self.on_error(exc)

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


def main(argv: Sequence[str] | None = None) -> int:
    """A standalone recorder node (``record`` defaults to true): SIGINT/SIGTERM finalize the bag."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    args = list(sys.argv if argv is None else argv)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = Node("bag_recorder")
    stop = threading.Event()

    def on_signal(_signum, _frame) -> None:
        stop.set()
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    declare_recording_parameters(node)
    try:
        p = {name: node.get_parameter(name).value for name in RECORDING_PARAMETERS}
        recorder = BagRecorder(node, str(p["bag_dir"]), list(p["record_topics"]), compression=p["compression"],
                               chunk_size=int(p["chunk_size"]), flush_period=float(p["flush_period"]))
    except BagError as exc:
        print(f"bag_recorder: error: {exc}", file=sys.stderr)
        node.destroy_node()
        rclpy.shutdown()
        return 2
    rc = 0 if recorder.error is None else 1
    if recorder.writer is not None:
        print(f"bag: {recorder.writer.path}", flush=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop.is_set() and rc == 0:
            executor.spin_once(timeout_sec=0.1)
    finally:
        recorder.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown()
    return 1 if recorder.error is not None else rc


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
