"""``replay``: publish a bag's topics into the ROS graph with their recorded timing.

    ros2 run sdfric_ros replay BAG [--rate F] [--clock] [--topics T ...] [--wait-subscribers N]

Messages go out in receive-time order as the recorded CDR bytes (serialized
publishing: no decode, byte-identical), spaced by their recorded receive
times divided by ``--rate`` (0: as fast as the middleware takes them).  With
``--clock`` a rosgraph_msgs/Clock carrying each message's recorded time is
published before it, so nodes with ``use_sim_time`` follow the bag's clock (do
not replay the bag's own /clock topic at the same time: it is skipped then).
Publishers are reliable, keep-all, so a live monitor receives every message; it
computes from the header stamps, hence its verdict equals ``sdfric analyze``
of the same bag.  SIGINT/SIGTERM stop the replay cleanly.

Exit status: 0 done; 2 bad input (one line ``replay: error: ...``); 130 interrupted.
"""

from __future__ import annotations

import argparse
import heapq
import signal
import sys
import threading
import time
from typing import Sequence

from sdfric_ros.bag import JOINT_STATE, BagError, read_bag

PROG = "replay"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:
        raise BagError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description="publish a rosbag2 MCAP bag's topics with the recorded timing")
    p.add_argument("bag", metavar="BAG", help="rosbag2 directory or .mcap file")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (0: no delays) [default 1]")
    p.add_argument("--clock", action="store_true", help="publish /clock from the recorded times")
    p.add_argument("--topics", nargs="+", metavar="T", help="only these topics (default: all)")
    p.add_argument("--wait-subscribers", type=int, default=0, metavar="N",
                   help="before starting, wait until the JointState topics (all topics if there is "
                        "none) have N subscribers each")
    p.add_argument("--wait-timeout", type=float, default=30.0, metavar="S",
                   help="give up waiting for subscribers after S seconds [default 30]")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args

    from sdfric_ros.recorder import message_class

    raw = list(sys.argv if argv is None else [PROG, *argv])
    try:
        args = build_parser().parse_args(remove_ros_args(raw)[1:])
        if not args.rate >= 0.0:
            raise BagError(f"--rate = {args.rate!r} must be >= 0 (0: as fast as possible)")
        bag = read_bag(args.bag, topics=args.topics)
        if args.topics:
            missing = [t for t in args.topics if t not in bag.topics]
            if missing:
                raise BagError(f"--topics: {', '.join(missing)} not in the bag: topics {', '.join(bag.topics)}")
        topics = [t for t in bag.messages if not (args.clock and t == "/clock")]
        if not any(bag.messages[t] for t in topics):
            raise BagError(f"bag {str(bag.path)!r} holds no message to replay")
        classes = {t: message_class(bag.topics[t].msgtype) for t in topics}
    except BagError as exc:
        print(f"{PROG}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except (ImportError, AttributeError, ValueError) as exc:
        print(f"{PROG}: error: a message type of the bag is not installed: {exc}", file=sys.stderr)
        return 2
    if bag.truncated:
        print(f"{PROG}: bag truncated ({bag.truncation}): replaying the readable part", file=sys.stderr)

    rclpy.init(args=raw, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("replay")
    stop = threading.Event()

    def on_signal(_signum, _frame) -> None:
        stop.set()
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {t: node.create_publisher(classes[t], t, qos) for t in topics}
    clock_pub = None
    if args.clock:
        from rosgraph_msgs.msg import Clock
        clock_pub = node.create_publisher(Clock, "/clock", qos)
        clock_msg = Clock()
    interrupted = False
    sent = 0
    try:
        if args.wait_subscribers > 0:
            deadline = time.monotonic() + args.wait_timeout
            watched = [p for t, p in pubs.items() if bag.topics[t].msgtype == JOINT_STATE] or list(pubs.values())
            while not stop.is_set() and any(p.get_subscription_count() < args.wait_subscribers for p in watched):
                if time.monotonic() > deadline:
                    print(f"{PROG}: error: fewer than {args.wait_subscribers} subscribers after "
                          f"{args.wait_timeout:g} s", file=sys.stderr)
                    return 1
                time.sleep(0.02)
        # merge the per-topic lists (each in file order) by receive time
        streams = [[(ts, i, t, d) for i, (ts, d) in enumerate(bag.messages[t])] for t in topics]
        merged = heapq.merge(*streams)
        wall0 = time.monotonic()
        bag0 = None
        last_clock = None
        for ts, _, topic, data in merged:
            if stop.is_set():
                interrupted = True
                break
            if bag0 is None:
                bag0 = ts
            if args.rate > 0.0:
                due = wall0 + (ts - bag0) * 1e-9 / args.rate
                while not stop.is_set():
                    wait = due - time.monotonic()
                    if wait <= 0.0:
                        break
                    time.sleep(min(wait, 0.1))
            if clock_pub is not None and ts != last_clock:
                clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(ts, 10**9)
                clock_pub.publish(clock_msg)
                last_clock = ts
            pubs[topic].publish(data)
            sent += 1
        for p in [*pubs.values(), *([clock_pub] if clock_pub else [])]:
            p.wait_for_all_acked(Duration(seconds=10))
    finally:
        node.destroy_node()
        rclpy.shutdown()
    print(f"{PROG}: published {sent} messages from {bag.path}", file=sys.stderr)
    return 130 if interrupted else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
