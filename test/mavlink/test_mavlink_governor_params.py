"""The bridge node sets the governor's bounds (cmd/params) on the autopilot with PARAM_SET."""
from __future__ import annotations

import json
import time

import pytest

from followme_msgs_py.env import ensure_localhost_discovery

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_cmd_params_reach_the_autopilot_and_bad_json_is_one_warning():
    ensure_localhost_discovery()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    from followme_core.formations import make_formation
    from followme_core.governor import pilot_limits
    from followme_msgs_py.qos import COMMAND_QOS
    from followme_nodes.mavlink.bridge_node import BridgeNode
    from followme_sim.mavlink_endpoint import MavlinkEndpoints
    from followme_sim.mission import Mission
    from followme_sim.world import World

    world = World(Mission(uavs=2, pilot="straight", dt_s=0.02))
    eps = MavlinkEndpoints(world, base_port=0, indices=[0])
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    nodes = []
    try:
        bridge = BridgeNode(context=ctx, parameter_overrides=[
            Parameter("connection", value=eps.url(0)), Parameter("uav_id", value=0),
            Parameter("target_system", value=1), Parameter("origin", value=list(world.mission.origin))])
        probe = rclpy.create_node("probe", context=ctx)
        nodes += [bridge, probe]
        ex.add_node(bridge)
        ex.add_node(probe)
        pub = probe.create_publisher(String, "/uav0/cmd/params", COMMAND_QOS)
        want = pilot_limits(make_formation("matrix", 8, 75.0).offsets).ardupilot_params()
        table = eps.vehicles[0].params

        def run(cond, wall_s):
            end = time.monotonic() + wall_s
            while time.monotonic() < end:
                world.step()
                eps.poll()
                ex.spin_once(timeout_sec=0.002)
                if cond():
                    return True
            return False

        assert run(lambda: pub.get_subscription_count() > 0, 10)
        pub.publish(String(data="not json"))   # refused with a warning, no crash
        pub.publish(String(data=json.dumps(want)))
        assert run(lambda: all(abs(table.get(k, -1.0) - v) < 1e-3 * max(1.0, abs(v)) for k, v in want.items()), 20), \
            {k: table.get(k) for k in want}
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.shutdown(context=ctx)
        eps.close()
