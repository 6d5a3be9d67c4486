"""``replay``: publish a bag's topics into the ROS graph with their recorded timing.

    ros2 run sdfric_ros replay BAG [--rate F] [--clock] [--topics T ...] [--wait-subscribers N]
                                   [--wait-timeout S] [--ack-timeout S]

Messages go out in receive-time order as the recorded CDR bytes (serialized
publishing: no decode, byte-identical), spaced by their recorded receive
times divided by ``--rate`` (0: as fast as the middleware takes them).  With
``--clock`` a rosgraph_msgs/Clock carrying each message's recorded time is
published before it, so nodes with ``use_sim_time`` follow the bag's clock (do
not replay the bag's own /clock topic at the same time: it is skipped then).
Publishers are reliable, keep-all, so a live monitor receives every message; it
computes from the header stamps, hence its verdict equals ``sdfric analyze``
of the same bag.  By default the replay waits (``--wait-timeout``) until the
JointState topics have a matched reader (``--wait-subscribers 0``: start at
once; messages published before a reader matched are lost to it), and at the
end it waits up to ``--ack-timeout`` seconds for every reader to acknowledge
them (a reliable writer learns of a lost sample at its next heartbeat, every
3 s with Fast DDS's defaults, so a reader that lags behind a full-speed replay
on a busy machine can take several of them) and reports the messages published
and whether every reader acknowledged them.  SIGINT/SIGTERM stop the replay
cleanly, in the acknowledgement wait too.

Exit status: 0 done; 1 not all messages acknowledged, or no subscriber within the timeout; 2 bad input (one
line ``replay: error: ...``); 130 interrupted.
"""

from __future__ import annotations

import argparse
import heapq
import sys
import time
from typing import Sequence

from rclpy.node import Node

from sdfric_ros.bags.interfaces import JOINT_STATE
from sdfric_ros.bags.reader import BagContents, read_bag
from sdfric_ros.core.errors import BagError, RuntimeFailure, UsageError
from sdfric_ros.ros.recorder import message_class
from sdfric_ros.ros.runtime import RELIABLE_ALL, StopRequest, run

__all__ = ["build_parser", "Replay", "main"]

PROG = "replay"

#: ``--ack-timeout``'s default [s]: ten of Fast DDS's default 3 s heartbeat periods.
ACK_TIMEOUT = 30.0


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description="publish a rosbag2 MCAP bag's topics with the recorded timing")
    p.add_argument("bag", metavar="BAG", help="rosbag2 directory or .mcap file")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (0: no delays) [default 1]")
    p.add_argument("--clock", action="store_true", help="publish /clock from the recorded times")
    p.add_argument("--topics", nargs="+", metavar="T", help="only these topics (default: all)")
    p.add_argument("--wait-subscribers", type=int, default=1, metavar="N",
                   help="before starting, wait until the JointState topics (all topics if there is "
                        "none) have N subscribers each [default 1; 0: start at once]")
    p.add_argument("--wait-timeout", type=float, default=30.0, metavar="S",
                   help="give up waiting for subscribers after S seconds [default 30]")
    p.add_argument("--ack-timeout", type=float, default=ACK_TIMEOUT, metavar="S",
                   help="at the end, wait up to S seconds for every reader to acknowledge every message "
                        f"[default {ACK_TIMEOUT:g}]")
    return p


class Replay:
    """One replay: the bag and options (:meth:`prepare`, before ROS), its node (:meth:`build`), the publishing
    (:meth:`publish`, the process body)."""

    def __init__(self) -> None:
        self.args: argparse.Namespace | None = None
        self.bag: BagContents | None = None
        self.topics: list[str] = []
        self.classes: dict[str, type] = {}
        self.sent = 0

    def prepare(self, argv: Sequence[str]) -> None:
        """Parse the options and read the bag; InputError (exit 2, one line) for anything unusable."""
        from rclpy.utilities import remove_ros_args
        args = build_parser().parse_args(remove_ros_args(list(argv))[1:])
        if not args.rate >= 0.0:
            raise UsageError(f"--rate = {args.rate!r} must be >= 0 (0: as fast as possible)")
        if args.wait_subscribers < 0:
            raise UsageError(f"--wait-subscribers = {args.wait_subscribers} must be >= 0 (0: do not wait)")
        if not args.wait_timeout > 0.0:
            raise UsageError(f"--wait-timeout = {args.wait_timeout!r} must be > 0 [s]")
        if not 0.0 <= args.ack_timeout <= 86400.0:
            raise UsageError(f"--ack-timeout = {args.ack_timeout!r} must be in [0, 86400] s")
        bag = read_bag(args.bag, topics=args.topics)
        if args.topics:
            missing = [t for t in args.topics if t not in bag.topics]
            if missing:
                raise BagError(f"--topics: {', '.join(missing)} not in the bag: topics {', '.join(bag.topics)}")
        topics = [t for t in bag.messages if not (args.clock and t == "/clock")]
        if not any(bag.messages[t] for t in topics):
            raise BagError(f"bag {str(bag.path)!r} holds no message to replay")
        try:
            self.classes = {t: message_class(bag.topics[t].msgtype) for t in topics}
        except (ImportError, AttributeError, ValueError) as exc:
            raise BagError(f"a message type of the bag is not installed: {exc}") from None
        if bag.truncated:
            print(f"{PROG}: bag truncated ({bag.truncation}): replaying the readable part", file=sys.stderr)
        self.args, self.bag, self.topics = args, bag, topics

    def build(self, argv: Sequence[str]) -> Node:
        import rclpy
        node = rclpy.create_node("replay")
        self.pubs = {t: node.create_publisher(self.classes[t], t, RELIABLE_ALL) for t in self.topics}
        self.clock_pub = None
        if self.args.clock:
            from rosgraph_msgs.msg import Clock
            self.clock_pub = node.create_publisher(Clock, "/clock", RELIABLE_ALL)
            self.clock_msg = Clock()
        return node

    def _wait_for_subscribers(self, stop: StopRequest) -> None:
        """Until the watched publishers have had ``--wait-subscribers`` readers each for 0.2 s.

        Matching is two-sided: a reader this side has matched may not have matched this publisher
        yet, and would drop what comes before (the plant's start-up rule, :mod:`sdfric_ros.ros.plant`).
        """
        n = self.args.wait_subscribers
        if n <= 0:
            return
        deadline = time.monotonic() + self.args.wait_timeout
        watched = [p for t, p in self.pubs.items() if self.bag.topics[t].msgtype == JOINT_STATE] or \
            list(self.pubs.values())
        since = None
        while not stop.is_set():
            now = time.monotonic()
            if all(p.get_subscription_count() >= n for p in watched):
                since = now if since is None else since
                if now - since >= 0.2:
                    return
            else:
                since = None
            if now > deadline:
                raise RuntimeFailure(f"fewer than {n} subscribers after {self.args.wait_timeout:g} s")
            stop.wait(0.02)

    def _wait_for_acks(self, stop: StopRequest) -> bool:
        """Whether every reader acknowledged every message within ``--ack-timeout`` (waited in short slices: a
        stop request ends the wait)."""
        from rclpy.duration import Duration
        pending = [*self.pubs.values(), *([self.clock_pub] if self.clock_pub else [])]
        deadline = time.monotonic() + self.args.ack_timeout
        while True:
            pending = [p for p in pending if not p.wait_for_all_acked(Duration(seconds=0.0))]
            left = deadline - time.monotonic()
            if not pending or left <= 0.0 or stop.is_set():
                return not pending
            pending[0].wait_for_all_acked(Duration(seconds=min(left, 0.2)))

    def publish(self, node: Node, stop: StopRequest) -> int:
        """Publish every message in receive-time order with the recorded spacing / ``--rate``; 130 if stopped."""
        self._wait_for_subscribers(stop)
        streams = [[(ts, i, t, d) for i, (ts, d) in enumerate(self.bag.messages[t])] for t in self.topics]
        rate = self.args.rate
        wall0 = time.monotonic()
        bag0 = last_clock = None
        interrupted = False
        for ts, _, topic, data in heapq.merge(*streams):
            if stop.is_set():
                interrupted = True
                break
            if bag0 is None:
                bag0 = ts
            if rate > 0.0:
                due = wall0 + (ts - bag0) * 1e-9 / rate
                while not stop.is_set() and due - time.monotonic() > 0.0:
                    stop.wait(min(due - time.monotonic(), 0.1))
            if self.clock_pub is not None and ts != last_clock:
                self.clock_msg.clock.sec, self.clock_msg.clock.nanosec = divmod(ts, 10**9)
                self.clock_pub.publish(self.clock_msg)
                last_clock = ts
            self.pubs[topic].publish(data)
            self.sent += 1
        acked = self._wait_for_acks(stop)
        interrupted = interrupted or stop.is_set()  # a stop during the acknowledgement wait too
        readers = {t: p.get_subscription_count() for t, p in self.pubs.items()}
        if acked:
            delivery = "every one acknowledged by every reader"
        elif interrupted:
            delivery = "stopped before every reader acknowledged every one"
        else:
            delivery = f"NOT all acknowledged within {self.args.ack_timeout:g} s (a reader left or lags)"
        print(f"{PROG}: published {self.sent} messages from {self.bag.path}; {delivery}; readers per topic: "
              + ", ".join(f"{t} {n}" for t, n in readers.items()), file=sys.stderr)
        if not acked and not interrupted:
            return 1
        return 130 if interrupted else 0


def main(argv: Sequence[str] | None = None) -> int:
    job = Replay()
    return run(PROG, job.build, sys.argv if argv is None else [PROG, *argv], body=job.publish, prepare=job.prepare)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
