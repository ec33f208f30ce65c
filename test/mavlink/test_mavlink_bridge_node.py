"""The bridge node in an rclpy executor (fresh Context) against the simulated MAVLink endpoint."""
from __future__ import annotations

import json

import numpy as np
import pytest
from bridge_harness import bridge_on_sim_endpoint

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_bridge_node_odom_moves_and_setpoint_drives_the_vehicle():
    from geometry_msgs.msg import Transform
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64, String
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

    from followme_msgs_py.qos import COMMAND_QOS, SETPOINT_QOS, STATE_QOS
    from followme_nodes.mavlink.bridge_node import _status_qos

    with bridge_on_sim_endpoint(1) as rig:
        world, bridge, probe = rig.world, rig.bridge, rig.probe
        got: dict = {"odom": [], "status": []}
        probe.create_subscription(Odometry, "/uav1/odom", lambda m: got["odom"].append(m), STATE_QOS)
        probe.create_subscription(String, "/uav1/vehicle_status", lambda m: got["status"].append(json.loads(m.data)),
                                  _status_qos())
        takeoff = probe.create_publisher(Float64, "/uav1/cmd/takeoff", COMMAND_QOS)
        setpoint = probe.create_publisher(MultiDOFJointTrajectory, "/uav1/setpoint", SETPOINT_QOS)

        def run(cond, wall_s):
            if not rig.step_until(cond, wall_s):
                raise AssertionError(f"timed out; last status {got['status'][-1:] }")

        run(lambda: got["odom"] and got["status"] and got["status"][-1]["link_ok"], 20)
        home = world.model.pos[1].copy()
        p0 = got["odom"][-1].pose.pose.position
        assert (p0.x, p0.y, p0.z) == pytest.approx(tuple(home), abs=0.05)
        assert got["odom"][-1].header.frame_id == "map" and got["odom"][-1].child_frame_id == "uav1/base_link"
        run(lambda: takeoff.get_subscription_count() > 0, 10)
        takeoff.publish(Float64(data=10.0))
        run(lambda: got["odom"][-1].pose.pose.position.z > 9.5, 60)
        target = home + np.array([20.0, -15.0, 12.0])
        msg = MultiDOFJointTrajectory()
        pt = MultiDOFJointTrajectoryPoint()
        tr = Transform()
        tr.translation.x, tr.translation.y, tr.translation.z = (float(v) for v in target)
        tr.rotation.w = 0.0          # all-zero quaternion: no yaw
        pt.transforms = [tr]
        msg.points = [pt]
        setpoint.publish(msg)

        def near():
            p = got["odom"][-1].pose.pose.position
            return np.linalg.norm(np.array([p.x, p.y, p.z]) - target) < 0.5
        run(near, 60)
        st = got["status"][-1]
        assert st["mode"] == "GUIDED" and st["armed"] and st["commanding"] and not st["landed"]
        assert bridge.bridge.core.stats["setpoints_sent"] == 1
