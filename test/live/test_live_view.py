"""The live view: a real WebSocket client subscribes to `followme view` and `followme fly --live`
and decodes what they serve (protobuf from the advertised schemas, JSON)."""
from __future__ import annotations

import asyncio
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from followme_core.headings import body_to_map
from followme_nodes.analysis.synthetic import T0_NS, SyntheticFlight, write_synthetic_bag

sys.path.insert(0, str(Path(__file__).parent))
from foxglove_client import collect  # noqa: E402
from test_tf import assert_tf_matches_odometry  # noqa: E402

CLI = [sys.executable, "-c", "import sys; from followme_nodes.cli import main; sys.exit(main())"]
SHIFT = (3.0, 4.0)  # every slave 5 m off its slot: epsilon = 5, sigma = 0
DROPPED = [0, 1, 2, 3, 4]  # Coordinates uav2 never hears


def _start(args: list[str]) -> tuple[subprocess.Popen, str]:
    p = subprocess.Popen(CLI + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = p.stderr.readline()
    m = re.search(r"ws://(\S+):(\d+)", line)
    if not m:
        p.kill()
        raise AssertionError(f"no server address: {line!r} {p.stderr.read()}")
    return p, m.group(0)


def _listening(port: int) -> list[str]:
    """Local addresses (hex ip:port, as /proc/net/tcp{,6} lists them) listening on ``port``."""
    out = []
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(name).read_text().splitlines()[1:]:
            f = line.split()
            if f[3] == "0A" and int(f[1].split(":")[1], 16) == port:
                out.append(f[1].split(":")[0])
    return out


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    bag = tmp_path_factory.mktemp("live") / "syn.mcap"
    truth = write_synthetic_bag(bag, SyntheticFlight(uavs=4, duration_s=40.0, shift_m=SHIFT, drop={2: DROPPED}))
    return bag, truth


def test_view_serves_poses_slots_errors_loss_and_states_of_a_bag(synthetic):
    bag, truth = synthetic
    proc, url = _start(["view", str(bag), "--port", "0", "--rate", "40"])
    try:
        port = int(url.rsplit(":", 1)[1])
        assert _listening(port) == ["0100007F"]  # 127.0.0.1 only, and no IPv6 socket
        res = asyncio.run(collect(url, ["/tf", "/followme/metrics", "/followme/states", "/followme/slots"],
                                  lambda r: False, timeout_s=60))
        assert proc.wait(timeout=30) == 0, proc.stderr.read()
    finally:
        proc.kill()
    assert res["subprotocol"] == "foxglove.sdk.v1"
    t_s, pos = truth["t"], truth["positions"]  # (N, T, 3)
    assert len(res["/tf"]) > 300  # 40 s at a frame per 0.1 s of bag time
    for log_ns, msg in res["/tf"]:
        k = int(np.searchsorted(T0_NS + np.round(t_s * 1e9), log_ns)) - 1  # the last sample before the frame
        assert [t.child_frame_id for t in msg.transforms] == [f"uav{i}/base_link" for i in range(4)]
        for i, t in enumerate(msg.transforms):
            assert t.parent_frame_id == "map"
            assert (t.translation.x, t.translation.y, t.translation.z) == pytest.approx(tuple(pos[i, k]), abs=1e-9)
    lo, hi = truth["t_start"] + 2, truth["t_end"] - 2
    follow = [(t, m) for t, m in res["/followme/metrics"] if lo < (t - T0_NS) / 1e9 < hi]
    assert len(follow) > 40
    for _t, m in follow:
        for uid in (1, 2, 3):
            assert m[f"uav{uid}"]["epsilon_m"] == pytest.approx(5.0, abs=1e-6)
            assert m[f"uav{uid}"]["sigma_m"] == pytest.approx(0.0, abs=1e-6)
    last = res["/followme/metrics"][-1][1]
    sent = truth["coordinates_sent"]
    assert (last["uav1"]["heard"], last["uav1"]["sent"]) == (sent, sent)
    assert (last["uav2"]["heard"], last["uav2"]["sent"]) == (sent - len(DROPPED), sent)
    assert last["uav2"]["loss_total"] == pytest.approx(len(DROPPED) / sent)
    states = {s for _t, m in res["/followme/states"] for s in m.values()}
    assert {"follow_me", "following", "landed"} <= states
    # slots of the master's last Coordinates: its position + its heading-rotated offsets
    log_ns, update = res["/followme/slots"][len(res["/followme/slots"]) // 2]
    tc = truth["t_start"] + np.floor(((log_ns - T0_NS) / 1e9 - truth["t_start"] - 1e-9) / 1.0)  # period 1 s
    i = int(round(tc * 10))
    heading = truth["headings"][0, i]
    for k, uid in enumerate((1, 2, 3)):
        (ent,) = [e for e in update.entities if e.id == f"slot{uid}"]
        want = pos[0, i, :2] + body_to_map(truth["offsets"][k], heading)
        p = ent.spheres[0].pose.position
        assert (p.x, p.y) == pytest.approx(tuple(want), abs=1e-4)  # Coordinates carry float32 positions
        assert ent.arrows, "no error vector"


@pytest.mark.ros
def test_fly_live_streams_a_running_ros_flight(tmp_path):
    bag = tmp_path / "live.mcap"
    t0 = time.monotonic()
    proc, url = _start(["fly", "--uavs", "3", "--formation", "linear", "--duration", "40", "--rtf", "5",
                        "--live", "0", "--bag", str(bag), "--no-progress"])
    try:
        assert _listening(int(url.rsplit(":", 1)[1])) == ["0100007F"]
        res = asyncio.run(collect(url, ["/tf", "/followme/states"], lambda r: False, timeout_s=120))
        ran_s = time.monotonic() - t0
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 0, err[-2000:]
    assert len(res["/tf"]) >= 50, (len(res["/tf"]), ran_s)  # 10 frames a wall second while it flies
    from followme_msgs_py.bag import BagReader

    with BagReader(bag) as r:
        odom = r.odometry_arrays(r"/uav[0-9]+/odom")
    recorded = {i: np.stack([odom[f"/uav{i}/odom"].x, odom[f"/uav{i}/odom"].y, odom[f"/uav{i}/odom"].z], -1)
                for i in range(3)}
    moved = set()
    for _log_ns, msg in res["/tf"]:
        for t in msg.transforms:
            i = int(t.child_frame_id.split("/")[0][3:])
            p = np.array([t.translation.x, t.translation.y, t.translation.z])
            # each live pose is one the sim published (and the bag recorded)
            assert np.min(np.abs(recorded[i] - p).max(axis=1)) < 1e-9, (i, p)
            if p[2] > 5.0:
                moved.add(i)
    assert moved == {0, 1, 2}
    seen = [m["uav1"] for _t, m in res["/followme/states"]]
    assert "following" in seen and seen[-1] in ("landing", "landed")
    assert_tf_matches_odometry(bag, 3)  # the ROS engine's bag has /tf too


@pytest.mark.parametrize("args, named", [
    (["view", "/nonexistent/x.mcap"], "/nonexistent/x.mcap"),
    (["view", "{bag}", "--port", "70000"], "70000"),
    (["fly", "--engine", "batch", "--live", "--bag", "{tmp}/b.mcap"], "--live"),
])
def test_bad_input_is_one_line_and_exit_2(synthetic, tmp_path, args, named):
    args = [a.format(bag=synthetic[0], tmp=tmp_path) for a in args]
    r = subprocess.run(CLI + args, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0] and "Traceback" not in r.stderr, r.stderr
