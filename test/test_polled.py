"""The polled subscription: matched and listed under its node, never waited on by an executor, every message
taken in order by ``take_all``."""

from __future__ import annotations

import time

import pytest

from ros_helpers import rclpy_available

pytestmark = pytest.mark.skipif(not rclpy_available(), reason="rclpy not installed")


@pytest.mark.parametrize("kind", ["events", "single"])
def test_a_polled_subscription_is_never_called_back_and_takes_every_message_in_order(domain, kind):
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState

    from sdfric_ros.bags.joint_reader import JointReader
    from sdfric_ros.ros.polled import PolledSubscription
    from sdfric_ros.ros.runtime import RELIABLE, RELIABLE_ALL, make_executor

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    reader_node = rclpy.create_node("polled_reader", context=context)
    writer_node = rclpy.create_node("polled_writer", context=context)
    called_back: list[bytes] = []
    polled = PolledSubscription(reader_node, JointState, "/polled_states", RELIABLE_ALL, called_back.append)
    publisher = writer_node.create_publisher(JointState, "/polled_states", RELIABLE)
    executor = make_executor(context, kind)
    executor.add_node(reader_node)
    executor.add_node(writer_node)
    try:
        assert polled.polled
        listed = writer_node.get_subscriptions_info_by_topic("/polled_states")
        assert [info.node_name for info in listed] == ["polled_reader"]
        deadline = time.monotonic() + 60.0
        while publisher.get_subscription_count() < 1 or polled.get_publisher_count() < 1:
            assert time.monotonic() < deadline, "the polled subscription never matched"
            executor.spin_once(timeout_sec=0.01)
        count = 3000
        for i in range(count):
            publisher.publish(JointState(name=["j"], position=[float(i)]))
        taken: list[bytes] = []
        while len(taken) < count:
            assert time.monotonic() < deadline, f"{len(taken)} of {count} taken"
            executor.spin_once(timeout_sec=0.01)  # the executor runs: it must not take them itself
            taken.extend(polled.take_all(limit=500))
        reader = JointReader("j")
        assert [reader.read(data).position for data in taken] == [float(i) for i in range(count)]
        assert called_back == []
        assert polled.take_all() == []
    finally:
        executor.shutdown()  # the nodes' order (ros/runtime.run): the executor first
        polled.destroy()
        assert not polled.polled and polled.take_all() == []
        assert list(reader_node.subscriptions) == []
        reader_node.destroy_node()
        writer_node.destroy_node()
        context.try_shutdown()
