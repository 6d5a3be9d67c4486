"""The raw rclpy reference of ``sdfric bench ros``: a ping-pong with the loop's message types.

``python -m sdfric_ros.ros.echo [--objects]`` answers every ``/sdfric_ping``
JointState with a Float64MultiArray on ``/sdfric_pong`` (reliable, keep-last
1000, the EventsExecutor in ``spin_until_future_complete``: what the nodes use).
:func:`ping_pong` measures the round trips per second from a ping node that
publishes the next ping from the pong's callback -- the floor of one lockstep
step, in another process (two processes) or on the same executor (in-process).
By default both sides send serialized bytes, as the nodes do; ``objects``
builds and reads rclpy message objects instead (what a plain rclpy node does).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Sequence

__all__ = ["main", "ping_pong"]

PING, PONG = "/sdfric_ping", "/sdfric_pong"


def _echo_node(objects: bool, context=None):
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from sdfric_ros.bags.cdr import float64_array_encoder
    from sdfric_ros.ros.runtime import RELIABLE
    node = rclpy.create_node("sdfric_echo", context=context)
    pub = node.create_publisher(Float64MultiArray, PONG, RELIABLE)
    if objects:
        def answer(msg) -> None:
            pub.publish(Float64MultiArray(data=[msg.position[0]]))
    else:
        from sdfric_ros.bags.cdr import decode_joint_state
        encode = float64_array_encoder(1)

        def answer(data: bytes) -> None:
            pub.publish(encode(decode_joint_state(data).position[0]))
    node.create_subscription(JointState, PING, answer, RELIABLE, raw=not objects)
    return node


def _listener_node(context=None):
    """A third process's reader of every ping, polled as the monitor polls ``/joint_states``."""
    import rclpy
    from sensor_msgs.msg import JointState

    from sdfric_ros.ros.polled import POLL_PERIOD, PolledSubscription
    from sdfric_ros.ros.runtime import RELIABLE_ALL
    node = rclpy.create_node("sdfric_listener", context=context)
    pings = PolledSubscription(node, JointState, PING, RELIABLE_ALL, lambda data: None)
    node.create_timer(POLL_PERIOD, pings.take_all)
    return node


def main(argv: Sequence[str] | None = None) -> int:
    from sdfric_ros.ros.runtime import run
    args = list(sys.argv if argv is None else argv)
    objects, listener = "--objects" in args, "--listen" in args
    make = _listener_node if listener else (lambda: _echo_node(objects))
    return run("sdfric_echo", lambda a: make(), [a for a in args if a not in ("--objects", "--listen")])


class _Ping:
    """The ping side: sends ping k, and from the pong's callback the next one, until ``n`` came back."""

    def __init__(self, context, n: int, objects: bool) -> None:
        import rclpy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from sdfric_ros.bags.cdr import decode_float64_array, joint_state_encoder
        from sdfric_ros.ros.runtime import RELIABLE
        from rclpy.task import Future
        self.n, self.objects, self.count = n, objects, 0
        self.done = Future()  # completed by the n-th pong
        self.warm = False  # a warm-up round trip came back (warm-up pings carry -1 and are ignored after)
        self._message, self._decode = JointState, decode_float64_array
        self.node = rclpy.create_node("sdfric_ping", context=context)
        self.pub = self.node.create_publisher(JointState, PING, RELIABLE)
        self._encode = joint_state_encoder(("disk_joint",), nanoseconds=True)
        self.node.create_subscription(Float64MultiArray, PONG, self._on_pong, RELIABLE, raw=not objects)

    def send(self, k: int) -> None:
        if self.objects:
            msg = self._message(name=["disk_joint"], position=[float(k)], velocity=[0.0], effort=[0.0])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k, 1_000_000_000)
            self.pub.publish(msg)
        else:
            self.pub.publish(self._encode(k, (float(k),), (0.0,), (0.0,)))

    def send_warm_up(self) -> None:
        if self.objects:
            self.pub.publish(self._message(name=["disk_joint"], position=[-1.0]))
        else:
            self.send(-1)

    def _on_pong(self, data) -> None:
        value = data.data[0] if self.objects else self._decode(data)[0]
        if value < 0.0:  # a warm-up round trip
            self.warm = True
            return
        self.count += 1
        if self.count < self.n:
            self.send(self.count)
        elif not self.done.done():
            self.done.set_result(True)


def ping_pong(n: int, *, in_process: bool = False, objects: bool = False, listener: bool = False,
              log_dir: str | Path, timeout: float = 120.0) -> float:
    """Round trips per second: ping (JointState) -> echo -> pong (Float64MultiArray) -> the next ping.

    ``listener``: a third process reads every ping too (polled, as the monitor reads the states), matched
    before the first timed ping -- what a second reader of the states costs the round trip.
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from sdfric_ros.ros import harness
    from sdfric_ros.ros.runtime import make_executor
    with harness.allocate_domain() as domain:
        proc = listening = None
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain.id, signal_handler_options=SignalHandlerOptions.NO)
        executor = make_executor(context)
        nodes = []
        try:
            if in_process:
                nodes.append(_echo_node(objects, context))
            else:
                argv = [sys.executable, "-m", "sdfric_ros.ros.echo", *(["--objects"] if objects else [])]
                proc = harness.start("echo", argv, harness.ros_env(domain.id), Path(log_dir))
            if listener:
                listening = harness.start("listener", [sys.executable, "-m", "sdfric_ros.ros.echo", "--listen"],
                                          harness.ros_env(domain.id), Path(log_dir))
            readers = 1 + int(listener)
            ping = _Ping(context, n, objects)
            nodes.append(ping.node)
            for node in nodes:
                executor.add_node(node)
            deadline = time.monotonic() + timeout
            # until both directions (and the listener) are matched and one message went round
            while not ping.warm or ping.pub.get_subscription_count() < readers:
                if time.monotonic() > deadline or any(p is not None and p.popen.poll() is not None
                                                      for p in (proc, listening)):
                    raise RuntimeError("the echo did not answer: " + (proc.output()[-300:] if proc else ""))
                if ping.pub.get_subscription_count():
                    ping.send_warm_up()
                executor.spin_once(timeout_sec=0.05)
            t0 = time.perf_counter()
            ping.send(0)
            executor.spin_until_future_complete(ping.done, timeout_sec=max(0.0, deadline - time.monotonic()))
            if ping.count < n:
                raise RuntimeError(f"ping-pong lost after {ping.count} round trips")
            return n / (time.perf_counter() - t0)
        finally:
            executor.shutdown()
            for node in nodes:
                node.destroy_node()
            rclpy.shutdown(context=context)
            for p in (proc, listening):
                if p is not None:
                    p.terminate()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
