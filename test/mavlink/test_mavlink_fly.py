"""``followme fly --vehicles mavlink``: whole FollowMe flights with every vehicle behind its own
MAVLink bridge, against the simulator's MAVLink vehicles (no SITL here): the sim serves ArduCopter-
like endpoints on loopback ports and publishes no vehicle interface, so every odom, setpoint and
command goes bridge ↔ MAVLink; the sim's radio medium still carries the protocol topics."""
from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import time

import pytest

from followme_sim.mission import Mission

pytestmark = [pytest.mark.ros]

SLAVE_PATH = ["hello", "taking_off", "moving_to_slot", "wait_master", "following", "landing", "landed"]


def free_base_port(n: int, step: int = 10) -> int:
    """A base port with base + step·k free on loopback for k < n."""
    for _ in range(100):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        base = s.getsockname()[1]
        s.close()
        if base + step * n >= 65535:
            continue
        socks = []
        try:
            for k in range(n):
                t = socket.socket()
                socks.append(t)
                t.bind(("127.0.0.1", base + step * k))
            return base
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
    raise RuntimeError("no free port block")


def fm_states(bag) -> dict[int, list[str]]:
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String

    from followme_msgs_py.bag import BagReader

    out: dict[int, list[str]] = {}
    with BagReader(bag) as r:
        for topic, _t, data in r.raw_messages(r"/uav[0-9]+/fm_state"):
            out.setdefault(int(topic.split("/")[1][3:]), []).append(deserialize_message(data, String).data)
    return out


def assert_flown(result, bag, n):
    assert result.ok, (result.final_states, result.notes)
    assert result.engine == "ros-mavlink"
    assert not result.collisions
    states = fm_states(bag)
    for uid in range(1, n):
        seq = [s for s in states.get(uid, []) if s in SLAVE_PATH]
        dedup = [s for k, s in enumerate(seq) if k == 0 or s != seq[k - 1]]
        assert dedup == SLAVE_PATH, (uid, states.get(uid))
    for uid, st in result.vehicle_status.items():   # every vehicle down and disarmed, as its bridge saw it
        assert st["landed"] and not st["armed"] and st["link_ok"], (uid, st)
    for uid in range(1, n):
        assert result.counters[uid]["setpoints_sent"] >= 20, result.counters
    from followme_nodes.analysis.compute import analyze_bag

    summary = analyze_bag(bag).summary
    s, e = summary["sigma"]["mean"], summary["epsilon"]["mean"]
    assert math.isfinite(s) and math.isfinite(e), summary
    # no lower bound on ε beyond "some": how far the followers trail depends on how fast this
    # machine runs the real-time autopilots and the graph, which load changes
    assert 0.0 <= s < 10.0 and 0.0 < e < 40.0, (s, e)
    assert summary["duration_s"] > 20.0


def test_fly_3_uavs_trace_replayed_as_rc_override(tmp_path):
    """The sim serves the autopilots (in process); --trace: the launcher flies the master with
    LOITER, arm and RC_CHANNELS_OVERRIDE; the vehicles start on a grid and fly to their slots."""
    from followme_nodes.launch import run_ros
    from followme_sim.pilot.trace import default_trace_path

    n = 3
    base = free_base_port(n)
    params = tmp_path / "p.yaml"
    params.write_text("sim:\n  ros__parameters:\n    mavlink: true\n")
    m = Mission(uavs=n, formation="linear", duration_s=75.0, seed=2, start_layout="grid",
                trace=str(default_trace_path()))
    bag = tmp_path / "mav.mcap"
    urls = [f"tcp:127.0.0.1:{base + 10 * k}" for k in range(n)]
    r = run_ros(m, bag, vehicles="mavlink", connect=urls, params_file=str(params), progress=False,
                wall_timeout_s=200)
    assert_flown(r, bag, n)
    assert any("RC_CHANNELS_OVERRIDE sent" in note and int(note.split()[1]) > 100 for note in r.notes), r.notes
    assert r.final_states[0] == "finished"
    assert r.bridge_stats[0].get("setpoints_sent", 0) == 0 and r.bridge_stats[1]["setpoints_sent"] >= 20


def test_fly_against_followme_sim_sim_mavlink(tmp_path, monkeypatch):
    """``followme_sim sim --mavlink`` in its own process is the autopilots, the radio and the clock
    (its pilot flies the master and lands it); run_ros drives its vehicles through bridges."""
    from followme_msgs_py.env import ensure_localhost_discovery
    from followme_nodes import launch_mavlink
    from followme_nodes.launch import run_ros

    monkeypatch.setattr(launch_mavlink, "DISCOVERY_WAIT_S", 20.0)  # a loaded machine discovers slowly

    n = 3
    base = free_base_port(n)
    m = Mission(uavs=n, formation="linear", duration_s=70.0, seed=5)
    env = dict(os.environ)
    ensure_localhost_discovery(env)
    import yaml

    params = tmp_path / "sim.yaml"
    params.write_text(yaml.safe_dump({"sim": {"ros__parameters": {"mission": m.to_json(),
                                                                   "wait_subscribers": n + 2, "rtf": 10.0}}}))
    log = open(tmp_path / "sim.log", "wb")
    sim = subprocess.Popen([sys.executable, "-m", "followme_sim.sim_node", "--mavlink", "--mavlink-base-port",
                            str(base), "--ros-args", "--params-file", str(params)],
                           env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        urls = [f"tcp:127.0.0.1:{base + 10 * k}" for k in range(n)]
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:   # the endpoints listen once the sim node is up
            try:
                socket.create_connection(("127.0.0.1", base + 10 * (n - 1)), timeout=0.5).close()
                break
            except OSError:
                assert sim.poll() is None, (tmp_path / "sim.log").read_text()
                time.sleep(0.2)
        bag = tmp_path / "ext.mcap"
        r = run_ros(m, bag, vehicles="mavlink", connect=urls, progress=False, wall_timeout_s=150)
        assert any("already running followme_sim sim" in note for note in r.notes), r.notes
        assert_flown(r, bag, n)
        assert not any("RC_CHANNELS_OVERRIDE" in note for note in r.notes)
    finally:
        sim.terminate()
        try:
            sim.wait(timeout=10)
        except subprocess.TimeoutExpired:
            sim.kill()
            sim.wait()
        log.close()


FAKE_SITL = """
import json, sys, time
import numpy as np
from followme_sim.mavlink_endpoint import MavlinkEndpoints
from followme_sim.mission import Mission
from followme_sim.vehicle import Mode
from followme_sim.world import World

mission, base, speedup = Mission.from_dict(json.loads(sys.argv[1])), int(sys.argv[2]), float(sys.argv[3])
world = World(mission)
eps = MavlinkEndpoints(world, base_port=base, prearm_delay_s=2.0)
print("listening", flush=True)
wall0, m = time.monotonic(), world.model
while world.time < 600:
    ahead = world.time - speedup * (time.monotonic() - wall0)
    if ahead > 0:
        time.sleep(ahead / speedup)
    m.step()   # the physics only (LOITER lift-off included): it is flown over MAVLink
    eps.poll()
"""


def test_fly_sitl_like_swarm_radio_from_the_launcher(tmp_path):
    """Autopilots elsewhere (a SITL-like process: MAVLink endpoints, no ROS, no pilot, running
    ``speedup`` times real time): the launcher's sim is only the radio medium (positions from the
    bridges' odometry) and the clock at ``rtf``; --trace flies the master over RC override."""
    from followme_msgs_py.env import ensure_localhost_discovery
    from followme_nodes.launch import run_ros
    from followme_sim.pilot.trace import default_trace_path

    n, speedup = 3, 8.0
    base = free_base_port(n)
    m = Mission(uavs=n, formation="linear", duration_s=100.0, seed=7, start_layout="grid",
                trace=str(default_trace_path()))
    script = tmp_path / "fake_sitl.py"
    script.write_text(FAKE_SITL)
    env = dict(os.environ)
    ensure_localhost_discovery(env)
    sitl = subprocess.Popen([sys.executable, str(script), m.to_json(), str(base), str(speedup)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        assert sitl.stdout.readline().strip() == b"listening"
        bag = tmp_path / "sitl.mcap"
        r = run_ros(m, bag, vehicles="mavlink", connect=[f"tcp:127.0.0.1:{base + 10 * k}" for k in range(n)],
                    rtf=speedup, progress=False, wall_timeout_s=150)
        assert not any("already running" in note for note in r.notes), r.notes
        assert_flown(r, bag, n)
        assert any("RC_CHANNELS_OVERRIDE sent" in note for note in r.notes), r.notes
    finally:
        sitl.kill()
        sitl.wait()


def test_sim_cli_flags():
    from followme_sim.sim_node import cli_overrides

    values, rest = cli_overrides(["sim", "--mavlink", "--mavlink-base-port", "6100", "--no-pilot",
                                  "--ros-args", "-p", "rtf:=1.0"])
    assert values == {"mavlink": True, "mavlink_base_port": 6100, "pilot": False}
    assert rest == ["sim", "--ros-args", "-p", "rtf:=1.0"]
    assert cli_overrides(["sim"]) == ({}, ["sim"])


def test_connect_errors(tmp_path):
    from followme_nodes.cli import UserError
    from followme_nodes.launch import run_ros

    with pytest.raises(UserError, match="one URL per vehicle"):
        run_ros(Mission(uavs=3), tmp_path / "a.mcap", vehicles="mavlink", connect=["tcp:127.0.0.1:5760"],
                progress=False)
    with pytest.raises(UserError, match="not a MAVLink connection"):
        run_ros(Mission(uavs=2), tmp_path / "b.mcap", vehicles="mavlink", connect=["tcp:127.0.0.1:5760", "bogus"],
                progress=False)
    with pytest.raises(UserError, match="without --connect"):
        run_ros(Mission(uavs=2), tmp_path / "c.mcap", vehicles="mavlink", progress=False)
    with pytest.raises(UserError, match="telemetry"):
        run_ros(Mission(uavs=2, pilot="telemetry", trace="x.txt"), tmp_path / "d.mcap",
                vehicles="mavlink", connect=["tcp:127.0.0.1:5760", "tcp:127.0.0.1:5770"], progress=False)
