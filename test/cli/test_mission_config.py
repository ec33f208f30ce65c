"""``followme fly --config mission.yaml`` and ``--print-config``: one file holds the whole mission."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from followme_nodes.cli import build_parser, main
from followme_nodes.cli.fly import mission_from_args

REPO = Path(__file__).resolve().parents[2]
FLAGS = ["--formation", "linear", "--uavs", "5", "--distance", "42", "--period", "0.5", "--controller", "predictive",
         "--lead-time", "0.3", "--loss", "fixed_range", "--extra-latency", "0.05", "--seed", "7", "--duration", "33",
         "--pilot", "sticks", "--firmware", "arducopter-3.5", "--altitude", "25", "--speed", "9", "--dt", "0.05",
         "--telemetry-hz", "4", "--record-rate", "5", "--start-layout", "grid", "--gps-noise", "0.2",
         "--stop-on-collision", "--trace", str(REPO / "test" / "data" / "FollowMeRealFlight.txt"),
         "--governor", "--status-period", "0.5", "--separation-guard", "0.5", "--reform", "20:matrix:40",
         "--reform", "30:circle:45", "--late-slave", "4@12"]


def _printed(capsys, argv: list[str]) -> str:
    assert main(["fly", *argv, "--print-config"]) == 0
    return capsys.readouterr().out


def _mission(argv: list[str]):
    from followme_nodes.cli import _innermost
    from followme_nodes.cli.fly import config_defaults

    parser, _ = build_parser()
    args = parser.parse_args(["fly", *argv])
    if args.config:
        sub = _innermost(parser, args)
        sub.set_defaults(**config_defaults(args.config, sub))
        args = parser.parse_args(["fly", *argv])
    return mission_from_args(args)


def test_print_config_round_trip(tmp_path, capsys):
    text = _printed(capsys, FLAGS)
    f = tmp_path / "mission.yaml"
    f.write_text(text)
    assert _printed(capsys, ["--config", str(f)]) == text  # the file prints itself back
    assert _mission(["--config", str(f)]) == _mission(FLAGS)  # and is the same Mission as the flags
    doc = yaml.safe_load(text)
    assert doc["formation"] == {"kind": "linear", "uavs": 5, "distance_m": 42.0, "custom_file": None,
                                "start_layout": "grid", "changes": ["20:matrix:40", "30:circle:45"],
                                "late_slaves": ["4@12"]}
    assert doc["law"]["governor"] is True and doc["law"]["separation_fraction"] == 0.5
    assert doc["protocol"]["status_period_s"] == 0.5
    m = _mission(FLAGS)
    assert m.reforms == ((20.0, "matrix", 40.0), (30.0, "circle", 45.0)) and m.late_slaves == ((4, 12.0),)
    assert doc["law"]["controller"] == "predictive" and doc["radio"]["loss"] == "fixed_range"
    assert doc["pilot"]["duration_s"] == 33.0 and doc["simulation"]["stop_on_collision"] is True


def test_flags_win_over_the_file(tmp_path):
    f = tmp_path / "m.yaml"
    f.write_text("formation: {kind: circle, uavs: 7, distance_m: 20}\nradio: {loss: unrestricted}\nseed: 3\n")
    m = _mission(["--config", str(f), "--uavs", "4"])
    assert (m.formation, m.uavs, m.distance_m, m.loss, m.seed) == ("circle", 4, 20.0, "unrestricted", 3)
    m = _mission(["--uavs", "4", "--config", str(f)])  # wherever --config stands
    assert m.uavs == 4


def test_relative_paths_are_relative_to_the_file(tmp_path):
    sub = tmp_path / "missions"
    sub.mkdir()
    (sub / "shape.yaml").write_text("offsets: [[0, -20], [20, -20]]\n")
    f = sub / "m.yaml"
    f.write_text("formation: {kind: custom, uavs: 3, custom_file: shape.yaml}\n")
    m = _mission(["--config", str(f)])
    assert m.custom_formation == str((sub / "shape.yaml").resolve())


@pytest.mark.parametrize("text, words", [
    ("formation: {kind: matrix, size: 3}\n", ["formation.size", "keys of formation"]),
    ("radios: {loss: wifi_5ghz}\n", ["unknown section 'radios'"]),
    ("formation: {uavs: many}\n", ["formation.uavs must be a int"]),
    ("vehicles: {firmware: px4-9}\n", ["vehicles.firmware must be one of"]),
    ("formation: [\n", ["not valid YAML", "line 2"]),
    ("- 1\n- 2\n", ["a mapping of sections"]),
])
def test_bad_mission_file_is_one_line_naming_it(tmp_path, capsys, text, words):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    assert main(["fly", "--config", str(f), "--print-config"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(f) in err
    for w in words:
        assert w in err


def test_missing_mission_file(tmp_path, capsys):
    assert main(["fly", "--config", str(tmp_path / "nope.yaml")]) == 2
    assert f"cannot read mission file {tmp_path / 'nope.yaml'}" in capsys.readouterr().err


def test_fly_flies_the_file(tmp_path, capsys):
    f = tmp_path / "m.yaml"
    f.write_text("formation: {kind: linear, uavs: 3, distance_m: 30}\npilot: {duration_s: 30}\n"
                 "simulation: {dt_s: 0.05}\n")
    bag = tmp_path / "f.mcap"
    assert main(["fly", "--config", str(f), "--engine", "batch", "--json", "--no-progress", "--bag", str(bag)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert (doc["formation"], doc["uavs"], doc["distance_m"], doc["land_command_s"]) == ("linear", 3, 30.0, 30.0)
