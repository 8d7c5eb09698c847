"""The interface's plain-data QoS (:class:`..interface.QosSpec`) as rclpy ``QoSProfile``s."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..interface import QosSpec, Topic


def profile(qos: QosSpec | Topic) -> QoSProfile:
    """The rclpy profile of ``qos`` (a :class:`QosSpec`, or a :class:`Topic`'s): keep last
    ``depth``, reliable or best effort, volatile or transient local."""
    if isinstance(qos, Topic):
        qos = qos.qos
    return QoSProfile(
        depth=qos.depth, history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if qos.transient_local
                    else DurabilityPolicy.VOLATILE))
