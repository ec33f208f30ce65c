"""Formations in flight, in whole batch-engine flights: an operator's formation change, a slave
that starts late and joins at a free slot, and one that dies and frees its slot.

Positions come from the bag's odometry (ENU m, frame ``map``); a slot is where the master's
position and heading (compass) put the slave's body-frame offset (:func:`body_to_map`).
"""
from __future__ import annotations

import re

import numpy as np
import pytest

from followme_core.formations import make_formation
from followme_core.headings import body_to_map
from followme_msgs_py.bag import BagReader
from followme_sim.batch import BatchEngine
from followme_sim.mission import Mission

pytestmark = [pytest.mark.slow]
D = 50.0
BASE = Mission(uavs=5, formation="linear", distance_m=D, pilot="straight", duration_s=130.0, loss="unrestricted",
               seed=11, follow_altitude_m=8.0, status_period_s=0.5)


def fly(mission: Mission, bag):
    engine = BatchEngine(mission, bag)
    return engine, engine.run()


def tracks(bag) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample times (s), positions (n_uav, t, 3) ENU m and the master's compass heading, on one time base."""
    with BagReader(bag) as r:
        odo = r.odometry_arrays(r"/uav[0-9]+/odom")
    ids = sorted(int(re.search(r"uav(\d+)", k).group(1)) for k in odo)
    t = np.sort(odo["/uav0/odom"].stamp_ns) * 1e-9
    pos = []
    for i in ids:
        o = odo[f"/uav{i}/odom"]
        ts = o.stamp_ns * 1e-9
        pos.append(np.stack([np.interp(t, ts, o.x), np.interp(t, ts, o.y), np.interp(t, ts, o.z)], axis=1))
    m = odo["/uav0/odom"]
    heading = np.unwrap(np.interp(t, m.stamp_ns * 1e-9, np.unwrap(np.asarray(m.heading, float))))
    return t, np.stack(pos), heading


def closest_pair_m(pos: np.ndarray, sel: np.ndarray, among=None) -> float:
    """The smallest 3-D distance (m) between two of the vehicles ``among`` over the samples ``sel``."""
    p = pos[:, sel] if among is None else pos[list(among)][:, sel]
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    d[np.arange(len(p)), np.arange(len(p))] = np.inf
    return float(d.min())


def slot_error_m(t, pos, heading, uav: int, offset, when: float) -> float:
    k = int(np.searchsorted(t, when))
    slot = pos[0, k, :2] + body_to_map(np.asarray(offset, float), heading[k])
    return float(np.hypot(*(pos[uav, k, :2] - slot)))


def change_logs(engine) -> list[str]:
    """The master's formation changes in flight (revision 0 is the setup's)."""
    return [line for line in engine.logs if "FormationChanged" in line and "revision=0" not in line]


def test_formation_change_in_flight_reaches_the_new_slots_and_keeps_half_the_distance(tmp_path):
    bag = tmp_path / "reform.mcap"
    engine, r = fly(BASE.with_(reforms=((60.0, "matrix", D),), duration_s=200.0), bag)
    assert r.ok and not r.collisions, (r.final_states, r.collisions[:3])
    changed = change_logs(engine)
    assert len(changed) == 1 and "formation='matrix'" in changed[0]
    slots = tuple(int(x) for x in re.search(r"slave_ids=\(([^)]*)\)", changed[0]).group(1).split(","))
    new = make_formation("matrix", 4, D).offsets
    # the travel is the least of every assignment of the 4 slaves to the 4 new slots
    old = make_formation("linear", 4, D).offsets
    travel = sum(np.hypot(*(new[k] - old[uav - 1])) for k, uav in enumerate(slots))
    from itertools import permutations
    best = min(sum(np.hypot(*(new[p[j]] - old[j])) for j in range(4)) for p in permutations(range(4)))
    assert travel == pytest.approx(best)
    t, pos, heading = tracks(bag)
    end = [float(x) for x in re.findall(r"([0-9.]+) s'", " ".join(line for line in engine.logs
                                                                  if "formation 1:" in line and "uav0" in line))][0]
    assert 5.0 < end < 120.0  # the planned transition (layers 25 m apart climb at 1.5 m/s)
    for k, uav in enumerate(slots):
        # (the straight pilot's master hovers before it lands at 200 s: no following lag then)
        assert slot_error_m(t, pos, heading, uav, new[k], 195.0) < 3.0, uav
    flying = (t > r.follow_window_s[0]) & (t < 200.0)
    assert closest_pair_m(pos, flying) >= D / 2
    # σ and ε are against the setup's formation: the engine's and analyze's window ends at the change
    from followme_nodes.analysis.loader import load_flight

    assert r.follow_window_s[1] == pytest.approx(60.0, abs=0.05)
    flight = load_flight(str(bag))
    assert flight.window[1] == pytest.approx(60.0, abs=0.1) and "formation change" in flight.window_source


def test_a_late_slave_joins_at_a_free_slot_and_never_comes_within_half_the_distance(tmp_path):
    bag = tmp_path / "join.mcap"
    engine, r = fly(BASE.with_(late_slaves=((4, 50.0),), duration_s=180.0), bag)
    assert r.ok and not r.collisions, (r.final_states, r.collisions[:3])
    assert engine.master.counters["joins"] == 1 and engine.master.counters["slaves_lost"] == 0
    joiner = engine.slaves[3]
    assert [s for _t, s in engine.states[4]][:4] == ["start", "hello", "taking_off", "following"]
    assert joiner.slot == 3 and engine.master.slave_ids == (1, 2, 3, 4)
    t, pos, heading = tracks(bag)
    joined = next(tt for tt, s in engine.states[4] if s == "following")
    assert slot_error_m(t, pos, heading, 4, make_formation("linear", 4, D).offset(3), joined + 115.0) < 3.0
    airborne = (t > joined) & (t < 180.0)  # until the pilot lands the master
    assert closest_pair_m(pos, airborne) >= D / 2
    # until its node started, it sat on the ground and said nothing
    assert pos[4, t < 50.0, 2].max() < 0.5


def test_a_slave_that_dies_is_reported_and_its_slot_goes_to_a_later_one(tmp_path, monkeypatch):
    import pathlib
    import sys
    sys.path.insert(0, str(pathlib.Path(__file__).parents[1] / "failsafe"))
    from faults import dead_after

    dead_after(monkeypatch, "batch", 2, 40.0)
    engine, r = fly(BASE.with_(late_slaves=((4, 60.0),), duration_s=200.0), tmp_path / "swap.mcap")
    timeout = BASE.master_status_timeout_s()
    lost = [line for line in engine.logs if "SlaveLost(uav_id=2" in line]
    assert len(lost) == 1
    t_lost = float(lost[0].split()[0])
    assert 40.0 + timeout - 0.5 <= t_lost <= 40.0 + timeout + 0.6  # the last Status, then the timeout
    assert engine.master.lost == {2}
    # slave 2 had slot 1 of the linear formation; the joiner takes that free slot, nobody else moves
    assert engine.master.slave_ids == (1, 4, 3)
    assert engine.slaves[3].slot == 1 and engine.slaves[0].slot == 0 and engine.slaves[2].slot == 2
    assert all(r.final_states[i] == "landed" for i in (1, 3, 4)), r.final_states
