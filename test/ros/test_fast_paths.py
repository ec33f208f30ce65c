"""The ROS engine's fast paths agree with the general ones: raw setpoint decoding, the shared
sim-time source of in-process nodes."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytestmark = [pytest.mark.ros]


def _msg(points):
    from geometry_msgs.msg import Transform, Twist
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

    m = MultiDOFJointTrajectory()
    m.header.frame_id = "a_longer_frame"
    m.header.stamp.sec = 12
    m.joint_names = ["j", "joint_two"]
    for tfs, vels in points:
        pt = MultiDOFJointTrajectoryPoint()
        for pos, q in tfs:
            tf = Transform()
            tf.translation.x, tf.translation.y, tf.translation.z = pos
            tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = q
            pt.transforms.append(tf)
        for v in vels:
            tw = Twist()
            tw.linear.x, tw.linear.y, tw.linear.z = v
            pt.velocities.append(tw)
        m.points.append(pt)
    return m


def _same(a, b):
    assert np.allclose(a.position, b.position)
    assert (a.yaw is None) == (b.yaw is None)
    if a.yaw is not None:
        assert math.isclose(a.yaw, b.yaw, abs_tol=1e-12)
    assert (a.velocity is None) == (b.velocity is None)
    if a.velocity is not None:
        assert np.allclose(a.velocity, b.velocity)


def test_raw_setpoint_matches_message_path():
    from rclpy.serialization import serialize_message

    from followme_core.control import Setpoint
    from followme_msgs_py.vehicle_io import parse_setpoint_cdr, setpoint_cdr, setpoint_from_msg

    for sp in (Setpoint(position=np.array([1.0, -2.0, 3.5]), yaw=0.7, velocity=np.array([0.1, 0.2, -0.3])),
               Setpoint(position=np.array([4.0, 5.0, 6.0]), yaw=None, velocity=None)):
        got = parse_setpoint_cdr(setpoint_cdr(3.25, sp))
        _same(got, sp)
    q = (0.0, 0.0, math.sin(0.3), math.cos(0.3))
    cases = [
        [([((1.0, 2.0, 3.0), q), ((9.0, 9.0, 9.0), q)], [(0.5, 0.6, 0.7), (1.0, 1.0, 1.0)])],
        [([((1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 0.0))], [])],
        [([((-1.0, 0.0, 2.0), q)], []), ([((7.0, 7.0, 7.0), q)], [(1.0, 2.0, 3.0)])],
    ]
    for pts in cases:
        m = _msg(pts)
        _same(parse_setpoint_cdr(serialize_message(m)), setpoint_from_msg(m))
    for bad in ([], [([], [(1.0, 2.0, 3.0)])], [([((math.nan, 0.0, 0.0), q)], [])]):
        with pytest.raises(ValueError):
            parse_setpoint_cdr(serialize_message(_msg(bad)))
    with pytest.raises(ValueError):
        parse_setpoint_cdr(setpoint_cdr(1.0, Setpoint(position=np.zeros(3)))[:30])


def test_shared_sim_time_drives_every_attached_clock():
    from followme_msgs_py.env import ensure_localhost_discovery

    ensure_localhost_discovery()
    import rclpy
    from rclpy.parameter import Parameter

    from followme_msgs_py.bag.cdr import encode_clock
    from followme_msgs_py.ros_runtime import SharedSimTime

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        off = [Parameter("use_sim_time", value=False)]
        nodes = [rclpy.create_node(f"n{i}", context=ctx, parameter_overrides=off, start_parameter_services=False,
                                   enable_rosout=False) for i in range(3)]
        shared = SharedSimTime()
        for nd in nodes[:2]:
            shared.attach(nd)
        shared.subscribe(nodes[2])
        shared._on_clock(encode_clock(42_500_000_000))
        assert [nd.get_clock().now().nanoseconds for nd in nodes[:2]] == [42_500_000_000] * 2
        assert nodes[2].get_clock().now().nanoseconds > 10**15  # not attached: wall time
        # only one /clock subscription in the graph (the shared one), none from the attached nodes
        assert nodes[2].count_subscribers("/clock") == 1
        for nd in nodes:
            nd.destroy_node()
    finally:
        ctx.try_shutdown()
