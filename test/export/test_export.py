"""followme export: each format read back by a library for it, or checked against its specification."""
from __future__ import annotations

import csv
import json
import re
import subprocess
import sys

import numpy as np
import pytest

from followme_core.geodesy import MissionFrame
from followme_nodes.analysis.synthetic import SyntheticFlight, write_synthetic_bag
from followme_nodes.exports import export_bag

ORIGIN = (39.725298, -0.733694, 393.62)  # the synthetic bags' origin
RATE = 2.0


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    path = tmp_path_factory.mktemp("export") / "flight.mcap"
    truth = write_synthetic_bag(path, SyntheticFlight(uavs=4, duration_s=40.0, rate_hz=10.0))
    keep = np.arange(0, len(truth["t"]), int(10 / RATE))  # every 5th sample at 2 Hz
    return path, truth["t"][keep], truth["positions"][:, keep].swapaxes(0, 1)  # (T, N, 3)


def _export(flight, tmp_path, fmt, **kw):
    return export_bag(flight[0], fmt, tmp_path / f"out.{fmt}", rate_hz=RATE, **kw)


def test_csv_holds_the_odometry_and_its_wgs84(flight, tmp_path):
    _, t, pos = flight
    (out,) = _export(flight, tmp_path, "csv")
    rows = list(csv.DictReader(open(out)))
    assert len(rows) == len(t) * 4
    got = np.array([[float(r["x_m"]), float(r["y_m"]), float(r["z_m"])] for r in rows]).reshape(len(t), 4, 3)
    np.testing.assert_allclose(got, pos, atol=2e-3)
    assert [int(r["uav"]) for r in rows[:4]] == [0, 1, 2, 3] and rows[0]["role"] == "master"
    lla = np.array([[float(r["lat_deg"]), float(r["lon_deg"]), float(r["alt_m"])] for r in rows])
    back = MissionFrame(*ORIGIN).wgs84_to_enu(lla[:, 0], lla[:, 1], lla[:, 2]).reshape(len(t), 4, 3)
    np.testing.assert_allclose(back, pos, atol=5e-3)


def test_geojson_is_valid_and_its_coordinates_are_the_tracks(flight, tmp_path):
    import geojson

    _, t, pos = flight
    (out,) = _export(flight, tmp_path, "geojson")
    text = out.read_text()
    fc = geojson.loads(text)
    assert fc.is_valid, fc.errors()
    assert all(f.is_valid for f in fc["features"])
    fc = json.loads(text)  # the numbers as written (geojson's objects round to 6 digits when read)
    lines = [f for f in fc["features"] if f["geometry"]["type"] == "LineString"]
    assert [f["properties"]["uav"] for f in lines] == [0, 1, 2, 3]
    frame = MissionFrame(*ORIGIN)
    for k, f in enumerate(lines):
        lon, lat, alt = np.array(f["geometry"]["coordinates"]).T  # RFC 7946: lon, lat, alt
        np.testing.assert_allclose(frame.wgs84_to_enu(lat, lon, alt), pos[:, k], atol=5e-3)
        np.testing.assert_allclose(f["properties"]["t_s"], t - t[0], atol=1e-3)
    (origin,) = [f for f in fc["features"] if f["id"] == "origin"]
    assert origin["geometry"]["coordinates"] == pytest.approx([ORIGIN[1], ORIGIN[0], ORIGIN[2]])


def test_kml_passes_the_schema_and_its_tracks_are_timed(flight, tmp_path):
    from fastkml import KML
    from fastkml.gx import Track

    _, t, pos = flight
    (out,) = _export(flight, tmp_path, "kml")
    doc = KML.parse(out, validate=True).features[0]  # validate: the OGC KML 2.2 schema
    folders = list(doc.features)
    assert [f.name for f in folders] == ["uav0", "uav1", "uav2", "uav3"]
    frame = MissionFrame(*ORIGIN)
    for k, folder in enumerate(folders):
        track = next(p.kml_geometry for p in folder.features if isinstance(p.kml_geometry, Track))
        assert track.altitude_mode.value == "relativeToGround"
        coords = np.array([item.coord.coords[0] for item in track.track_items])
        enu = frame.wgs84_to_enu(coords[:, 1], coords[:, 0], ORIGIN[2])
        np.testing.assert_allclose(enu[:, :2], pos[:, k, :2], atol=5e-3)
        np.testing.assert_allclose(coords[:, 2], pos[:, k, 2], atol=1e-3)  # height above the origin
        whens = np.array([item.when.dt.timestamp() for item in track.track_items])
        np.testing.assert_allclose(whens - whens[0], t - t[0], atol=1e-3)
        assert whens[0] == pytest.approx(1_700_000_000.0)  # the bag's own time base


NS2_SET = re.compile(r"^\$node_\((\d+)\) set ([XYZ])_ (-?\d+(?:\.\d+)?)$")
NS2_DEST = re.compile(r'^\$ns_ at (\d+(?:\.\d+)?) "\$node_\((\d+)\) setdest (\d+(?:\.\d+)?) (\d+(?:\.\d+)?) '
                      r'(\d+(?:\.\d+)?)"$')


def test_ns2_movement_file_replays_the_flight(flight, tmp_path):
    """Every line is a comment, a `set X_/Y_/Z_` or a `setdest X Y SPEED` (X, Y, SPEED ≥ 0, as the
    ns-2 manual's movement files); moving each node as ns-2 does (straight at SPEED from the
    command's time) puts it where the odometry was at every sample."""
    _, t, pos = flight
    (out,) = _export(flight, tmp_path, "ns2")
    start, moves = {}, []
    for line in open(out).read().splitlines():
        if line.startswith("#"):
            continue
        if m := NS2_SET.match(line):
            start.setdefault(int(m[1]), {})[m[2]] = float(m[3])
        else:
            m = NS2_DEST.match(line)
            assert m, f"not an ns-2 movement line: {line!r}"
            moves.append((float(m[1]), int(m[2]), float(m[3]), float(m[4]), float(m[5])))
    assert sorted(start) == [0, 1, 2, 3] and all(set(v) == {"X", "Y", "Z"} for v in start.values())
    assert [m[0] for m in moves] == sorted(m[0] for m in moves)
    shift = pos[..., :2].reshape(-1, 2).min(axis=0)
    ts = np.round(t - t[0], 3)
    for k in range(4):
        p = np.array([start[k]["X"], start[k]["Y"]])
        seen = [p.copy()]
        for s in range(1, len(ts)):
            for t_cmd, node, x, y, speed in moves:
                if node == k and t_cmd == ts[s - 1]:
                    d = np.array([x, y]) - p
                    travel = speed * (ts[s] - t_cmd)
                    p = p + d * min(1.0, travel / max(np.linalg.norm(d), 1e-12))
            seen.append(p.copy())
        np.testing.assert_allclose(np.array(seen), pos[:, k, :2] - shift, atol=0.01)


def test_bonnmotion_movements_and_params(flight, tmp_path):
    """BonnMotion's format: one line per node of `t x y` waypoints (`t x y z` in 3D), times
    non-decreasing, coordinates inside the area of the .params file."""
    _, t, pos = flight
    for three_d, width in ((False, 3), (True, 4)):
        movements, params = _export(flight, tmp_path, "bonnmotion", three_d=three_d)
        assert params.suffix == ".params"
        kv = dict(line.split("=", 1) for line in params.read_text().splitlines())
        lines = movements.read_text().splitlines()
        assert len(lines) == int(kv["nn"]) == 4
        shift = pos[..., :2].reshape(-1, 2).min(axis=0)
        for k, line in enumerate(lines):
            w = np.array(line.split(), float).reshape(-1, width)
            assert np.all(np.diff(w[:, 0]) >= 0)
            np.testing.assert_allclose(w[:, 0], t - t[0], atol=1e-3)
            np.testing.assert_allclose(w[:, 1:3], pos[:, k, :2] - shift, atol=2e-3)
            assert w[:, 1].min() >= 0 and w[:, 1].max() <= float(kv["x"])
            assert w[:, 2].min() >= 0 and w[:, 2].max() <= float(kv["y"])
            if three_d:
                np.testing.assert_allclose(w[:, 3], pos[:, k, 2], atol=2e-3)
        assert float(kv["duration"]) == pytest.approx(t[-1] - t[0], abs=1e-3)


def _cli(*args):
    return subprocess.run([sys.executable, "-c", "import sys; from followme_nodes.cli import main; sys.exit(main())",
                           "export", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("make", ["missing", "not_mcap", "no_folder", "bad_rate"])
def test_bad_input_is_one_line_naming_the_file_and_exit_2(flight, tmp_path, make):
    bag, extra, named = flight[0], [], None
    if make == "missing":
        bag = named = tmp_path / "nope.mcap"
    elif make == "not_mcap":
        bag = named = tmp_path / "junk.mcap"
        bag.write_text("not a bag\n")
    elif make == "no_folder":
        named = tmp_path / "absent" / "out.kml"
        extra = ["-o", named]
    else:
        extra = ["--rate", "0"]
    r = _cli(bag, "--format", "kml", *extra)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith("followme export: error: ")
    if named is not None:
        assert str(named) in lines[0]
    assert r.stdout == ""
