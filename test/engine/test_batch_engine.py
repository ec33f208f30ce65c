"""The batch engine flies whole FollowMe missions deterministically and records them."""
import json

import pytest

from followme_msgs_py.bag import BagReader, check_rosbag2_compat
from followme_sim.batch import BatchEngine, run_batch
from followme_sim.mission import Mission, MissionError

SHORT = dict(uavs=9, duration_s=60.0)
MASTER_PATH = ["start", "wait_slaves", "wait_takeoff", "ready", "taking_off", "follow_me", "landing", "finished"]
SLAVE_PATH = ["start", "hello", "taking_off", "moving_to_slot", "wait_master", "following", "landing", "landed"]


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    bag = tmp_path_factory.mktemp("batch") / "flight.mcap"
    engine = BatchEngine(Mission(**SHORT), bag)
    return engine, engine.run(), bag


def test_every_slave_passes_every_state_and_lands(flight):
    engine, result, _ = flight
    assert result.ok
    for uid in range(1, 9):
        assert [s for _, s in engine.states[uid]] == SLAVE_PATH
    assert [s for _, s in engine.states[0]] == MASTER_PATH
    assert not result.collisions


def test_errors_are_finite_and_plausible(flight):
    _, result, _ = flight
    s, e = result.errors.sigma_overall, result.errors.epsilon_overall
    assert 0.0 <= s.mean < 5.0
    # position-only following on 4.7 lags ~10.6 + 3.5·T m at 5 m/s; the pilot flies ≤ 5 m/s
    assert 3.0 < e.mean < 20.0
    assert result.follow_window_s[1] - result.follow_window_s[0] > 30.0


def test_bag_has_the_layout_and_passes_the_rosbag2_checker(flight):
    _, result, bag = flight
    assert check_rosbag2_compat(str(bag)) == []
    with BagReader(str(bag)) as r:
        names = set(r.topics)
        rec = r.mission
        odom = r.odometry_arrays(r"/uav\d+/odom")
    for uid in range(9):
        for t in ("odom", "fix", "fm_state", "protocol_tx", "protocol_rx"):
            assert f"/uav{uid}/{t}" in names
    assert "/clock" in names and "/followme/origin" in names
    assert rec["mission"]["uavs"] == 9 and rec["slave_ids"] == list(range(1, 9)) and len(rec["offsets"]) == 8
    assert Mission.from_dict(rec["mission"]) == Mission(**SHORT)
    assert len(odom) == 9 and all(len(a.t) > 500 for a in odom.values())


def test_same_seed_same_flight_and_another_seed_differs(tmp_path):
    m = Mission(uavs=4, duration_s=40.0, loss="wifi_5ghz", distance_m=400.0, seed=3)
    a = run_batch(m, tmp_path / "a.mcap")
    b = run_batch(m, tmp_path / "b.mcap")
    c = run_batch(m.with_(seed=4), tmp_path / "c.mcap")
    assert a.errors.sigma_overall == b.errors.sigma_overall
    assert a.counters == b.counters

    def missed(r):
        return [r.counters[k]["coordinates_missed"] for k in sorted(r.counters)]

    assert missed(a) == missed(b) and missed(a) != missed(c)  # another seed, other radio losses
    assert a.errors.epsilon_overall != c.errors.epsilon_overall


def test_predictive_controller_beats_the_paper_law(tmp_path):
    paper = run_batch(Mission(uavs=5, duration_s=90.0), tmp_path / "p.mcap")
    pred = run_batch(Mission(uavs=5, duration_s=90.0, controller="predictive"), tmp_path / "q.mcap")
    assert pred.errors.epsilon_overall.mean < 0.3 * paper.errors.epsilon_overall.mean


def test_high_loss_completes_and_slaves_count_missed_coordinates(tmp_path):
    r = run_batch(Mission(uavs=5, duration_s=60.0, formation="linear", distance_m=500.0, loss="wifi_5ghz",
                          link_timeout_s=3.0, abort_timeout_s=60.0), tmp_path / "loss.mcap")
    missed = sum(c["coordinates_missed"] for c in r.counters.values())
    assert missed > 0
    assert all(s in ("landed", "landing", "link_lost", "following") for s in r.final_states.values() if s != "finished")


def test_firmware_profiles_differ_as_the_recordings_do(tmp_path):
    kw = dict(uavs=3, duration_s=80.0, period_s=0.25)
    new = run_batch(Mission(**kw), tmp_path / "n.mcap")
    old = run_batch(Mission(**kw, firmware="arducopter-3.5", speed_mps=10.0), tmp_path / "o.mcap")
    # 3.5 restarts its path on every target, so 4 Hz updates make it lag far more than 4.7
    assert old.errors.epsilon_overall.mean > 1.5 * new.errors.epsilon_overall.mean


def test_summary_json_is_serialisable(flight):
    _, result, _ = flight
    s = json.loads(json.dumps(result.summary()))
    assert set(s["sigma"]) == {"mean", "max", "std"} and s["uavs"] == 9


@pytest.mark.parametrize("kw", [dict(uavs=1), dict(formation="hexagon"), dict(period_s=-1.0), dict(loss="lte"),
                                dict(controller="pid"), dict(firmware="px9"), dict(formation="custom")])
def test_bad_missions_are_refused(kw):
    with pytest.raises(MissionError):
        Mission(**kw)


def test_record_rate_defaults_to_a_swarm_budget_and_can_be_set():
    from followme_sim.mission import Mission, MissionError, auto_record_rate

    assert [auto_record_rate(n) for n in (2, 9, 100, 200, 1000, 2001)] == [10.0, 10.0, 10.0, 5.0, 1.0, 1.0]
    assert Mission(uavs=1000).record_rate_hz == 1.0 and Mission(uavs=9).record_rate_hz == 10.0
    m = Mission(uavs=1000, record_rate_hz=10.0)
    assert m.record_rate_hz == 10.0 and Mission.from_dict(m.to_dict()).record_rate_hz == 10.0
    with pytest.raises(MissionError, match="record_rate_hz"):
        Mission(record_rate_hz=0.0)


def test_fly_refuses_bad_record_rate_and_vehicle_blocks(tmp_path, capsys):
    from followme_nodes.cli import main

    assert main(["fly", "--engine", "batch", "--record-rate", "0", "--bag", str(tmp_path / "a.mcap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "record_rate_hz must be a positive number" in err[0]
    assert main(["fly", "--vehicle-blocks", "-3", "--bag", str(tmp_path / "b.mcap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--vehicle-blocks must be 0 or more" in err[0]
    assert not (tmp_path / "a.mcap").exists() and not (tmp_path / "b.mcap").exists()


def test_default_record_rate_follows_the_swarm_size():
    from followme_sim.mission import Mission

    assert Mission(uavs=5).with_(uavs=1000).record_rate_hz == 1.0
    assert Mission(uavs=5, record_rate_hz=10.0).with_(uavs=1000, record_rate_hz=10.0).record_rate_hz == 10.0
    assert Mission(uavs=1000, record_rate_hz=4.0).with_(uavs=9).record_rate_hz == 4.0
    assert Mission(uavs=500.0).record_rate_hz == 2.0
