"""followme sweep: grid expansion, commands, resume, interruption, bad grids (short 3-UAV flights)."""
from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time

import pytest

from followme_nodes.cli import main
from followme_nodes.sweep_runner import Campaign
from followme_sim.sweep import AXES, Grid, ResultsTable, SweepError, expand, markdown_summary

FOLLOWME = [sys.executable, "-c", "import sys; from followme_nodes.cli import main; sys.exit(main())"]
SHORT = ["--uavs", "3", "--duration", "20", "--dt", "0.05"]


def _rows(out):
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_grid_expansion_product_order_and_ids():
    g = Grid(axes={"formation": ["matrix", "linear"], "uavs": "3,5", "period": [0.5, 1], "seed": [1, 2]},
             fixed={"duration": 20})
    runs = expand(g)
    assert len(runs) == 2 * 2 * 2 * 2
    assert [r.params["formation"] for r in runs[:8]] == ["matrix"] * 8   # formation is the slowest axis
    assert [r.params["seed"] for r in runs[:2]] == [1, 2]                # seed the fastest
    assert all(list(r.params) == list(AXES) for r in runs)
    assert runs[0].params["uavs"] == 3 and isinstance(runs[0].params["uavs"], int)
    assert runs[0].params["distance"] == 75.0 and runs[0].params["firmware"] == "arducopter-4.7"  # defaults
    ids = [r.id for r in runs]
    assert len(set(ids)) == len(ids)
    assert ids == [r.id for r in expand(g)]                                # stable
    assert ids[0].startswith("matrix-n3-d75-T0.5-paper-wifi_5ghz-ac47-s1-")
    # fixed options and the engine are part of the identity
    assert expand(Grid(axes=g.axes, fixed={"duration": 30}))[0].id != ids[0]
    assert expand(Grid(axes={"uavs": [3, 3]}))[0].id == expand(Grid(axes={"uavs": [3]}))[0].id
    assert len(expand(Grid(axes={"uavs": [3, 3]}))) == 1


@pytest.mark.parametrize("grid, message", [
    ({"colour": ["red"]}, "unknown axis"),
    ({"uavs": [1]}, "--uavs"),
    ({"uavs": ["many"]}, "not a int"),
    ({"uavs": []}, "no values"),
    ({"formation": ["hexagon"]}, "formation"),
    ({"period": [-1]}, "period"),
    ({"controller": ["magic"]}, "controller"),
])
def test_bad_grids_raise(grid, message):
    with pytest.raises(SweepError, match=message):
        expand(Grid(axes=grid))


def test_print_commands(tmp_path, capsys):
    out = tmp_path / "camp"
    assert main(["sweep", "--formation", "matrix,linear", *SHORT, "--period", "0.5,1", "--out", str(out),
                 "--print-commands"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 4
    for line in lines:
        assert line.startswith("followme fly --formation ")
        assert "--duration 20 " in line and "--engine batch" in line and line.endswith("--json --no-progress")
        assert f"--bag {out}/runs/" in line
    assert (out / "runs").is_dir() and not (out / "results.csv").exists()   # nothing flew


def test_yaml_grid_and_flag_override(tmp_path, capsys):
    y = tmp_path / "g.yaml"
    y.write_text("name: demo\ngrid:\n  formation: [matrix, circle]\n  uavs: [3]\n  seed: [1, 2]\n"
                 "fixed:\n  duration: 20\n  telemetry-hz: 4\nout: here\n")
    assert main(["sweep", str(y), "--seed", "7", "--print-commands"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 2 and all("--seed 7 " in ln and "--telemetry-hz 4 " in ln for ln in lines)
    assert all(f"--bag {tmp_path}/here/runs/" in ln for ln in lines)


@pytest.mark.parametrize("argv, message", [
    (["--formation", "hexagon", "--uavs", "3"], "formation"),
    (["--uavs", "3", "--set", "no-such-option=1"], "unrecognized"),
    (["--uavs", "3", "--firmware", "px4"], "firmware"),
    (["--uavs", "3", "--jobs", "0"], "--jobs"),
    (["--uavs", "3,x"], "uavs"),
    ([], "give a YAML grid"),
])
def test_bad_grid_cli_exit_2_one_line(tmp_path, capsys, argv, message):
    assert main(["sweep", *argv, "--out", str(tmp_path / "o"), "--print-commands"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and err[0].startswith("followme sweep: error:")


def test_bad_yaml_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("grid: [unclosed\n")
    assert main(["sweep", str(bad)]) == 2
    assert "not valid YAML" in capsys.readouterr().err
    bad.write_text("grid:\n  uavs: [3]\nwhatever: 1\n")
    assert main(["sweep", str(bad)]) == 2
    assert "unknown grid key" in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "missing.yaml")]) == 2


@pytest.mark.slow
def test_campaign_runs_then_resume_skips(tmp_path):
    out = tmp_path / "camp"
    # 40 s: the set-up and the master's take-off take about 23 s of it
    runs = expand(Grid(axes={"formation": ["matrix", "linear"], "uavs": [3]}, fixed={"duration": 40, "dt": 0.05}))
    c = Campaign(runs, out, jobs=2, program=FOLLOWME, progress=False)
    rep = c.run()
    assert (rep.done, rep.failed, rep.skipped) == (2, 0, 0)
    rows = _rows(out)
    assert [r["status"] for r in rows] == ["done", "done"] and {r["id"] for r in rows} == {r.id for r in runs}
    assert all(r["ok"] == "true" for r in rows)
    from followme_nodes.analysis import analyze_bag

    for row in rows:  # each row's figures are those of the flight in its bag
        doc = analyze_bag(str(out / "runs" / f"{row['id']}.mcap")).summary
        assert float(row["epsilon_mean"]) == pytest.approx(doc["epsilon"]["mean"], abs=1e-3)
        assert float(row["sigma_mean"]) == pytest.approx(doc["sigma"]["mean"], abs=1e-3)
    md = (out / "results.md").read_text()
    assert "| formation |" in md and "linear" in md and "matrix" in md
    mtimes = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*.mcap")}
    # second pass: nothing to do
    rep2 = Campaign(runs, out, jobs=2, program=FOLLOWME, progress=False).run()
    assert (rep2.done, rep2.skipped) == (0, 2)
    assert len(_rows(out)) == 2
    assert {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*.mcap")} == mtimes
    # a lost bag (or a row without its bag) is flown again; a bag without a row too
    lost = out / "runs" / f"{runs[0].id}.mcap"
    lost.unlink()
    rep3 = Campaign(runs, out, jobs=1, program=FOLLOWME, progress=False).run()
    assert (rep3.done, rep3.skipped) == (1, 1) and lost.exists()
    assert set(ResultsTable(out / "results.csv").rows()) == {r.id for r in runs}


@pytest.mark.slow
def test_cli_campaign_end_to_end(tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["sweep", "--formation", "circle", *SHORT, "--out", str(out), "--jobs", "1", "--no-progress"]) == 0
    assert len(_rows(out)) == 1
    assert main(["sweep", "--formation", "circle", *SHORT, "--out", str(out), "--print-commands"]) == 0
    assert "followme fly" not in capsys.readouterr().out       # nothing pending
    assert main(["sweep", "--formation", "circle", *SHORT, "--out", str(out), "--no-progress"]) == 0
    assert len(_rows(out)) == 1


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_killed_campaign_keeps_finished_rows(tmp_path, sig):
    """Signal a 1-job campaign after its first row: that row stays, the run in flight leaves no row,
    and re-running finishes the rest without flying the first again."""
    out = tmp_path / "killed"
    argv = [*FOLLOWME, "sweep", "--formation", "matrix", *SHORT, "--seed", "1,2,3", "--out", str(out),
            "--jobs", "1", "--no-progress"]
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not (out / "results.csv").exists():
        time.sleep(0.02)
    proc.send_signal(sig)
    _stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode in (0, 130), stderr
    rows = _rows(out)
    assert 1 <= len(rows) <= 3 and all(r["status"] == "done" for r in rows)
    if proc.returncode == 130:
        assert "interrupted" in stderr and len(rows) < 3
    first = {r["id"]: r["finished_at"] for r in rows}
    again = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=180)
    assert again.returncode == 0, again.stderr
    rows = _rows(out)
    assert len(rows) == 3 and len({r["id"] for r in rows}) == 3      # nothing flew twice
    assert all(os.path.exists(r["bag"]) for r in rows)
    assert {r["id"]: r["finished_at"] for r in rows if r["id"] in first} == first
    assert not list((out / "runs").glob("*.tmp"))


def test_results_table_tolerates_torn_line(tmp_path):
    t = ResultsTable(tmp_path / "results.csv")
    run = expand(Grid(axes={"uavs": [3]}))[0]
    from followme_sim.sweep import row_from_summary

    t.append(row_from_summary(run, {"ok": True, "sigma": {"mean": 1.0, "max": 2.0, "std": 0.5},
                                    "epsilon": {"mean": 3.0, "max": 4.0, "std": 0.1}}, 0, tmp_path / "a.mcap"))
    with open(t.path, "a") as f:
        f.write("torn-id,matrix,3")          # a campaign killed while writing a row
    assert set(t.rows()) == {run.id}
    run2 = expand(Grid(axes={"uavs": [5]}))[0]
    t.append(row_from_summary(run2, None, 2, tmp_path / "b.mcap"))
    rows = t.rows()
    assert rows[run.id]["sigma_mean"] == "1.0000" and rows[run2.id]["status"] == "failed"
    md = markdown_summary(rows.values())
    assert "| 1.00 | 2.00 | 0.50 | 3.00 | 4.00 | 0.10 |" in md  # the done row; the failed one is left out
    assert "1 runs" in md
