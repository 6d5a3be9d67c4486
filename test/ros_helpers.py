"""Helpers for the ROS integration tests: isolated environments and small publisher/subscriber processes.

Every ROS process gets ``ROS_DOMAIN_ID`` in 40..69 (this suite's range on shared machines) and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

VENV = Path(sys.prefix)


def ros_env(domain: int) -> dict[str, str]:
    """The environment of a ROS process of one test graph (each test its own domain, 40..69)."""
    if not 40 <= domain <= 69:
        raise ValueError(f"ROS_DOMAIN_ID {domain} is outside this suite's range 40..69")
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    prefix = env.get("AMENT_PREFIX_PATH", "")
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(p for p in (str(VENV), prefix) if p)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def rclpy_available() -> bool:
    try:
        import rclpy  # noqa: F401
        import sensor_msgs.msg  # noqa: F401
    except Exception:  # noqa: BLE001
        return False
    return True


#: Publishes N JointStates (stamps k * dt, positions from a formula) once a subscriber matched, then
#: waits until every one is acknowledged.  argv: N dt
PUBLISHER = r'''
import sys, time, math
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from sensor_msgs.msg import JointState
n, dt = int(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("test_publisher")
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(10, n), reliability=ReliabilityPolicy.RELIABLE)
pub = node.create_publisher(JointState, "/joint_states", qos)
while pub.get_subscription_count() < 1:
    time.sleep(0.02)
time.sleep(0.3)
for k in range(n):
    m = JointState()
    t = k * dt
    m.header.stamp.sec = int(t)
    m.header.stamp.nanosec = int(round((t - int(t)) * 1e9))
    m.name = ["disk_joint"]
    m.position = [0.4 * math.cos(40.0 * t)]
    m.velocity = [-16.0 * math.sin(40.0 * t)]
    m.effort = [float(k)]
    pub.publish(m)
    if k % 50 == 49:
        time.sleep(0.002)
ok = pub.wait_for_all_acked(rclpy.duration.Duration(seconds=30))
print("published", n, "acked", ok, flush=True)
node.destroy_node()
rclpy.shutdown()
'''

#: Counts JointStates on /joint_states until N arrived (or stdin closes); prints the count and the
#: efforts and stamps seen.  argv: N
SUBSCRIBER = r'''
import sys, signal, json
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from rosgraph_msgs.msg import Clock
n = int(sys.argv[1])
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = rclpy.create_node("test_subscriber")
got, clocks = [], []
stop = []
signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE)
def on_joint_state(m):
    got.append((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m.position[0]))
node.create_subscription(JointState, "/joint_states", on_joint_state, qos)
node.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), qos)
print("ready", flush=True)
ex = SingleThreadedExecutor(); ex.add_node(node)
while len(got) < n and not stop:
    ex.spin_once(timeout_sec=0.05)
monotonic = all(a <= b for a, b in zip(clocks, clocks[1:]))
print(json.dumps({"count": len(got), "stamps": [g[0] for g in got], "positions": [g[1] for g in got],
                  "clocks": len(clocks), "clock_monotonic": monotonic}), flush=True)
node.destroy_node(); rclpy.shutdown()
'''
