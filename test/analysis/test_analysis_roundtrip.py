"""Round trips: synthetic flights with known answers → bag → followme analysis → the same numbers."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from followme_core.formations import make_formation
from followme_core.headings import body_to_map
from followme_core.metrics import flight_errors
from followme_nodes.analysis import AnalysisError, analyze_bag, load_flight, validate
from followme_nodes.analysis.synthetic import T0_NS, SyntheticFlight, master_path, write_synthetic_bag


@pytest.fixture(scope="module")
def shifted(tmp_path_factory):
    path = tmp_path_factory.mktemp("rt") / "shift.mcap"
    truth = write_synthetic_bag(path, SyntheticFlight(uavs=9, formation="matrix", distance_m=25.0, duration_s=120.0,
                                                      shift_m=(5.0, 0.0)))
    return str(path), truth, analyze_bag(str(path))


def test_rigid_shift_gives_epsilon_5_sigma_0(shifted):
    _, truth, a = shifted
    doc = a.summary
    assert doc["sigma"]["mean"] == pytest.approx(0.0, abs=1e-6)
    assert doc["sigma"]["max"] == pytest.approx(0.0, abs=1e-6)
    assert doc["epsilon"]["mean"] == pytest.approx(5.0, abs=1e-6)
    assert doc["epsilon"]["max"] == pytest.approx(5.0, abs=1e-6)
    assert doc["epsilon"]["std"] == pytest.approx(0.0, abs=1e-6)
    for u in doc["per_uav"][1:]:
        assert u["epsilon"]["mean"] == pytest.approx(5.0, abs=1e-6)
        assert u["epsilon"]["max"] == pytest.approx(5.0, abs=1e-6)
        assert u["epsilon"]["std"] == pytest.approx(0.0, abs=1e-6)
        assert u["sigma"]["max"] == pytest.approx(0.0, abs=1e-6)
    assert doc["window"] == {"start_s": pytest.approx(15.0), "end_s": pytest.approx(105.0), "source": "fm_state"}
    assert doc["duration_s"] == pytest.approx(90.0)
    assert doc["uavs"] == 9 and doc["formation"] == "matrix" and doc["distance_m"] == 25.0
    assert doc["period_s"] == 1.0 and doc["engine"] == "batch"


def test_same_numbers_as_followme_core_on_the_true_states(shifted):
    _, truth, a = shifted
    pos, head = truth["positions"], truth["headings"]
    fe = flight_errors(truth["t"], pos[0, :, :2], head[0], np.moveaxis(pos[1:, :, :2], 0, 1), truth["offsets"],
                       truth["t_start"], truth["t_end"], 0.1)
    assert a.errors.sigma.shape == fe.sigma.shape
    np.testing.assert_allclose(a.errors.epsilon, fe.epsilon, atol=1e-6)
    np.testing.assert_allclose(a.errors.sigma, fe.sigma, atol=1e-6)
    assert a.summary["epsilon"]["mean"] == pytest.approx(fe.epsilon_overall.mean, abs=1e-9)


def test_nearest_neighbour_flight_time_distance_and_loss(shifted):
    _, truth, a = shifted
    doc = a.summary
    # a 25 m matrix shifted 5 m away from its master: slaves keep 25 m between them, the master
    # sees its closest slave at 20..25 m (20 m when the shift points at it)
    nn = a.nn
    assert np.all(nn[:, 1:] <= 25.0 + 1e-6)
    assert doc["nearest_neighbour_m"]["min"] >= 20.0 - 1e-6
    assert doc["nearest_neighbour_m"]["min"] == pytest.approx(20.0, abs=0.1)
    assert doc["nearest_neighbour_m"]["uav_at_min"] is not None
    assert doc["collisions"]["count"] == 0 and doc["collisions"]["events"] == []
    # airborne (z > 2 m) from the climb at t = 3.5 s to the descent at t = 105 + 4.5 s, 10 Hz samples
    assert doc["flight_time_s"]["master"] == pytest.approx(105.8, abs=0.15)
    step = np.linalg.norm(np.diff(truth["positions"][0], axis=0), axis=-1).sum()
    assert doc["distance_flown_m"]["master"] == pytest.approx(step, rel=1e-9)
    assert step == pytest.approx(8.0 * 110 + 40.0, rel=0.03)  # 8 m/s after a 10 s ramp, 20 m up and down
    sent = truth["coordinates_sent"]
    assert sent == 91 and doc["message_loss"]["coordinates_sent"] == sent
    for u in doc["per_uav"][1:]:
        assert u["message_loss"] == {"sent": sent, "received": sent, "lost": 0, "loss_ratio": 0.0, "duplicates": 0}
        assert u["final_state"] == "landed"
    assert doc["per_uav"][0]["role"] == "master" and doc["per_uav"][0]["sigma"] is None


def test_json_document_is_valid_and_strict_json(shifted):
    doc = shifted[2].summary
    assert validate(doc) == []
    text = json.dumps(doc, allow_nan=False)
    assert json.loads(text)["schema_version"] == 1


def test_known_lag_is_recovered(tmp_path):
    lags = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]
    path = tmp_path / "lag.mcap"
    write_synthetic_bag(path, SyntheticFlight(uavs=9, distance_m=30.0, duration_s=150.0, lag_s=lags, speed_mps=10.0))
    doc = analyze_bag(str(path)).summary
    got = [u["lag_s"] for u in doc["per_uav"][1:]]
    np.testing.assert_allclose(got, lags, atol=0.03)
    for u in doc["per_uav"][1:]:
        assert u["lag_error_m"] < 0.05 < u["error_at_zero_lag_m"]
    assert doc["lag_s"]["min"] == pytest.approx(0.5, abs=0.03)
    assert doc["lag_s"]["max"] == pytest.approx(4.0, abs=0.03)


def test_message_loss_by_seq(tmp_path):
    path = tmp_path / "loss.mcap"
    truth = write_synthetic_bag(path, SyntheticFlight(uavs=4, duration_s=60.0, period_s=0.5,
                                                      drop={1: [0, 1, 2], 3: list(range(10))}))
    doc = analyze_bag(str(path)).summary
    sent = truth["coordinates_sent"]
    loss = {u["id"]: u["message_loss"] for u in doc["per_uav"][1:]}
    assert loss[1]["lost"] == 3 and loss[1]["received"] == sent - 3
    assert loss[2]["lost"] == 0
    assert loss[3]["lost"] == 10 and loss[3]["loss_ratio"] == pytest.approx(10 / sent)
    assert doc["message_loss"]["max_loss_ratio"] == pytest.approx(10 / sent)


def test_offsets_rebuilt_with_make_formation_when_absent(tmp_path, shifted):
    path = tmp_path / "nooff.mcap"
    write_synthetic_bag(path, SyntheticFlight(uavs=9, formation="matrix", distance_m=25.0, duration_s=120.0,
                                              shift_m=(5.0, 0.0), write_offsets=False))
    doc = analyze_bag(str(path)).summary
    assert doc["offsets_source"] == "make_formation"
    assert doc["epsilon"] == pytest.approx(shifted[2].summary["epsilon"])


def test_collisions_of_a_tight_linear_formation(tmp_path):
    # linear, d = 8 m: slots at x = +8, -8, +16 → pairs (M,1), (M,2), (1,3) are 8 m apart: 3 onsets at take-off
    path = tmp_path / "tight.mcap"
    write_synthetic_bag(path, SyntheticFlight(uavs=4, formation="linear", distance_m=8.0, duration_s=60.0))
    doc = analyze_bag(str(path)).summary
    pairs = sorted((e["a"], e["b"]) for e in doc["collisions"]["events"])
    assert pairs == [(0, 1), (0, 2), (1, 3)]
    assert all(e["horizontal_m"] == pytest.approx(8.0, abs=1e-6) for e in doc["collisions"]["events"])
    assert doc["nearest_neighbour_m"]["min"] == pytest.approx(8.0, abs=1e-6)


def _write_unsynchronised(path, log_scale: float):
    """Each UAV sampled at its own times; log time = wall clock of a recorder while the sim runs
    1/log_scale times real time; fm_state only has log times."""
    from followme_msgs_py.bag import BagWriter
    from followme_msgs_py.bag.cdr import encode_string

    form = make_formation("circle", 5, 30.0)
    rec = {"mission": {"formation": "circle", "uavs": 6, "distance_m": 30.0, "period_s": 1.0},
           "slave_ids": [1, 2, 3, 4, 5], "offsets": form.offsets.tolist(), "engine": "ros"}

    def log_of(stamp_ns):
        return T0_NS + ((np.asarray(stamp_ns) - T0_NS) * log_scale).astype(np.int64) + 300_000_000

    with BagWriter(path, mission=rec) as w:
        for uid in range(6):
            t = np.arange(0.0, 100.0, 0.1) + 0.013 * uid
            xy, h = master_path(t, 6.0)
            if uid:
                xy = xy + body_to_map(form.offsets[uid - 1][None, :], h)
            pos = np.c_[xy, np.full(len(t), 20.0)]
            stamp = T0_NS + np.round(t * 1e9).astype(np.int64)
            w.write_odometry_batch(f"/uav{uid}/odom", log_of(stamp), pos, heading=h, stamp_ns=stamp)
        w.add_topic("/uav0/fm_state", "std_msgs/msg/String")
        for ts, name in ((1.0, "ready"), (10.0, "follow_me"), (90.0, "landing")):
            w.write_raw("/uav0/fm_state", int(log_of(T0_NS + int(ts * 1e9))), encode_string(name))


@pytest.mark.parametrize("log_scale", [1.0, 0.25])
def test_unsynchronised_tracks_and_a_wall_clock_recorder(tmp_path, log_scale):
    path = tmp_path / "ros.mcap"
    _write_unsynchronised(path, log_scale)
    tr = load_flight(str(path))
    assert tr.time_base == "header_stamp"
    assert tr.window == (pytest.approx(10.0, abs=1e-6), pytest.approx(90.0, abs=1e-6))
    doc = analyze_bag(str(path)).summary
    assert doc["engine"] == "ros"
    assert doc["epsilon"]["max"] < 0.05 and doc["sigma"]["max"] < 0.05  # interpolation error only
    assert doc["message_loss"]["coordinates_sent"] is None  # no protocol topics recorded
    assert all(u["message_loss"] is None for u in doc["per_uav"])
    assert validate(doc) == []


def test_window_falls_back_to_coordinates(tmp_path):
    from followme_msgs_py.bag import BagReader, BagWriter

    src = tmp_path / "full.mcap"
    write_synthetic_bag(src, SyntheticFlight(uavs=3, duration_s=60.0, follow_start_s=12.0, follow_end_s=44.0))
    dst = tmp_path / "nostate.mcap"
    with BagReader(src) as r, BagWriter(dst, mission=r.mission) as w:
        for tp, info in r.topics.items():
            if not tp.endswith("fm_state"):
                w.add_topic(tp, info.msgtype)
        for tp, t, data in r.raw_messages():
            if not tp.endswith("fm_state"):
                w.write_raw(tp, t, data)
    doc = analyze_bag(str(dst)).summary
    assert doc["window"]["source"] == "coordinates"
    assert doc["window"]["start_s"] == pytest.approx(12.0) and doc["window"]["end_s"] == pytest.approx(44.0)


def test_a_slave_without_odometry_is_an_error(tmp_path):
    from followme_msgs_py.bag import BagWriter

    path = tmp_path / "partial.mcap"
    with BagWriter(path, mission={"mission": {"formation": "linear", "distance_m": 10.0}, "slave_ids": [1, 2]}) as w:
        t = T0_NS + np.arange(10) * 100_000_000
        w.write_odometry_batch(["/uav0/odom", "/uav1/odom"], t, np.zeros((2, 10, 3)))
    with pytest.raises(AnalysisError, match=r"no odometry for UAV\(s\) \[2\]"):
        load_flight(str(path))


def test_batch_engine_round_trip(tmp_path):
    """A real (short) batch flight: the analysis of its bag gives the engine's own σ/ε."""
    from followme_sim import batch
    from followme_sim.mission import Mission

    bag = tmp_path / "batch.mcap"
    result = batch.run_batch(Mission(uavs=4, formation="linear", distance_m=40.0, duration_s=60.0), bag,
                             progress=False)
    assert result.errors is not None, result.notes  # a flight with a bag always has σ/ε
    doc = analyze_bag(str(bag)).summary
    for key, stats in (("sigma", result.errors.sigma_overall), ("epsilon", result.errors.epsilon_overall)):
        for k in ("mean", "max", "std"):
            assert doc[key][k] == pytest.approx(getattr(stats, k), rel=1e-6, abs=1e-6), (key, k)
    assert doc["collisions"]["count"] == len(result.collisions)
    assert all(math.isfinite(u["flight_time_s"]) for u in doc["per_uav"])
