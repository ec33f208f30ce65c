"""ROS engine: whole flights through the ROS graph (in-process and one process per drone), lossy
radio, malformed frames, agreement with the batch engine, and the node plumbing."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

from followme_sim.mission import Mission

pytestmark = [pytest.mark.ros]

SLAVE_PATH = ["hello", "taking_off", "moving_to_slot", "wait_master", "following", "landing", "landed"]


def fm_states(bag) -> dict[int, list[str]]:
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String

    from followme_msgs_py.bag import BagReader

    out: dict[int, list[str]] = {}
    with BagReader(bag) as r:
        for topic, _t, data in r.raw_messages(r"/uav[0-9]+/fm_state"):
            uid = int(topic.split("/")[1][3:])
            out.setdefault(uid, []).append(deserialize_message(data, String).data)
    return out


def assert_sane_flight(result, bag, n):
    assert result.ok, (result.final_states, result.notes)
    assert not result.collisions, result.collisions[:3]
    states = fm_states(bag)
    for uid in range(1, n):
        seq = [s for s in states.get(uid, []) if s in SLAVE_PATH]
        # every state, in order (latched topics may repeat a state, never skip one)
        dedup = [s for k, s in enumerate(seq) if k == 0 or s != seq[k - 1]]
        assert dedup == SLAVE_PATH, (uid, states.get(uid))
    assert result.errors is not None, result.notes
    s, e = result.errors.sigma_overall, result.errors.epsilon_overall
    assert math.isfinite(s.mean) and math.isfinite(e.mean)
    assert 0.0 <= s.mean < 10.0, s
    assert 0.5 < e.mean < 40.0, e  # the paper law lags by about speed × period
    t0, t1 = result.follow_window_s
    assert t1 - t0 > 20.0


@pytest.mark.slow
def test_matrix_flight_9_uavs_in_process(tmp_path):
    from followme_nodes.launch import run_ros

    m = Mission(uavs=9, formation="matrix", duration_s=70.0, pilot="sticks", seed=3)
    bag = tmp_path / "ros9.mcap"
    r = run_ros(m, bag, progress=False, wall_timeout_s=150)
    assert_sane_flight(r, bag, 9)
    assert r.engine == "ros"
    for uid in range(1, 9):
        c = r.counters[uid]
        assert c["coordinates_received"] >= 40 and c["dropped_frames"] == 0 and c["setpoints_sent"] >= 40, (uid, c)
    from followme_msgs_py.bag import BagReader

    with BagReader(bag) as br:
        assert br.mission["mission"]["uavs"] == 9 and br.mission["engine"] == "ros"
        names = set(br.topics)
    for want in ("/uav0/odom", "/uav8/fix", "/uav3/setpoint", "/uav2/fm_state", "/uav0/protocol_tx",
                 "/uav5/protocol_rx", "/followme/origin", "/clock"):
        assert want in names


@pytest.mark.slow
def test_flight_one_process_per_drone(tmp_path):
    from followme_nodes.launch import run_ros

    m = Mission(uavs=5, formation="matrix", duration_s=90.0, seed=4)  # node processes: a 30-45 s set-up
    bag = tmp_path / "procs.mcap"
    r = run_ros(m, bag, processes=True, rtf=20.0, progress=False, wall_timeout_s=150)
    assert r.engine == "ros-processes"
    assert_sane_flight(r, bag, 5)


@pytest.mark.slow
def test_high_loss_completes_and_counts_missed_coordinates(tmp_path):
    from followme_nodes.launch import run_ros

    # linear d=450 m: the outer slaves fly 900 m out, where wifi_5ghz loses ~46 % of the seconds
    m = Mission(uavs=5, formation="linear", distance_m=450.0, loss="wifi_5ghz", duration_s=40.0, speed_mps=15.0,
                seed=5)
    r = run_ros(m, tmp_path / "loss.mcap", progress=False, wall_timeout_s=150)
    assert set(r.final_states) == set(range(5))
    missed = {uid: c["coordinates_missed"] for uid, c in r.counters.items()}
    assert sum(missed.values()) > 0, r.counters
    assert all(s in ("landed", "landing", "link_lost", "following", "returning") for uid, s in r.final_states.items()
               if uid), r.final_states


def test_malformed_frames_are_counted_and_ignored(tmp_path):
    import rclpy
    from std_msgs.msg import UInt8MultiArray

    from followme_core.messages import Land
    from followme_msgs_py import qos
    from followme_msgs_py.auth import Signer, write_key
    from followme_msgs_py.bag.cdr import encode_uint8_multiarray
    from followme_msgs_py.codec import encode
    from followme_msgs_py.ros_runtime import make_executor, overrides, tear_down
    from followme_nodes.slave_node import SlaveNode

    key = write_key(tmp_path / "swarm.key")
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    slave = pub_node = ex = None
    try:
        key_param = overrides({"key_file": str(tmp_path / "swarm.key")})
        slave = SlaveNode(uav_id=7, context=ctx, parameter_overrides=key_param)
        pub_node = rclpy.create_node("junk", context=ctx)
        pub = pub_node.create_publisher(UInt8MultiArray, "/uav7/protocol_rx", qos.PROTOCOL_QOS)
        ex = make_executor(ctx)
        ex.add_node(slave)
        ex.add_node(pub_node)
        deadline = time.monotonic() + 10
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        good = Signer(key).encode(Land(sender=0, seq=1, stamp=0.0))
        junk = [b"", b"FM", b"XX" + good[2:], good[:-1] + b"\x00\x00", bytes(range(200)), good[:3] + b"\x09" + good[4:],
                encode(Land(sender=0, seq=1, stamp=0.0)), good[:-1] + bytes([good[-1] ^ 1])]
        for j in junk:
            pub.publish(encode_uint8_multiarray(j))
        pub.publish(b"\x00\x01\x00\x00\xff\xff")  # not even a carrier
        pub.publish(encode_uint8_multiarray(good))
        deadline = time.monotonic() + 10
        while slave.dropped_frames + slave.machine.counters["received"] < len(junk) + 2 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert slave.dropped_frames == len(junk) + 1
        assert slave.counters["unsigned"] == 1 and slave.counters["bad_tag"] == 1
        assert slave.counters["malformed"] == len(junk) - 1
        assert slave.machine.counters["received"] == 1
        assert slave.machine.state.value == "start"
    finally:
        tear_down(ex, [nd for nd in (slave, pub_node) if nd is not None], [ctx])


@pytest.mark.slow
def test_ros_and_batch_engines_agree(tmp_path):
    from followme_nodes.launch import run_ros
    from followme_sim import batch

    m = Mission(uavs=5, formation="matrix", duration_s=60.0, loss="unrestricted", seed=11)
    rb = batch.run_batch(m, tmp_path / "batch.mcap", progress=False)
    rr = run_ros(m, tmp_path / "ros.mcap", progress=False, wall_timeout_s=150)
    assert rb.ok and rr.ok
    sb, eb = rb.errors.sigma_overall.mean, rb.errors.epsilon_overall.mean
    sr, er = rr.errors.sigma_overall.mean, rr.errors.epsilon_overall.mean
    # Stated tolerance: the ROS graph quantises vehicle state to the 10 Hz odometry and delivers
    # through DDS callbacks, so ε̄ may differ by 1.5 m + 15 % and σ̄ by 1 m.
    assert abs(er - eb) <= 1.5 + 0.15 * eb, (er, eb)
    assert abs(sr - sb) <= 1.0, (sr, sb)
    # and the ROS engine's own σ/ε from the batch bag match the batch engine's numbers
    from followme_nodes.launch import errors_from_bag

    eb2, _ = errors_from_bag(tmp_path / "batch.mcap")
    assert abs(eb2.epsilon_overall.mean - eb) < 0.5


def test_a_finished_flight_leaves_nothing_in_the_graph(tmp_path):
    """After run_ros returns, no endpoint of its vehicles is left on the domain: a second flight
    (or any node) in the same process meets none of them, and no latched state survives."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from followme_msgs_py.ros_runtime import make_executor, tear_down
    from followme_nodes.launch import run_ros

    r = run_ros(Mission(uavs=3, formation="linear", duration_s=30.0, loss="unrestricted", seed=2),
                tmp_path / "gone.mcap", progress=False, wall_timeout_s=150)
    assert r.ok, (r.final_states, r.notes)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("after_the_flight", context=ctx)
    ex = make_executor(ctx)
    ex.add_node(node)
    latched: list[str] = []
    node.create_subscription(String, "/uav2/fm_state", lambda m: latched.append(m.data),
                             QoSProfile(depth=50, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                        reliability=ReliabilityPolicy.RELIABLE))
    seen: set[str] = set()
    fm_state_writers = 0
    try:
        deadline = time.monotonic() + 3.0  # the flight's own participants matched in well under 1 s
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.1)
            seen |= {name for name, _ in node.get_topic_names_and_types()}
            fm_state_writers = max(fm_state_writers, node.count_publishers("/uav2/fm_state"))
    finally:
        tear_down(ex, [node], [ctx])
    assert not [t for t in seen if t.startswith("/uav") and t != "/uav2/fm_state"], sorted(seen)  # (ours)
    assert fm_state_writers == 0 and latched == []


def test_vehicle_io_round_trips():
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from followme_core.control import Setpoint
    from followme_msgs_py import vehicle_io as vio

    ids = [0, 7, 42, 999]
    rng = np.random.default_rng(1)
    pos, vel = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    head, rate = rng.uniform(0, 2 * np.pi, 4), rng.normal(size=4)
    for k, data in enumerate(vio.odometry_cdr_batch(12.5, ids, pos, vel, head, rate)):
        msg = deserialize_message(data, Odometry)
        assert msg.header.frame_id == "map" and msg.child_frame_id == f"uav{ids[k]}/base_link"
        o = vio.parse_odometry_cdr(data)
        assert np.allclose(o.position, pos[k]) and np.allclose(o.velocity, vel[k])
        assert abs(o.heading - head[k]) < 1e-9 and abs(o.yaw_rate - rate[k]) < 1e-12 and o.stamp == 12.5
        # ENU yaw = π/2 − compass
        q = msg.pose.pose.orientation
        assert abs(math.remainder(2 * math.atan2(q.z, q.w) - (math.pi / 2 - head[k]), 2 * math.pi)) < 1e-9
    for sp in (Setpoint(np.array([1.0, 2.0, 3.0])), Setpoint(np.array([1.0, 2, 3]), 4.0, np.array([0.5, -1, 0]))):
        back = vio.setpoint_from_msg(deserialize_message(vio.setpoint_cdr(1.0, sp), MultiDOFJointTrajectory))
        assert np.allclose(back.position, sp.position) and back.yaw == pytest.approx(sp.yaw)
        assert (back.velocity is None) == (sp.velocity is None)
        back2 = vio.setpoint_from_msg(vio.setpoint_msg(1.0, sp))
        assert back2.yaw == pytest.approx(sp.yaw)


def test_odometry_events_ready_once_and_bad_messages_logged():
    from followme_core.protocol import VehicleReady, VehicleState
    from followme_msgs_py import vehicle_io as vio

    class Log:
        def __init__(self):
            self.lines = []

        def warning(self, text):
            self.lines.append(text)

    log = Log()
    (data,) = vio.odometry_cdr_batch(3.0, [4], np.array([[1.0, 2.0, 3.0]]), np.zeros((1, 3)), np.array([0.5]),
                                      np.zeros(1))
    first = vio.odometry_events(data, 7.0, False, vio.VehicleStatus(armed=True, landed=False), log)
    assert [type(e) for e in first] == [VehicleReady, VehicleState]
    assert first[1].now == 7.0 and first[1].armed and not first[1].landed and np.allclose(first[1].position, [1, 2, 3])
    assert [type(e) for e in vio.odometry_events(data, 8.0, True, None, log)] == [VehicleState]
    assert vio.odometry_events(data[:20], 9.0, True, None, log) == [] and len(log.lines) == 1
    assert log.lines[0].startswith("bad odometry")


def test_params_file_and_mavlink_refusal(tmp_path):
    from followme_msgs_py.ros_runtime import load_params_file, params_for
    from followme_nodes.cli import UserError
    from followme_nodes.launch import run_ros

    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    tick_period_s: 0.2\n"
                 "slave:\n  ros__parameters:\n    controller: predictive\n"
                 "/uav3/slave:\n  ros__parameters:\n    lead_time_s: 0.5\n")
    p = load_params_file(f)
    assert params_for(p, "slave", "/uav3") == {"tick_period_s": 0.2, "controller": "predictive", "lead_time_s": 0.5}
    assert params_for(p, "master", "/uav0") == {"tick_period_s": 0.2}
    with pytest.raises(UserError, match="without --connect"):
        run_ros(Mission(uavs=3), tmp_path / "x.mcap", vehicles="mavlink", progress=False)


def test_echo_formats_frames():
    from followme_core.messages import Coordinates
    from followme_msgs_py.codec import encode
    from followme_nodes.cli.echo import format_frame

    line = format_frame(encode(Coordinates(sender=0, seq=5, stamp=2.0, position=(1.0, 2.0, 3.0), heading=1.0)))
    assert line.startswith("Coordinates(") and "seq=5" in line
    assert format_frame(b"junk").startswith("undecodable")
