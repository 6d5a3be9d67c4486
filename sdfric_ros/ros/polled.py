"""A subscription that no executor waits on: its messages queue in the middleware until taken in a batch.

A reader that may lag by a fraction of a second (the monitor's ``/joint_states``) does
not need a wake-up, a wait-set pass and a Python callback per message: on this 2-core
machine those cost the three-process loop a large part of its rate, because the
monitor's process competes with the plant and the controller for the CPU.
:class:`PolledSubscription` is a regular rclpy subscription (matched, counted in the
graph under its node's name, reliable keep-all so nothing is lost while it waits) that
is kept out of the node's list of subscriptions, so neither the SingleThreadedExecutor
nor the EventsExecutor waits on it; :meth:`PolledSubscription.take_all` takes what has
arrived, in order, from a timer.

What waits is bounded by the middleware: Fast DDS keeps at most 5,000 samples for a
keep-all reader (its default resource limit). What does not fit stays with a reliable
writer that still holds it and is re-sent once taken (measured: a reader not taken from
for 6 s received all of 20,000 from a writer keeping 100,000, and 6,000 from one keeping
1000), so the loop's writers keep 100,000 (``runtime.RELIABLE_DEEP``).

rclpy has no public "subscription without callback": the subscription is created by
``Node.create_subscription`` and then removed from ``Node._subscriptions`` (rclpy 7, Jazzy).
On an rclpy without that list it stays an ordinary subscription whose callback
receives each message (``fallback``), so the caller's code path is the same either way.
"""

from __future__ import annotations

from typing import Callable

from rclpy.node import Node
from rclpy.qos import QoSProfile

__all__ = ["POLL_PERIOD", "PolledSubscription"]

#: How often a polled subscription is taken from [s]: Fast DDS holds 5,000 samples for a keep-all reader,
#: so this takes them all as they come up to 250,000 messages/s.
POLL_PERIOD = 0.02


class PolledSubscription:
    """Serialized messages of ``topic`` taken in batches with :meth:`take_all` instead of one callback each.

    Parameters
    ----------
    node : rclpy.node.Node
        The node the subscription belongs to (the graph lists it under this node's name).
    msg_type : type
        The message class (the bytes are not deserialized).
    topic : str
        The topic name.
    qos : rclpy.qos.QoSProfile
        Its QoS; keep-all reliable, so messages wait in the middleware (and in their reliable writer).
    fallback : callable
        Called with each message's bytes when this rclpy keeps no removable subscription list
        (the subscription then is an ordinary one).
    """

    def __init__(self, node: Node, msg_type: type, topic: str, qos: QoSProfile,
                 fallback: Callable[[bytes], None]) -> None:
        self._node = node
        self.subscription = node.create_subscription(msg_type, topic, fallback, qos, raw=True)
        listed = getattr(node, "_subscriptions", None)
        self.polled = isinstance(listed, list) and self.subscription in listed
        if self.polled:
            listed.remove(self.subscription)  # no executor waits on it from now on

    def take_all(self, limit: int = 100_000) -> list[bytes]:
        """The messages that have arrived, oldest first (at most ``limit``); empty when not polled."""
        if not self.polled:
            return []
        sub = self.subscription
        taken: list[bytes] = []
        with sub.handle:
            take = sub.handle.take_message
            while len(taken) < limit:
                message = take(sub.msg_type, True)
                if message is None:
                    break
                taken.append(message[0])
        return taken

    def get_publisher_count(self) -> int:
        """The matched publishers (as ``Subscription.get_publisher_count``)."""
        return self.subscription.get_publisher_count()

    def destroy(self) -> None:
        """Destroy the subscription (before its node, which does not list it): handed back to the node, which
        destroys it and its QoS event handlers its own way and wakes its executor."""
        if self.polled:
            self.polled = False
            self._node._subscriptions.append(self.subscription)
        self._node.destroy_subscription(self.subscription)
