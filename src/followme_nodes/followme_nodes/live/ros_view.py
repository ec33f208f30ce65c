"""The live view of a running flight: a node that hears the swarm's topics and feeds a
:class:`~.model.SwarmView`, and a wall-clock timer that sends its frames to a :class:`~.server.LiveServer`.

Subscriptions (raw CDR, the FollowMe QoS of :mod:`followme_msgs_py.qos`): ``/uav{i}/odom`` and
``/uav{i}/fm_state`` of every vehicle, the master's ``protocol_tx`` and each slave's ``protocol_rx``.
Times are the node's clock (sim time under ``use_sim_time``).  In the ROS engine's vehicle blocks
(large swarms, their own DDS domains) the followers' topics are not on this node's domain: the view
then shows the vehicles of the main domain only.
"""
from __future__ import annotations

from typing import Any

from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String, UInt8MultiArray

from followme_msgs_py import qos, topics

from .model import SwarmView
from .server import LiveServer


class LiveNode(Node):
    """Feeds the live view of ``uavs`` vehicles (0 = the master) from the ROS graph."""

    def __init__(self, uavs: int, server: LiveServer, period_s: float = 0.1, node_name: str = "followme_live",
                 **kwargs: Any) -> None:
        kwargs.setdefault("parameter_overrides", [Parameter("use_sim_time", value=True)])
        super().__init__(node_name, **kwargs)

        self.server = server
        self.view = SwarmView(master=0)
        for i in range(uavs):
            wanted = [(topics.ODOM, Odometry, qos.STATE_QOS), (topics.FM_STATE, String, qos.FM_STATE_QOS),
                      (topics.PROTOCOL_TX if i == 0 else topics.PROTOCOL_RX, UInt8MultiArray, qos.PROTOCOL_QOS)]
            for name, cls, profile in wanted:
                topic = topics.uav_topic(i, name)
                self.create_subscription(cls, topic, lambda data, t=topic: self._on(t, data), profile, raw=True)
        self.create_timer(period_s, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on(self, topic: str, data: bytes) -> None:
        self.view.feed(topic, self.get_clock().now().nanoseconds, data)

    def publish(self) -> None:
        """Send the current frame (nothing before the first odometry)."""
        if self.view.pos:
            self.server.publish(self.view.frame())
