"""Hand-written CDR for String and the setpoint type decodes with rclpy to the same values."""
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from followme_msgs_py.bag.cdr import encode_setpoint, encode_string


def test_string_matches_rclpy():
    assert encode_string("follow_me") == serialize_message(String(data="follow_me"))


@pytest.mark.parametrize("velocity", [None, (1.5, -2.0, 0.25)])
def test_setpoint_round_trips_through_rclpy(velocity):
    raw = encode_setpoint(12_500_000_001, "map", (10.0, -3.0, 20.0), (0.0, 0.0, 0.6, 0.8), velocity)
    msg = deserialize_message(raw, MultiDOFJointTrajectory)
    assert msg.header.stamp.sec == 12 and msg.header.stamp.nanosec == 500_000_001
    assert msg.header.frame_id == "map" and list(msg.joint_names) == []
    (pt,) = msg.points
    t = pt.transforms[0]
    assert (t.translation.x, t.translation.y, t.translation.z) == (10.0, -3.0, 20.0)
    assert (t.rotation.z, t.rotation.w) == (0.6, 0.8)
    if velocity is None:
        assert len(pt.velocities) == 0
    else:
        v = pt.velocities[0].linear
        assert (v.x, v.y, v.z) == velocity
    assert len(pt.accelerations) == 0
    # same length as rclpy's own encoding of the same message
    assert len(serialize_message(msg)) == len(raw)
