"""/tf and /tf_static: tf2_msgs/msg/TFMessage CDR read by independent decoders, and recorded in bags."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from bridge_harness import bridge_on_sim_endpoint

from followme_msgs_py import tf, topics
from followme_msgs_py.bag.schemas import SHIPPED_SHARE, message_definition, type_hash


def _rosbags():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def test_vehicle_tf_decodes_with_rosbags_as_the_odometry_pose():
    pos = np.array([[1.0, 2.0, 3.0], [-4.5, 5.25, 20.0], [7.0, -8.0, 9.0]])
    heading = np.array([0.0, math.pi / 2, 3.5])  # compass: north, east, ...
    ids = [0, 1, 12]  # names of different lengths: alignment changes between transforms
    msg = _rosbags().deserialize_cdr(tf.vehicle_tf(1_234_567_890_123, ids, pos, heading), "tf2_msgs/msg/TFMessage")
    assert len(msg.transforms) == 3
    for k, tr in enumerate(msg.transforms):
        assert (tr.header.stamp.sec, tr.header.stamp.nanosec) == (1234, 567_890_123)
        assert tr.header.frame_id == "map" and tr.child_frame_id == f"uav{ids[k]}/base_link"
        t, q = tr.transform.translation, tr.transform.rotation
        assert (t.x, t.y, t.z) == tuple(pos[k])
        yaw_enu = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        assert math.isclose(math.remainder(yaw_enu - (math.pi / 2 - heading[k]), 2 * math.pi), 0.0, abs_tol=1e-12)


def test_pose_and_static_tf_decode_with_rosbags():
    ts = _rosbags()
    m = ts.deserialize_cdr(tf.vehicle_pose_tf(5, 7, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3, 0.927)), "tf2_msgs/msg/TFMessage")
    (tr,) = m.transforms
    assert tr.child_frame_id == "uav7/base_link"
    assert (tr.transform.rotation.x, tr.transform.rotation.w) == (0.1, 0.927)
    s = ts.deserialize_cdr(tf.static_tf([0, 1, 10]), "tf2_msgs/msg/TFMessage")
    assert [(t.header.frame_id, t.child_frame_id) for t in s.transforms] == [
        (f"uav{i}/base_link", f"uav{i}/gps") for i in (0, 1, 10)]
    assert all(t.transform.rotation.w == 1.0 and t.transform.translation.x == 0.0 for t in s.transforms)


def test_batch_encoder_rows_equal_single_messages():
    rng = np.random.default_rng(1)
    pos, head = rng.normal(size=(4, 11, 3)), rng.uniform(0, 2 * math.pi, (4, 11))
    stamps = np.array([0, 10**9, 2 * 10**9 + 7, 3 * 10**9])
    rows = tf.vehicle_tf_batch(stamps, range(11), pos, head)
    for t in range(4):
        assert rows[t].tobytes() == tf.vehicle_tf(int(stamps[t]), range(11), pos[t], head[t])


def test_shipped_definition_and_hash_are_tf2_msgs_own():
    """The hash shipped for tf2_msgs/msg/TFMessage is the one rosbags computes from the definition."""
    assert type_hash(tf.TF_TYPE) == _rosbags().hash_rihs01("tf2_msgs/msg/TFMessage")
    assert message_definition(tf.TF_TYPE).startswith("geometry_msgs/TransformStamped[] transforms\n")
    shipped = json.loads((SHIPPED_SHARE / "tf2_msgs/msg/TFMessage.json").read_text())
    assert shipped["type_description_msg"]["type_description"]["type_name"] == tf.TF_TYPE


def decode_topic(bag, topic):
    """(log_time_ns, decoded message) of ``topic``, through mcap_ros2's decoder (the schema text
    in the bag, as Foxglove decodes)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(bag, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(m.log_time, d) for _s, _c, m, d in reader.iter_decoded_messages(topics=[topic])]


def assert_tf_matches_odometry(bag, n):
    from followme_msgs_py.bag import BagReader

    with BagReader(bag) as r:
        assert r.topics[topics.TF].msgtype == tf.TF_TYPE and r.topics[topics.TF].type_hash == type_hash(tf.TF_TYPE)
        odom = r.odometry_arrays(r"/uav[0-9]+/odom")
    (static,) = [d for _t, d in decode_topic(bag, topics.TF_STATIC)]
    assert {(t.header.frame_id, t.child_frame_id) for t in static.transforms} == {
        (f"uav{i}/base_link", f"uav{i}/gps") for i in range(n)}
    seen = 0
    for log_ns, msg in decode_topic(bag, topics.TF):
        for tr in msg.transforms:
            assert tr.header.frame_id == "map"
            uid = int(tr.child_frame_id.split("/")[0][3:])
            o = odom[f"/uav{uid}/odom"]
            k = int(np.searchsorted(o.t_ns, log_ns))
            assert o.t_ns[k] == log_ns, "a /tf transform without an odom at the same time"
            t, q = tr.transform.translation, tr.transform.rotation
            assert (t.x, t.y, t.z) == pytest.approx((o.x[k], o.y[k], o.z[k]), abs=1e-9)
            assert (q.z, q.w) == pytest.approx((o.qz[k], o.qw[k]), abs=1e-9)
            seen += 1
    assert seen == sum(len(o) for o in odom.values())  # every odometry pose is on /tf


def test_batch_flight_records_tf_of_every_odometry(tmp_path):
    from followme_sim.batch import run_batch
    from followme_sim.mission import Mission

    bag = tmp_path / "b.mcap"
    run_batch(Mission(uavs=3, duration_s=5.0, formation="linear"), bag, progress=False)
    assert_tf_matches_odometry(bag, 3)


@pytest.mark.ros
def test_mavlink_bridge_puts_each_odometry_pose_on_tf():
    """The bridge's /tf bytes (through its tap, as a launcher's recorder gets them) carry the pose of
    the Odometry it publishes, and its /tf_static comes once, first."""
    from nav_msgs.msg import Odometry

    from followme_msgs_py.qos import STATE_QOS

    tapped, odoms = [], []
    with bridge_on_sim_endpoint(1) as rig:
        rig.bridge.bridge.tap = lambda topic, t_ns, data: tapped.append((topic, t_ns, data))
        rig.probe.create_subscription(Odometry, "/uav1/odom", odoms.append, STATE_QOS)
        rig.step_until(lambda: len(odoms) >= 5, 30)
        assert len(odoms) >= 5
        ts = _rosbags()
        assert [t for t, _n, _d in tapped].count(topics.TF_STATIC) == 1 and tapped[0][0] == topics.TF_STATIC
        (st,) = ts.deserialize_cdr(tapped[0][2], tf.TF_TYPE).transforms
        assert (st.header.frame_id, st.child_frame_id) == ("uav1/base_link", "uav1/gps")
        by_stamp = {}
        for topic, t_ns, data in tapped[1:]:
            assert topic == topics.TF
            (tr,) = ts.deserialize_cdr(data, tf.TF_TYPE).transforms
            assert tr.header.stamp.sec * 10**9 + tr.header.stamp.nanosec == t_ns
            by_stamp[t_ns] = tr
        for o in odoms:
            tr = by_stamp[o.header.stamp.sec * 10**9 + o.header.stamp.nanosec]
            assert (tr.header.frame_id, tr.child_frame_id) == (o.header.frame_id, o.child_frame_id)
            p, q = o.pose.pose.position, o.pose.pose.orientation
            t = tr.transform.translation
            assert (t.x, t.y, t.z) == (p.x, p.y, p.z)
            assert (tr.transform.rotation.z, tr.transform.rotation.w) == (q.z, q.w)
