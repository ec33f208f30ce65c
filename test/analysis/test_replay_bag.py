"""followme replay: recorded CDR republished with its timing, /clock from log time (in-process DDS)."""
from __future__ import annotations

import threading
import time

import pytest

from followme_nodes.analysis.synthetic import SyntheticFlight, write_synthetic_bag
from followme_nodes.replay import ReplayError, ReplayOptions, replay, select_topics

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def small_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "small.mcap"
    write_synthetic_bag(path, SyntheticFlight(uavs=3, duration_s=6.0, follow_start_s=1.0, follow_end_s=5.0,
                                              rate_hz=10.0, period_s=0.5))
    return str(path)


def test_select_topics_names_and_regex():
    avail = ["/uav0/odom", "/uav1/odom", "/uav0/fm_state", "/clock"]
    assert select_topics(avail, None) == sorted(avail)
    assert select_topics(avail, ["/uav0/fm_state"]) == ["/uav0/fm_state"]
    assert select_topics(avail, [r"/uav\d+/odom"]) == ["/uav0/odom", "/uav1/odom"]
    with pytest.raises(ReplayError):
        select_topics(avail, ["/nope"])
    with pytest.raises(ReplayError):
        replay("x.mcap", None, ReplayOptions(rate=0.0))  # options are checked before anything else


def test_replay_publishes_raw_cdr_with_timing_and_clock(small_bag):
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    ctx = Context()
    rclpy.init(context=ctx, args=[])
    sub_node = pub_node = ex = None
    try:
        sub_node = rclpy.create_node("replay_test_sub", context=ctx)
        pub_node = rclpy.create_node("replay_test_pub", context=ctx)
        got: dict[str, list] = {"odom": [], "state": [], "clock": []}
        sub_node.create_subscription(Odometry, "/uav1/odom", lambda m: got["odom"].append((time.monotonic(), m)), 100)
        sub_node.create_subscription(String, "/uav0/fm_state", lambda m: got["state"].append(m.data), 100)
        sub_node.create_subscription(Clock, "/clock", lambda m: got["clock"].append(
            m.clock.sec * 1_000_000_000 + m.clock.nanosec), 1000)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(sub_node)
        stop = threading.Event()

        def spin_until_stopped() -> None:
            while not stop.is_set():
                ex.spin_once(timeout_sec=0.02)

        spin = threading.Thread(target=spin_until_stopped)
        spin.start()
        try:
            opt = ReplayOptions(topics=[r"/uav1/odom", "/uav0/fm_state"], rate=4.0, clock_period_s=0.1,
                                wait_for_subscribers_s=10.0)
            stats = replay(small_bag, pub_node, opt)
            time.sleep(0.5)
        finally:
            stop.set()
            spin.join(5)
        assert stats.per_topic["/uav1/odom"] == 61
        assert stats.messages == 61 + 8
        # 6 s of bag at 4x: ~1.5 s of wall time
        assert 1.2 < stats.wall_s < 4.0
        assert len(got["odom"]) >= 55  # loopback, reliable: all of them in practice
        assert got["state"][0] == "start" and "follow_me" in got["state"]
        # received odometry is the recorded content, spaced ~0.1 s / 4 in wall time
        first = got["odom"][0][1]
        assert first.header.frame_id == "map" and abs(first.pose.pose.position.z) < 1e-9
        gaps = [b[0] - a[0] for a, b in zip(got["odom"], got["odom"][1:])]
        assert 0.01 < sorted(gaps)[len(gaps) // 2] < 0.06
        # /clock from log time, monotonic, covering the bag
        clk = got["clock"]
        assert len(clk) > 40 and all(b >= a for a, b in zip(clk, clk[1:]))
        from followme_nodes.analysis.synthetic import T0_NS
        assert clk[0] >= T0_NS and clk[-1] >= T0_NS + 5_900_000_000
    finally:
        if ex is not None:
            ex.shutdown()
        for n in (sub_node, pub_node):
            if n is not None:
                n.destroy_node()
        if ctx.ok():
            rclpy.shutdown(context=ctx)


def test_replay_start_duration_loop(small_bag):
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, args=[])
    node = None
    try:
        node = rclpy.create_node("replay_test_window", context=ctx)
        opt = ReplayOptions(topics=["/uav0/odom"], start_s=2.0, duration_s=1.0, rate=20.0, loop=True, max_loops=3,
                            clock=False)
        stats = replay(small_bag, node, opt)
        assert stats.loops == 3
        assert stats.per_topic["/uav0/odom"] == 3 * 11  # t = 2.0 .. 3.0 s at 10 Hz, three passes
        assert stats.clock_messages == 0
        with pytest.raises(ReplayError):
            replay(small_bag, node, ReplayOptions(start_s=100.0))
    finally:
        if node is not None:
            node.destroy_node()
        if ctx.ok():
            rclpy.shutdown(context=ctx)
