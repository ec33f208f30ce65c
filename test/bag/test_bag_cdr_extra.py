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


def test_batch_encoders_equal_the_scalar_ones():
    """The vectorised Clock and NavSatFix encoders give, row by row, the scalar encoders' bytes
    (which are checked against rclpy above), for several frame-id lengths (alignment)."""
    import numpy as np

    from followme_msgs_py.bag.cdr import encode_clock, encode_clock_batch, encode_navsatfix, encode_navsatfix_batch

    stamps = np.array([0, 1, 999_999_999, 1_000_000_000, 1_765_432_109_876_543_210 // 1000], dtype=np.int64)
    rows = encode_clock_batch(stamps)
    assert [r.tobytes() for r in rows] == [encode_clock(int(s)) for s in stamps]
    lat, lon, alt = np.array([39.4, -33.9, 0, 1, 2.5]), np.array([-0.3, 151.2, 0, 3, 4]), np.array([10, 0, -5, 1e3, 7])
    for fid in ("", "g", "uav7/gps", "uav123/gps_x"):
        rows = encode_navsatfix_batch(stamps, fid, lat, lon, alt)
        assert [r.tobytes() for r in rows] == [encode_navsatfix(int(s), fid, a, b, c)
                                               for s, a, b, c in zip(stamps, lat, lon, alt)]


def test_write_batch_reads_back_and_rejects_bad_rows(tmp_path):
    import numpy as np

    from followme_msgs_py.bag import BagError, BagReader, BagWriter
    from followme_msgs_py.bag.cdr import encode_navsatfix_batch

    t = np.arange(5, dtype=np.int64) * 100_000_000
    with BagWriter(str(tmp_path / "b.mcap")) as w:
        for i in range(3):
            w.add_topic(f"/uav{i}/fix", "sensor_msgs/msg/NavSatFix")
        n = w.write_batch([f"/uav{i}/fix" for i in range(3)], t,
                          [encode_navsatfix_batch(t, f"uav{i}/gps", t / 1e9 + i, t * 0.0, t * 0.0) for i in range(3)])
        assert n == 15
        with pytest.raises(BagError, match="unknown topic"):
            w.write_batch(["/nope"], t, [np.zeros((5, 4), np.uint8)])
        with pytest.raises(BagError, match="must be"):
            w.write_batch(["/uav0/fix"], t, [np.zeros((4, 4), np.uint8)])
    with BagReader(str(tmp_path / "b.mcap")) as r:
        got = [(topic, ts, m.latitude, m.header.frame_id) for topic, ts, m in r.messages(["/uav2/fix"])]
    assert [g[1] for g in got] == t.tolist()
    assert [g[2] for g in got] == pytest.approx((t / 1e9 + 2).tolist())
    assert {g[3] for g in got} == {"uav2/gps"}


@pytest.mark.parametrize("with_velocity", [False, True])
def test_setpoint_batch_equals_scalar_and_fanout_reads_back(tmp_path, with_velocity):
    import numpy as np

    from followme_msgs_py.bag import BagError, BagReader, BagWriter
    from followme_msgs_py.bag.cdr import encode_setpoint_batch

    rng = np.random.default_rng(3)
    pos, vel = rng.normal(0, 50, (6, 3)), rng.normal(0, 5, (6, 3))
    q = np.zeros((6, 4))
    yaw = rng.uniform(-3, 3, 6)
    q[:, 2], q[:, 3] = np.sin(yaw / 2), np.cos(yaw / 2)
    rows = encode_setpoint_batch(1_500_000_123, "map", pos, q, vel if with_velocity else None)
    ref = [encode_setpoint(1_500_000_123, "map", pos[j], q[j], vel[j] if with_velocity else None) for j in range(6)]
    assert [r.tobytes() for r in rows] == ref
    topics_ = [f"/uav{j + 1}/setpoint" for j in range(6)]
    with BagWriter(str(tmp_path / "f.mcap")) as w:
        for tp in topics_:
            w.add_topic(tp, "trajectory_msgs/msg/MultiDOFJointTrajectory")
        assert w.write_fanout(topics_, 1_500_000_123, rows) == 6
        assert w.write_fanout(topics_[:2], 1_600_000_000, rows[:2]) == 2
        with pytest.raises(BagError, match="rows must be"):
            w.write_fanout(topics_, 1, rows[:3])
    with BagReader(str(tmp_path / "f.mcap")) as r:
        got = list(r.messages(topics_))
        assert r.topics["/uav1/setpoint"].count == 2 and r.topics["/uav6/setpoint"].count == 1
    first = {tp: m for tp, t, m in got if t == 1_500_000_123}
    for j, tp in enumerate(topics_):
        tr = first[tp].points[0].transforms[0].translation
        assert (tr.x, tr.y, tr.z) == pytest.approx(tuple(pos[j]))
        assert len(first[tp].points[0].velocities) == (1 if with_velocity else 0)


def test_group_encoders_equal_the_per_vehicle_ones():
    import numpy as np

    from followme_msgs_py.bag import BagError
    from followme_msgs_py.bag.cdr import (
        encode_navsatfix_batch,
        encode_navsatfix_group,
        encode_odometry_batch,
        encode_odometry_group,
        same_length_groups,
    )

    names = ["uav7/base_link", "uav42/base_link", "uav3/base_link", "uav100/base_link", "uav55/base_link"]
    groups = same_length_groups(names)
    assert groups == [[0, 2], [1, 4], [3]]
    rng = np.random.default_rng(1)
    t = np.array([0, 5, 1_000_000_001, 7_000_000_000], dtype=np.int64)
    pos, quat = rng.normal(size=(5, 4, 3)), rng.normal(size=(5, 4, 4))
    lin, ang = rng.normal(size=(5, 4, 3)), rng.normal(size=(5, 4, 3))
    for g in groups:
        rows = encode_odometry_group(t, "map", [names[i] for i in g], pos[g], quat[g], lin[g], ang[g])
        for j, i in enumerate(g):
            assert np.array_equal(rows[j], encode_odometry_batch(t, "map", names[i], pos[i], quat[i], lin[i], ang[i]))
    frames = ["uav1/gps", "uav2/gps"]
    lat, lon, alt = rng.normal(size=(2, 4)), rng.normal(size=(2, 4)), rng.normal(size=(2, 4))
    rows = encode_navsatfix_group(t, frames, lat, lon, alt)
    for j in range(2):
        assert np.array_equal(rows[j], encode_navsatfix_batch(t, frames[j], lat[j], lon[j], alt[j]))
    with pytest.raises(BagError, match="one length"):
        encode_odometry_group(t, "map", ["a", "abcdefghijklmnop"], pos[:2])
