"""World pieces: radio medium statistics, collisions, the pilot remote and scripted pilots."""
import numpy as np
import pytest

from followme_core.channel import ChannelModel, wifi_5ghz_loss
from followme_sim.collisions import CollisionMonitor, close_pairs
from followme_sim.mission import Mission
from followme_sim.pilot.remote import StickPilot, TelemetryPilot, scripted_sticks
from followme_sim.radio import RadioMedium
from followme_sim.world import World


def test_radio_loss_rate_matches_p_of_d():
    n = 301
    radio = RadioMedium(ChannelModel("wifi_5ghz", seed=11), n)
    pos = np.zeros((n, 3))
    pos[1:, 0] = 700.0
    for t in range(60):
        radio.send(0, b"x" * 54, pos, float(t))
    rate = radio.stats.lost[1:].sum() / radio.stats.offered[1:].sum()
    p = float(wifi_5ghz_loss(700.0))
    assert rate == pytest.approx(p, abs=0.03)


def test_radio_delivers_after_airtime_and_extra_latency():
    radio = RadioMedium(ChannelModel("unrestricted", extra_latency_s=0.2), 3)
    radio.send(0, b"abc", np.zeros((3, 3)), 10.0)
    assert radio.deliver_due(10.1) == []
    got = radio.deliver_due(10.3)
    assert sorted(rx for rx, _, _ in got) == [1, 2] and all(tx == 0 for _, tx, _ in got)


def test_collision_pairs_spatial_hash_matches_brute_force():
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(0, 400, 500), rng.uniform(0, 400, 500), rng.uniform(0, 30, 500)])
    a, b, dh, dv = close_pairs(p, 10.0, 20.0)
    got = set(zip(a.tolist(), b.tolist()))
    d = p[:, None] - p[None]
    h = np.hypot(d[..., 0], d[..., 1])
    v = np.abs(d[..., 2])
    want = {(i, j) for i, j in zip(*np.nonzero((h < 10) & (v < 20))) if i < j}
    assert got == want and len(want) > 10


def test_collision_monitor_records_onsets_once():
    mon = CollisionMonitor(10.0, 20.0)
    far = np.array([[0, 0, 20.0], [50, 0, 20.0]])
    near = np.array([[0, 0, 20.0], [5, 0, 20.0]])
    assert mon.check(0.0, far) == []
    assert len(mon.check(1.0, near)) == 1
    assert mon.check(2.0, near) == []
    mon.check(3.0, far)
    assert len(mon.check(4.0, near)) == 1 and len(mon.events) == 2


def test_stick_replay_holds_each_sample_until_the_next():
    pilot = StickPilot(np.array([0.0, 0.2, 0.4]), np.array([[1500, 1500, 1000, 1500], [1600, 1500, 1000, 1500],
                                                           [1700, 1500, 1000, 1500]], float))
    assert pilot.sticks_at(-1.0)[0] == 1500
    assert pilot.sticks_at(0.19)[0] == 1500 and pilot.sticks_at(0.2)[0] == 1600 and pilot.sticks_at(5.0)[0] == 1700


def test_master_replaying_real_sticks_reproduces_the_real_flight_shape():
    w = World(Mission(uavs=2, pilot="sticks"))
    w.start_pilot()
    trace_speed = []
    for _ in range(int(120 / w.mission.dt_s)):
        w.step()
        trace_speed.append(np.hypot(*w.model.vel[0, :2]))
    speed = np.asarray(trace_speed)
    # the real pilot flew at ≤ 5.8 m/s, about 4.25 m/s on average once airborne; LOIT_SPEED 500
    assert 4.0 < speed[int(40 / w.mission.dt_s):].mean() < 5.5
    assert speed.max() < 6.5
    assert 15.0 < w.model.pos[0, 2] < 25.0


def test_telemetry_pilot_puts_the_master_on_the_recorded_track():
    t = np.array([0.0, 10.0, 20.0])
    enu = np.array([[0, 0, 0], [0, 50, 20], [50, 50, 20.0]])
    pilot = TelemetryPilot(t, enu, np.array([0.0, 0.0, np.pi / 2]))
    pos, vel, h, _ = pilot.state_at(15.0)
    assert pos == pytest.approx([25.0, 50.0, 20.0]) and h == pytest.approx(np.pi / 4)


@pytest.mark.parametrize("kind", ["straight", "yaw_turns", "figure_eight", "sudden_stop"])
def test_scripted_pilots_fly(kind):
    w = World(Mission(uavs=2, pilot=kind, duration_s=90.0))
    w.start_pilot()
    yaw0 = None
    moved = 0.0
    turned = 0.0  # the master's largest heading change from its heading at 10 s, rad
    for k in range(int(60 / w.mission.dt_s)):
        w.step()
        moved = max(moved, float(np.hypot(*w.model.pos[0, :2])))
        if k == int(10 / w.mission.dt_s):
            yaw0 = float(w.model.yaw[0])
        if yaw0 is not None:
            turned = max(turned, abs((float(w.model.yaw[0]) - yaw0 + np.pi) % (2 * np.pi) - np.pi))
    assert w.model.pos[0, 2] > 5.0
    assert moved > 20.0
    if kind in ("yaw_turns", "figure_eight"):
        assert turned > 0.3
    with pytest.raises(ValueError):
        scripted_sticks("loop_the_loop")


def test_master_on_real_sticks_stays_on_the_real_gps_path_for_two_minutes():
    """The paper's MasterRemote, open loop: with LOIT_SPEED 500 real ArduCopter 4.7 SITL stays
    within 3.8 m (mean) of the real GPS path over the first 120 s; we allow 6 m for our model."""
    import importlib.util
    import pathlib

    spec = importlib.util.spec_from_file_location(
        "pilot_fidelity", pathlib.Path(__file__).resolve().parents[2] / "bench" / "bench_pilot_fidelity.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    r = mod.fidelity(500.0, dt_s=0.05, until_s=120.0)
    assert r["path_error_m"]["mean"] < 6.0
    assert r["altitude_error_m"]["mean"] < 3.0
    assert abs(r["distance_m"]["sim"] - r["distance_m"]["real"]) < 0.1 * r["distance_m"]["real"]
    assert r["speed_mps"]["correlation"] > 0.9


def test_close_pairs_in_a_dense_crowd_match_brute_force():
    # more close pairs than the first pass has room for: the search must run again, complete
    rng = np.random.default_rng(1)
    p = rng.uniform(0, 30, (300, 3))
    a, b, _, _ = close_pairs(p, 10.0, 20.0)
    d = p[:, None] - p[None]
    want = {(i, j) for i, j in zip(*np.nonzero((np.hypot(d[..., 0], d[..., 1]) < 10) & (np.abs(d[..., 2]) < 20)))
            if i < j}
    assert set(zip(a.tolist(), b.tolist())) == want and len(want) > 4 * len(p)


@pytest.mark.parametrize("n", [6, 90])
def test_collision_check_many_equals_check_in_order(n):
    """check_many over S instants reports the same onsets, in the same order, as check at each
    instant; pairs come close, stay close (no new event), part and meet again (a new one)."""
    from followme_sim.collisions import CollisionMonitor

    rng = np.random.default_rng(n)
    S = 60
    pos = np.repeat(rng.uniform(-400, 400, (1, n, 3)), S, axis=0)
    pos[..., 2] = 30.0
    gap = 30.0 * np.abs(np.sin(np.arange(S) / 6.0))  # 0 → 30 m → 0: two meetings of UAVs 0 and 1
    pos[:, 1] = pos[:, 0] + np.stack([gap, np.zeros(S), np.zeros(S)], axis=-1)
    air = np.ones((S, n), bool)
    air[40:, 1] = False  # on the ground from t = 4 s: no longer counted
    t = np.arange(S) * 0.1
    one, many = CollisionMonitor(10.0, 20.0), CollisionMonitor(10.0, 20.0)
    ref = [e for s in range(S) for e in one.check(t[s], pos[s], air[s])]
    got = many.check_many(t, pos, air)
    assert got == ref and many.events == one.events
    assert len([e for e in ref if (e.a, e.b) == (0, 1)]) >= 2
    assert many.check_many(t[:0], pos[:0], air[:0]) == []
