"""Topic names and types of the FollowMe system, in one place.

Per-vehicle topics live under ``/uav{id}/``.  The node-relative names (no leading slash) are
what nodes create, so a namespace and remaps place them.

Vehicle interface (the same from the sim node and from the MAVLink bridge):

=================  =====================================  ===========================================
name               type                                    meaning
=================  =====================================  ===========================================
odom               nav_msgs/msg/Odometry                   ENU pose/twist, frame ``map``, child
                                                           ``uav{id}/base_link``
fix                sensor_msgs/msg/NavSatFix               WGS84 position
setpoint           trajectory_msgs/msg/MultiDOFJointTrajectory  one point: transforms[0] = position +
                                                           yaw (ENU quaternion); velocities[0] = ENU
                                                           velocity feed-forward, or no velocities
                                                           for position only
cmd/arm            std_msgs/msg/Bool                       arm (true) / disarm (false)
cmd/takeoff        std_msgs/msg/Float64                    take off to this altitude (m above origin)
cmd/land           std_msgs/msg/Empty                      land in place
cmd/mode           std_msgs/msg/String                     GUIDED, LOITER, BRAKE, RTL, LAND
cmd/params         std_msgs/msg/String                     JSON {ArduCopter name: value}, firmware units (PARAM_SET)
rc                 sensor_msgs/msg/Joy                     pilot sticks (axes −1..1; buttons = PWM µs)
vehicle_status     std_msgs/msg/String                     JSON: mode, armed, landed, link_ok
=================  =====================================  ===========================================

Protocol: ``protocol_tx`` (what this UAV transmits) and ``protocol_rx`` (what it hears), both
std_msgs/msg/UInt8MultiArray carriers.  On a real swarm they are remapped onto the shared radio
topics :data:`DOWNLINK` (master → slaves broadcast) and :data:`UPLINK` (slaves → master); in
simulation the sim node is the medium between every ``/uav{id}/protocol_tx`` and ``protocol_rx``.
``fm_state`` (std_msgs/msg/String, latched) is the protocol state machine's state; the master's
``formation`` (std_msgs/msg/String JSON, latched) the formation it flies (revision, formation,
distance_m, slots: the slave id of each slot or null, lost: the slaves reported lost), published at
setup and at every change.

Transforms (:mod:`followme_msgs_py.tf`): :data:`TF` carries ``map`` → ``uav{id}/base_link`` of every
vehicle (the pose of its ``odom``), :data:`TF_STATIC` ``uav{id}/base_link`` → ``uav{id}/gps``.
"""
from __future__ import annotations

ODOM = "odom"
FIX = "fix"
SETPOINT = "setpoint"
CMD_ARM = "cmd/arm"
CMD_TAKEOFF = "cmd/takeoff"
CMD_LAND = "cmd/land"
CMD_MODE = "cmd/mode"
CMD_PARAMS = "cmd/params"
RC = "rc"
VEHICLE_STATUS = "vehicle_status"
PROTOCOL_TX = "protocol_tx"
PROTOCOL_RX = "protocol_rx"
FM_STATE = "fm_state"
FORMATION = "formation"

DOWNLINK = "/followme/downlink"
UPLINK = "/followme/uplink"
ORIGIN = "/followme/origin"
MISSION = "/followme/mission"
CLOCK = "/clock"
TF = "/tf"
TF_STATIC = "/tf_static"

TYPES = {
    ODOM: "nav_msgs/msg/Odometry",
    FIX: "sensor_msgs/msg/NavSatFix",
    SETPOINT: "trajectory_msgs/msg/MultiDOFJointTrajectory",
    CMD_ARM: "std_msgs/msg/Bool",
    CMD_TAKEOFF: "std_msgs/msg/Float64",
    CMD_LAND: "std_msgs/msg/Empty",
    CMD_MODE: "std_msgs/msg/String",
    RC: "sensor_msgs/msg/Joy",
    VEHICLE_STATUS: "std_msgs/msg/String",
    PROTOCOL_TX: "std_msgs/msg/UInt8MultiArray",
    PROTOCOL_RX: "std_msgs/msg/UInt8MultiArray",
    FM_STATE: "std_msgs/msg/String",
    FORMATION: "std_msgs/msg/String",
    ORIGIN: "sensor_msgs/msg/NavSatFix",
    MISSION: "std_msgs/msg/String",
    CLOCK: "rosgraph_msgs/msg/Clock",
    DOWNLINK: "std_msgs/msg/UInt8MultiArray",
    UPLINK: "std_msgs/msg/UInt8MultiArray",
    TF: "tf2_msgs/msg/TFMessage",
    TF_STATIC: "tf2_msgs/msg/TFMessage",
}


def ns(uav_id: int) -> str:
    """Namespace of a vehicle: ``/uav{id}``."""
    return f"/uav{int(uav_id)}"


def uav_topic(uav_id: int, name: str) -> str:
    """Absolute topic of a per-vehicle name, e.g. ``/uav3/odom``."""
    return f"{ns(uav_id)}/{name}"


def type_of(topic: str) -> str:
    """ROS type of an absolute or relative FollowMe topic name."""
    if topic in TYPES:
        return TYPES[topic]
    rel = topic.split("/", 2)[2] if topic.startswith("/uav") else topic
    return TYPES[rel]
