"""Shared helpers for the bag tests (imported by path; unique module name)."""
from __future__ import annotations

import numpy as np
from nav_msgs.msg import Odometry


def odom(x: float, frame: str = "map", child: str = "uav_01/base_link") -> Odometry:
    m = Odometry()
    m.header.frame_id = frame
    m.child_frame_id = child
    m.header.stamp.sec = int(x)
    m.pose.pose.position.x = float(x)
    m.pose.pose.position.y = 2.0 * x
    m.pose.pose.position.z = 10.0
    m.twist.twist.linear.x = 1.5
    return m


def sample_bag(path, n: int = 50, mission: dict | None = None, **kw):
    from followme_msgs_py.bag import BagWriter

    with BagWriter(path, mission=mission if mission is not None else {"name": "unit", "uavs": 2}, **kw) as w:
        w.add_topic("/uav_01/odom", "nav_msgs/msg/Odometry")
        for i in range(n):
            w.write("/uav_01/odom", 1_000_000_000 + i * 100_000_000, odom(i))
        t = 1_000_000_000 + np.arange(n, dtype=np.int64) * 100_000_000
        pos = np.stack([np.arange(n) * 1.0, np.zeros(n), np.full(n, 5.0)], axis=1)
        w.write_odometry_batch("/uav_02/odom", t, pos, heading=np.full(n, np.pi / 2), velocity=np.ones((n, 3)))
    return path
