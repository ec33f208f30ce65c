"""Whole FollowMe missions on the real ArduCopter firmware (SITL), each in its own loopback-only
network namespace (:mod:`netns_flight`), every SITL instance killed by its process id.

Skipped, with the reason, unless FOLLOWME_SITL and FOLLOWME_SITL_PARM (4.7) name the binary and its
parameter file (``make test-sitl``).  FOLLOWME_SITL_SPEEDUP (default 1) runs SITL that much faster
than real time, and the flight's clock with it; each test checks that SITL kept that pace.
"""
from __future__ import annotations

import math
import os

import numpy as np
import pytest
from netns_flight import run_in_netns
from sitl_missions import FAR_AWAY, TEST_SITE, firmware, homes, spec

from followme_sim.mission import Mission
from followme_sim.pilot.trace import default_trace_path

pytestmark = [pytest.mark.sitl, pytest.mark.slow, pytest.mark.timeout(3600)]   # real-time flights

SPEEDUP = float(os.environ.get("FOLLOWME_SITL_SPEEDUP", "1"))
GUIDED, LOITER, LAND, RTL = 4, 5, 9, 6


def need(version: str = "4.7") -> None:
    if firmware(version) is None:
        var = "FOLLOWME_SITL" if version == "4.7" else "FOLLOWME_SITL_35"
        pytest.skip(f"{var} and {var}_PARM not set: no real ArduCopter {version} SITL to fly "
                    "(build it as docs/real-firmware.md says, then make test-sitl)")


def fly(tmp_path, mission: Mission, site=TEST_SITE, version: str = "4.7", timeout_s: float = 1200.0, **extra) -> dict:
    need(version)
    sp = spec(tmp_path, mission, site, version=version, speedup=SPEEDUP, wall_timeout_s=timeout_s, **extra)
    r = run_in_netns(sp, tmp_path / "result.json", timeout_s + 120)
    assert "error" not in r or r["error"] is None, (r.get("error"), (tmp_path / "result.log").read_text()[-3000:])
    return r


def slave_paths(bag) -> dict[int, list[str]]:
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String

    from followme_msgs_py.bag import BagReader

    out: dict[int, list[str]] = {}
    with BagReader(bag) as rd:
        for topic, _t, data in rd.raw_messages(r"/uav[0-9]+/fm_state"):
            out.setdefault(int(topic.split("/")[1][3:]), []).append(deserialize_message(data, String).data)
    return out


def assert_paced(r: dict) -> None:
    """SITL kept the pace the flight's clock assumed (else the result would be unfaithful)."""
    speeds = [v for v in r["autopilot_speed"].values() if v is not None]
    assert speeds and min(speeds) > 0.9 * SPEEDUP, r["autopilot_speed"]


def assert_stamps_increase(bag, n: int) -> None:
    from followme_msgs_py.bag import BagReader

    with BagReader(bag) as rd:
        odo = rd.odometry_arrays(r"/uav[0-9]+/odom")
    for k in range(n):
        s = odo[f"/uav{k}/odom"].stamp_ns
        assert len(s) > 100 and np.all(np.diff(s) > 0), (k, int(np.sum(np.diff(s) <= 0)))


def mission3(**kw) -> Mission:
    base = dict(uavs=3, formation="linear", distance_m=30.0, duration_s=120.0, trace=str(default_trace_path()))
    return Mission(**{**base, **kw})


def assert_whole_mission(r: dict, n: int, site) -> None:
    assert r["summary"]["ok"], (r["final_states"], r["notes"])
    assert r["final_states"]["0"] == "finished"
    paths = slave_paths(r["summary"]["bag"])
    for k in range(1, n):
        assert "following" in paths[k] and paths[k][-1] == "landed", (k, paths[k])
    for k, st in r["vehicle_status"].items():    # every autopilot down, disarmed, parameters confirmed
        assert st["landed"] and not st["armed"] and st["link_ok"] and st["params"] == "ok", (k, st)
    # the mission origin is the master's home, wherever that is
    lat, lon, _ = r["mission"]["origin"]
    home = homes(n, site)[0]
    assert abs(lat - home[0]) < 1e-5 and abs(lon - home[1]) < 1e-5, (r["mission"]["origin"], home)
    assert any("(the master's home)" in x for x in r["notes"]), r["notes"]
    e = r["summary"]["epsilon"]["mean"]
    assert math.isfinite(e) and e < r["summary"]["distance_m"], r["summary"]["epsilon"]
    assert_paced(r)
    assert_stamps_increase(r["summary"]["bag"], n)


def test_three_vehicles_at_the_test_site(tmp_path):
    """The trace's sticks fly the master at ArduPilot's test site; the slaves take off, follow and
    land when the master lands."""
    r = fly(tmp_path, mission3())
    assert_whole_mission(r, 3, TEST_SITE)


def test_three_vehicles_far_away(tmp_path):
    """The same mission with the vehicles in Iceland: nothing assumes a place."""
    r = fly(tmp_path, mission3(seed=3), site=FAR_AWAY)
    assert_whole_mission(r, 3, FAR_AWAY)


def test_three_vehicles_on_3_5_7(tmp_path):
    """The paper's firmware: no SET_MESSAGE_INTERVAL, no MAV_CMD_DO_SET_MODE, WPNAV_LOIT_SPEED."""
    r = fly(tmp_path, mission3(firmware="arducopter-3.5"), version="3.5")
    assert_whole_mission(r, 3, TEST_SITE)
    log = (tmp_path / "result.log").read_text()
    assert "REQUEST_DATA_STREAM instead" in log and "SET_MODE instead" in log
    assert "parameters read back: WPNAV_LOIT_SPEED=500" in log


def test_pilot_takes_a_slave_over_and_hands_it_back(tmp_path):
    r = fly(tmp_path, mission3(duration_s=150.0),
            events=[{"when": "all_following", "do": "takeover", "uav": 1, "hold_s": 15.0, "delay_s": 5.0}])
    assert [e["event"] for e in r["events"]] == ["pilot took uav1 over (LOITER)", "pilot handed uav1 back (GUIDED)"]
    assert r["summary"]["ok"], (r["final_states"], r["notes"])
    log = (tmp_path / "result.log").read_text()
    assert "uav1: pilot changed mode to LOITER: bridge stops commanding" in log
    assert "uav1: pilot returned to GUIDED: commanding again" in log
    assert r["bridge_stats"]["1"].get("setpoints_dropped", 0) > 0     # dropped while the pilot flew it
    paths = slave_paths(r["summary"]["bag"])
    assert paths[1][-1] == "landed"


def test_slave_sitl_killed_the_others_go_on(tmp_path):
    r = fly(tmp_path, mission3(duration_s=150.0),
            events=[{"when": "all_following", "do": "kill_sitl", "uav": 2, "delay_s": 10.0}])
    assert any(x.startswith("uav2 lost at") for x in r["notes"]), r["notes"]
    assert r["final_states"]["2"] == "fault" and r["final_states"]["1"] == "landed"
    assert r["final_states"]["0"] == "finished"
    assert not r["summary"]["ok"]   # a slave was lost: not a clean flight


def test_master_sitl_killed_slaves_hold_then_land(tmp_path):
    r = fly(tmp_path, mission3(duration_s=150.0),
            events=[{"when": "all_following", "do": "kill_sitl", "uav": 0, "delay_s": 10.0}])
    assert any(x.startswith("uav0 lost at") for x in r["notes"]), r["notes"]
    paths = slave_paths(r["summary"]["bag"])
    for k in (1, 2):
        assert r["final_states"][str(k)] == "landed", r["final_states"]
        after = paths[k][paths[k].index("following"):]
        assert after[:2] == ["following", "link_lost"] and after[-1] == "landed", after   # held, then landed


def test_bridge_dies_autopilot_failsafe_lands(tmp_path):
    """The whole flight process dies mid-flight: ArduCopter's GCS failsafe (FS_GCS_ENABLE 5, set
    and read back by the launcher) lands every vehicle by itself."""
    r = fly(tmp_path, mission3(duration_s=150.0), watch_s=60.0,
            events=[{"when": "all_following", "do": "exit", "delay_s": 5.0}])
    watch = r["watch"]
    assert watch, r
    last = watch[-1]
    for k in ("1", "2"):
        modes = {w[k]["mode"] for w in watch if k in w and "mode" in w[k]}
        assert LAND in modes, (k, modes)
        assert not last[k]["armed"] and last[k].get("rel_alt_m", 0.0) < 1.0, last   # landed and disarmed
    assert any("rel_alt_m" in w.get("1", {}) for w in watch), watch[-1]


def test_predictive_nine_vehicles_matrix(tmp_path):
    # --duration counts from the mission start: about 40 s of set-up, then 120 s of the trace
    r = fly(tmp_path, Mission(uavs=9, formation="matrix", distance_m=75.0, duration_s=160.0, controller="predictive",
                              trace=str(default_trace_path())), timeout_s=1800.0)
    assert r["summary"]["ok"], (r["final_states"], r["notes"])
    assert r["summary"]["collisions"] == 0
    assert_paced(r)
    assert r["summary"]["epsilon"]["mean"] < 20.0, r["summary"]["epsilon"]
