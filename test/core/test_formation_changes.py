"""Formation changes, Status, joins and the separation guard in the pure core (no engine)."""
from __future__ import annotations

import numpy as np
import pytest

from followme_core.control import PaperLaw
from followme_core.messages import FREE_SLOT, Coordinates, Hello, Ready, Reform, Status, TakeOff
from followme_core.protocol import (
    FormationChanged,
    GoTo,
    LandNow,
    Log,
    MasterConfig,
    MasterMachine,
    MasterState,
    OperatorReform,
    Received,
    Send,
    SlaveConfig,
    SlaveLost,
    SlaveMachine,
    SlaveState,
    Tick,
    VehicleReady,
    VehicleState,
)
from followme_core.protocol.slave import STATUS_CODES
from followme_core.separation import keep_clear
from followme_core.transition import SlotTransition
from followme_msgs_py.codec import DecodeError, decode, encode, frame_type


def vstate(now, pos, heading=0.0, vel=(0, 0, 0)):
    return VehicleState(now=now, position=np.asarray(pos, float), velocity=np.asarray(vel, float), heading=heading,
                        landed=False, armed=True)


def sent(actions, cls):
    return [a.msg for a in actions if isinstance(a, Send) and isinstance(a.msg, cls)]


def following_master(n_slaves=4, **cfg) -> MasterMachine:
    """A master in Follow me at the origin, heading north, with slaves 1..n in a linear 50 m formation."""
    m = MasterMachine(MasterConfig(expected_slaves=n_slaves, formation="linear", distance_m=50.0, **cfg))
    m.handle(VehicleReady(0.0))
    m.handle(vstate(0.0, [0, 0, 0]))
    for i in range(1, n_slaves + 1):
        m.handle(Received(0.1, Hello(sender=i, seq=1, stamp=0.1, position=(0.0, -500.0 - i, 0.0))))
    for i in range(1, n_slaves + 1):
        m.handle(Received(1.0, Ready(sender=i, seq=2, stamp=1.0, master=0)))
    m.handle(vstate(10.0, [0, 0, 20.0]))
    assert m.state is MasterState.FOLLOW_ME
    return m


def test_status_and_reform_round_trip_and_frame_type():
    st = Status(sender=3, seq=9, stamp=2.5, position=(1.0, 2.0, 20.0), velocity=(0.5, 0.0, 0.0), state=6, master=0)
    rf = Reform(sender=0, seq=10, stamp=3.0, revision=2, formation=1, distance=50.0, slave_ids=(3, FREE_SLOT, 1),
                layers_m=(0.0, 0.0, 25.0), climb_s=25.0, cross_s=40.0, elapsed_s=1.5)
    for msg in (st, rf):
        frame = encode(msg)
        assert decode(frame) == msg and frame_type(frame) is msg.TYPE
    assert frame_type(b"not a frame at all, definitely") is None
    bad = bytearray(encode(rf))
    bad[-4:] = b"\x00\x00\xc0\x7f"  # the last layer becomes NaN
    with pytest.raises(DecodeError):
        decode(bytes(bad))


def test_operator_reform_plans_least_travel_with_layers_and_repeats_the_reform():
    m = following_master()
    out = m.handle(OperatorReform(20.0, formation="matrix", distance_m=50.0))
    (changed,) = [a for a in out if isinstance(a, FormationChanged)]
    assert changed.revision == 1 and changed.formation == "matrix" and sorted(changed.slave_ids) == [1, 2, 3, 4]
    reforms = sent(out, Reform)
    assert len(reforms) == 1 and reforms[0].revision == 1 and any(reforms[0].layers_m)
    repeats = []
    for k in range(1, 10):
        repeats += sent(m.handle(Tick(20.0 + 0.5 * k)), Reform)
    assert len(repeats) == m.config.reform_repeats - 1
    assert {r.revision for r in repeats} == {1}
    assert [r.elapsed_s for r in repeats] == pytest.approx([0.5 * k for k in range(1, len(repeats) + 1)])


def test_an_impossible_or_misplaced_formation_change_is_refused_with_a_reason():
    m = following_master()
    out = m.handle(OperatorReform(20.0, formation="matrix", distance_m=-3.0))
    assert m.revision == 0 and any(isinstance(a, Log) and a.level == "error" for a in out)
    m = MasterMachine(MasterConfig(expected_slaves=2))
    m.handle(VehicleReady(0.0))
    out = m.handle(OperatorReform(1.0, formation="circle", distance_m=30.0))
    assert m.config.formation == "circle" and m.config.distance_m == 30.0  # before setup: the setup's formation


def test_a_silent_slave_is_reported_lost_once_and_a_landing_one_at_once():
    m = following_master(status_timeout_s=2.0)
    for t in np.arange(10.5, 12.6, 0.5):  # slaves 1..3 report; 4 never does
        for i in (1, 2, 3):
            m.handle(Received(t, Status(sender=i, seq=int(t * 10), stamp=t, state=STATUS_CODES[SlaveState.FOLLOWING])))
    lost = [a for t in np.arange(10.5, 13.0, 0.1) for a in m.handle(Tick(float(t))) if isinstance(a, SlaveLost)]
    assert [a.uav_id for a in lost] == [4]
    out = m.handle(Received(12.7, Status(sender=2, seq=200, stamp=12.7, state=STATUS_CODES[SlaveState.LANDING])))
    assert [a.uav_id for a in out if isinstance(a, SlaveLost)] == [2]
    assert m.lost == {2, 4} and m.slot_holders.count(None) == 2


def test_a_joiner_under_the_formation_waits_and_one_clear_of_it_gets_a_slot():
    m = following_master(accept_joins=True)
    out = m.handle(Received(20.0, Hello(sender=9, seq=1, stamp=20.0, position=(50.0, 0.0, 0.0))))  # under slot 0
    assert m.counters["joins_deferred"] == 1 and not sent(out, Reform)
    out = m.handle(Received(20.5, Hello(sender=9, seq=2, stamp=20.5, position=(0.0, -400.0, 0.0))))
    assert m.counters["joins"] == 1 and 9 in m.active_slaves
    (takeoff,) = sent(out, TakeOff)
    (reform,) = sent(out, Reform)
    assert takeoff.slave_ids == reform.slave_ids and reform.slot_of(9) is not None
    assert reform.layers_m[reform.slot_of(9)] >= 25.0  # its own layer, above the formation


def test_a_slave_moves_on_the_reform_legs_and_one_without_a_slot_lands():
    s = SlaveMachine(SlaveConfig(uav_id=1), law=PaperLaw())
    s.handle(VehicleReady(0.0))
    s.handle(vstate(0.0, [0, 0, 0]))
    s.handle(Received(1.0, TakeOff(sender=0, seq=1, stamp=1.0, position=(0.0, 0.0, 0.0), heading=0.0, formation=0,
                                   distance=50.0, altitude=20.0, slave_ids=(1, 2))))
    s.handle(vstate(5.0, [0, 0, 19.5]))
    s.handle(vstate(30.0, s.slot_setpoint().position))
    s.handle(Received(31.0, Coordinates(sender=0, seq=2, stamp=31.0, position=(0.0, 0.0, 20.0))))
    assert s.state is SlaveState.FOLLOWING
    out = s.handle(Received(40.0, Reform(sender=0, seq=3, stamp=40.0, revision=1, formation=1, distance=50.0,
                                         slave_ids=(2, 1), layers_m=(0.0, 25.0), climb_s=10.0, cross_s=20.0)))
    (goto,) = [a for a in out if isinstance(a, GoTo)]
    new = s.offset
    assert s.slot == 1 and s.transition is not None
    assert s.offset_at(45.0)[2] == pytest.approx(12.5)          # half way up to its layer
    assert s.offset_at(60.0)[2] == pytest.approx(25.0)          # crossing at the layer
    assert s.offset_at(75.0)[:2] == pytest.approx(new) and s.offset_at(80.0)[2] == pytest.approx(0.0)
    assert s.transition is None                                  # done: the plain slot again
    out = s.handle(Received(90.0, Reform(sender=0, seq=4, stamp=90.0, revision=2, formation=1, distance=50.0,
                                         slave_ids=(2,), layers_m=(0.0,))))
    assert s.state is SlaveState.LANDING and LandNow() in out and s.counters["released"] == 1


def test_slot_transition_legs_are_continuous():
    tr = SlotTransition(10.0, (50.0, 0.0, 0.0), (-50.0, 50.0), layer_m=25.0, climb_s=10.0, cross_s=30.0)
    path = np.array([tr.offset_at(t) for t in np.arange(9.0, 62.0, 0.01)])
    assert np.abs(np.diff(path, axis=0)).max() < 0.1  # no jump at any leg boundary
    assert path[0] == pytest.approx([50.0, 0.0, 0.0]) and path[-1] == pytest.approx([-50.0, 50.0, 0.0])


def test_keep_clear_pushes_the_target_out_and_drops_the_approach():
    others = np.array([[10.0, 0.0, 20.0], [0.0, 100.0, 60.0]])  # the second is 40 m above: no conflict
    target, vel, pushed = keep_clear(np.array([5.0, 0.0, 20.0]), np.array([2.0, 1.0, 0.0]), others, 25.0)
    assert pushed and np.hypot(*(target[:2] - others[0, :2])) == pytest.approx(25.0)
    assert vel[0] <= 1e-9 and vel[1] == pytest.approx(1.0)  # nothing left towards the neighbour
    target, _vel, pushed = keep_clear(np.array([0.0, 100.0, 20.0]), None, others[1:], 25.0)
    assert not pushed
    # a vehicle already near its neighbour gets no target nearer to it along the line between them
    own = np.array([-20.0, 0.0, 20.0])
    target, _vel, pushed = keep_clear(np.array([60.0, 0.0, 20.0]), None, others[:1], 25.0, own=own)
    assert pushed and target[0] <= own[0] + 1e-9
