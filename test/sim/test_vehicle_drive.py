"""SwarmModel.advance (vehicle/drive.py): many steps with stick changes and snapshots in one call.

The reference is the plain per-step loop: apply the sticks held at each step boundary (as
``StickPilot.apply`` does), ``step(1)``, and copy the state whenever a snapshot stream is due.
``advance`` must give the same state, the same snapshots and the same cursor, whatever the split
into calls, on both backends, with GPS noise on (random draws in the same order).
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from followme_sim.pilot.remote import StickPilot
from followme_sim.vehicle import Mode, SwarmModel, load_profile
from followme_sim.vehicle import kernels as K
from followme_sim.vehicle.drive import COLLISION, RECORD, SnapshotClock, StickSchedule

RNG = np.random.default_rng(7)
RC_T = np.cumsum(RNG.uniform(0.05, 0.35, 120))
RC_PWM = RNG.uniform(1150.0, 1850.0, (120, 4))
RC_PWM[:5, 2] = 1500.0   # on the ground at first, then a climb stick: a LOITER lift-off mid-call
RC_PWM[5:, 2] = RNG.uniform(1560.0, 1800.0, 115)


def swarm(backend: str, gps: float) -> SwarmModel:
    m = SwarmModel(4, profile=load_profile("arducopter-4.7"), dt=0.02, seed=11, backend=backend, gps_noise_std_m=gps)
    m.set_mode(0, Mode.LOITER)
    m.arm(0)
    rest = np.arange(1, 4)
    m.set_mode(rest, Mode.GUIDED)
    m.arm(rest)
    m.takeoff(rest, 12.0)
    return m


def clock(periods=(0.1, 0.25)) -> SnapshotClock:
    c = SnapshotClock()
    c.next[:] = 0.0
    c.period[:] = periods
    return c


def reference(backend: str, gps: float, steps: int, periods=(0.1, 0.25)):
    m = swarm(backend, gps)
    pilot = StickPilot(RC_T, RC_PWM)
    pilot.start_time = 0.0
    nxt = [0.0, 0.0]
    rows = []
    for _ in range(steps):
        pilot.apply(m, m.time)
        m.step(1)
        kind = 0
        for q in range(2):
            if m.time + 1e-9 >= nxt[q]:
                kind |= 1 << q
                nxt[q] = m.time + periods[q]
        if kind:
            rows.append((m.time, kind, m.pos.copy(), m.yaw.copy(), m.landed.copy()))
    return m, rows


def driven(backend: str, gps: float, splits: list[int], periods=(0.1, 0.25)):
    m = swarm(backend, gps)
    sticks = StickSchedule(0, RC_T, RC_PWM, start=0.0)
    c = clock(periods)
    snaps = [copy.deepcopy(m.advance(k, sticks, c)) for k in splits]  # views of a reused buffer
    return m, snaps, sticks


@pytest.mark.parametrize("backend", ["numba", "numpy"] if K.AVAILABLE else ["numpy"])
@pytest.mark.parametrize("gps", [0.0, 0.8])
def test_advance_equals_the_per_step_loop(backend, gps):
    steps = 1500
    ref, rows = reference(backend, gps, steps)
    assert ref.landed[0] == np.False_ and ref.pos[0, 2] > 5.0, "the master must have lifted off and climbed"
    cuts = np.unique(RNG.integers(1, steps, 40))
    for splits in ([steps], [1] * 40 + [steps - 40], np.diff(np.concatenate([[0], cuts, [steps]])).tolist()):
        assert sum(splits) == steps
        m, snaps, sticks = driven(backend, gps, splits)
        assert np.max(np.abs(m._F - ref._F)) <= 1e-12
        assert np.array_equal(m._B, ref._B) and np.array_equal(m._I, ref._I)
        t = np.concatenate([s.t for s in snaps])
        kind = np.concatenate([s.kind for s in snaps])
        pos = np.concatenate([s.pos for s in snaps])
        assert np.allclose(t, [r[0] for r in rows], atol=1e-12, rtol=0)
        assert kind.tolist() == [r[1] for r in rows]
        assert np.max(np.abs(pos - np.stack([r[2] for r in rows]))) <= 1e-12
        assert int(sticks.cursor[0]) == int(np.searchsorted(RC_T, m.time, side="right"))


def test_streams_split_and_record_period():
    _, snaps, _ = driven("numba" if K.AVAILABLE else "numpy", 0.0, [500])
    s = snaps[0]
    col, rec = s.of(COLLISION), s.of(RECORD)
    assert len(col) == 100 and len(rec) == 39          # 10 s at 0.1 s, and at 0.25 s rounded up to 0.26
    assert np.allclose(np.diff(col.t), 0.1)
    assert np.allclose(np.diff(rec.t), 0.26)  # 0.25 s lands on the 0.02 grid at 0.26
    assert set(np.flatnonzero(s.kind == 3)) and len(s) == len(col) + len(rec) - int((s.kind == 3).sum())


def test_advance_zero_steps_changes_nothing():
    m = swarm("numba" if K.AVAILABLE else "numpy", 0.5)
    before = (m._F.copy(), m._B.copy(), m._I.copy(), m.time)
    sticks = StickSchedule(0, RC_T, RC_PWM, start=0.0)
    snaps = m.advance(0, sticks, clock())
    assert len(snaps) == 0 and m.time == before[3] and int(sticks.cursor[0]) == 0
    assert np.array_equal(m._F, before[0]) and np.array_equal(m._B, before[1])


def test_world_advance_to_equals_world_step(tmp_path):
    """World.advance_to (sticks, collision checks and record samples in one call) flies the same
    master as World.step called at every stick change, and records the same samples."""
    from followme_sim.mission import Mission
    from followme_sim.world import World

    class Rec:
        period_s = 0.1

        def __init__(self):
            self.nxt, self.t, self.pos = 0.0, [], []

        def next_sample_time(self):
            return self.nxt

        def take(self, snaps, next_time):
            self.t += snaps.t.tolist()
            self.pos += list(snaps.pos.copy())
            self.nxt = next_time

    a, b = World(Mission(uavs=3, duration_s=40.0)), World(Mission(uavs=3, duration_s=40.0))
    for w in (a, b):
        w.start_pilot()
    rec = Rec()
    while a.time < 30.0:
        a.advance_to(a.time + 0.73, rec)
    t_ref, pos_ref = [], []
    nxt = 0.0
    while b.time < a.time - 1e-9:
        t_next = min(b.pilot.next_change(b.time), b._next_collision_check, nxt, a.time)
        b.step(max(1, int(np.ceil((t_next - b.time) / 0.02 - 1e-6))))
        if b.time + 1e-9 >= nxt:
            nxt = b.time + 0.1
            t_ref.append(b.time)
            pos_ref.append(b.model.pos.copy())
    assert abs(a.time - b.time) < 1e-9
    assert np.max(np.abs(a.model.pos - b.model.pos)) < 1e-9
    assert np.linalg.norm(a.model.pos[0, :2]) > 20.0, "the trace's master must have moved"
    assert np.allclose(rec.t, t_ref) and np.max(np.abs(np.stack(rec.pos) - np.stack(pos_ref))) < 1e-9
