"""Vehicle commands as services (std_srvs) beside the command topics, on the simulator's vehicles."""
from __future__ import annotations

import time

import pytest

pytestmark = pytest.mark.ros


@pytest.fixture
def sim():
    import rclpy

    from followme_msgs_py.ros_runtime import make_executor, overrides, tear_down
    from followme_sim.mission import Mission
    from followme_sim.sim_node import SimNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = SimNode(mission=Mission(uavs=2, altitude_m=15.0), context=ctx,
                   parameter_overrides=overrides({"wait_timeout_s": 0.0, "rtf": 0.0}))
    client = rclpy.create_node("services_client", context=ctx)
    ex = make_executor(ctx)
    ex.add_node(node)
    ex.add_node(client)
    try:
        yield node, client, ex
    finally:
        tear_down(ex, [node, client], [ctx])


def _call(ex, client, srv_type, name, request):
    cli = client.create_client(srv_type, name)
    deadline = time.monotonic() + 30
    while not cli.service_is_ready():
        ex.spin_once(timeout_sec=0.05)
        assert time.monotonic() < deadline, f"no service {name}"
    future = cli.call_async(request)
    while not future.done():
        ex.spin_once(timeout_sec=0.05)
        assert time.monotonic() < deadline, f"{name} did not answer"
    return future.result()


def test_arm_takeoff_mode_land_through_services(sim):
    from std_srvs.srv import SetBool, Trigger

    from followme_msgs_py.command_services import service_names

    node, client, ex = sim
    names = {n for n, _types in client.get_service_names_and_types()}
    deadline = time.monotonic() + 20
    while not set(service_names(1)) <= names and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
        names = {n for n, _types in client.get_service_names_and_types()}
    assert set(service_names(1)) <= names  # arm, takeoff, land, mode/* of /uav1

    refused = _call(ex, client, Trigger, "/uav1/takeoff", Trigger.Request())
    assert not refused.success and "not armed" in refused.message
    res = _call(ex, client, SetBool, "/uav1/arm", SetBool.Request(data=True))
    assert res.success and bool(node.world.model.armed[1])
    assert _call(ex, client, Trigger, "/uav1/takeoff", Trigger.Request()).success
    t_end = time.monotonic() + 60
    while node.world.model.pos[1, 2] < 10.0 and time.monotonic() < t_end:  # the vehicle climbs to 15 m
        ex.spin_once(timeout_sec=0.01)
    assert node.world.model.pos[1, 2] >= 10.0
    assert _call(ex, client, Trigger, "/uav1/mode/brake", Trigger.Request()).success
    from followme_sim.vehicle import Mode

    assert Mode(int(node.world.model.mode[1])) is Mode.BRAKE
    assert _call(ex, client, Trigger, "/uav1/land", Trigger.Request()).success
    assert Mode(int(node.world.model.mode[1])) is Mode.LAND
    assert _call(ex, client, SetBool, "/uav0/arm", SetBool.Request(data=False)).success
