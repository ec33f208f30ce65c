"""BagWriter/BagReader round trips and decoder compatibility (rclpy, mcap-ros2-support, rosbags)."""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

sys.path.insert(0, os.path.dirname(__file__))
from bag_helpers import odom, sample_bag  # noqa: E402

from followme_msgs_py.bag import BagError, BagReader, BagWriter, check_rosbag2_compat, message_definition, type_hash
from followme_msgs_py.bag import _records as R
from followme_msgs_py.bag._scan import scan


def test_roundtrip_topics_counts_mission(tmp_path):
    p = sample_bag(tmp_path / "a.mcap", n=30, mission={"name": "unit", "uavs": 2, "params": {"d": 5.0}})
    with BagReader(p) as r:
        assert r.profile == "ros2"
        assert {t: (i.msgtype, i.count) for t, i in r.topics.items()} == {
            "/uav_01/odom": ("nav_msgs/msg/Odometry", 30), "/uav_02/odom": ("nav_msgs/msg/Odometry", 30)}
        assert r.message_count == 60
        assert r.mission == {"name": "unit", "uavs": 2, "params": {"d": 5.0}}
        msgs = list(r.messages("/uav_01/odom"))
        assert [m.pose.pose.position.x for _, _, m in msgs] == [float(i) for i in range(30)]
        assert msgs[3][1] == 1_300_000_000
        assert r.topics["/uav_01/odom"].type_hash == type_hash("nav_msgs/msg/Odometry")
    assert check_rosbag2_compat(p) == []


def test_rosbag2_metadata_record(tmp_path):
    p = sample_bag(tmp_path / "m.mcap", n=10)
    with BagReader(p) as r:
        md = r.rosbag2_metadata
        recs = r.metadata_records()
    assert recs["rosbag2"]["ROS_DISTRO"] == "jazzy"
    assert md["version"] == 9 and md["storage_identifier"] == "mcap" and md["message_count"] == 20
    assert md["starting_time"]["nanoseconds_since_epoch"] == 1_000_000_000
    assert md["duration"]["nanoseconds"] == 900_000_000
    t = {x["topic_metadata"]["name"]: x for x in md["topics_with_message_count"]}
    assert t["/uav_02/odom"]["message_count"] == 10
    assert t["/uav_02/odom"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    assert t["/uav_02/odom"]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"


def test_schema_text_has_dependencies():
    text = message_definition("nav_msgs/msg/Odometry")
    sep = "\n" + "=" * 80 + "\nMSG: "
    names = [s.split("\n", 1)[0] for s in text.split(sep)[1:]]
    assert names == ["geometry_msgs/PoseWithCovariance", "geometry_msgs/Pose", "geometry_msgs/Point",
                     "geometry_msgs/Quaternion", "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist",
                     "geometry_msgs/Vector3", "std_msgs/Header", "builtin_interfaces/Time"]
    assert text.startswith("# This represents an estimate of a position and velocity")
    assert type_hash("nav_msgs/msg/Odometry") == \
        "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"


def test_decodes_with_mcap_ros2_and_rosbags(tmp_path):
    p = sample_bag(tmp_path / "d.mcap", n=20)
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(p, "rb") as f:
        xs = [d.pose.pose.position.x for _, c, _, d in
              make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=["/uav_02/odom"])]
    assert xs == [float(i) for i in range(20)]
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(p)]) as r:
        conns = [c for c in r.connections if c.topic == "/uav_02/odom"]
        out = [r.deserialize(raw, c.msgtype) for c, _, raw in r.messages(connections=conns)]
        assert r.message_count == 40
    assert [m.pose.pose.position.x for m in out] == [float(i) for i in range(20)]
    assert out[0].header.frame_id == "map" and out[0].child_frame_id == "uav_02/base_link"
    # heading pi/2 (east) -> ENU yaw 0 -> identity quaternion
    assert out[0].pose.pose.orientation.w == pytest.approx(1.0)


def test_odometry_arrays_fast_path(tmp_path):
    p = sample_bag(tmp_path / "o.mcap", n=40)
    with BagReader(p) as r:
        a = r.odometry_arrays(r"/uav_\d+/odom")
    assert set(a) == {"/uav_01/odom", "/uav_02/odom"}
    o1, o2 = a["/uav_01/odom"], a["/uav_02/odom"]
    np.testing.assert_array_equal(o1.x, np.arange(40.0))
    np.testing.assert_array_equal(o1.y, 2 * np.arange(40.0))
    np.testing.assert_array_equal(o1.vx, np.full(40, 1.5))
    np.testing.assert_allclose(o2.heading, np.pi / 2, atol=1e-12)  # compass: east
    np.testing.assert_allclose(o1.heading, np.pi / 2, atol=1e-12)  # identity quaternion = ENU yaw 0 = east
    assert o1.stamp_ns[5] == 5_000_000_000 and o1.t_ns[5] == 1_500_000_000 and o1.t[5] == pytest.approx(0.5)
    assert o1.frame_id == "map" and len(o2) == 40


def test_batch_many_topics_interleaved(tmp_path):
    p = tmp_path / "b.mcap"
    n, v = 300, 4
    t = np.arange(n, dtype=np.int64) * 100_000_000
    pos = np.random.default_rng(1).normal(size=(v, n, 3))
    topics = [f"/uav_{i}/odom" for i in range(v)]
    with BagWriter(p, chunk_size=20_000) as w:
        assert w.write_odometry_batch(topics, t, pos, child_frame_ids=["a", "bb", "ccc", "dddd"]) == n * v
    with BagReader(p) as r:
        a = r.odometry_arrays()
        order = [tp for tp, _, _ in r.raw_messages()][:8]
        assert len(r._summary.chunk_indexes) > 10
    assert order == topics + topics
    for i, tp in enumerate(topics):
        np.testing.assert_array_equal(a[tp].x, pos[i, :, 0])
        np.testing.assert_array_equal(a[tp].t_ns, t)
    assert check_rosbag2_compat(p) == []


def _chunks_on_disk(path) -> int:
    data = Path(path).read_bytes()
    recs, _, _ = scan(data)
    return sum(1 for r in recs if r.op == R.OP_CHUNK)


def test_chunk_flushed_by_size(tmp_path):
    w = BagWriter(tmp_path / "s.mcap", chunk_size=4000, autoflush=False)
    w.add_topic("/o", "nav_msgs/msg/Odometry")
    for i in range(20):
        w.write("/o", i, odom(i))
    assert _chunks_on_disk(tmp_path / "s.mcap") >= 3
    w.close()


def test_chunk_flushed_by_wall_age(tmp_path):
    p = tmp_path / "age.mcap"
    w = BagWriter(p, max_chunk_age_s=0.3)
    w.add_topic("/o", "nav_msgs/msg/Odometry")
    w.write("/o", 1, odom(1))
    assert _chunks_on_disk(p) == 0
    time.sleep(0.8)  # no further write: the autoflush timer must push the chunk
    assert _chunks_on_disk(p) == 1
    w.write("/o", 2, odom(2))
    time.sleep(0.35)
    w.write("/o", 3, odom(3))  # age check on write
    assert _chunks_on_disk(p) == 2
    w.close()


def test_writer_errors(tmp_path):
    with BagWriter(tmp_path / "e.mcap") as w:
        with pytest.raises(BagError, match="unknown topic"):
            w.write_raw("/nope", 0, b"\x00\x01\x00\x00")
        with pytest.raises(BagError, match="offered_qos_profiles"):
            w.add_topic("/q", "std_msgs/msg/Float64", qos_yaml="history: keep_last")
        with pytest.raises(BagError, match="no definition file"):
            w.add_topic("/x", "std_msgs/msg/NoSuchType")
        w.add_topic("/f", "std_msgs/msg/Float64")
        with pytest.raises(BagError, match="already has type"):
            w.add_topic("/f", "std_msgs/msg/UInt8MultiArray")
        with pytest.raises(BagError, match="has type std_msgs/msg/Float64"):
            w.write("/f", 0, odom(0))
        with pytest.raises(BagError, match="JSON"):
            w.write_mission({"bad": object()})
    with pytest.raises(BagError, match="closed"):
        w.add_topic("/g", "std_msgs/msg/Float64")


def test_qos_profile_object(tmp_path):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    with BagWriter(tmp_path / "q.mcap") as w:
        w.add_topic("/be", "std_msgs/msg/Float64",
                    qos_yaml=QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))
    with BagReader(tmp_path / "q.mcap") as r:
        prof = yaml.safe_load(r.topics["/be"].offered_qos_profiles)
    assert prof[0]["reliability"] == "best_effort" and prof[0]["depth"] == 5


def test_reader_errors(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"hello world, not a bag at all" * 3)
    with pytest.raises(BagError, match="not an mcap file"):
        BagReader(bad)
    good = sample_bag(tmp_path / "g.mcap", n=200)
    data = good.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(BagError, match="truncated"):
        BagReader(cut)
    with pytest.raises(BagError, match="cannot open"):
        BagReader(tmp_path / "missing.mcap")
    nomission = tmp_path / "nm.mcap"
    with BagWriter(nomission) as w:
        w.add_topic("/f", "std_msgs/msg/Float64")
    with BagReader(nomission) as r:
        assert not r.has_mission
        with pytest.raises(BagError, match="no 'followme_mission'"):
            _ = r.mission
        with pytest.raises(BagError, match="no topic"):
            list(r.messages(["/nope"]))


def test_full_size_swarm_bag_round_trip(tmp_path):
    """49 UAVs x 684 s x 10 Hz odometry: one batch write, then the vectorised read gives it all back.
    (Its speed is a benchmark's business: bench/bench_analysis.py.)"""
    n, v = 6840, 49
    t = np.arange(n, dtype=np.int64) * 100_000_000
    tt = t / 1e9
    pos = np.stack([np.stack([50 * np.cos(tt / 60 + i), 50 * np.sin(tt / 60 + i), np.full(n, 20.0)], -1)
                    for i in range(v)])
    topics = [f"/uav_{i:02d}/odom" for i in range(v)]
    p = tmp_path / "swarm.mcap"
    with BagWriter(p, mission={"name": "swarm"}) as w:
        w.write_odometry_batch(topics, t, pos, heading=np.zeros((v, n)))
    with BagReader(p) as r:
        a = r.odometry_arrays(r"/uav_\d+/odom")
    assert len(a) == v and all(len(x) == n for x in a.values())
    np.testing.assert_array_equal(a["/uav_17/odom"].y, pos[17, :, 1])
    np.testing.assert_array_equal(a["/uav_17/odom"].t_ns, t)
    np.testing.assert_allclose(a["/uav_17/odom"].heading, 0.0, atol=1e-9)


def test_metadata_yaml_fast_path_equals_reference_dump(tmp_path):
    """The templated BagMetadata YAML parses to exactly what PyYAML dumps of the full dict,
    with many topics, two QoS texts, odd (quoted) names and differing counts."""
    from followme_msgs_py.bag.qos_yaml import dump_qos, qos_dict

    w = BagWriter(str(tmp_path / "t.mcap"), autoflush=False)
    try:
        other = dump_qos([qos_dict(reliability="best_effort", depth=1)])
        for i in range(40):
            w.add_topic(f"/uav{i}/odom", "nav_msgs/msg/Odometry", other if i % 3 else None)
            w.add_topic(f"/uav{i}/fm_state", "std_msgs/msg/String")
        w.add_topic("/weird: name #1", "std_msgs/msg/String")
        for i in range(40):
            w.write_raw(f"/uav{i}/fm_state", 10 + i, b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00")
        fast = yaml.safe_load(w._bag_metadata_yaml())
        ref = yaml.safe_load(yaml.safe_dump(w._bag_metadata(), sort_keys=False))
        assert fast == ref
        names = [t["topic_metadata"]["name"] for t in fast["topics_with_message_count"]]
        assert names[-1] == "/weird: name #1" and len(names) == 81
        assert fast["topics_with_message_count"][1]["message_count"] == 1
    finally:
        w.close()


def test_batch_writes_refuse_mismatched_or_repeated_topics(tmp_path):
    w = BagWriter(str(tmp_path / "d.mcap"), autoflush=False)
    try:
        t = np.arange(3, dtype=np.int64)
        for tp in ("/u1/odom", "/u2/odom", "/u3/odom"):
            w.add_topic(tp, "nav_msgs/msg/Odometry")
        w.add_topic("/b", "std_msgs/msg/String")
        with pytest.raises(BagError, match="2 child frame ids for 3"):
            w.write_odometry_batch(["/u1/odom", "/u2/odom", "/u3/odom"], t, np.zeros((3, 3, 3)),
                                   child_frame_ids=["a", "b"])
        with pytest.raises(BagError, match="twice"):
            w.write_odometry_batch(["/u1/odom", "/u1/odom"], t, np.zeros((2, 3, 3)))
        with pytest.raises(BagError, match="twice"):
            w.write_batch(["/b", "/b"], t, [np.zeros((3, 8), np.uint8)] * 2)
        with pytest.raises(BagError, match="uint8"):
            w.write_batch(["/b"], t, [b"\x00" * 8])
        with pytest.raises(BagError, match="twice"):
            w.write_fanout(["/b", "/b"], 5, np.zeros((2, 8), np.uint8))
        with pytest.raises(BagError, match="integers"):
            w.write_fanout(np.array([1.7]), 5, np.zeros((1, 8), np.uint8))
        assert w.message_count == 0
    finally:
        w.close()


def test_metadata_keeps_non_bmp_topic_names(tmp_path):
    with BagWriter(str(tmp_path / "u.mcap")) as w:
        w.add_topic("/uav1/😀", "std_msgs/msg/String")
        w.write_raw("/uav1/😀", 1, b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00")
    with BagReader(str(tmp_path / "u.mcap")) as r:
        names = [t["topic_metadata"]["name"] for t in r.rosbag2_metadata["topics_with_message_count"]]
    assert names == ["/uav1/😀"]
