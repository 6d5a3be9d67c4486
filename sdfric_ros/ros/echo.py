"""The raw rclpy reference of ``sdfric bench ros``: a ping-pong with the loop's message types.

``python -m sdfric_ros.ros.echo [--objects]`` answers every ``/sdfric_ping``
JointState with a Float64MultiArray on ``/sdfric_pong`` (reliable, keep-last
1000, the EventsExecutor driven by ``spin_once``: what the nodes use).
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


def main(argv: Sequence[str] | None = None) -> int:
    from sdfric_ros.ros.runtime import run
    args = list(sys.argv if argv is None else argv)
    objects = "--objects" in args
    return run("sdfric_echo", lambda a: _echo_node(objects), [a for a in args if a != "--objects"])


def ping_pong(n: int, *, in_process: bool = False, objects: bool = False, log_dir: str | Path,
              timeout: float = 120.0) -> float:
    """Round trips per second: ping (JointState) -> echo -> pong (Float64MultiArray) -> the next ping."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from sdfric_ros.bags.cdr import decode_float64_array, joint_state_encoder
    from sdfric_ros.ros import harness
    from sdfric_ros.ros.runtime import RELIABLE, make_executor
    with harness.allocate_domain() as domain:
        proc = None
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
            ping = rclpy.create_node("sdfric_ping", context=context)
            nodes.append(ping)
            pub = ping.create_publisher(JointState, PING, RELIABLE)
            encode = joint_state_encoder(("disk_joint",), nanoseconds=True)
            count = [0]
            warm = [False]  # a warm-up round trip came back (warm-up pings carry -1 and are ignored after)

            def send(k: int) -> None:
                if objects:
                    msg = JointState(name=["disk_joint"], position=[float(k)], velocity=[0.0], effort=[0.0])
                    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k, 1_000_000_000)
                    pub.publish(msg)
                else:
                    pub.publish(encode(k, (float(k),), (0.0,), (0.0,)))

            def on_pong(data) -> None:
                value = data.data[0] if objects else decode_float64_array(data)[0]
                if value < 0.0:  # a warm-up round trip
                    warm[0] = True
                    return
                count[0] += 1
                if count[0] < n:
                    send(count[0])
            ping.create_subscription(Float64MultiArray, PONG, on_pong, RELIABLE, raw=not objects)
            for node in nodes:
                executor.add_node(node)
            deadline = time.monotonic() + timeout
            while not warm[0]:  # until both directions are matched and one message went round
                if time.monotonic() > deadline or (proc is not None and proc.popen.poll() is not None):
                    raise RuntimeError("the echo did not answer: " + (proc.output()[-300:] if proc else ""))
                if pub.get_subscription_count():
                    send(-1) if not objects else pub.publish(JointState(name=["disk_joint"], position=[-1.0]))
                executor.spin_once(timeout_sec=0.05)
            t0 = time.perf_counter()
            send(0)
            while count[0] < n:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"ping-pong lost after {count[0]} round trips")
                executor.spin_once(timeout_sec=0.05)
            return n / (time.perf_counter() - t0)
        finally:
            executor.shutdown()
            for node in nodes:
                node.destroy_node()
            rclpy.shutdown(context=context)
            if proc is not None:
                proc.terminate()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
