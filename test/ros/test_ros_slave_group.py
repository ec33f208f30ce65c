"""ROS engine with every follower hosted by one SlaveGroupNode (what large in-process swarms use):
the same flight, per-vehicle topics and bag as with a node per follower; the shared frame decoder."""
from __future__ import annotations

import pytest

from followme_sim.mission import Mission

pytestmark = [pytest.mark.ros]


@pytest.mark.slow
def test_slave_group_flight_records_every_follower(tmp_path):
    from test_ros_flight import assert_sane_flight  # test/ros is on sys.path (rootdir-relative import mode)

    from followme_msgs_py.bag import BagReader
    from followme_nodes.launch import run_ros

    m = Mission(uavs=6, formation="matrix", duration_s=55.0, loss="unrestricted", seed=5)
    bag = tmp_path / "group.mcap"
    r = run_ros(m, bag, progress=False, wall_timeout_s=150, slave_group=True)
    assert_sane_flight(r, bag, 6)
    for uid in range(1, 6):
        c = r.counters[uid]
        assert c["coordinates_received"] >= 30 and c["dropped_frames"] == 0 and c["setpoints_sent"] >= 30, (uid, c)
    with BagReader(bag) as br:
        counts = {t: 0 for t in br.topics}
        for topic, _t, _d in br.raw_messages(r"/uav[0-9]+/.*"):
            counts[topic] += 1
    for uid in range(1, 6):  # every follower's own topics, recorded from the shared node's endpoints
        for name in ("setpoint", "protocol_tx", "protocol_rx", "fm_state", "odom", "fix"):
            assert counts.get(f"/uav{uid}/{name}", 0) > 0, (uid, name)
    assert counts["/uav0/protocol_tx"] > 30


def test_slave_group_endpoints_are_per_vehicle():
    import rclpy

    from followme_msgs_py.ros_runtime import overrides
    from followme_nodes.slave_group import SlaveGroupNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        g = SlaveGroupNode(context=ctx, parameter_overrides=overrides({"uav_ids": [3, 4], "counters_topic": False,
                                                                               "insecure": True}))
        names = {name for name, _types in g.get_topic_names_and_types()}
        for uid in (3, 4):
            for t in ("setpoint", "protocol_tx", "cmd/arm", "cmd/takeoff", "cmd/land", "cmd/mode", "fm_state",
                      "odom", "vehicle_status", "protocol_rx"):
                assert f"/uav{uid}/{t}" in names, (uid, t)
        assert "/uav3/slave/counters" not in names
        assert [u.uav_id for u in g.units] == [3, 4]
        desc = g.describe_parameters(["uav_ids", "controller", "counters_topic"])
        assert all(d.description for d in desc)
        with pytest.raises(ValueError):
            SlaveGroupNode(context=ctx, node_name="bad", parameter_overrides=overrides({"uav_ids": [0, 2]}))
        g.destroy_node()
    finally:
        ctx.try_shutdown()


@pytest.mark.slow
def test_vehicle_blocks_on_their_own_domains(tmp_path):
    """Followers in blocks, each block's interfaces and SlaveGroupNode on its own Context and DDS
    domain, one executor: the same flight and bag; a block's topics are on its domain only."""
    from test_ros_flight import assert_sane_flight  # test/ros is on sys.path (rootdir-relative import mode)

    from followme_nodes.launch import run_ros

    seen: dict = {"topics": {}}

    def probe(ctx, context_of):
        import rclpy

        nodes = {"main": rclpy.create_node("probe_main", context=ctx)}
        for uid in (1, 4):
            nodes[f"block_of_{uid}"] = rclpy.create_node(f"probe_uav{uid}", context=context_of(uid))
        seen["domains"] = [ctx.get_domain_id(), context_of(1).get_domain_id(), context_of(2).get_domain_id(),
                           context_of(4).get_domain_id()]

        def snapshot():  # what each domain's graph shows, accumulated over the flight
            for label, node in nodes.items():
                seen["topics"].setdefault(label, set()).update(n for n, _ in node.get_topic_names_and_types())

        nodes["main"].create_timer(0.5, snapshot)
        return list(nodes.values())

    m = Mission(uavs=6, formation="matrix", duration_s=50.0, loss="unrestricted", seed=6)
    bag = tmp_path / "blocks.mcap"
    # domains 200+: clear of the test workers' 40..119
    r = run_ros(m, bag, progress=False, wall_timeout_s=150, block_size=2, block_domain=200 + (m.seed % 4) * 8,
                probe=probe)
    assert_sane_flight(r, bag, 6)
    main, d1, d2, d4 = seen["domains"]
    assert d1 == d2 == 200 + (m.seed % 4) * 8 and d4 == d1 + 1 and main not in (d1, d4)
    assert all(r.counters[uid]["setpoints_sent"] >= 25 for uid in range(1, 6)), r.counters

    def vehicles(label: str, topic: str) -> set[int]:
        """The UAV ids whose /uav{id}/<topic> the probe on that domain saw."""
        return {int(t.split("/")[1][3:]) for t in seen["topics"][label] if t.startswith("/uav") and
                t.endswith(f"/{topic}")}

    for topic in ("setpoint", "protocol_rx", "protocol_tx", "cmd/arm"):
        assert vehicles("block_of_1", topic) == {1, 2}, (topic, seen["topics"]["block_of_1"])
        assert vehicles("block_of_4", topic) == {3, 4}, (topic, seen["topics"]["block_of_4"])
        assert vehicles("main", topic) <= {0}, (topic, seen["topics"]["main"])
    assert "/uav0/protocol_tx" in seen["topics"]["main"] and "/clock" in seen["topics"]["main"]


def test_follower_faults_only_when_a_link_that_was_up_is_lost():
    import json

    import rclpy
    from std_msgs.msg import String

    from followme_msgs_py.ros_runtime import overrides
    from followme_nodes.slave_node import SlaveNode

    def status(ok: bool) -> String:
        return String(data=json.dumps({"mode": "STABILIZE", "armed": False, "landed": True, "link_ok": ok}))

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        slave = SlaveNode(uav_id=9, context=ctx, parameter_overrides=overrides({"insecure": True}))
        slave.unit._on_status(status(False))  # no heartbeat yet: not a fault
        slave.unit._on_status(status(False))
        assert slave.machine.state.value == "start"
        slave.unit._on_status(status(True))
        slave.unit._on_status(status(False))  # the link was up and is lost
        assert slave.machine.state.value == "fault"
        slave.destroy_node()
    finally:
        ctx.try_shutdown()


def test_vehicle_blocks_past_the_last_domain_are_refused(tmp_path):
    from followme_nodes.launch import MAX_DOMAIN_ID, run_ros

    m = Mission(uavs=6, formation="matrix", duration_s=10.0)
    with pytest.raises(ValueError, match="domain"):
        run_ros(m, tmp_path / "x.mcap", progress=False, wall_timeout_s=30, block_size=1,
                block_domain=MAX_DOMAIN_ID - 2)


def test_one_argument_probe_still_works(tmp_path):
    from followme_nodes.launch import run_ros

    made = []

    def probe(ctx):
        import rclpy

        made.append(rclpy.create_node("probe_one_arg", context=ctx))
        return made[-1]

    m = Mission(uavs=3, formation="linear", duration_s=10.0, loss="unrestricted", seed=2)
    run_ros(m, tmp_path / "p.mcap", progress=False, wall_timeout_s=60, probe=probe)
    assert len(made) == 1
