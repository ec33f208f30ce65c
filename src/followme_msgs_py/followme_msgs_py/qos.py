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
* **fm_state** (protocol state names): reliable, transient local, keep last 32, so a late
  subscriber (a recorder in another process) still gets every transition.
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
# Every state change kept for late joiners (a recorder in another process may match after the
# first changes): reliable, transient local, deep enough for a whole flight's transitions.
FM_STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=32,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


# A follower's receive queue: the setup profile, deep enough that a burst of junk or hostile frames
# (each refused in tens of µs) cannot push a genuine one out of the history before its callback runs.
DOWNLINK_RX_QOS = QoSProfile(history=SETUP_QOS.history, depth=256, reliability=SETUP_QOS.reliability,
                             durability=SETUP_QOS.durability)


def uplink_rx_qos(n_slaves: int) -> QoSProfile:
    """The master's receive queue on the shared uplink: the setup profile, deep enough for one
    burst of every slave's Hello and Ready (2 per slave), or keep-last would drop all but the
    last few slaves of each burst and setup would never complete."""
    return QoSProfile(history=SETUP_QOS.history, depth=max(SETUP_QOS.depth, 2 * max(n_slaves, 0) + 10),
                      reliability=SETUP_QOS.reliability, durability=SETUP_QOS.durability)


def recorder_qos(offered: QoSProfile, depth: int = 1000) -> QoSProfile:
    """A recorder's subscription: the offered reliability and durability (so it matches every
    publisher), with a deep queue so a busy recorder drops nothing."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(offered.depth, depth),
                      reliability=offered.reliability, durability=offered.durability)


# tf2's own profiles (tf2_ros' broadcasters): /tf reliable, keep last 100, volatile; /tf_static
# reliable, keep last 1, transient local (one message holds every static transform).
TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
TF_STATIC_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
