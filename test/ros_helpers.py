"""Helpers for the ROS integration tests: small publisher/subscriber processes (environments:
:func:`sdfric_ros.ros.harness.ros_env` on the ``domain`` fixture's id)."""

from __future__ import annotations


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
