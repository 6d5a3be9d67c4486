"""The raw rclpy reference of ``sdfric bench ros``: an echo process and the round-trip rate through it.

``python -m sdfric_ros.ros.echo`` answers every ``/sdfric_ping``
Float64MultiArray on ``/sdfric_pong`` (same QoS and executor as the nodes);
:func:`raw_round_trips` measures publish -> echo process -> subscription
round trips per second from this process: the floor of one lockstep step.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Sequence

from sdfric_ros.ros import harness

__all__ = ["main", "raw_round_trips"]


def _echo_node():
    import rclpy
    from std_msgs.msg import Float64MultiArray

    from sdfric_ros.ros.runtime import RELIABLE
    node = rclpy.create_node("sdfric_echo")
    pub = node.create_publisher(Float64MultiArray, "/sdfric_pong", RELIABLE)
    node.create_subscription(Float64MultiArray, "/sdfric_ping", pub.publish, RELIABLE)
    return node


def main(argv: Sequence[str] | None = None) -> int:
    from sdfric_ros.ros.runtime import run
    return run("sdfric_echo", lambda args: _echo_node(), argv)


def raw_round_trips(n: int, *, log_dir: str | Path, timeout: float = 60.0) -> float:
    """Round trips per second of a bare rclpy publish -> echo process -> subscription loop (same QoS)."""
    from std_msgs.msg import Float64MultiArray

    from sdfric_ros.ros.runtime import RELIABLE
    log_dir = Path(log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    with harness.allocate_domain() as domain:
        collector = harness.Collector(domain.id, name="sdfric_ping")
        proc = harness.start("echo", [sys.executable, "-m", "sdfric_ros.ros.echo"], harness.ros_env(domain.id),
                             log_dir)
        try:
            node = collector.node
            pub = node.create_publisher(Float64MultiArray, "/sdfric_ping", RELIABLE)
            got: list[float] = []
            node.create_subscription(Float64MultiArray, "/sdfric_pong", lambda m: got.append(m.data[0]), RELIABLE)
            # wait until both directions are matched and one message went round
            if not collector.spin_until(lambda: pub.get_subscription_count() > 0 and
                                        node.count_publishers("/sdfric_pong") > 0, timeout, [proc]):
                raise RuntimeError("echo process not discovered: " + proc.output()[-300:])
            while not got:
                pub.publish(Float64MultiArray(data=[-1.0]))
                collector.spin_until(lambda: bool(got), 0.2, [proc])
            got.clear()
            t0 = time.perf_counter()
            for i in range(n):
                pub.publish(Float64MultiArray(data=[float(i)]))
                if not collector.spin_until(lambda: len(got) > i, timeout, [proc]):
                    raise RuntimeError(f"echo lost after {i} round trips")
            return n / (time.perf_counter() - t0)
        finally:
            proc.terminate()
            collector.close()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
