"""Failsafes in whole flights, on both engines: radio cut, master death, a slave's death, a loss
sweep, and the end of a flight at its first collision.

Times come from the bag (``fm_state`` and ``protocol_rx`` log times, sim seconds).  The ROS
engine passes time to a follower's state machine every ``tick_period_s`` (0.1 s) on a /clock
published every 0.1 s, so its state changes may come up to TICK_SLACK_S after the deadline; the
batch engine wakes every machine at its deadline, on the next world step (0.02 s).
"""
from __future__ import annotations

import math
import pathlib
import sys

import numpy as np
import pytest

from followme_sim.mission import Mission

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from faults import dead_after, dies_before_joining, operator_proceeds_on_report, radio_fault  # noqa: E402

pytestmark = [pytest.mark.slow]
ENGINES = ["batch", pytest.param("ros", marks=pytest.mark.ros)]
SLACK_S = {"batch": 0.021, "ros": 0.25}  # batch: a deadline lands on the next 0.02 s world step
LINK_TIMEOUT_S, ABORT_TIMEOUT_S = 3.0, 8.0
# The pilot flies straight legs and the slaves fly abreast of the master (linear): a slave that
# holds is left beside the master's track, not in it.  (The master does not know where a silent
# slave is: a pilot flying blind into a holding slave's place would hit it.)
BASE = Mission(uavs=5, formation="linear", distance_m=50.0, pilot="straight", duration_s=70.0, loss="unrestricted",
               seed=11, link_timeout_s=LINK_TIMEOUT_S, abort_timeout_s=ABORT_TIMEOUT_S,
               follow_altitude_m=8.0)  # the scripted climb levels off near 10 m
FAULT_AT_S = 40.0  # sim s, in Follow me


def fly(engine: str, mission: Mission, bag):
    if engine == "batch":
        from followme_sim.batch import run_batch

        return run_batch(mission, bag)
    from followme_nodes.launch import run_ros

    return run_ros(mission, bag, progress=False, wall_timeout_s=240)


def states(bag) -> dict[int, list[tuple[float, str]]]:
    from followme_msgs_py.bag import BagReader
    from followme_msgs_py.bag.cdr import decode_string

    out: dict[int, list[tuple[float, str]]] = {}
    with BagReader(bag) as r:
        for topic, t, data in r.raw_messages(r"/uav[0-9]+/fm_state"):
            out.setdefault(int(topic.split("/")[1][3:]), []).append((t * 1e-9, decode_string(data, errors="strict")))
    return out


def first(seq, state, after=-math.inf) -> float | None:
    return next((t for t, s in seq if s == state and t >= after), None)


def formation_reports(bag) -> list[tuple[float, dict]]:
    """The master's ``formation`` topic: (log time s, report)."""
    import json

    from followme_msgs_py.bag import BagReader
    from followme_msgs_py.bag.cdr import decode_string

    with BagReader(bag) as r:
        return [(t * 1e-9, json.loads(decode_string(data, errors="strict")))
                for _tp, t, data in r.raw_messages(["/uav0/formation"])]


def rx_times(bag, uid: int) -> np.ndarray:
    from followme_msgs_py.bag import BagReader

    with BagReader(bag) as r:
        return np.array([t * 1e-9 for _tp, t, _d in r.raw_messages([f"/uav{uid}/protocol_rx"])])


def track(bag, uid: int):
    from followme_msgs_py.bag import BagReader

    with BagReader(bag) as r:
        o = r.odometry_arrays(rf"/uav{uid}/odom")[f"/uav{uid}/odom"]
    return o.stamp_ns * 1e-9, np.c_[o.x, o.y, o.z]


def assert_holds_then_lands(engine, bag, r, silent_from: float):
    """Every slave: Link lost (hold) within link timeout of its last frame, then landing after the
    abort timeout, holding its place in between; all landed, no collision."""
    assert not r.collisions, r.collisions[:3]
    assert all(r.final_states[i] == "landed" for i in range(1, BASE.uavs)), r.final_states
    st = states(bag)
    slack = SLACK_S[engine]
    for uid in range(1, BASE.uavs):
        rx = rx_times(bag, uid)
        last = float(rx[rx < silent_from + 0.5].max())
        assert last <= silent_from + 0.1
        hold, land = first(st[uid], "link_lost", silent_from - 1.0), first(st[uid], "landing", silent_from - 1.0)
        assert hold is not None and land is not None, st[uid]
        # within one period plus the timeout of the radio going silent, and not before the timeout
        latest_hold = silent_from + BASE.period_s + LINK_TIMEOUT_S + slack
        assert last + LINK_TIMEOUT_S <= hold + 1e-6 <= latest_hold, (uid, last, hold)
        assert last + ABORT_TIMEOUT_S <= land + 1e-6 <= last + ABORT_TIMEOUT_S + slack, (uid, last, land)
        t, pos = track(bag, uid)
        held = (t >= hold + 3.0) & (t <= land)
        drift = np.linalg.norm(pos[held, :2] - pos[held][0, :2], axis=1).max()
        assert drift < 3.0, (uid, drift)  # braked to a hover: it stays where it is
        assert pos[-1, 2] < 1.0  # on the ground


@pytest.mark.parametrize("engine", ENGINES)
def test_radio_cut_to_every_slave_holds_then_lands(engine, tmp_path, monkeypatch):
    stats = radio_fault(monkeypatch, senders=(0,), cut_at=FAULT_AT_S)
    bag = tmp_path / "cut.mcap"
    r = fly(engine, BASE, bag)
    assert stats["dropped"] > 0
    assert_holds_then_lands(engine, bag, r, FAULT_AT_S)
    # the master was alive and flew on (the ROS run ends once every slave has landed)
    assert r.final_states[0] in ("follow_me", "landing", "finished"), r.final_states


@pytest.mark.parametrize("engine", ENGINES)
def test_master_death_every_slave_lands_without_collision(engine, tmp_path, monkeypatch):
    dead_after(monkeypatch, engine, 0, FAULT_AT_S)
    bag = tmp_path / "master_dead.mcap"
    r = fly(engine, BASE, bag)
    assert_holds_then_lands(engine, bag, r, FAULT_AT_S)
    master = states(bag)[0]
    assert [s for t, s in master if t < FAULT_AT_S][-1] == "follow_me"
    assert [s for t, s in master if t >= FAULT_AT_S] == []  # it died following: nothing more came out of it


@pytest.mark.parametrize("engine", ENGINES)
def test_one_slave_dies_the_master_reports_it_and_the_others_fly_on(engine, tmp_path, monkeypatch):
    """With the slaves' Status broadcast on, the master reports a slave that dies in Follow me
    (once, within its Status timeout of the last Status) and frees its slot; the others fly on."""
    from followme_msgs_py.drops import read_counters

    dead = 2
    mission = BASE.with_(status_period_s=0.5)
    timeout = mission.master_status_timeout_s()
    clean = fly(engine, mission, tmp_path / "clean.mcap")
    dead_after(monkeypatch, engine, dead, FAULT_AT_S)
    bag = tmp_path / "slave_dead.mcap"
    r = fly(engine, mission, bag)
    st = states(bag)
    assert not r.collisions, r.collisions[:3]
    for uid in range(1, BASE.uavs):
        if uid == dead:
            continue
        assert r.final_states[uid] == "landed"
        assert first(st[uid], "link_lost") is None  # never lost its master
        # its slot error during Follow me is the clean flight's
        a, b = r.errors.per_uav_epsilon[uid - 1].mean, clean.errors.per_uav_epsilon[uid - 1].mean
        assert abs(a - b) <= 0.1 * b + 0.1, (uid, a, b)
    # the dead one's vehicle kept its last target: it stopped following when it died
    t, pos = track(bag, dead)
    after = t > FAULT_AT_S + 5.0
    assert np.linalg.norm(pos[after, :2] - pos[after][0, :2], axis=1).max() < 3.0
    assert [s for t, s in st[dead] if t >= FAULT_AT_S] == []  # nothing came out of it after it died
    # the master reported exactly this slave, once, within its Status timeout of the death (the
    # last Status came at most one status period before it), and freed its slot; none when clean
    assert read_counters(str(bag))[0]["slaves_lost"] == 1
    assert read_counters(str(tmp_path / "clean.mcap"))[0]["slaves_lost"] == 0
    reports = formation_reports(bag)
    t_lost = next(t for t, rep in reports if rep["lost"])
    assert [rep["lost"] for _t, rep in reports][-1] == [dead]
    slack = SLACK_S[engine] + 0.05
    assert FAULT_AT_S + timeout - mission.status_period_s - slack <= t_lost <= FAULT_AT_S + timeout + slack, t_lost
    assert reports[-1][1]["slots"] == [i if i != dead else None for i in range(1, BASE.uavs)]
    assert all(not rep["lost"] for _t, rep in formation_reports(tmp_path / "clean.mcap"))


@pytest.mark.parametrize("engine", ENGINES)
def test_slave_dead_at_setup_is_reported_and_the_others_fly(engine, tmp_path, monkeypatch):
    """A slave that said Hello and died before it was Ready: the master reports it missing (after
    its slave timeout), the operator proceeds, and the swarm flies without it."""
    dead = 3
    reports = operator_proceeds_on_report(monkeypatch, engine)
    dies_before_joining(monkeypatch, dead)
    bag = tmp_path / "dead_at_setup.mcap"
    r = fly(engine, BASE.with_(duration_s=120.0), bag)  # the report comes after the 60 s slave timeout
    assert [ids for _t, ids in reports] == [(dead,)], reports
    st = states(bag)
    assert r.final_states[dead] == "hello" and "taking_off" not in [s for _t, s in st[dead]]
    for uid in range(1, BASE.uavs):
        if uid != dead:
            assert first(st[uid], "following") is not None and r.final_states[uid] == "landed", (uid, st[uid])
    assert not r.collisions
    t, pos = track(bag, dead)
    assert pos[:, 2].max() < 1.0  # it never took off


@pytest.mark.parametrize("engine", ENGINES)
def test_loss_sweep_completes_and_errors_grow_smoothly(engine, tmp_path, monkeypatch):
    from followme_sim.world import World

    original = World.transmit
    eps = []
    # a lossy link holds and resumes; this sweep measures that, not aborts.  130 s: at 90 % loss the
    # set-up (TakeOff and Ready repeated until heard) takes about a minute of the flight
    m = BASE.with_(abort_timeout_s=120.0, duration_s=130.0)
    for loss in (0.0, 0.3, 0.6, 0.9):
        monkeypatch.setattr(World, "transmit", original)
        radio_fault(monkeypatch, senders=tuple(range(BASE.uavs)), loss=loss)
        r = fly(engine, m, tmp_path / f"loss{int(loss * 100)}.mcap")
        assert r.ok, (loss, r.final_states, r.notes)
        assert not r.collisions, (loss, r.collisions[:3])
        missed = sum(c["coordinates_missed"] for c in r.counters.values())
        assert (missed > 0) == (loss > 0), (loss, missed)
        eps.append(r.errors.epsilon_overall.mean)
    # more loss, more error, and no more than the longer gaps between Coordinates explain: a slave
    # lags by about speed × the time since the last Coordinates, whose mean is period / (1 - loss)
    assert all(b >= a - 0.05 for a, b in zip(eps, eps[1:])), eps
    for loss, e in zip((0.3, 0.6, 0.9), eps[1:]):
        assert e <= 1.5 * eps[0] / (1.0 - loss) + 2.0, (loss, eps)


@pytest.mark.parametrize("engine", ENGINES)
def test_stop_on_collision_ends_the_flight_within_a_tenth_of_a_second(engine, tmp_path):
    m = BASE.with_(distance_m=4.0, stop_on_collision=True)  # 4 m apart: they collide once airborne
    r = fly(engine, m, tmp_path / "collide.mcap")
    assert r.collisions, r.notes
    first_t = min(c.t for c in r.collisions)
    assert 0.0 <= r.sim_time_s - first_t <= 0.1 + 1e-6, (r.sim_time_s, first_t)
    assert not r.ok
