"""Features the README and the command-line help promise, each flown once through `followme`:
repeating a recorded experiment, the demo, a custom formation, a dataflash .bin pilot trace, and
what `ok` means."""
import json
import struct

import numpy as np
import pytest

from followme_msgs_py.bag import BagReader
from followme_nodes.cli import main
from followme_sim.mission import Mission
from followme_sim.result import FlightResult


def fly_json(capsys, *argv) -> dict:
    rc = main(["fly", "--engine", "batch", "--no-progress", "--json", *argv])
    out = capsys.readouterr().out
    doc = json.loads(out[:out.rindex("}") + 1])
    assert rc == (0 if doc["ok"] else 1)
    return doc


def recorded_mission(bag) -> dict:
    with BagReader(str(bag)) as reader:
        return reader.mission


def test_fly_from_bag_repeats_the_recorded_experiment(tmp_path, capsys):
    first = fly_json(capsys, "--uavs", "4", "--formation", "linear", "--distance", "30", "--seed", "7",
                     "--duration", "30", "--loss", "fixed_range", "--bag", str(tmp_path / "a.mcap"))
    again = fly_json(capsys, "--from-bag", str(tmp_path / "a.mcap"), "--bag", str(tmp_path / "b.mcap"))
    assert recorded_mission(tmp_path / "b.mcap")["mission"] == recorded_mission(tmp_path / "a.mcap")["mission"]
    assert again["uavs"] == 4 and again["formation"] == "linear" and again["seed"] == 7
    for key in ("sigma", "epsilon", "sim_time_s", "follow_window_s", "coordinates_missed"):
        assert again[key] == first[key], key  # the batch engine is deterministic for a mission


def test_fly_from_a_missing_bag_is_one_line(tmp_path, capsys):
    assert main(["fly", "--engine", "batch", "--from-bag", str(tmp_path / "none.mcap"),
                 "--bag", str(tmp_path / "b.mcap")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.slow
def test_demo_flies_analyses_and_draws(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--engine", "batch", "--duration", "40", "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    rec = recorded_mission(out / "demo.mcap")
    m = rec["mission"]
    assert (m["formation"], m["uavs"], m["distance_m"], m["period_s"], m["loss"], m["seed"], m["duration_s"]) == \
        ("matrix", 9, 75.0, 1.0, "wifi_5ghz", 1, 40.0)
    for png in ("trajectories.png", "sigma_time.png", "epsilon_time.png", "sigma_box.png", "nearest_neighbour.png"):
        assert (out / "plots" / png).stat().st_size > 10_000, png
    assert "epsilon" in text and "analysis failed" not in text


def test_custom_formation_in_a_whole_flight(tmp_path, capsys):
    """A V of four followers from a YAML file: each slave flies to and follows its own offset."""
    offsets = [[-20.0, -20.0], [20.0, -20.0], [-40.0, -40.0], [40.0, -40.0]]
    path = tmp_path / "vee.yaml"
    path.write_text("offsets:\n" + "".join(f"  - [{x}, {y}]\n" for x, y in offsets))
    bag = tmp_path / "vee.mcap"
    doc = fly_json(capsys, "--formation", "custom", "--custom-formation", str(path), "--uavs", "5",
                   "--loss", "unrestricted", "--controller", "predictive", "--duration", "60", "--bag", str(bag))
    assert doc["ok"] and doc["formation"] == "custom" and doc["collisions"] == 0
    rec = recorded_mission(bag)
    assert rec["offsets"] == offsets
    # the predictive law on the 4.7 profile holds each slot to about a metre: the custom offsets were flown
    assert doc["epsilon"]["max"] < 3.0, doc["epsilon"]
    with BagReader(str(bag)) as reader:
        odom = reader.odometry_arrays(r"/uav[0-9]+/odom")
    final = {i: np.array([odom[f"/uav{i}/odom"].x[-1], odom[f"/uav{i}/odom"].y[-1]]) for i in range(5)}
    spread = max(np.linalg.norm(final[i] - final[j]) for i in range(1, 5) for j in range(1, 5))
    assert spread > 60.0  # the outer slaves landed 80 m apart, as the V puts them


def write_dataflash_bin(path, seconds: float = 60.0) -> None:
    """A minimal ArduPilot dataflash log: FMT records, then RCIN at 10 Hz and GPS at 5 Hz.
    The pilot pushes pitch (C2) forward from 10 s on; the GPS walks north."""
    def fmt(msg_type: int, length: int, name: str, form: str, cols: str) -> bytes:
        return struct.pack("<BBBBB4s16s64s", 0xA3, 0x95, 128, msg_type, length, name.encode(), form.encode(),
                           cols.encode())

    out = bytearray(fmt(128, 89, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns"))
    out += fmt(129, 19, "RCIN", "QHHHH", "TimeUS,C1,C2,C3,C4")
    out += fmt(130, 38, "GPS", "QBIHLLfff", "TimeUS,Status,GMS,GWk,Lat,Lng,Alt,Spd,GCrs")
    for k in range(int(seconds * 10)):
        us = 1_000_000 + k * 100_000
        pitch = 1300 if k >= 100 else 1500
        out += struct.pack("<BBBQHHHH", 0xA3, 0x95, 129, us, 1500, pitch, 1500, 1500)
        if k % 2 == 0:
            out += struct.pack("<BBBQBIHiifff", 0xA3, 0x95, 130, us, 3, 300_000_000 + us // 1000, 2300,
                               int(39.4800e7) + 4 * k, int(-0.3400e7), 100.0 + 0.01 * k, 2.0, 0.0)
    path.write_bytes(bytes(out))


def test_bin_trace_import_and_flight(tmp_path, capsys):
    from followme_sim.pilot import load_trace

    src, dst = tmp_path / "flight.bin", tmp_path / "trace.mcap"
    write_dataflash_bin(src)
    assert main(["trace", "import", str(src), str(dst)]) == 0
    capsys.readouterr()
    tr = load_trace(dst)
    assert tr.rc_pwm.shape[1] == 4 and len(tr.rc_t) == 600
    assert set(tr.rc_pwm[:, 1].tolist()) == {1500, 1300}
    assert tr.gps_lat[0] == pytest.approx(39.48, abs=1e-6) and tr.gps_lat[-1] > tr.gps_lat[0]
    assert tr.duration == pytest.approx(59.9, abs=0.2)
    doc = fly_json(capsys, "--trace", str(dst), "--uavs", "3", "--loss", "unrestricted",
                   "--bag", str(tmp_path / "bin.mcap"))
    assert doc["ok"]


def result(states: dict[int, str]) -> FlightResult:
    return FlightResult(mission=Mission(uavs=3), bag=None, engine="batch", sim_time_s=1.0,
                        wall_time_s=1.0, final_states=states)


def test_ok_means_every_slave_landed_and_the_master_finished():
    assert result({0: "finished", 1: "landed", 2: "landed"}).ok
    assert not result({0: "landing", 1: "landed", 2: "landed"}).ok   # the master never finished
    assert not result({1: "landed", 2: "landed"}).ok                 # no word from the master
    assert not result({0: "finished", 1: "landed", 2: "following"}).ok
    assert not result({0: "finished"}).ok                            # no slaves at all
