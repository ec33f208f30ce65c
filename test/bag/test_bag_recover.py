"""Crash safety: SIGKILL mid-write then recover(); SIGTERM/SIGINT with install_signal_close."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from followme_msgs_py.bag import BagError, BagReader, check_rosbag2_compat, recover
from followme_msgs_py.bag.recover import main as recover_main

CHILD = r"""
import signal, sys, time
from followme_msgs_py.bag import BagWriter, install_signal_close
# a child of a background job starts with SIGINT ignored; the test is about Python's default
signal.signal(signal.SIGINT, signal.default_int_handler)
from followme_msgs_py.bag.cdr import encode_odometry
path, mode = sys.argv[1], sys.argv[2]
w = BagWriter(path, chunk_size=8000, mission={"name": "crash", "mode": mode})
w.add_topic("/uav_01/odom", "nav_msgs/msg/Odometry")
if mode != "kill":
    install_signal_close(w)
i = 0
try:
    while True:
        w.write_raw("/uav_01/odom", i * 100_000_000, encode_odometry(i, "map", "b", (float(i), 0.0, 0.0)))
        i += 1
        if i == 120:
            print("ready", flush=True)
        if i > 120:
            time.sleep(0.001)
except KeyboardInterrupt:
    print("interrupted", w.closed, flush=True)
    sys.exit(3)
"""


def _run_child(tmp_path: Path, mode: str) -> tuple[subprocess.Popen, Path]:
    path = tmp_path / f"{mode}.mcap"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path), mode], stdout=subprocess.PIPE,
                            text=True, env=env)
    line = proc.stdout.readline()
    assert line.strip() == "ready", line
    time.sleep(0.2)
    return proc, path


def test_sigkill_then_recover(tmp_path):
    proc, path = _run_child(tmp_path, "kill")
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    with pytest.raises(BagError, match="truncated"):
        BagReader(path)
    assert any("truncated" in p for p in check_rosbag2_compat(path))
    dst = tmp_path / "fixed.mcap"
    info = recover(path, dst)
    # 120 Odometry messages of ~720 B each fill >= 10 chunks of 8000 B before "ready"
    assert info["chunks"] >= 10 and info["messages"] >= 120 and info["truncated"]
    assert check_rosbag2_compat(dst) == []
    with BagReader(dst) as r:
        assert r.mission == {"name": "crash", "mode": "kill"}
        xs = r.odometry_arrays()["/uav_01/odom"].x
        assert r.topics["/uav_01/odom"].count == info["messages"] == len(xs)
    assert list(xs) == [float(i) for i in range(len(xs))]


def test_recover_of_complete_bag_is_lossless_and_cli(tmp_path, capsys):
    sys.path.insert(0, os.path.dirname(__file__))
    from bag_helpers import sample_bag

    src = sample_bag(tmp_path / "ok.mcap", n=25)
    dst = tmp_path / "copy.mcap"
    info = recover(src, dst)
    assert info == {"messages": 50, "chunks": 1, "dropped_bytes": 0, "truncated": False}
    with BagReader(src) as a, BagReader(dst) as b:
        assert list(a.raw_messages()) == list(b.raw_messages())
        assert a.mission == b.mission
    assert recover_main([str(tmp_path / "nope.mcap"), str(tmp_path / "x.mcap")]) == 2
    assert "error: cannot read" in capsys.readouterr().err
    with pytest.raises(BagError, match="different"):
        recover(src, src)


@pytest.mark.parametrize("sig, code, says", [(signal.SIGTERM, -signal.SIGTERM, ""),
                                             (signal.SIGINT, 3, "interrupted True")])
def test_signal_closes_file(tmp_path, sig, code, says):
    proc, path = _run_child(tmp_path, "signal")
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=10)
    assert proc.returncode == code
    assert says in out
    assert check_rosbag2_compat(path) == []
    with BagReader(path) as r:
        assert r.topics["/uav_01/odom"].count >= 120
        assert r.mission["mode"] == "signal"
