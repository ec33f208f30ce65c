"""`followme echo TOPIC`, live: a separate process subscribes to a carrier topic and prints every
FollowMe frame that a publisher in this process sends, decoded, filtered by type."""
import json
import os
import subprocess
import sys
import time

import pytest

pytestmark = [pytest.mark.ros]
CLI = "import sys; from followme_nodes.cli import main; sys.exit(main())"


def test_echo_prints_live_frames_decoded_and_filtered():
    import rclpy
    from std_msgs.msg import UInt8MultiArray

    from followme_core.messages import Coordinates, Hello
    from followme_msgs_py import qos
    from followme_msgs_py.bag.cdr import encode_uint8_multiarray
    from followme_msgs_py.codec import encode

    topic = f"/echo_test_{os.getpid()}/protocol_tx"
    echo = subprocess.Popen([sys.executable, "-c", CLI, "echo", topic, "--json", "-n", "3",
                             "--type", "Coordinates", "--timeout", "90"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("echo_test_publisher", context=ctx, start_parameter_services=False)
        pub = node.create_publisher(UInt8MultiArray, topic, qos.PROTOCOL_QOS)
        seq = 0
        deadline = time.monotonic() + 90
        while echo.poll() is None and time.monotonic() < deadline:
            seq += 1
            for frame in (encode(Hello(sender=4, seq=seq, stamp=float(seq))), b"FM-not-a-frame",
                          encode(Coordinates(sender=0, seq=seq, stamp=float(seq), position=(1.5, -2.0, 20.0),
                                             heading=0.25, velocity=(3.0, 0.0, 0.0)))):
                pub.publish(encode_uint8_multiarray(frame))  # serialized publish: the carrier's CDR
            time.sleep(0.1)
        node.destroy_node()
    finally:
        ctx.try_shutdown()
    out, err = echo.communicate(timeout=30)
    assert echo.returncode == 0, err
    lines = [json.loads(line) for line in out.splitlines()]
    assert len(lines) == 3, out  # -n 3: exits after three frames that pass the filter
    assert {d["type"] for d in lines} == {"Coordinates"}   # the Hellos and the junk were filtered out
    for d in lines:
        assert d["sender"] == 0 and d["position"] == [1.5, -2.0, 20.0] and d["heading"] == 0.25
        assert d["stamp"] == float(d["seq"])
    assert [d["seq"] for d in lines] == sorted(d["seq"] for d in lines)
