"""QoS profiles of every FollowMe topic, defined once.

Reasoning:

* **Coordinates** are a stream where only the newest value matters and a late one is worse than
  none (the paper's slaves act on each as it comes): best effort, keep last 1, volatile.
  Retransmitting an old position over a lossy radio would only add delay.
* **Setup messages** (Hello, TakeOff, Ready, Land) are repeated periodically by their senders,
  as the paper's talker threads do, so losing one copy is harmless: best effort, keep last 10
  (a burst of several slaves' Hellos fits), volatile.  Reliability comes from repetition, which
  also works over a real radio where DDS reliability would flood the channel with NACKs.
* **Vehicle state** (odom, fix, rc): sensor data, best effort, keep last 5.
* **Setpoints and commands** on the companion-computer link are local: reliable, keep last 1/10.
* **Mission origin** ``/followme/origin``: reliable, transient local, depth 1 (latched), so late
  joiners get it.
* **/clock**: best effort keep last 1 would let a subscriber miss a tick: reliable, keep last 1.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

COORDINATES_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
SETUP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
PROTOCOL_QOS = SETUP_QOS  # one topic carries every type; sized for the bursty setup phase
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                       reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
SETPOINT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
ORIGIN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
