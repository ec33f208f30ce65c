"""Robustness at volume (shortened; bench/bench_fuzz.py and bench/bench_recover.py run the full
counts): fuzzed frames into a running follower node, and a recorder killed mid-recording."""
from __future__ import annotations

import pathlib
import random
import sys
import time

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).parent))

pytestmark = [pytest.mark.ros]


def test_fuzzed_frames_into_a_running_slave_are_all_counted(tmp_path):
    import rclpy
    from fuzz_frames import FrameFuzzer
    from std_msgs.msg import UInt8MultiArray

    from followme_msgs_py import qos
    from followme_msgs_py.auth import write_key
    from followme_msgs_py.bag.cdr import encode_uint8_multiarray
    from followme_msgs_py.ros_runtime import make_executor, overrides, tear_down
    from followme_nodes.slave_node import SlaveNode

    key = write_key(tmp_path / "swarm.key")
    fuzz = FrameFuzzer(key, seed=5)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    slave = src = ex = None
    try:
        key_param = overrides({"key_file": str(tmp_path / "swarm.key")})
        slave = SlaveNode(uav_id=7, context=ctx, parameter_overrides=key_param)
        src = rclpy.create_node("fuzzer", context=ctx)
        pub = src.create_publisher(UInt8MultiArray, "/uav7/protocol_rx", qos.PROTOCOL_QOS)
        ex = make_executor(ctx)
        ex.add_node(slave)
        ex.add_node(src)
        deadline = time.monotonic() + 10
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)

        def counted() -> int:
            return slave.dropped_frames + slave.machine.counters["received"]

        sent = 0
        for _ in range(100):  # 20 000 frames, 200 at a time (within the follower's receive queue)
            for _ in range(200):
                pub.publish(encode_uint8_multiarray(fuzz.next()))
                sent += 1
            deadline = time.monotonic() + 10
            while counted() < sent and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.01)
        c = slave.counters
        assert counted() == sent, (counted(), sent, c)
        # each kind was seen: garbage, broken tags, no tag, and the genuine frames (replays) got through
        assert c["malformed"] > 1000 and c["bad_tag"] > 1000 and c["unsigned"] > 500, c
        assert 0 < c["received"] < 0.2 * sent, c
        assert slave.machine.state.value == "start"  # no frame moved it (no vehicle yet)
    finally:
        tear_down(ex, [nd for nd in (slave, src) if nd is not None], [ctx])


@pytest.mark.slow
def test_recorder_killed_mid_recording_loses_at_most_a_second(tmp_path):
    from recorder_kill import Heartbeat, kill_and_recover

    beat = Heartbeat()
    rng = random.Random(11)
    try:
        runs = [kill_and_recover(beat, str(tmp_path), rng, k) for k in range(5)]
    finally:
        beat.close()
    for r in runs:
        assert r["recovered"], r
        assert r["messages"] > 0 and 0.0 <= r["loss_s"] <= 1.0, runs
