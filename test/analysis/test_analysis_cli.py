"""followme analyze / bag / trace on the command line: output formats and bad input (exit 2, one line)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from followme_nodes.analysis import validate
from followme_nodes.analysis.plots import FIGURES
from followme_nodes.analysis.synthetic import T0_NS, SyntheticFlight, write_synthetic_bag
from followme_nodes.cli import main

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    a, b = d / "run_a.mcap", d / "run_b.mcap"
    write_synthetic_bag(a, SyntheticFlight(uavs=5, duration_s=60.0, lag_s=1.0))
    write_synthetic_bag(b, SyntheticFlight(uavs=5, duration_s=60.0, formation="linear", shift_m=(2.0, 0.0)))
    return str(a), str(b)


def _bad_inputs(d: Path) -> dict[str, str]:
    from followme_msgs_py.bag import BagWriter

    out = {}
    p = d / "text.mcap"
    p.write_text("this is not a bag\n")
    out["not_mcap"] = str(p)
    full = d / "full.mcap"
    write_synthetic_bag(full, SyntheticFlight(uavs=9, duration_s=120.0))  # several chunks: half survive
    data = full.read_bytes()
    p = d / "truncated.mcap"
    p.write_bytes(data[: len(data) // 2])
    out["truncated"] = str(p)
    p = d / "no_uavs.mcap"
    with BagWriter(p, mission={"mission": {"formation": "matrix", "distance_m": 10.0}, "slave_ids": [1]}) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        from followme_msgs_py.bag.cdr import encode_clock
        w.write_raw("/clock", T0_NS, encode_clock(T0_NS))
    out["no_uav_topics"] = str(p)
    p = d / "no_mission.mcap"
    with BagWriter(p) as w:
        w.write_odometry_batch(["/uav0/odom", "/uav1/odom"], T0_NS + np.arange(20) * 100_000_000, np.zeros((2, 20, 3)))
    out["no_mission"] = str(p)
    out["missing_file"] = str(d / "does_not_exist.mcap")
    p = d / "empty.mcap"
    p.write_bytes(b"")
    out["empty_file"] = str(p)
    return out


BAD = ["not_mcap", "truncated", "no_uav_topics", "no_mission", "missing_file", "empty_file"]
EXPECT = {"not_mcap": "not an mcap", "truncated": "truncated", "no_uav_topics": "no /uav{id}/odom",
          "no_mission": "no followme_mission", "missing_file": "no such file", "empty_file": "not an mcap"}


@pytest.fixture(scope="module")
def bad(tmp_path_factory):
    return _bad_inputs(tmp_path_factory.mktemp("bad"))


@pytest.mark.parametrize("case", BAD)
def test_bad_input_exit_2_one_line(bad, case, capsys):
    rc = main(["analyze", bad[case]])
    out, err = capsys.readouterr()
    assert rc == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("followme analyze: error: ")
    assert EXPECT[case] in lines[0]


@pytest.mark.parametrize("case", ["not_mcap", "truncated", "no_uav_topics", "no_mission"])
def test_bad_input_in_a_real_process_has_no_traceback(bad, case):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("FOLLOWME_DEBUG", None)
    p = subprocess.run([sys.executable, "-c", "import sys; from followme_nodes.cli import main; sys.exit(main())",
                        "analyze", bad[case], "--json"], capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert p.stdout == ""


def test_text_report_has_the_table_1_layout(bags, capsys):
    assert main(["analyze", bags[0]]) == 0
    out = capsys.readouterr().out
    assert "sigma (m)" in out and "epsilon (m)" in out
    overall = next(line for line in out.splitlines() if line.startswith("overall"))
    assert len(overall.split()) == 7  # label + mean/max/std twice
    assert "across the slaves of each slave's time-mean error" in out
    assert "follower lag" in out and "collisions" in out


def test_json_schema_keys_and_types(bags, capsys):
    assert main(["analyze", bags[0], "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert validate(doc) == []
    for key in ("sigma", "epsilon"):
        assert set(doc[key]) == {"mean", "max", "std"} and all(isinstance(v, float) for v in doc[key].values())
    assert isinstance(doc["per_uav"], list) and len(doc["per_uav"]) == doc["uavs"] == 5
    assert isinstance(doc["collisions"]["count"], int)
    assert doc["formation"] == "matrix" and isinstance(doc["distance_m"], float)
    assert isinstance(doc["period_s"], float) and isinstance(doc["duration_s"], float)
    assert doc["schema_version"] == 1
    assert all(u["lag_s"] == pytest.approx(1.0, abs=0.05) for u in doc["per_uav"][1:])


def test_plots_written(bags, tmp_path, capsys):
    out = tmp_path / "figs"
    assert main(["analyze", bags[0], "--plots", str(out)]) == 0
    capsys.readouterr()
    for name in FIGURES:
        f = out / name
        assert f.is_file() and f.stat().st_size > 1000
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_compare_one_row_per_run(bags, capsys):
    assert main(["analyze", "--compare", *bags]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = [line for line in out if line.startswith("run_")]
    assert len(rows) == 2
    assert rows[0].split()[0] == "run_a.mcap" and rows[1].split()[0] == "run_b.mcap"
    assert "linear" in rows[1] and "matrix" in rows[0]
    assert main(["analyze", *bags, "--json"]) == 0
    docs = json.loads(capsys.readouterr().out)
    assert isinstance(docs, list) and len(docs) == 2
    assert docs[1]["epsilon"]["mean"] == pytest.approx(2.0, abs=1e-6)


def test_compare_stops_at_a_bad_bag(bags, bad, capsys):
    assert main(["analyze", "--compare", bags[0], bad["no_mission"]]) == 2
    assert "no followme_mission" in capsys.readouterr().err


def test_bad_options(bags, capsys):
    assert main(["analyze", bags[0], "--dt", "0"]) == 2
    assert main(["analyze"]) == 2
    capsys.readouterr()


# --------------------------------------------------------------------- followme bag / trace
def test_bag_info_and_check(bags, bad, capsys):
    assert main(["bag", "info", bags[0]]) == 0
    out = capsys.readouterr().out
    assert "/uav0/odom" in out and "nav_msgs/msg/Odometry" in out and "engine=batch" in out
    assert main(["bag", "info", bags[0], "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {t["topic"]: t["count"] for t in doc["topics"]}["/uav1/odom"] == 601
    assert main(["bag", "check", bags[0]]) == 0
    assert "OK" in capsys.readouterr().out
    assert main(["bag", "check", bad["not_mcap"]]) == 1
    assert "problem" in capsys.readouterr().out
    assert main(["bag", "info", bad["truncated"]]) == 2
    assert main(["bag", "info", bad["missing_file"]]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("followme bag: error: ") for line in err)


def test_bag_recover(bad, tmp_path, capsys):
    from followme_msgs_py.bag import BagReader

    dst = tmp_path / "fixed.mcap"
    assert main(["bag", "recover", bad["truncated"], str(dst)]) == 0
    assert "recovered" in capsys.readouterr().out
    with BagReader(dst) as r:
        assert r.has_mission and r.message_count > 0
    assert main(["bag", "recover", bad["truncated"], str(dst)]) == 2  # exists, no --force
    assert main(["bag", "recover", bad["truncated"], str(dst), "--force"]) == 0
    assert main(["bag", "recover", bad["not_mcap"], str(tmp_path / "x.mcap")]) == 2
    capsys.readouterr()


def test_trace_import(tmp_path, capsys):
    from followme_msgs_py.bag import BagReader

    src = REPO / "test" / "data" / "FollowMeRealFlight.txt"
    dst = tmp_path / "trace.mcap"
    assert main(["trace", "import", str(src), str(dst)]) == 0
    assert "RC samples" in capsys.readouterr().out
    with BagReader(dst) as r:
        assert "/pilot/rc" in r.topics and r.topics["/pilot/fix"].count > 100
    assert main(["trace", "import", str(tmp_path / "nope.txt"), str(dst)]) == 2
    bogus = tmp_path / "bogus.xyz"
    bogus.write_text("1 2 3\n")
    assert main(["trace", "import", str(bogus), str(dst)]) == 2
    capsys.readouterr()


def test_trace_import_default_destination():
    from followme_nodes.cli import build_parser

    parser, _ = build_parser()
    args = parser.parse_args(["trace", "import", "x.txt"])
    assert args.dst is None  # SRC's name with .mcap in the current folder, never the shipped trace
