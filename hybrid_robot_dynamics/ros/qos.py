"""The interface's topic declarations (:mod:`..interface`) as rclpy endpoints: QoS profiles
and message classes."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..interface import QosSpec, Topic


def profile(qos: QosSpec | Topic) -> QoSProfile:
    """The rclpy ``QoSProfile`` of a QoS declaration (or of a topic's): keep last ``depth``,
    reliable or best effort, volatile or transient local."""
    if isinstance(qos, Topic):
        qos = qos.qos
    return QoSProfile(
        depth=qos.depth, history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if qos.transient_local
                    else DurabilityPolicy.VOLATILE))


def endpoint(topic: Topic) -> tuple[type, str, QoSProfile]:
    """``(message class, name, QoS profile)`` of a declared topic, the arguments of
    ``create_publisher`` / ``create_subscription`` (the class found through the ament index,
    :func:`..msgtypes.message_class`)."""
    from ..msgtypes import message_class
    return message_class(topic.type), topic.name, profile(topic)
