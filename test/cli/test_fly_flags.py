"""`followme fly` honours every flag it is given, or refuses the run with one line and exit 2.

Each refusal happens before anything flies: no bag is written.
"""
import pytest

from followme_nodes.cli import main

BATCH_REFUSED = [
    (["--vehicles", "mavlink"], "--vehicles mavlink"),
    (["--connect", "tcp:127.0.0.1:5760"], "--connect"),
    (["--processes"], "--processes"),
    (["--rtf", "1"], "--rtf"),
    (["--params-file", "p.yaml"], "--params-file"),
    (["--vehicle-blocks", "2"], "--vehicle-blocks"),
]


def _refused(tmp_path, capsys, argv: list[str]) -> str:
    bag = tmp_path / "never.mcap"
    assert main(["fly", "--no-progress", "--bag", str(bag), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert not bag.exists()
    return err[0]


@pytest.mark.parametrize("argv,flag", BATCH_REFUSED, ids=[f for _, f in BATCH_REFUSED])
def test_batch_engine_refuses_run_flags_it_cannot_honour(tmp_path, capsys, argv, flag):
    line = _refused(tmp_path, capsys, ["--engine", "batch", *argv])
    assert line.startswith("followme fly: error: ") and flag in line and "--engine ros" in line


def test_batch_engine_names_every_refused_flag_at_once(tmp_path, capsys):
    line = _refused(tmp_path, capsys, ["--engine", "batch", "--processes", "--rtf", "2"])
    assert "--processes" in line and "--rtf" in line


def test_ros_engine_refuses_telemetry_rate(tmp_path, capsys):
    line = _refused(tmp_path, capsys, ["--engine", "ros", "--telemetry-hz", "4"])
    assert "--telemetry-hz" in line and "--engine batch" in line


@pytest.mark.parametrize("argv,needs", [
    (["--connect", "tcp:127.0.0.1:5760"], "--vehicles mavlink"),
    (["--vehicle-blocks", "2", "--processes"], "--vehicle-blocks"),
    (["--vehicle-blocks", "2", "--vehicles", "mavlink", "--connect", "tcp:127.0.0.1:5760"], "--vehicle-blocks"),
])
def test_ros_engine_refuses_flags_that_its_other_flags_make_void(tmp_path, capsys, argv, needs):
    assert needs in _refused(tmp_path, capsys, ["--engine", "ros", *argv])


def test_live_host_needs_live(tmp_path, capsys):
    assert "--live-host needs --live" in _refused(tmp_path, capsys, ["--engine", "batch", "--live-host", "0.0.0.0"])


def test_from_bag_refuses_mission_flags(tmp_path, capsys):
    source = tmp_path / "source.mcap"
    assert main(["fly", "--engine", "batch", "--no-progress", "--uavs", "3", "--duration", "5",
                 "--bag", str(source)]) in (0, 1)
    capsys.readouterr()
    line = _refused(tmp_path, capsys, ["--engine", "batch", "--from-bag", str(source), "--uavs", "5",
                                       "--loss", "unrestricted"])
    assert "--uavs" in line and "--loss" in line and "--from-bag" in line


def test_batch_engine_honours_telemetry_rate(tmp_path, capsys):
    """--telemetry-hz changes how often the master reads its vehicle, hence the flight."""
    import json

    from followme_msgs_py.bag import BagReader

    def fly(*extra):
        bag = tmp_path / f"t{len(extra)}.mcap"
        assert main(["fly", "--engine", "batch", "--no-progress", "--json", "--uavs", "3", "--duration", "30",
                     "--bag", str(bag), *extra]) == 0
        out = capsys.readouterr().out
        with BagReader(str(bag)) as reader:
            recorded = reader.mission["mission"]["telemetry_hz"]
        return json.loads(out[:out.rindex("}") + 1]), recorded

    (every_step, rate0), (slow, rate1) = fly(), fly("--telemetry-hz", "1")
    assert rate0 is None and rate1 == 1.0
    assert slow["follow_window_s"] != every_step["follow_window_s"]
