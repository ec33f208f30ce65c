"""A new user's first run of the command line: usage, output streams, error lines, files kept safe."""
from __future__ import annotations

import json
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from followme_nodes.cli import main, one_line

REPO = Path(__file__).resolve().parents[2]
FOLLOWME = [sys.executable, "-c", "import sys; from followme_nodes.cli import main; sys.exit(main())"]
SHORT = ["--uavs", "3", "--dt", "0.05", "--no-progress"]


def test_unknown_flag_prints_the_sub_command_usage(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["fly", "--bogus"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: followme fly ") and "--formation" in err
    assert "followme fly: error: unrecognized arguments: --bogus" in err


def test_unknown_flag_of_a_nested_action_prints_its_usage(capsys):
    with pytest.raises(SystemExit):
        main(["bag", "info", "x.mcap", "--bogus"])
    assert capsys.readouterr().err.startswith("usage: followme bag info ")


def test_fly_json_is_pure_json_on_stdout(tmp_path, capsys):
    bag = tmp_path / "f.mcap"
    rc = main(["fly", "--engine", "batch", *SHORT, "--duration", "30", "--json", "--bag", str(bag)])
    out = capsys.readouterr().out
    doc = json.loads(out)  # the whole of stdout: no "bag:" line after it
    assert rc == 0 and doc["bag"] == str(bag) and doc["ok"] is True


def test_fly_text_names_the_bag_once(tmp_path, capsys):
    bag = tmp_path / "f.mcap"
    assert main(["fly", "--engine", "batch", *SHORT, "--duration", "30", "--bag", str(bag)]) == 0
    out = capsys.readouterr().out
    assert out.count(str(bag.resolve())) == 1 and out.count("σ formation error") == 1


@pytest.mark.parametrize("duration", [40.0, 75.0])
def test_duration_is_the_flight_up_to_the_landing_command(tmp_path, duration):
    """``--duration D``: the Land command leaves the master at sim time D (set-up and take-off
    counted); the landing comes after and is reported apart."""
    from followme_core.messages import Land
    from followme_msgs_py.bag import BagReader
    from followme_msgs_py.carrier import carrier_payload
    from followme_msgs_py.codec import decode
    from followme_sim.batch import run_batch
    from followme_sim.mission import Mission

    bag = tmp_path / "d.mcap"
    r = run_batch(Mission(uavs=3, duration_s=duration, dt_s=0.05), bag)
    assert r.ok
    assert r.land_command_s == pytest.approx(duration, abs=0.05)
    assert r.follow_window_s[1] == pytest.approx(duration, abs=0.15)
    with BagReader(bag) as rd:
        lands = [t * 1e-9 for _tp, t, d in rd.raw_messages(["/uav0/protocol_tx"])
                 if isinstance(decode(carrier_payload(d)), Land)]
    assert lands and lands[0] == pytest.approx(duration, abs=0.15)
    assert r.sim_time_s > duration  # the landing is not part of D...
    assert f"flight {duration:.1f} s to the landing command (--duration)" in r.table()  # ...and said so


def test_duration_shorter_than_the_set_up_lands_at_once():
    from followme_sim.batch import run_batch
    from followme_sim.mission import Mission

    r = run_batch(Mission(uavs=3, duration_s=2.0, dt_s=0.05), None)
    assert r.ok  # every slave back on the ground
    assert r.land_command_s is not None and r.land_command_s < 30.0


def test_pilot_end_follows_the_trace_without_a_duration():
    from followme_sim.mission import Mission

    assert Mission().pilot_end_s(9.0, 684.0) == pytest.approx(693.0)
    assert Mission(duration_s=60.0).pilot_end_s(9.0, 684.0) == pytest.approx(60.0)
    assert Mission(duration_s=5.0).pilot_end_s(9.0, 684.0) == pytest.approx(9.0)


def test_demo_prints_each_result_once(tmp_path, capsys):
    out_dir = tmp_path / "demo"
    rc = main(["demo", "--engine", "batch", "--duration", "30", "--out", str(out_dir), "--no-progress"])
    out = capsys.readouterr().out
    assert rc == 0
    assert out.count("σ formation error") == 1 and out.count("ε global error") == 1
    assert out.count("demo.mcap") == 1
    assert f"plots: {out_dir / 'plots'}/" in out and (out_dir / "plots" / "sigma_box.png").exists()
    assert "took " in out.splitlines()[-1]


@pytest.mark.ros
@pytest.mark.slow
def test_ros_demo_keeps_node_logs_off_the_console(tmp_path):
    out_dir = tmp_path / "demo"
    p = subprocess.run([*FOLLOWME, "demo", "--duration", "40", "--out", str(out_dir)], capture_output=True,
                       text=True, timeout=240)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "[INFO]" not in p.stderr and "[INFO]" not in p.stdout
    logs = list((out_dir / "logs").glob("*.log"))
    assert logs and "→ follow_me" in "".join(f.read_text() for f in logs)  # the lines went to the file
    assert "node logs: " in p.stdout


@pytest.mark.ros
def test_echo_says_what_it_waits_for():
    p = subprocess.run([*FOLLOWME, "echo", "/uav0/protocol_tx", "--timeout", "1"], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0
    assert "listening on /uav0/protocol_tx" in p.stderr and "waiting for a publisher" in p.stderr


def test_yaml_errors_are_one_line_naming_the_file(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("offsets: [\n")
    rc = main(["fly", "--engine", "batch", "--formation", "custom", "--custom-formation", str(bad), "--bag",
               str(tmp_path / "x.mcap")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err and str(bad) in err and "line 2, column 1" in err


def test_os_error_without_its_file_gets_the_name():
    assert one_line(FileNotFoundError(2, "No such file or directory", "/x/y.mcap")) == \
        "/x/y.mcap: No such file or directory"


def test_refused_mavlink_connection_names_the_url():
    from followme_nodes.mavlink.connection import MavlinkLink

    with socket.socket() as s:  # a loopback port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(OSError, match=f"cannot connect to tcp:127.0.0.1:{port}"):
        MavlinkLink(f"tcp:127.0.0.1:{port}", connect_retries=0)


def test_analyze_on_a_pilot_trace_says_what_it_is(capsys):
    trace = REPO / "bags" / "pilot_trace.mcap"
    assert main(["analyze", str(trace)]) == 2
    err = capsys.readouterr().err
    assert "is a pilot trace" in err and f"followme fly --trace {trace}" in err and "'mission'" not in err


def test_bag_info_on_a_truncated_bag_suggests_the_command(tmp_path, capsys):
    src = REPO / "bags" / "sample_matrix9.mcap"
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[:50_000])
    assert main(["bag", "info", str(cut)]) == 2
    err = capsys.readouterr().err
    assert f"followme bag recover {cut} " in err and "recover()" not in err


def test_trace_import_never_overwrites_the_shipped_trace(tmp_path, capsys):
    from followme_sim.pilot.trace import shipped_trace_paths

    src = REPO / "test" / "data" / "FollowMeRealFlight.txt"
    for shipped in shipped_trace_paths():
        before = shipped.read_bytes() if shipped.exists() else None
        for force in ([], ["--force"]):
            assert main(["trace", "import", str(src), str(shipped), *force]) == 2
            assert "the pilot trace the project ships" in capsys.readouterr().err
        assert (shipped.read_bytes() if shipped.exists() else None) == before


def test_trace_import_keeps_an_existing_file_without_force(tmp_path, capsys, monkeypatch):
    src = REPO / "test" / "data" / "FollowMeRealFlight.txt"
    dst = tmp_path / "mine.mcap"
    dst.write_bytes(b"precious")
    assert main(["trace", "import", str(src), str(dst)]) == 2
    assert "use --force" in capsys.readouterr().err and dst.read_bytes() == b"precious"
    assert main(["trace", "import", str(src), str(dst), "--force"]) == 0
    assert dst.read_bytes()[:8] != b"precious"
    monkeypatch.chdir(tmp_path)  # the default destination: SRC's name in the current folder
    shutil.copy(src, tmp_path / "flight.txt")
    assert main(["trace", "import", "flight.txt"]) == 0
    assert (tmp_path / "flight.mcap").exists() and "followme fly --trace flight.mcap" in capsys.readouterr().out


def test_sigma_box_axis_is_not_squashed_by_outliers():
    from followme_nodes.analysis.plots import box_axis_top

    rng = np.random.default_rng(1)
    bulk = [rng.normal(2.0, 0.3, 2000).clip(0) for _ in range(4)]
    spiky = [b.copy() for b in bulk]
    spiky[2][:5] = 300.0  # five far outliers (a slave's take-off, a lost link)
    top, above, highest = box_axis_top(spiky)
    q3 = max(np.percentile(b, 75) for b in bulk)
    assert q3 < top < 10.0  # the boxes fill the axis...
    assert above == 5 and highest == 300.0  # ...and the clipped samples are counted
    top, above, _ = box_axis_top(bulk)
    assert above == 0 and top >= max(b.max() for b in bulk)  # nothing to clip: everything shows
