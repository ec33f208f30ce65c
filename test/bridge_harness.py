"""A MAVLink bridge node on its own rclpy Context, flying one vehicle of the simulated MAVLink
endpoint, with a probe node beside it: the set-up that the bridge-node tests share."""
from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from followme_msgs_py.env import ensure_localhost_discovery


@dataclass
class BridgeRig:
    world: Any      # followme_sim.world.World: the simulated vehicles behind the endpoint
    eps: Any        # followme_sim.mavlink_endpoint.MavlinkEndpoints serving vehicle uav_id
    executor: Any
    bridge: Any     # followme_nodes.mavlink.bridge_node.BridgeNode
    probe: Any      # a plain rclpy node for the test's publishers and subscriptions

    def step_until(self, cond: Callable[[], Any], wall_s: float) -> bool:
        """Step the world, the endpoint and the executor until ``cond()`` holds (True) or ``wall_s``
        wall seconds pass (False)."""
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            self.world.step()
            self.eps.poll()
            self.executor.spin_once(timeout_sec=0.002)
            if cond():
                return True
        return False


@contextmanager
def bridge_on_sim_endpoint(uav_id: int) -> Iterator[BridgeRig]:
    """A 2-UAV straight-pilot World whose vehicle ``uav_id`` (MAVLink system uav_id + 1) is served
    on a free loopback port, and a BridgeNode connected to it; everything is torn down after."""
    ensure_localhost_discovery()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from followme_nodes.mavlink.bridge_node import BridgeNode
    from followme_sim.mavlink_endpoint import MavlinkEndpoints
    from followme_sim.mission import Mission
    from followme_sim.world import World

    world = World(Mission(uavs=2, pilot="straight", dt_s=0.02))
    eps = MavlinkEndpoints(world, base_port=0, indices=[uav_id])
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    nodes = []
    try:
        bridge = BridgeNode(context=ctx, parameter_overrides=[
            Parameter("connection", value=eps.url(0)), Parameter("uav_id", value=uav_id),
            Parameter("target_system", value=uav_id + 1), Parameter("origin", value=list(world.mission.origin))])
        nodes.append(bridge)
        probe = rclpy.create_node("probe", context=ctx)
        nodes.append(probe)
        for n in nodes:
            ex.add_node(n)
        yield BridgeRig(world, eps, ex, bridge, probe)
    finally:
        for n in nodes:
            ex.remove_node(n)
            n.destroy_node()
        ex.shutdown()
        rclpy.shutdown(context=ctx)
        eps.close()
