"""Formation changes through the ROS graph: the master node's parameters (``followme formation
set`` over the set_parameters_atomically service, on a live master), and a scripted change in a
whole ROS flight."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

from followme_core.formations import make_formation
from followme_core.reassign import plan_change

pytestmark = [pytest.mark.ros]
CLI = "import sys; from followme_nodes.cli import main; sys.exit(main())"


def followme(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", CLI, *args], capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ))


@pytest.fixture
def live_master():
    """A master node (waiting for slaves) spinning in this process, in a namespace of its own."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from followme_msgs_py.ros_runtime import overrides
    from followme_nodes.master_node import MasterNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ns = f"/fmtest{os.getpid()}"
    node = MasterNode(context=ctx, namespace=ns, parameter_overrides=overrides({"insecure": True}))
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        yield node, f"{ns}/master"
    finally:
        executor.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
        thread.join(timeout=5)


def test_formation_set_changes_a_live_master_and_show_reports_it(live_master):
    node, name = live_master
    done = followme("formation", "set", "circle", "--distance", "40", "--master", name)
    assert done.returncode == 0, done.stderr
    assert "accepted" in done.stdout
    assert node.machine.config.formation == "circle" and node.machine.config.distance_m == 40.0
    assert node.get_parameter("distance_m").value == 40.0 and node.get_parameter("formation").value == "circle"
    shown = followme("formation", "show", "--master", name)
    assert shown.returncode == 0, shown.stderr
    report = json.loads(shown.stdout)
    assert report["formation"] == "circle" and report["distance_m"] == 40.0 and report["revision"] == 0


def test_a_formation_the_master_refuses_leaves_its_parameters_and_says_why(live_master):
    import rclpy
    from rcl_interfaces.srv import SetParametersAtomically
    from rclpy.parameter import Parameter

    node, name = live_master
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        client_node = rclpy.create_node("formation_refusal_test", context=ctx)
        client = client_node.create_client(SetParametersAtomically, f"{name}/set_parameters_atomically")
        assert client.wait_for_service(timeout_sec=20)
        req = SetParametersAtomically.Request(parameters=[Parameter("distance_m", value=-5.0).to_parameter_msg()])
        future = client.call_async(req)
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(client_node)
        executor.spin_until_future_complete(future, timeout_sec=20)
        result = future.result().result
        client_node.destroy_node()
    finally:
        ctx.try_shutdown()
    assert not result.successful and "distance" in result.reason
    assert node.get_parameter("distance_m").value == 50.0 and node.machine.config.distance_m == 50.0
    # the command line's own checks: one line, exit 2, no traceback
    bad = followme("formation", "set", "hexagon", "--distance", "40", "--master", name)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "Traceback" not in bad.stderr


def test_a_scripted_formation_change_in_a_ros_flight_reaches_the_new_slots_at_half_the_distance(tmp_path):
    from followme_msgs_py.bag import BagReader
    from followme_msgs_py.bag.cdr import decode_string
    from followme_nodes.launch import run_ros
    from followme_sim.mission import Mission

    sys.path.insert(0, os.path.dirname(__file__))
    from test_formation_in_flight import closest_pair_m, slot_error_m, tracks

    d = 50.0
    m = Mission(uavs=5, formation="linear", distance_m=d, pilot="straight", duration_s=200.0, loss="unrestricted",
                seed=11, follow_altitude_m=8.0, status_period_s=0.5, reforms=((60.0, "matrix", d),))
    bag = tmp_path / "ros_reform.mcap"
    r = run_ros(m, bag, progress=False, wall_timeout_s=400)
    assert r.ok and not r.collisions, (r.final_states, r.notes)
    with BagReader(bag) as reader:
        reports = [json.loads(decode_string(data, errors="strict"))
                   for _tp, _t, data in reader.raw_messages(["/uav0/formation"])]
    assert [rep["revision"] for rep in reports][-1] == 1 and reports[-1]["formation"] == "matrix"
    old, new = make_formation("linear", 4, d).offsets, make_formation("matrix", 4, d).offsets
    plan = plan_change(old, new, d / 2)
    assert reports[-1]["slots"] == [int(1 + np.flatnonzero(plan.assignment == k)[0]) for k in range(4)]
    t, pos, heading = tracks(bag)
    for j in range(4):  # (the master hovers before it lands at 200 s: no following lag then)
        assert slot_error_m(t, pos, heading, j + 1, new[plan.assignment[j]], 195.0) < 3.0, j + 1
    flying = (t > r.follow_window_s[0]) & (t < 200.0)  # until the pilot lands the master
    assert closest_pair_m(pos, flying) >= d / 2


def test_a_slave_node_started_late_joins_the_flying_swarm_through_ros(tmp_path):
    from followme_msgs_py.bag import BagReader
    from followme_msgs_py.bag.cdr import decode_string
    from followme_msgs_py.drops import read_counters
    from followme_nodes.launch import run_ros
    from followme_sim.mission import Mission

    sys.path.insert(0, os.path.dirname(__file__))
    from test_formation_in_flight import closest_pair_m, tracks

    d = 50.0
    m = Mission(uavs=5, formation="linear", distance_m=d, pilot="straight", duration_s=180.0, loss="unrestricted",
                seed=11, follow_altitude_m=8.0, status_period_s=0.5, late_slaves=((4, 50.0),))
    bag = tmp_path / "ros_join.mcap"
    r = run_ros(m, bag, progress=False, wall_timeout_s=400)
    assert r.ok and not r.collisions, (r.final_states, r.notes)
    with BagReader(bag) as reader:
        reports = [json.loads(decode_string(data, errors="strict"))
                   for _tp, _t, data in reader.raw_messages(["/uav0/formation"])]
        states4 = [decode_string(data, errors="strict") for _tp, _t, data in reader.raw_messages(["/uav4/fm_state"])]
    slots = [rep["slots"] for rep in reports]
    assert slots[-1] == [1, 2, 3, 4] and [1, 2, 3] in slots[:-1]  # the setup's, then the joiner's
    assert states4[:4] == ["start", "hello", "taking_off", "following"]
    assert read_counters(str(bag))[0]["joins"] == 1 and read_counters(str(bag))[0]["slaves_lost"] == 0
    t, pos, _heading = tracks(bag)
    assert pos[4, t < 50.0, 2].max() < 0.5  # on the ground until its node started
    airborne = (t > 60.0) & (t < 150.0)  # (the straight pilot starts down at 155 s)
    assert closest_pair_m(pos, airborne) >= d / 2
