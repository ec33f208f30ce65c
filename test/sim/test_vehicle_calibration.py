"""Calibration: replay the recorded ArduCopter SITL command sequences into the model.

Recordings live in test/data/arducopter-sitl (4.7.0-dev) and
test/data/arducopter-sitl-3.5.7 (ArduSim's 3.5.7).  Tolerances are chosen from
what matters for formation errors (metres of lag) and from the sample
resolution (20 ms, a step at 10 m/s is 0.2 m); each is explained inline and in
docs/vehicle-model.md.
"""
from pathlib import Path

import numpy as np
import pytest

from followme_sim.vehicle import load_profile
from followme_sim.vehicle.metrics import follow_metrics, path_error, step_metrics
from followme_sim.vehicle.replay import enu, replay

DATA = Path(__file__).resolve().parents[1] / "data"
D47 = DATA / "arducopter-sitl"
D35 = DATA / "arducopter-sitl-3.5.7"


def _replay(path, profile, **kw):
    return replay(str(path), profile, **kw)


STEPS = [("A_step_n10", None), ("A_step_n30", None), ("A_step_n100", None),
         ("A_step_n100_wpnav500", {"WPNAV_SPEED": 500.0}), ("A_step_n100_wpnav1500", {"WPNAV_SPEED": 1500.0})]


@pytest.mark.parametrize("name,ov", STEPS)
def test_steps_match_recording(name, ov):
    r = _replay(D47 / f"{name}.csv.gz", load_profile("arducopter-4.7", ov))
    ty = r["rec"]["tgt_n_m"][-1]
    rec = step_metrics(r["t"], r["rec_pos"], r["rec_vel"], ty)
    mod = step_metrics(r["model_t"], r["model_pos"], r["model_vel"], ty)
    # start of motion: within 0.15 s (7 samples); the SITL adds MAVLink/EKF latency we do not model
    assert abs(mod["start_s"] - rec["start_s"]) < 0.15
    # time to 90 %: within 4 % (0.5 s on the 12 s step): worth < 1 m of position at that point
    assert abs(mod["t90_s"] - rec["t90_s"]) < max(0.04 * rec["t90_s"], 0.2)
    # peak speed within 0.3 m/s (3 % at cruise), peak acceleration within 0.3 m/s^2
    assert abs(mod["peak_speed"] - rec["peak_speed"]) < 0.3
    assert abs(mod["peak_acc"] - rec["peak_acc"]) < 0.3
    # overshoot within 0.25 m (recorded 0.4-0.8 m)
    assert abs(mod["overshoot_m"] - rec["overshoot_m"]) < 0.25


def _follow(dirname, name, profile):
    r = _replay(dirname / f"{name}.csv.gz", profile)
    ref = enu(r["rec"], "ref")
    return (follow_metrics(r["t"], r["rec_pos"], ref), follow_metrics(r["t"], r["model_pos"], ref),
            path_error(r["t"], r["rec_pos"], r["model_pos"], 80.0))


@pytest.fixture(scope="module")
def b47():
    p = load_profile("arducopter-4.7")
    return {T: _follow(D47, f"B_posonly_T{T}", p) for T in ("0.25", "1")}


@pytest.fixture(scope="module")
def b35():
    p = load_profile("arducopter-3.5")
    return {T: _follow(D35, f"B_posonly_T{T}", p) for T in ("0.25", "1", "2")}


def test_b47_position_only_lag(b47):
    for T, (rec, mod, (pe_mean, pe_max)) in b47.items():
        # steady lag behind a 5 m/s target within 0.5 m (recorded 11.5 / 14.0 m)
        assert abs(mod["lag_leg1_m"] - rec["lag_leg1_m"]) < 0.5, T
        # the model path stays within 0.5 m (mean) / 1 m (max) of the firmware path
        assert pe_mean < 0.5 and pe_max < 1.0, T
    # 4.7: faster updates -> less lag
    assert b47["0.25"][1]["lag_leg1_m"] < b47["1"][1]["lag_leg1_m"] - 1.5


def test_c47_velocity_feed_forward():
    rec, mod, (pe_mean, pe_max) = _follow(D47, "C_posvel_T1", load_profile("arducopter-4.7"))
    assert mod["straight_err_m"] < 0.5          # recorded 0.04 m: "centimetres"
    assert abs(mod["max_err_corner_m"] - rec["max_err_corner_m"]) < 1.5   # recorded 13.2 m
    assert pe_mean < 1.0 and pe_max < 5.0         # max is at the instantaneous corner


def test_b35_restart_behaviour(b35):
    lag = {T: v[1]["lag_leg1_m"] for T, v in b35.items()}
    # the paper's finding: faster updates are worse on 3.5.7
    assert lag["0.25"] > lag["1"] > lag["2"]
    for T, (rec, mod, (pe_mean, _)) in b35.items():
        # leg-1 lag within 12 % and mean error 0-80 s within 15 % of the 3.5.7 recording:
        # the T = 0.25 case is a slow, still-growing lag (the vehicle never reaches cruise),
        # so relative tolerances are the meaningful ones
        assert abs(mod["lag_leg1_m"] - rec["lag_leg1_m"]) < 0.12 * rec["lag_leg1_m"], T
        assert abs(mod["mean_err_0_80_m"] - rec["mean_err_0_80_m"]) < 0.15 * rec["mean_err_0_80_m"], T
        assert abs(mod["speed_leg1"] - rec["speed_leg1"]) < 0.3, T
        assert pe_mean < (10.0 if T == "0.25" else 1.5), T


def test_loiter_replay_tracks_firmware():
    p = load_profile("arducopter-4.7", {"LOIT_SPEED": 500.0})
    r = _replay(D47 / "D_loiter_rc_neutral_LOITSPEED500.csv.gz", p)
    mean, mx = path_error(r["t"], r["rec_pos"], r["model_pos"], 120.0)
    # firmware vs real GPS was 3.8 m mean / 8.2 m max; the model vs firmware must be tighter
    assert mean < 3.5 and mx < 8.0
    assert np.abs(r["rec_pos"][:, 2] - r["model_pos"][:, 2]).max() < 1.0


def test_loiter_default_speed_flies_further():
    r = _replay(D47 / "D_loiter_rc_neutral.csv.gz", load_profile("arducopter-4.7"))
    mean, _ = path_error(r["t"], r["rec_pos"], r["model_pos"], 120.0)
    # LOIT_SPEED 1250: lean-limited most of the time; open-loop sticks for 120 s
    assert mean < 10.0
    spd = np.hypot(r["model_vel"][:, 0], r["model_vel"][:, 1])
    assert spd.max() < 10.6


def test_e35_swarm_slave_on_position_velocity_targets():
    """A corner slave of a 9-vehicle 3.5.7 SITL swarm (formation law, turning pilot, 300 s of Follow
    me) driven with its own position + velocity setpoints: the 3.5 profile's slave flies the real
    one's path (it was 84 m off with every target flown as an AC_WPNav leg)."""
    from bench.sitl_replay import GRID_S, model_path

    d = np.load(D35 / "E_formation_turns_uav8.npz")
    s, m, (ox, oy) = d["slave"], d["master"], d["offset"]
    grid = np.arange(d["window"][0], d["window"][1], GRID_S)
    path = model_path(d["setpoints"], s[:, 0], s[:, 1:], load_profile("arducopter-3.5"), grid)
    real = np.stack([np.interp(grid, s[:, 0], s[:, 1]), np.interp(grid, s[:, 0], s[:, 2])], axis=1)
    mx, my, mh = (np.interp(grid, m[:, 0], m[:, c]) for c in (1, 2, 3))
    slot = np.stack([mx + ox * np.cos(mh) + oy * np.sin(mh), my - ox * np.sin(mh) + oy * np.cos(mh)], axis=1)
    apart = np.hypot(*(path - real).T)
    eps_real, eps_model = np.hypot(*(real - slot).T).mean(), np.hypot(*(path - slot).T).mean()
    # recorded: the real slave 9.5 m from its slot on average through the turns, the model 9.2 m
    assert apart.mean() < 1.5 and apart.max() < 8.0
    assert abs(eps_model - eps_real) < 0.15 * eps_real
    speed = np.hypot(*np.gradient(path, GRID_S, axis=0).T)
    real_speed = np.hypot(np.interp(grid, s[:, 0], s[:, 4]), np.interp(grid, s[:, 0], s[:, 5]))
    assert abs(np.percentile(speed, 99) - np.percentile(real_speed, 99)) < 0.5
