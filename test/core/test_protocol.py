"""Master and slave state machines: the paper's Figure 3, drops, duplicates, lost link."""
import math

import numpy as np
import pytest

from followme_core.control import PaperLaw
from followme_core.protocol import (
    Arm,
    GoTo,
    Hold,
    LandNow,
    Log,
    MasterConfig,
    MasterMachine,
    MasterState,
    MissingSlaves,
    OperatorLand,
    OperatorProceed,
    OperatorSetup,
    Received,
    ReturnToLaunch,
    Send,
    SlaveConfig,
    SlaveMachine,
    SlaveState,
    StateChanged,
    TakeOffTo,
    Tick,
    VehicleFault,
    VehicleReady,
    VehicleState,
    seq_newer,
)
from followme_msgs_py import Coordinates, Hello, Land, Ready, TakeOff


def sent(actions, cls=None):
    return [a.msg for a in actions if isinstance(a, Send) and (cls is None or isinstance(a.msg, cls))]


def vstate(now, pos, heading=0.0, landed=False, armed=True, vel=(0, 0, 0)):
    return VehicleState(now=now, position=np.asarray(pos, float), velocity=np.asarray(vel, float),
                        heading=heading, landed=landed, armed=armed)


def takeoff_msg(ids=(1, 2), sender=0, seq=1, heading=0.0, formation=1, distance=50.0):
    return TakeOff(sender=sender, seq=seq, stamp=1.0, origin_lat_deg=39.0, origin_lon_deg=-0.3,
                   position=(0.0, 0.0, 0.0), heading=heading, formation=formation, distance=distance,
                   altitude=20.0, slave_ids=tuple(ids))


# --- master --------------------------------------------------------------------------------
def test_master_runs_through_every_state():
    m = MasterMachine(MasterConfig(expected_slaves=2, distance_m=50.0, period_s=1.0))
    assert m.handle(VehicleReady(0.0))[0] == StateChanged("start", "wait_slaves", 0.0)
    m.handle(vstate(0.0, [0, 0, 0], landed=True, armed=False))
    m.handle(Received(0.1, Hello(sender=2, seq=1, stamp=0.1)))
    out = m.handle(Received(0.2, Hello(sender=1, seq=1, stamp=0.2)))
    assert m.state is MasterState.WAIT_TAKEOFF
    (t,) = sent(out, TakeOff)
    assert t.slave_ids == (1, 2) and t.formation == 1 and t.distance == 50.0
    # TakeOff is repeated every setup period with fresh sequence numbers
    assert sent(m.handle(Tick(0.3))) == []
    again = sent(m.handle(Tick(0.8)), TakeOff)
    assert len(again) == 1 and again[0].seq > t.seq
    m.handle(Received(1.0, Ready(sender=1, seq=2, stamp=1.0, master=0)))
    assert m.state is MasterState.WAIT_TAKEOFF
    m.handle(Received(1.1, Ready(sender=2, seq=2, stamp=1.1, master=0)))
    assert m.state is MasterState.TAKING_OFF  # auto start
    assert sent(m.handle(vstate(2.0, [0, 0, 10.0]))) == []
    out = m.handle(vstate(3.0, [0, 0, 19.0], heading=1.0, vel=(1, 2, 0)))
    assert m.state is MasterState.FOLLOW_ME
    (c,) = sent(out, Coordinates)
    assert c.position == (0, 0, 19.0) and c.heading == pytest.approx(1.0) and c.velocity == (1, 2, 0)
    n = sum(len(sent(m.handle(Tick(3.0 + 0.1 * i)), Coordinates)) for i in range(1, 101))
    assert n == 10  # one a second over 10 s
    out = m.handle(OperatorLand(14.0))
    assert m.state is MasterState.LANDING and len(sent(out, Land)) == 1
    for i in range(1, 20):
        m.handle(Tick(14.0 + 0.5 * i))
    assert m.state is MasterState.FINISHED


def test_master_ignores_unknown_duplicates_and_foreign_ready():
    m = MasterMachine(MasterConfig(expected_slaves=1))
    m.handle(VehicleReady(0.0))
    m.handle(vstate(0.0, [0, 0, 0]))
    m.handle(Received(0.1, Hello(sender=1, seq=5, stamp=0.1)))
    assert m.state is MasterState.WAIT_TAKEOFF
    m.handle(Received(0.2, Ready(sender=9, seq=1, stamp=0.2, master=0)))      # not in the swarm
    m.handle(Received(0.3, Ready(sender=1, seq=6, stamp=0.3, master=7)))      # ready for another master
    m.handle(Received(0.4, Hello(sender=1, seq=5, stamp=0.4)))                # duplicate seq
    m.handle(Received(0.5, Coordinates(sender=4, seq=1, stamp=0.5)))          # another master talking
    assert m.counters["unknown_sender"] == 1
    assert m.counters["foreign_master"] == 2
    assert m.counters["duplicate"] == 1
    assert m.state is MasterState.WAIT_TAKEOFF
    m.handle(Received(0.6, Ready(sender=1, seq=7, stamp=0.6, master=0)))
    assert m.state is MasterState.TAKING_OFF


def test_master_reports_missing_slaves_and_can_go_on_without_them():
    m = MasterMachine(MasterConfig(expected_slaves=2, slave_timeout_s=2.0))
    m.handle(VehicleReady(0.0))
    m.handle(vstate(0.0, [0, 0, 0]))
    m.handle(Received(0.0, Hello(sender=1, seq=1, stamp=0.0)))
    m.handle(Received(0.0, Hello(sender=2, seq=1, stamp=0.0)))
    m.handle(Received(1.0, Ready(sender=1, seq=2, stamp=1.0, master=0)))
    reports = [a for t in np.arange(1.0, 4.0, 0.25) for a in m.handle(Tick(float(t))) if isinstance(a, MissingSlaves)]
    assert reports == [MissingSlaves((2,))]
    assert m.state is MasterState.WAIT_TAKEOFF
    m.handle(OperatorProceed(4.0))
    assert m.state is MasterState.TAKING_OFF and m.active_slaves == (1,)


def test_master_setup_by_operator():
    m = MasterMachine(MasterConfig(expected_slaves=None))
    m.handle(VehicleReady(0.0))
    m.handle(vstate(0.0, [5, 5, 0], heading=2.0))
    m.handle(Received(0.1, Hello(sender=3, seq=1, stamp=0.1)))
    m.handle(Tick(5.0))
    assert m.state is MasterState.WAIT_SLAVES
    (t,) = sent(m.handle(OperatorSetup(5.0)), TakeOff)
    assert t.slave_ids == (3,) and t.position == (5, 5, 0) and t.heading == pytest.approx(2.0)


# --- slave ---------------------------------------------------------------------------------
def flying_slave(uav_id=1, **cfg):
    s = SlaveMachine(SlaveConfig(uav_id=uav_id, **cfg), law=PaperLaw())
    s.handle(VehicleReady(0.0))
    s.handle(vstate(0.0, [0, 0, 0], landed=True, armed=False))
    out = s.handle(Received(1.0, takeoff_msg(ids=(2, uav_id), distance=50.0)))
    assert any(isinstance(a, Arm) for a in out) and TakeOffTo(20.0) in out
    assert s.slot == 1
    out = s.handle(vstate(5.0, [0, 0, 19.0]))
    (goto,) = [a for a in out if isinstance(a, GoTo)]
    slot = goto.setpoint.position
    assert s.state is SlaveState.MOVING_TO_SLOT
    out = s.handle(vstate(9.0, slot))
    assert s.state is SlaveState.WAIT_MASTER
    (r,) = sent(out, Ready)
    assert r.master == 0
    return s, slot


def test_slave_runs_through_every_state():
    s = SlaveMachine(SlaveConfig(uav_id=1))
    out = s.handle(VehicleReady(0.0))
    assert s.state is SlaveState.HELLO and len(sent(out, Hello)) == 1
    assert len(sent(s.handle(Tick(0.6)), Hello)) == 1
    s, slot = flying_slave()
    # matrix, 2 slaves, slot 1 = the second nearest cell; 50 m from the master at heading 0
    assert np.hypot(*slot[:2]) == pytest.approx(50.0) and slot[2] == 20.0
    assert len(sent(s.handle(Tick(9.6)), Ready)) == 1
    out = s.handle(Received(10.0, Coordinates(sender=0, seq=10, stamp=10.0, position=(100.0, 0.0, 20.0),
                                              heading=math.pi / 2)))
    assert s.state is SlaveState.FOLLOWING
    (goto,) = [a for a in out if isinstance(a, GoTo)]
    expect = np.array([100.0, 0.0]) + np.array([s.offset[0] * 0 + s.offset[1], -s.offset[0]])
    assert goto.setpoint.position[:2] == pytest.approx(expect)
    out = s.handle(Received(20.0, Land(sender=0, seq=11, stamp=20.0)))
    assert s.state is SlaveState.LANDING and LandNow() in out
    s.handle(vstate(30.0, [0, 0, 0], landed=True, armed=False))
    assert s.state is SlaveState.LANDED


def test_slave_ignores_takeoff_not_naming_it_and_other_masters():
    s = SlaveMachine(SlaveConfig(uav_id=5))
    s.handle(VehicleReady(0.0))
    s.handle(Received(1.0, takeoff_msg(ids=(1, 2))))
    assert s.state is SlaveState.HELLO and s.counters["not_in_swarm"] == 1
    s, _ = flying_slave()
    out = s.handle(Received(10.0, Coordinates(sender=7, seq=1, stamp=10.0, position=(1e3, 0, 20))))
    assert out == [] and s.counters["foreign_master"] == 1 and s.state is SlaveState.WAIT_MASTER
    s.handle(Received(10.5, Land(sender=7, seq=2, stamp=10.5)))
    assert s.state is SlaveState.WAIT_MASTER


def test_slave_drops_duplicates_and_out_of_order_and_counts_gaps():
    s, _ = flying_slave()
    s.handle(Received(10.0, Coordinates(sender=0, seq=10, stamp=10.0, position=(1, 0, 20))))
    assert [a for a in s.handle(Received(10.1, Coordinates(sender=0, seq=10, stamp=10.0))) if isinstance(a, GoTo)] == []
    assert [a for a in s.handle(Received(10.2, Coordinates(sender=0, seq=8, stamp=8.0))) if isinstance(a, GoTo)] == []
    assert s.counters["duplicate"] == 2
    s.handle(Received(14.0, Coordinates(sender=0, seq=14, stamp=14.0, position=(2, 0, 20))))
    assert s.counters["coordinates_missed"] == 3 and s.counters["coordinates_received"] == 2
    assert s.leader.position[0] == 2


def test_seq_wraparound():
    assert seq_newer(0, 0xFFFFFFFF) and not seq_newer(0xFFFFFFFF, 0) and not seq_newer(3, 3)


@pytest.mark.parametrize("action,expect_state,expect_action", [
    ("land", SlaveState.LANDING, LandNow()), ("rtl", SlaveState.RETURNING, ReturnToLaunch()),
    ("hold", SlaveState.LINK_LOST, None)])
def test_lost_link_holds_then_aborts(action, expect_state, expect_action):
    s, _ = flying_slave(link_timeout_s=2.0, abort_timeout_s=6.0, abort_action=action)
    s.handle(Received(10.0, Coordinates(sender=0, seq=5, stamp=10.0, position=(0, 0, 20))))
    assert s.handle(Tick(11.9)) == []
    out = s.handle(Tick(12.1))
    assert Hold() in out and s.state is SlaveState.LINK_LOST
    out = [a for t in np.arange(12.5, 20.0, 0.5) for a in s.handle(Tick(float(t)))]
    assert s.state is expect_state
    if expect_action is not None:
        assert out.count(expect_action) == 1
    else:
        assert not any(isinstance(a, (LandNow, ReturnToLaunch)) for a in out)


def test_lost_link_resumes_when_coordinates_return():
    s, _ = flying_slave(link_timeout_s=2.0, abort_timeout_s=6.0)
    s.handle(Received(10.0, Coordinates(sender=0, seq=5, stamp=10.0, position=(0, 0, 20))))
    s.handle(Tick(13.0))
    assert s.state is SlaveState.LINK_LOST
    out = s.handle(Received(14.0, Coordinates(sender=0, seq=6, stamp=14.0, position=(5, 0, 20))))
    assert s.state is SlaveState.FOLLOWING and any(isinstance(a, GoTo) for a in out)
    assert any(isinstance(a, Log) for a in out)


def test_vehicle_fault_stops_commanding():
    s, _ = flying_slave()
    s.handle(VehicleFault(11.0, reason="heartbeat lost"))
    assert s.state is SlaveState.FAULT
    assert s.handle(Received(12.0, Coordinates(sender=0, seq=5, stamp=12.0))) == []


def test_slave_config_validation():
    with pytest.raises(ValueError):
        SlaveConfig(uav_id=1, abort_action="explode")
    with pytest.raises(ValueError):
        SlaveConfig(uav_id=1, link_timeout_s=10, abort_timeout_s=5)
    with pytest.raises(ValueError):
        MasterConfig(formation="hexagon")


def test_master_goes_on_after_the_discovery_timeout_with_the_slaves_it_heard():
    m = MasterMachine(MasterConfig(expected_slaves=3, discovery_timeout_s=10.0))
    m.handle(VehicleReady(0.0))
    m.handle(vstate(0.0, [0, 0, 0]))
    m.handle(Received(1.0, Hello(sender=2, seq=1, stamp=1.0)))
    assert m.next_deadline() == pytest.approx(10.0)
    assert m.handle(Tick(9.0)) == [] and m.state is MasterState.WAIT_SLAVES
    out = m.handle(Tick(10.0))
    assert m.state is MasterState.WAIT_TAKEOFF and m.slave_ids == (2,)
    assert any(isinstance(a, Log) and "discovery timed out" in a.text for a in out)


def _coords(seq, sender=0, t=20.0, heading=0.4):
    return Coordinates(sender=sender, seq=seq, stamp=t, position=(3.0, -4.0, 21.0), heading=heading,
                       velocity=(1.0, 2.0, 0.0), yaw_rate=0.05)


@pytest.mark.parametrize("law_name", ["paper", "predictive"])
def test_receive_coordinates_batch_equals_one_by_one(law_name):
    """One broadcast heard by a mixed swarm: the batched path leaves every machine (state,
    counters, sequence numbers, leader, timers) and every action as handle() would."""

    from followme_core.control import make_control_law
    from followme_core.protocol import receive_coordinates

    law = make_control_law(law_name, **({"lead_time_s": 0.7} if law_name == "predictive" else {}))

    def population():
        slaves = []
        for i in (1, 3, 4, 5, 6, 7, 8, 9):  # flying_slave's TakeOff names UAV 2 first
            s, _ = flying_slave(uav_id=i, resend_period_s=0.5 if i == 4 else None)
            s.law = law
            slaves.append(s)
        for s in slaves[:6]:
            s.handle(Received(10.0, _coords(5)))          # following from seq 5
        slaves[1].handle(Received(11.0, _coords(7)))      # seq 7 already: seq 7 again is a duplicate
        slaves[2].handle(Tick(15.0))                      # link lost: back to following on this one
        slaves[7].handle(Received(12.0, Land(sender=0, seq=6, stamp=12.0)))  # landing: ignores
        return slaves                                     # 6 and 7 are still waiting for the master

    a, b = population(), population()
    msg = _coords(7, t=16.0)
    one = [s.handle(Received(16.0, msg)) for s in a]
    res = receive_coordinates(b, msg, 16.0)
    assert res.following == [0, 3, 4, 5] and sorted(res.others) == [1, 2, 6, 7]
    for k, (sa, sb) in enumerate(zip(a, b)):
        assert sa.state is sb.state and sa.counters == sb.counters, k
        assert sa._last_rx_seq == sb._last_rx_seq and sa._last_coord_seq == sb._last_coord_seq
        assert sa._last_coord_rx == sb._last_coord_rx and sa._next_resend == sb._next_resend
        assert sa.next_deadline() == sb.next_deadline()
        if k in res.others:
            assert [type(x) for x in res.others[k]] == [type(x) for x in one[k]]
        else:
            (g,) = one[k]
            got = res.setpoints.row(res.following.index(k))
            assert np.allclose(got.position, g.setpoint.position, atol=1e-12)
            assert (got.yaw is None) == (g.setpoint.yaw is None)
            assert (got.velocity is None) == (g.setpoint.velocity is None)
            if got.yaw is not None:
                assert got.yaw == pytest.approx(g.setpoint.yaw, abs=1e-12)
                assert np.allclose(got.velocity, g.setpoint.velocity, atol=1e-12)
    assert b[1].counters["duplicate"] == 1 and b[2].state is SlaveState.FOLLOWING
    assert any(isinstance(x, GoTo) for x in res.others[2]) and res.others[7] == []


def test_resend_batch_equals_one_by_one_ticks():
    """Followers re-evaluating the formation law between Coordinates: the batched path gives the
    setpoints and leaves the machines as one Tick each would."""
    from followme_core.control import FormationLaw
    from followme_core.protocol import receive_coordinates, resend_setpoints

    def population():
        law = FormationLaw()
        slaves = []
        for i in (1, 3, 4, 5):
            s, _ = flying_slave(uav_id=i, resend_period_s=0.1)
            s.law = law
            slaves.append(s)
        for s in slaves[:3]:
            s.handle(Received(9.0, _coords(4, t=9.0)))
        receive_coordinates(slaves[:3], _coords(5, t=10.0), 10.0)  # one broadcast: one leader state
        slaves[2].handle(Received(10.5, _coords(6, t=10.5)))  # a newer leader state than the others
        return slaves                                          # slaves[3] still waits for the master

    a, b = population(), population()
    now = 10.65
    one = [s.handle(Tick(now)) for s in a]
    groups, rest = resend_setpoints(b, now)
    assert sorted(k for ks, _ in groups for k in ks) == [0, 1, 2] and rest == [3]
    assert [type(x) for x in b[3].handle(Tick(now))] == [type(x) for x in one[3]]  # the rest: ordinary Ticks
    assert len(groups) == 2  # one vectorised call per leader state heard
    for ks, batch in groups:
        for j, k in enumerate(ks):
            (g,) = [x for x in one[k] if isinstance(x, GoTo)]
            assert np.allclose(batch.row(j).position, g.setpoint.position, atol=1e-12)
            assert np.allclose(batch.row(j).velocity, g.setpoint.velocity, atol=1e-12)
    for sa, sb in zip(a, b):
        assert sa.state is sb.state and sa._next_resend == sb._next_resend
        assert sa.next_deadline() == sb.next_deadline()


def test_master_sends_early_coordinates_when_its_motion_changes():
    def following_master():
        m = MasterMachine(MasterConfig(expected_slaves=1, distance_m=50.0, period_s=1.0, send_motion=True,
                                       update_threshold_m=0.5))
        m.handle(VehicleReady(0.0))
        m.handle(vstate(0.0, [0, -4.0, 0], vel=(0, 4, 0)))
        m.handle(Received(0.1, Hello(sender=1, seq=1, stamp=0.1)))
        m.handle(Received(0.5, Ready(sender=1, seq=2, stamp=0.5, master=0)))
        for k in range(20):  # climbing out while already flying north at 4 m/s
            m.handle(vstate(0.5 + 0.025 * k, [0, 4 * (0.5 + 0.025 * k - 1.0), 10.0], vel=(0, 4, 0)))
        m.handle(vstate(1.0, [0, 0, 19.0], vel=(0, 4, 0)))
        assert m.state is MasterState.FOLLOW_ME
        return m

    steady = following_master()
    n = 0
    for i in range(1, 100):  # 4 m/s north, exactly as extrapolated: only the periodic messages
        t = 1.0 + 0.01 * i
        n += len(sent(steady.handle(vstate(t, [0, 4 * (t - 1.0), 19.0], vel=(0, 4, 0))), Coordinates))
    assert n == 0 and steady.counters["coordinates_early"] == 0
    stop = following_master()
    early = []
    for i in range(1, 100):  # the master brakes at 2 m/s² from t = 1 s
        t = 1.0 + 0.01 * i
        v = max(0.0, 4 - 2 * (t - 1.0))
        y = 4 * (t - 1.0) - (t - 1.0) ** 2
        early += sent(stop.handle(vstate(t, [0, y, 19.0], vel=(0, v, 0))), Coordinates)
    assert stop.counters["coordinates_early"] >= 1 and early[0].stamp < 1.6
    assert early[0].acceleration is not None and early[0].acceleration[1] < -0.5


def _master_flying_north(**config):
    """A master in Follow me at t = 1 s, flying north at 4 m/s (motion filter on)."""
    m = MasterMachine(MasterConfig(expected_slaves=1, distance_m=50.0, period_s=1.0, send_motion=True, **config))
    m.handle(VehicleReady(0.0))
    m.handle(vstate(0.0, [0, -4.0, 0], vel=(0, 4, 0)))
    m.handle(Received(0.1, Hello(sender=1, seq=1, stamp=0.1)))
    m.handle(Received(0.5, Ready(sender=1, seq=2, stamp=0.5, master=0)))
    for k in range(20):
        m.handle(vstate(0.5 + 0.025 * k, [0, 4 * (0.5 + 0.025 * k - 1.0), 10.0], vel=(0, 4, 0)))
    m.handle(vstate(1.0, [0, 0, 19.0], vel=(0, 4, 0)))
    assert m.state is MasterState.FOLLOW_ME
    return m


def _fly(m, until_s, brake_at_s=None):
    """Feed 100 Hz states (4 m/s north, braking at 2 m/s² from ``brake_at_s``) with ticks at each
    deadline; the Coordinates sent, in order."""
    out, t = [], 1.0
    while t < until_s:
        t = round(t + 0.01, 6)
        tb = t - brake_at_s if brake_at_s is not None and t > brake_at_s else 0.0
        v = max(0.0, 4 - 2 * tb)
        y = 4 * (t - 1.0) - tb ** 2 if v > 0 else 4 * (brake_at_s - 1.0) + 4.0
        out += sent(m.handle(vstate(t, [0, y, 19.0], vel=(0, v, 0))), Coordinates)
        if m.next_deadline() <= t + 1e-9:
            out += sent(m.handle(Tick(t)), Coordinates)
    return out


def test_a_transient_coordinates_is_repeated_once_and_steady_flight_costs_nothing_extra():
    """With transient_repeat_s, a Coordinates sent early or while the master accelerates is
    followed by a fresh one that much later, once; in steady flight the traffic is the
    periodic messages only, as without it."""
    plain = _fly(_master_flying_north(update_threshold_m=0.5), 6.0)
    steady_m = _master_flying_north(update_threshold_m=0.5, transient_repeat_s=0.25)
    steady = _fly(steady_m, 6.0)
    assert [c.stamp for c in steady] == [c.stamp for c in plain] and steady_m.counters["coordinates_repeated"] == 0
    m = _master_flying_north(update_threshold_m=0.5, transient_repeat_s=0.25)
    braking = _fly(m, 6.0, brake_at_s=3.0)
    stamps = [c.stamp for c in braking]
    assert m.counters["coordinates_repeated"] >= 1
    gaps = np.diff(stamps)
    assert min(gaps) >= 0.2 - 1e-9  # never faster than the early-update gap
    # while braking (3 s to 5 s) no two messages are more than a repeat (plus one state period) apart
    during = [s for s in stamps if 3.0 < s < 5.0]
    assert len(during) >= 4 and max(np.diff(during)) <= 1.0
    def transient(c):
        return c.acceleration is not None and math.hypot(*c.acceleration[:2]) >= 0.3

    near = 0.25 + 0.011  # the repeat delay, plus one 10 ms state step
    for k in range(1, len(braking) - 1):
        if not transient(braking[k]):
            continue
        is_repeat = transient(braking[k - 1]) and stamps[k] - stamps[k - 1] <= near
        # a transient message is repeated soon after, unless it is the repeat
        assert is_repeat or stamps[k + 1] - stamps[k] <= near, (stamps[k - 1], stamps[k], stamps[k + 1])


def _master_taking_off(**config) -> MasterMachine:
    """A master with two ready slaves, in Taking off, its vehicle armed on the ground."""
    m = MasterMachine(MasterConfig(expected_slaves=2, distance_m=50.0, period_s=1.0, **config))
    m.handle(VehicleReady(0.0))
    m.handle(vstate(0.0, [0, 0, 0], landed=True, armed=False))
    m.handle(Received(0.1, Hello(sender=1, seq=1, stamp=0.1)))
    m.handle(Received(0.2, Hello(sender=2, seq=1, stamp=0.2)))
    m.handle(Received(1.0, Ready(sender=1, seq=2, stamp=1.0, master=0)))
    m.handle(Received(1.1, Ready(sender=2, seq=2, stamp=1.1, master=0)))
    assert m.state is MasterState.TAKING_OFF
    return m


def _climb(m: MasterMachine, lift_off_s: float = 3.0, step_s: float = 0.1) -> list[Coordinates]:
    """Ground until ``lift_off_s``, then a 2 m/s climb past the follow altitude; Coordinates sent."""
    out = []
    for k in range(1, 150):
        now = 1.1 + step_s * k
        z = max(0.0, 2.0 * (now - lift_off_s))
        actions = m.handle(vstate(now, [0, 0, z], heading=0.3, landed=z == 0.0, armed=True))
        actions += m.handle(Tick(now))
        out += [(now, c) for c in sent(actions, Coordinates)]
    return out


def test_climb_coordinates_start_at_lift_off_and_follow_me_starts_at_the_follow_altitude():
    """With climb_coordinates the master sends Coordinates every period from the moment its vehicle
    leaves the ground; without it (the paper) the first one is at the follow altitude (18 m)."""
    paper = _climb(_master_taking_off())
    assert paper and paper[0][1].position[2] >= 18.0
    m = _master_taking_off(climb_coordinates=True)
    climb = _climb(m)
    first_t, first = climb[0]
    assert first_t == pytest.approx(3.1) and 0.0 < first.position[2] < 1.0  # the first state off the ground
    below = [t for t, c in climb if c.position[2] < 18.0]
    assert len(below) >= 8 and max(np.diff(below)) <= 1.0 + 1e-9
    assert m.state is MasterState.FOLLOW_ME


def test_slave_waits_at_its_altitude_while_the_master_climbs():
    """With the master's follow altitude configured, Coordinates from below it (its climb) place a
    waiting slave about the master's heading at the flight altitude; it follows once the master is up."""
    plain, _slot = flying_slave()  # the paper: any Coordinates starts Following
    plain.handle(Received(10.0, Coordinates(sender=0, seq=10, stamp=10.0, position=(5.0, 0.0, 4.0), heading=0.0)))
    assert plain.state is SlaveState.FOLLOWING
    s, _slot = flying_slave(follow_altitude_m=10.0)
    climbing = Coordinates(sender=0, seq=10, stamp=10.0, position=(5.0, 0.0, 4.0), heading=math.pi / 2)
    out = s.handle(Received(10.0, climbing))
    assert s.state is SlaveState.WAIT_MASTER
    (goto,) = [a for a in out if isinstance(a, GoTo)]
    expect = np.array([5.0, 0.0]) + np.array([s.offset[1], -s.offset[0]])
    assert goto.setpoint.position[:2] == pytest.approx(expect)
    assert goto.setpoint.position[2] == 20.0  # not down to the climbing master's 4 m
    assert sent(s.handle(Tick(10.6)), Ready)  # still waiting: Ready goes on
    up = Coordinates(sender=0, seq=11, stamp=11.0, position=(5.0, 0.0, 9.0), heading=math.pi / 2)  # within 1.5 m
    s.handle(Received(11.0, up))
    assert s.state is SlaveState.FOLLOWING


def test_coordinates_carry_the_yaw_rate_less_the_autopilots_bias_for_every_law():
    """The heading holds while the autopilot reports a small steady yaw rate (its EKF trailing a
    drifting gyro): after two minutes the Coordinates say the heading holds, with or without the motion
    filter's other outputs."""
    b = math.radians(0.045)
    for send_motion in (False, True):
        m = MasterMachine(MasterConfig(expected_slaves=1, distance_m=50.0, period_s=1.0, send_motion=send_motion))
        m.handle(VehicleReady(0.0))
        m.handle(vstate(0.0, [0, 0, 0]))
        m.handle(Received(0.1, Hello(sender=1, seq=1, stamp=0.1)))
        m.handle(Received(0.5, Ready(sender=1, seq=2, stamp=0.5, master=0)))
        m.handle(vstate(1.0, [0, 0, 19.0], vel=(0, 4, 0)))
        assert m.state is MasterState.FOLLOW_ME
        coords = []
        for k in range(1, 1201):
            t = 1.0 + 0.1 * k
            v = VehicleState(now=t, position=np.array([0.0, 4 * (t - 1.0), 19.0]), velocity=np.array([0.0, 4.0, 0.0]),
                             heading=0.0, yaw_rate=b, landed=False, armed=True)
            coords += sent(m.handle(v), Coordinates)
            if m.next_deadline() <= t + 1e-9:
                coords += sent(m.handle(Tick(t)), Coordinates)
        assert coords[0].yaw_rate > 0.5 * b  # learnt, not assumed
        assert abs(coords[-1].yaw_rate) < 0.05 * b, send_motion
