"""What a careful ground station does with a real autopilot: parameters set and read back, sample
time stamps that never repeat, the vehicle's own place, older firmware's stream requests, arming
in the pilot's mode, and the master's protocol landing the swarm when its vehicle comes down."""
from __future__ import annotations

import numpy as np
import pytest
from mavlink_fakes import LOITER, STABILIZE, FakeAutopilot, commands, logs, sent, statuses
from pymavlink.dialects.v20 import ardupilotmega as mav2

from followme_nodes.mavlink.params import ParamSync
from followme_nodes.mavlink.stamps import SampleStamps

SET_MODE = mav2.MAV_CMD_DO_SET_MODE
ARM = mav2.MAV_CMD_COMPONENT_ARM_DISARM
OK = mav2.MAV_RESULT_ACCEPTED


def param_value(name: str, value: float):
    return mav2.MAVLink_param_value_message(name.encode(), value, mav2.MAV_PARAM_TYPE_REAL32, 900, 1)


def test_params_set_then_read_back_each_one():
    f = FakeAutopilot()
    f.heartbeat(0.0, STABILIZE, False)
    acts = f.core.set_params(0.1, {"LOIT_SPEED": 500.0, "WPNAV_ACCEL": 250.0})
    sets = sent(acts, "PARAM_SET")
    assert {m.param_id: m.param_value for m in sets} == {"LOIT_SPEED": 500.0, "WPNAV_ACCEL": 250.0}
    assert f.core.status()["params"] == "pending"
    acts = f.feed(param_value("ESC_CALIBRATION", 0.0), 0.2)     # somebody else's parameter: ignored
    assert sent(acts) == []
    acts = f.feed(param_value("LOIT_SPEED", 500.0), 0.2)        # the set's echo: then a read of its own
    reads = sent(acts, "PARAM_REQUEST_READ")
    assert [m.param_id for m in reads] == ["LOIT_SPEED"] and reads[0].param_index == -1
    f.feed(param_value("LOIT_SPEED", 500.0), 0.3)
    assert f.core.status()["params"] == "pending"                # WPNAV_ACCEL still unanswered
    acts = f.tick(1.2)                                            # resent after command_retry_s
    assert [m.param_id for m in sent(acts, "PARAM_SET")] == ["WPNAV_ACCEL"]
    f.feed(param_value("WPNAV_ACCEL", 250.0), 1.3)
    acts = f.feed(param_value("WPNAV_ACCEL", 250.0), 1.4) + f.tick(1.5)
    assert f.core.params.state == "ok" and statuses(acts)[-1]["params"] == "ok"
    assert any("parameters read back: LOIT_SPEED=500, WPNAV_ACCEL=250" in s for s in logs(acts, "info"))


def test_param_mismatch_and_unknown_name_are_reported_once():
    f = FakeAutopilot(command_attempts=3)
    f.heartbeat(0.0, STABILIZE, False)
    f.core.set_params(0.0, {"WPNAV_SPEED": 1000.0, "LOIT_SPEED": 500.0})
    acts = []
    for k in range(8):   # the autopilot clips WPNAV_SPEED to 500, and knows no LOIT_SPEED (3.5)
        t = 0.1 + k * 0.5
        acts += f.heartbeat(t, STABILIZE, False) + f.feed(param_value("WPNAV_SPEED", 500.0), t) + f.tick(t + 0.1)
    assert f.core.params.state == "failed"
    problems = f.core.params.problems()
    assert "WPNAV_SPEED set to 1000 but reads back 500" in problems[0]
    assert "LOIT_SPEED: no answer after 3 attempts" in problems[1]
    errors = [s for s in logs(acts, "error") if "parameter check failed" in s]
    assert len(errors) == 1 and "WPNAV_SPEED" in errors[0] and "LOIT_SPEED" in errors[0]


def test_param_sync_sets_again_once_when_the_read_back_differs():
    p = ParamSync(1, retry_s=1.0, attempts=2)
    p.request(0.0, {"WPNAV_SPEED": 1000.0})
    p.on_value(param_value("WPNAV_SPEED", 500.0), 0.1)            # an old value, not the set's echo
    again = p.on_value(param_value("WPNAV_SPEED", 500.0), 0.2)
    assert [m.get_type() for m in again] == ["PARAM_SET"]
    p.on_value(param_value("WPNAV_SPEED", 1000.0), 0.3)
    p.on_value(param_value("WPNAV_SPEED", 1000.0), 0.4)
    assert p.state == "ok"
    with pytest.raises(ValueError):
        p.request(0.0, {"A_NAME_LONGER_THAN_16": 1.0})


def test_sample_stamps_strictly_increase_and_skip_repeats():
    s = SampleStamps(max_lag_s=0.3)
    assert s.stamp_ns(0.5, 0) is None                # no ROS time yet (no /clock): no stamp
    # a coarse ROS clock (0.1 s ticks, as /clock at 10 Hz) reads samples taken every 20 ms:
    # five samples share each ROS time, their stamps must not
    boot = 1.0 + 0.02 * np.arange(200)
    ros = (9_000_000_000 + np.floor((boot + 0.005) * 10) * 100_000_000).astype(np.int64)
    stamps = [s.stamp_ns(float(b), int(r)) for b, r in zip(boot, ros)]
    assert all(isinstance(x, int) for x in stamps) and all(b > a for a, b in zip(stamps, stamps[1:]))
    # once the least delay is known (one clock tick), the samples keep their own spacing
    assert np.diff(stamps[10:]) == pytest.approx(20_000_000, abs=2)
    assert all(r - 300_000_000 <= t <= r for t, r in zip(stamps[10:], ros[10:]))
    assert s.stamp_ns(float(boot[-1]), int(ros[-1]) + 10**8) is None and s.repeats == 1   # the same sample
    t = s.stamp_ns(30.0, 60 * 10**9)                 # the clocks drifted apart: re-anchored
    assert t == 60 * 10**9 and s.reanchored == 1
    assert s.stamp_ns(0.5, 60 * 10**9) == 60 * 10**9 + 1000   # rebooted, same ROS time: still later
    # float noise never makes two stamps equal (a real 4.7 flight did: 138.2 s twice)
    s2 = SampleStamps()
    out = [s2.stamp_ns(0.1 * k, int(round((100.0 + 0.1 * k) * 1e9))) for k in range(1, 3000)]
    assert all(b > a for a, b in zip(out, out[1:]))


def test_origin_comes_from_the_vehicle_home_and_arming_waits_for_it():
    f = FakeAutopilot()
    f.core.frame = None
    f.heartbeat(0.0, STABILIZE, False)
    acts = f.core.takeoff(0.1, 10.0) + f.tick(0.2)
    assert commands(acts, ARM) == [] and f.core.vehicle_location() is None
    assert any("waiting for the autopilot's home position" in s for s in logs(acts))
    f.heartbeat(2.9, STABILIZE, False)
    home_req = [m for m in commands(f.tick(3.0)) if m.command == mav2.MAV_CMD_REQUEST_MESSAGE]
    assert home_req and int(home_req[0].param1) == mav2.MAVLINK_MSG_ID_HOME_POSITION
    f.ready(3.1, -35.363261, 149.165230, 584.0)
    assert f.core.vehicle_location() == pytest.approx((-35.363261, 149.165230, 584.0))
    acts = f.tick(3.2)
    assert [int(m.param2) for m in commands(acts, SET_MODE)] == [4] and commands(acts, ARM) == []
    f.heartbeat(3.3, 4, False)
    assert len(commands(f.tick(3.4), ARM)) == 1


def test_older_firmware_gets_request_data_stream():
    f = FakeAutopilot()
    f.heartbeat(0.0, STABILIZE, False)
    acts = f.ack(0.1, mav2.MAV_CMD_SET_MESSAGE_INTERVAL, mav2.MAV_RESULT_UNSUPPORTED)
    acts += f.ack(0.1, mav2.MAV_CMD_SET_MESSAGE_INTERVAL, mav2.MAV_RESULT_UNSUPPORTED)
    req = sent(acts, "REQUEST_DATA_STREAM")
    assert {m.req_stream_id: m.req_message_rate for m in req} == {
        mav2.MAV_DATA_STREAM_POSITION: 10, mav2.MAV_DATA_STREAM_EXTRA1: 10, mav2.MAV_DATA_STREAM_RC_CHANNELS: 5,
        mav2.MAV_DATA_STREAM_EXTENDED_STATUS: 2, mav2.MAV_DATA_STREAM_EXTRA3: 1}
    assert all(m.start_stop == 1 for m in req)
    assert len([s for s in logs(acts) if "REQUEST_DATA_STREAM" in s]) == 1
    f.heartbeat(4.9, STABILIZE, False)
    home = [m for m in commands(f.tick(5.0)) if m.command == mav2.MAV_CMD_GET_HOME_POSITION]
    assert home   # 3.5 has no MAV_CMD_REQUEST_MESSAGE


def test_repeated_position_sample_gives_no_second_odometry():
    from followme_nodes.mavlink.common import Odom

    f = FakeAutopilot()
    f.heartbeat(0.0, STABILIZE, False)
    gpi = mav2.MAVLink_global_position_int_message(1234, 397252980, -7336940, 393620, 0, 0, 0, 0, 0)
    a = f.feed(gpi, 0.1)
    b = f.feed(gpi, 0.2)
    assert [x.boot_s for x in a if isinstance(x, Odom)] == [1.234]
    assert not [x for x in b if isinstance(x, Odom)] and f.core.stats["repeated_samples"] == 1


def test_odometry_velocity_is_the_position_sample_s_own():
    """ArduPilot sends LOCAL_POSITION_NED just after GLOBAL_POSITION_INT: the odometry's velocity
    is the GLOBAL_POSITION_INT's own (ENU), never the previous stream period's local one."""
    from followme_nodes.mavlink.common import Odom

    f = FakeAutopilot()
    f.heartbeat(0.0, STABILIZE, False)
    f.feed(mav2.MAVLink_local_position_ned_message(1134, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0), 0.05)  # 0.1 s older
    gpi = mav2.MAVLink_global_position_int_message(1234, 397252980, -7336940, 393620, 0, 300, -120, 50, 0)
    (odom,) = [x for x in f.feed(gpi, 0.1) if isinstance(x, Odom)]
    # NED (3.0 north, -1.2 east, 0.5 down) m/s -> ENU (-1.2, 3.0, -0.5)
    assert odom.vel_enu == pytest.approx((-1.2, 3.0, -0.5))


def test_master_arms_in_loiter_and_each_prearm_reason_is_said_once():
    f = FakeAutopilot(arm_retry_s=2.0, arm_timeout_s=10.0)
    f.heartbeat(0.0, STABILIZE, False)
    f.ready(0.05)
    acts = f.core.arm(0.1, True, "LOITER")
    assert [int(m.param2) for m in commands(acts, SET_MODE)] == [LOITER] and commands(acts, ARM) == []
    f.heartbeat(0.15, LOITER, False)
    assert len(commands(f.tick(0.16), ARM)) == 1
    roll = mav2.MAVLink_statustext_message(mav2.MAV_SEVERITY_CRITICAL, b"Arm: Roll (RC1) is not neutral")
    said = []
    t = 0.2
    while t < 11.0:
        acts = f.feed(roll, t) + f.ack(t, ARM, mav2.MAV_RESULT_FAILED) + f.heartbeat(t, LOITER, False) + f.tick(t)
        said += [s for s in logs(acts, "warn") + logs(acts, "error") if "Roll (RC1)" in s]
        t += 0.5
    assert len(said) == 2, said    # once while retrying, once in the give-up line
    assert "cannot arm yet" in said[0] and "could not arm in 10 s" in said[1]
    assert f.core.phase == "arm_failed" and "Roll (RC1)" in f.core.fault
    # arming again starts a new report; a heartbeat in LOITER, armed, is no pilot override
    f.core.arm(12.0, True, "LOITER")
    f.ack(12.1, ARM, OK)
    f.heartbeat(12.2, LOITER, True)
    assert f.core.armed and not f.core.override


def test_master_machine_lands_the_swarm_when_its_vehicle_comes_down():
    from followme_core.messages import Land
    from followme_core.protocol import MasterConfig, MasterMachine, MasterState, Send, VehicleLanded, VehicleState

    m = MasterMachine(MasterConfig(expected_slaves=0))
    assert m.handle(VehicleLanded(now=0.0, reason="disarmed")) == []   # not flying yet: nothing to land
    m.state = MasterState.FOLLOW_ME
    m.handle(VehicleState(now=1.0, position=np.array([0.0, 0.0, 15.0])))
    out = m.handle(VehicleLanded(now=2.0, reason="touched down"))
    assert m.state is MasterState.LANDING
    assert any(isinstance(a, Send) and isinstance(a.msg, Land) for a in out)


def test_vehicle_came_down_reasons():
    from followme_core.protocol import VehicleState
    from followme_core.protocol.master import vehicle_came_down

    air = VehicleState(now=1.0, landed=False, armed=True)
    assert vehicle_came_down(air, VehicleState(now=2.0, landed=True, armed=True)) == "touched down"
    assert vehicle_came_down(air, VehicleState(now=2.0, landed=True, armed=False)) == "disarmed"
    assert vehicle_came_down(None, VehicleState(now=2.0, landed=True)) == ""
    assert vehicle_came_down(air, air) == ""
    # lifting off is not coming down
    assert vehicle_came_down(VehicleState(now=0.0, landed=True, armed=True), air) == ""


def test_master_lands_the_swarm_when_its_vehicle_touches_down():
    from followme_core.messages import Land
    from followme_core.protocol import MasterConfig, MasterMachine, MasterState, Send, VehicleState

    def fly(config: MasterConfig) -> tuple[MasterMachine, list]:
        m = MasterMachine(config)
        m.state = MasterState.FOLLOW_ME
        m.handle(VehicleState(now=1.0, position=np.array([0.0, 0.0, 15.0]), landed=False, armed=True))
        return m, m.handle(VehicleState(now=2.0, position=np.zeros(3), landed=True, armed=True))

    m, out = fly(MasterConfig(expected_slaves=0))
    assert m.state is MasterState.LANDING
    assert any(isinstance(a, Send) and isinstance(a.msg, Land) for a in out)
    m, out = fly(MasterConfig(expected_slaves=0, land_on_vehicle_land=False))
    assert m.state is MasterState.FOLLOW_ME
    assert not any(isinstance(a, Send) and isinstance(a.msg, Land) for a in out)


def test_master_node_sees_a_landing_mode_switch():
    from followme_msgs_py.vehicle_io import VehicleStatus
    from followme_nodes.master_node import entered_landing_mode

    air = VehicleStatus(mode="LOITER", armed=True, landed=False)
    assert entered_landing_mode(air, VehicleStatus(mode="RTL", armed=True, landed=False))
    assert entered_landing_mode(None, VehicleStatus(mode="LAND"))
    assert not entered_landing_mode(VehicleStatus(mode="LAND"), VehicleStatus(mode="LAND"))
    assert not entered_landing_mode(air, VehicleStatus(mode="LOITER", armed=True, landed=True))


def test_mission_parameters_per_firmware():
    from followme_nodes.launch_mavlink import mission_autopilot_params
    from followme_sim.mission import Mission

    m = Mission()
    assert mission_autopilot_params(m, master=True) == {"LOIT_SPEED": 500.0, "FS_GCS_ENABLE": 5.0}
    assert mission_autopilot_params(m, master=False) == {"WPNAV_SPEED": 1000.0, "WPNAV_ACCEL": 250.0,
                                                         "WPNAV_SPEED_UP": 250.0, "WPNAV_SPEED_DN": 150.0,
                                                         "FS_GCS_ENABLE": 5.0}
    old = Mission(firmware="arducopter-3.5", speed_mps=8.0)
    assert mission_autopilot_params(old, master=True) == {"WPNAV_LOIT_SPEED": 500.0, "FS_GCS_ENABLE": 1.0}
    assert mission_autopilot_params(old, master=False)["WPNAV_SPEED"] == 800.0
    assert mission_autopilot_params(old, master=False)["WPNAV_ACCEL"] == 100.0


def test_origin_argument():
    import argparse

    from followme_nodes.cli.fly import parse_origin

    assert parse_origin("-35.363261,149.165230,584") == (-35.363261, 149.16523, 584.0)
    for bad in ("1,2", "a,b,c", "95,0,0", "0,0,nan"):
        with pytest.raises(argparse.ArgumentTypeError):
            parse_origin(bad)


def test_older_firmware_gets_set_mode_messages():
    f = FakeAutopilot()
    f.heartbeat(0.0, STABILIZE, False)
    f.ready(0.05)
    acts = f.core.takeoff(0.1, 10.0)
    assert [int(m.param2) for m in commands(acts, SET_MODE)] == [4]
    acts = f.ack(0.2, SET_MODE, mav2.MAV_RESULT_UNSUPPORTED)       # ArduCopter 3.5
    msgs = sent(acts, "SET_MODE")
    assert len(msgs) == 1 and msgs[0].custom_mode == 4 and msgs[0].target_system == 1
    f.heartbeat(2.5, STABILIZE, False)
    acts = f.tick(2.6)
    assert [m.custom_mode for m in sent(acts, "SET_MODE")] == [4] and commands(acts, SET_MODE) == []


def _stamp_errors(phase_s: float, ticked: bool) -> np.ndarray:
    """Stamp minus true ROS time (s) of 10 Hz autopilot samples taken ``phase_s`` into each 0.1 s
    /clock tick and read by a 100 Hz poll, over 60 s, with or without :class:`TickedClock`."""
    from followme_nodes.mavlink.stamps import TickedClock

    stamps, clock = SampleStamps(), TickedClock()
    boot0 = 3.0  # the autopilot booted 3 s before sim time 10 s
    errors = []
    for k in range(6000):  # poll every 10 ms of steady time, from sim time 10 s
        wall = 10.0 + 0.01 * k + 0.0013    # the poll's true time
        ros_ns = int(round(np.floor(wall * 10.0 + 1e-9) * 1e8))  # /clock: the last 0.1 s tick
        steady_ns = int(round(wall * 1e9))
        clock.observe(ros_ns, steady_ns)
        sample_t = np.floor((wall - phase_s) * 10.0) / 10.0 + phase_s   # the newest sample so far
        if sample_t <= wall - 0.01:  # read by the poll after it was taken
            continue
        now = clock.now_ns(ros_ns, steady_ns) if ticked else ros_ns
        t = stamps.stamp_ns(sample_t - 10.0 + boot0, now)
        if t is not None and k > 500:  # once anchored
            errors.append(t * 1e-9 - sample_t)
    return np.asarray(errors)


@pytest.mark.parametrize("phase_s", [0.003, 0.03, 0.06, 0.08])
def test_a_ticking_clock_does_not_give_each_vehicle_its_own_stamp_offset(phase_s):
    """On a /clock that ticks every 0.1 s, samples that always arrive at one phase of the tick were
    stamped up to a tick off (0.4 m at 4 m/s); read between ticks they are off by at most one poll."""
    plain = _stamp_errors(phase_s, ticked=False)
    ticked = _stamp_errors(phase_s, ticked=True)
    assert len(ticked) > 400
    assert np.all(np.abs(ticked) <= 0.0105)
    if phase_s > 0.05:  # late in the tick: the staircase alone puts the stamps that far early
        assert np.median(np.abs(plain)) > 0.04


def test_the_ticked_clock_is_the_ros_time_on_a_continuous_clock_and_never_passes_the_next_tick():
    from followme_nodes.mavlink.stamps import TickedClock

    c = TickedClock()
    assert [c.now_ns(r, r + 5) for r in (1_000, 2_000, 3_000, 4_000)] == [0, 2_000, 3_000, 4_000]
    c = TickedClock()
    c.now_ns(10**9, 0)
    c.now_ns(11 * 10**8, 10**8)                 # a 0.1 s tick
    assert c.now_ns(11 * 10**8, 15 * 10**7) == 11 * 10**8 + 5 * 10**7
    assert c.now_ns(11 * 10**8, 10**9) == 12 * 10**8   # the sim stalled: capped at one tick


def test_stamps_follow_an_autopilot_clock_that_drifts_and_shrug_off_one_stalled_read():
    """The autopilot's clock runs 0.1 % slow (0.6 s over 600 s) and one read, in a stall, looks
    30 ms early: every stamp stays within a few ms of the sample's true ROS time (a flight-long
    least delay would lag up to max_lag_s, then jump, and keep the stall's 30 ms for good)."""
    s = SampleStamps(max_lag_s=0.3)
    rng = np.random.default_rng(4)
    errors = []
    for k in range(6000):                     # 10 Hz for 600 s
        true_s = 20.0 + 0.1 * k               # the sample's time on the ROS clock
        boot_s = 5.0 + 0.999 * (true_s - 20.0)
        read_s = true_s + 0.002 + 0.003 * rng.random()
        if k == 1000:
            read_s = true_s - 0.03           # a stalled executor's bad read
        t = s.stamp_ns(boot_s, int(round(read_s * 1e9)))
        if k > 50:
            errors.append(t * 1e-9 - true_s)
    errors = np.asarray(errors)
    assert np.all(np.abs(errors) < 0.006) and s.reanchored == 0
