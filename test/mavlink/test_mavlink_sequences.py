"""The bridge state machines against a fake autopilot link (no sockets, no ROS)."""
from __future__ import annotations

import math

import pytest
from mavlink_fakes import GUIDED, LAND, LOITER, ORIGIN, STABILIZE, FakeAutopilot, commands, logs, sent, statuses
from pymavlink.dialects.v20 import ardupilotmega as mav2

from followme_core.geodesy import MissionFrame
from followme_nodes.mavlink.common import Fix, Odom, Rc, type_mask
from followme_nodes.mavlink.px4 import px4_custom_mode

ARM = mav2.MAV_CMD_COMPONENT_ARM_DISARM
SET_MODE = mav2.MAV_CMD_DO_SET_MODE
TAKEOFF = mav2.MAV_CMD_NAV_TAKEOFF
OK, FAILED = mav2.MAV_RESULT_ACCEPTED, mav2.MAV_RESULT_FAILED


def flying(fake: FakeAutopilot, t: float = 0.0) -> float:
    """Bring the fake to: linked, armed in GUIDED, taking off to 10 m.  Returns the time."""
    fake.heartbeat(t, STABILIZE, False)
    fake.ready(t + 0.05)
    fake.core.takeoff(t + 0.1, 10.0)
    fake.ack(t + 0.2, ARM, OK)
    fake.heartbeat(t + 0.3, GUIDED, True)
    fake.ack(t + 0.4, TAKEOFF, OK)
    return t + 0.5


def test_nothing_commanded_before_heartbeat_then_streams_requested():
    f = FakeAutopilot()
    acts = f.tick(0.0) + f.core.takeoff(0.1, 10.0) + f.tick(1.0)
    assert commands(acts) == []                       # only our own HEARTBEAT goes out
    assert [m.get_type() for m in sent(acts)] == ["HEARTBEAT"] * 2
    assert statuses(acts)[-1]["link_ok"] is False
    acts = f.heartbeat(2.0, STABILIZE, False)
    asked = {int(m.param1): m.param2 for m in commands(acts, mav2.MAV_CMD_SET_MESSAGE_INTERVAL)}
    for name, hz in (("GLOBAL_POSITION_INT", 10), ("ATTITUDE", 10), ("LOCAL_POSITION_NED", 10),
                     ("RC_CHANNELS", 5), ("HEARTBEAT", 1)):
        assert asked[getattr(mav2, f"MAVLINK_MSG_ID_{name}")] == pytest.approx(1e6 / hz)


def test_arm_retries_while_prearm_fails_resending_guided_then_takes_off_straight_away():
    f = FakeAutopilot(arm_retry_s=2.0)
    f.heartbeat(0.0, STABILIZE, False)
    f.ready(0.05)
    acts = f.core.takeoff(0.1, 10.0)
    # the mode first, and no arming in the wrong mode (ArduCopter 3.5 would arm in STABILIZE)
    assert [int(m.param2) for m in commands(acts, SET_MODE)] == [GUIDED] and commands(acts, ARM) == []
    f.heartbeat(0.12, GUIDED, False)
    acts = f.tick(0.13)
    assert len(commands(acts, ARM)) == 1 and commands(acts, ARM)[0].param1 == 1
    gyros = mav2.MAVLink_statustext_message(mav2.MAV_SEVERITY_CRITICAL, b"PreArm: Gyros inconsistent")
    acts = f.feed(gyros, 0.15)
    said = [s for s in logs(acts, "warn") if '"PreArm: Gyros inconsistent"' in s]
    assert len(said) == 1 and "retrying every 2 s" in said[0] and "60 s" in said[0]
    acts = f.ack(0.2, ARM, FAILED)
    assert any("arming refused (FAILED)" in s for s in logs(acts))
    assert commands(f.tick(1.0), ARM) == []           # not before arm_retry_s
    for attempt, t in enumerate((2.2, 4.2), start=2):
        f.heartbeat(t - 0.05, GUIDED, False)
        acts = f.tick(t)
        assert len(commands(acts, ARM)) == 1, attempt
        assert [int(m.param2) for m in commands(acts, SET_MODE)] == [GUIDED]   # GUIDED again, every time
        acts = f.feed(gyros, t + 0.05) + f.ack(t + 0.1, ARM, FAILED)
        assert logs(acts, "warn") == [] and logs(acts, "info") == [], attempt   # each reason said once
    acts = f.feed(mav2.MAVLink_statustext_message(mav2.MAV_SEVERITY_CRITICAL, b"PreArm: Compass not healthy"), 4.3)
    assert len([s for s in logs(acts, "warn") if "Compass not healthy" in s]) == 1   # a new reason is said
    assert f.core.stats["arm_rejected"] == 3
    f.heartbeat(6.1, STABILIZE, False)               # the mode was reset: GUIDED again before arming
    acts = f.tick(6.2)
    assert [int(m.param2) for m in commands(acts, SET_MODE)] == [GUIDED] and commands(acts, ARM) == []
    f.heartbeat(6.25, GUIDED, False)
    assert len(commands(f.tick(6.26), ARM)) == 1
    acts = f.ack(6.3, ARM, OK)
    tk = commands(acts, TAKEOFF)
    assert len(tk) == 1 and tk[0].param7 == pytest.approx(10.0)     # straight after the arm ACK
    acts = f.heartbeat(6.4, GUIDED, True)
    assert commands(acts, TAKEOFF) == []                            # not twice
    assert f.core.status()["armed"] and f.core.phase == "taking_off"
    assert commands(f.tick(7.0), ARM) == []                         # arming is over


def test_mode_reset_during_boot_resends_guided_and_is_not_an_override():
    f = FakeAutopilot(arm_retry_s=5.0)
    f.heartbeat(0.0, STABILIZE, False)
    f.core.arm(0.1)
    f.heartbeat(1.0, GUIDED, False)
    acts = f.heartbeat(2.0, STABILIZE, False)        # the autopilot reset the mode while booting
    assert [int(m.param2) for m in commands(acts, SET_MODE)] == [GUIDED]   # at once, not at the retry
    assert f.core.stats["mode_resets"] == 1
    assert any("during boot" in s for s in logs(acts, "warn"))
    assert not f.core.override and f.core.phase == "arming"


def test_pilot_override_stops_commanding_and_says_so():
    f = FakeAutopilot()
    t = flying(f)
    acts = f.core.setpoint(t, (10.0, 20.0, 15.0))
    sp = sent(acts, "SET_POSITION_TARGET_GLOBAL_INT")
    assert len(sp) == 1 and sp[0].type_mask == 3576 and sp[0].coordinate_frame == 6
    acts = f.heartbeat(t + 1, LOITER, True)           # the pilot flips the mode switch
    st = statuses(f.tick(t + 1.1))[-1]
    assert st["override"] is True and st["commanding"] is False and st["mode"] == "LOITER"
    assert any("pilot changed mode to LOITER" in s for s in logs(acts, "warn"))
    acts = f.core.setpoint(t + 2, (11.0, 20.0, 15.0)) + f.core.takeoff(t + 2, 20.0) + f.core.land(t + 2)
    acts += f.core.set_mode(t + 2, "GUIDED") + f.tick(t + 3) + f.heartbeat(t + 4, LOITER, True) + f.tick(t + 5)
    assert sent(acts, "SET_POSITION_TARGET_GLOBAL_INT") == []
    assert [m for m in commands(acts) if m.command != mav2.MAV_CMD_SET_MESSAGE_INTERVAL] == []
    assert f.core.stats["refused_override"] == 3
    assert f.core.stats["setpoints_dropped"] == 1
    f.heartbeat(t + 6, GUIDED, True)                  # the pilot hands back
    assert f.core.commanding
    assert len(sent(f.core.setpoint(t + 7, (12.0, 20.0, 15.0)), "SET_POSITION_TARGET_GLOBAL_INT")) == 1


def test_mode_change_the_bridge_asked_for_is_not_an_override():
    f = FakeAutopilot()
    t = flying(f)
    acts = f.core.set_mode(t, "BRAKE")
    assert [int(m.param2) for m in commands(acts, SET_MODE)] == [17]
    f.heartbeat(t + 0.5, 17, True)
    assert not f.core.override


def test_setpoint_masks_frame_and_units():
    f = FakeAutopilot()
    t = flying(f)
    frame = MissionFrame(*ORIGIN)
    m = sent(f.core.setpoint(t, (100.0, -50.0, 12.0), (1.0, 2.0, -0.5), math.pi / 2),
             "SET_POSITION_TARGET_GLOBAL_INT")[0]
    assert m.type_mask == 3520 & ~1024 == type_mask(True, True)
    assert (m.vx, m.vy, m.vz) == pytest.approx((2.0, 1.0, 0.5))           # NED
    assert m.yaw == pytest.approx(0.0, abs=1e-9)                          # ENU pi/2 = north = compass 0
    assert m.alt == pytest.approx(12.0)
    e = frame.wgs84_to_enu(m.lat_int * 1e-7, m.lon_int * 1e-7, frame.alt_m + 12.0)
    assert e[:2] == pytest.approx([100.0, -50.0], abs=0.02)
    m = sent(f.core.setpoint(t, (0.0, 0.0, 5.0), (1.0, 0.0, 0.0)), "SET_POSITION_TARGET_GLOBAL_INT")[0]
    assert m.type_mask == 3520
    m = sent(f.core.setpoint(t, (0.0, 0.0, 5.0), None, 0.0), "SET_POSITION_TARGET_GLOBAL_INT")[0]
    assert m.type_mask == 3576 & ~1024 and m.yaw == pytest.approx(math.pi / 2)


def test_heartbeat_loss_is_published_and_recovery_rerequests_streams():
    f = FakeAutopilot(heartbeat_timeout_s=3.0)
    t = flying(f)
    assert f.core.link_ok
    assert all(st["link_ok"] for st in statuses(f.tick(t + 2.5)))
    acts = f.tick(t + 3.5)
    st = statuses(acts)[-1]
    assert st["link_ok"] is False and "heartbeat lost" in st["fault"] and st["commanding"] is False
    assert any("heartbeat lost" in s for s in logs(acts, "error"))
    assert sent(f.core.setpoint(t + 4, (1.0, 1.0, 10.0)), "SET_POSITION_TARGET_GLOBAL_INT") == []
    acts = f.heartbeat(t + 5, GUIDED, True)
    assert f.core.link_ok and len(commands(acts, mav2.MAV_CMD_SET_MESSAGE_INTERVAL)) >= 5
    assert statuses(f.tick(t + 5.1))[-1]["link_ok"] is True


def test_malformed_and_unexpected_messages_are_ignored_and_counted():
    f = FakeAutopilot()
    f.heartbeat(0.0, STABILIZE, False)
    stats = f.core.stats
    f.bytes_in(b"\x00\x01garbage-not-mavlink\xff" * 3, 0.1)
    assert stats["bad_data"] >= 1
    corrupt = bytearray(mav2.MAVLink_attitude_message(1, 0, 0, 0, 0, 0, 0).pack(f.enc))
    corrupt[-3] ^= 0xFF                               # CRC broken
    f.bytes_in(bytes(corrupt), 0.2)
    f.feed(mav2.MAVLink_sys_status_message(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0), 0.3)    # unexpected type
    assert f.core.ignored_types["SYS_STATUS"] == 1
    f.feed(mav2.MAVLink_heartbeat_message(2, 3, ARMED_FLAG, LOITER, 4, 3), 0.4, enc=f.other)   # other system
    assert stats["other_system"] == 1 and f.core.mode == STABILIZE
    acts = f.feed(mav2.MAVLink_global_position_int_message(1, 950000000, 0, 0, 0, 0, 0, 0, 0), 0.5)
    acts += f.feed(mav2.MAVLink_attitude_message(1, float("nan"), 0, 0, 0, 0, 0), 0.6)
    acts += f.feed(mav2.MAVLink_rc_channels_message(1, 40, *([1500] * 18), 0), 0.7)
    assert stats["malformed"] == 3 and not [a for a in acts if isinstance(a, (Fix, Odom, Rc))]
    assert statuses(f.tick(1.0))[-1]["ignored"] >= 6
    # and the bridge still works
    acts = f.feed(mav2.MAVLink_global_position_int_message(2, int(ORIGIN[0] * 1e7), int(ORIGIN[1] * 1e7),
                                                           int(ORIGIN[2] * 1000), 0, 0, 0, 0, 0), 1.1)
    od = [a for a in acts if isinstance(a, Odom)]
    assert od and od[0].pos_enu == pytest.approx((0.0, 0.0, 0.0), abs=0.02)


ARMED_FLAG = mav2.MAV_MODE_FLAG_SAFETY_ARMED | mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def test_telemetry_to_interface():
    f = FakeAutopilot()
    f.heartbeat(0.0, GUIDED, True)
    f.feed(mav2.MAVLink_attitude_message(1, 0.0, 0.0, math.pi / 2, 0.1, 0.2, 0.3), 0.1)       # facing east
    f.feed(mav2.MAVLink_local_position_ned_message(1, 0, 0, 0, 1.0, 2.0, -0.5), 0.1)
    frame = MissionFrame(*ORIGIN)
    lat, lon, _ = frame.enu_to_wgs84([30.0, 40.0, 7.0])
    lat_e7, lon_e7 = int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7))
    acts = f.feed(mav2.MAVLink_global_position_int_message(2, lat_e7, lon_e7, 400000, 7000, 100, 200, -50, 9000),
                  0.15)
    od = [a for a in acts if isinstance(a, Odom)][0]
    assert od.pos_enu == pytest.approx((30.0, 40.0, 7.0), abs=0.02)
    assert od.vel_enu == pytest.approx((2.0, 1.0, 0.5))
    x, y, z, w = od.quat_xyzw
    assert math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)) == pytest.approx(0.0, abs=1e-6)  # ENU yaw 0
    assert od.ang_vel_flu == pytest.approx((0.1, -0.2, -0.3))
    acts = f.feed(mav2.MAVLink_rc_channels_message(1, 4, 1000, 2000, 1500, 1750, *([0] * 14), 255), 0.2)
    rc = [a for a in acts if isinstance(a, Rc)][0]
    assert rc.axes == pytest.approx((-1.0, 1.0, 0.0, 0.5)) and rc.buttons == (1000, 2000, 1500, 1750)


def test_land_falls_back_to_land_mode_then_watches_the_disarm():
    f = FakeAutopilot()
    t = flying(f)
    acts = f.core.land(t)
    assert len(commands(acts, mav2.MAV_CMD_NAV_LAND)) == 1
    acts = f.ack(t + 0.1, mav2.MAV_CMD_NAV_LAND, mav2.MAV_RESULT_DENIED)
    assert [int(m.param2) for m in commands(acts, SET_MODE)] == [LAND]
    f.heartbeat(t + 1, LAND, True)
    assert not f.core.override and f.core.phase == "landing"
    acts = f.heartbeat(t + 20, LAND, False)
    assert f.core.phase == "landed" and any("landed and disarmed" in s for s in logs(acts))
    assert statuses(f.tick(t + 20.1))[-1]["armed"] is False


def test_px4_offboard_stream_modes_and_local_ned():
    off = px4_custom_mode(6)
    assert off == 6 << 16 and px4_custom_mode(4, 6) == (4 << 16) | (6 << 24)
    f = FakeAutopilot("px4", setpoint_rate_hz=10.0, offboard_warmup_s=1.0)
    f.heartbeat(0.0, px4_custom_mode(3), False)
    assert f.core.interface_mode() == "POSCTL"
    frame = MissionFrame(*ORIGIN)
    # the vehicle sits at ENU (10, 20, 0); PX4's local origin is there too
    lat, lon, _ = frame.enu_to_wgs84([10.0, 20.0, 0.0])
    f.feed(mav2.MAVLink_global_position_int_message(100, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                                                    393620, 0, 0, 0, 0, 0), 0.05)
    f.feed(mav2.MAVLink_local_position_ned_message(100, 0.0, 0.0, 0.0, 0, 0, 0), 0.05)
    assert f.core.local_origin_enu == pytest.approx((10.0, 20.0, 0.0), abs=0.02)
    f.ready(0.06, float(lat), float(lon))
    acts = f.core.takeoff(0.1, 10.0)
    for k in range(1, 12):
        acts += f.tick(0.1 + 0.1 * k)
    first_mode = next(i for i, a in enumerate(sent(acts)) if a.get_type() == "COMMAND_LONG" and a.command == SET_MODE)
    streamed_before = [m for m in sent(acts)[:first_mode] if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert len(streamed_before) >= 10                  # >= 1 s at 10 Hz before asking for OFFBOARD
    mode_cmd = commands(acts, SET_MODE)[0]
    assert (mode_cmd.param1, mode_cmd.param2, mode_cmd.param3) == (1, 6, 0)
    f.ack(1.3, ARM, OK)
    acts = f.heartbeat(1.4, off, True)
    sp = sent(acts, "SET_POSITION_TARGET_LOCAL_NED")
    assert sp and sp[-1].z == pytest.approx(-10.0, abs=0.05) and sp[-1].coordinate_frame == mav2.MAV_FRAME_LOCAL_NED
    assert f.core.status()["mode"] == "GUIDED" and f.core.commanding
    m = sent(f.core.setpoint(1.5, (15.0, 22.0, 12.0), (1.0, 0.0, 0.0)), "SET_POSITION_TARGET_LOCAL_NED")[-1]
    assert (m.x, m.y, m.z) == pytest.approx((2.0, 5.0, -12.0), abs=0.05) and m.type_mask == 3520
    assert (m.vx, m.vy, m.vz) == pytest.approx((0.0, 1.0, 0.0))
    later = sent(f.tick(2.5), "SET_POSITION_TARGET_LOCAL_NED")[-1]       # extrapolated along the velocity
    assert later.y == pytest.approx(6.0, abs=0.05)
    # the pilot takes over: the stream only holds where it is, ROS setpoints are dropped
    f.heartbeat(3.0, px4_custom_mode(3), True)
    assert f.core.override and not f.core.commanding
    assert sent(f.core.setpoint(3.1, (0.0, 0.0, 10.0)), "SET_POSITION_TARGET_LOCAL_NED") == []


BRAKE = 17


def test_setpoint_after_the_protocols_hold_returns_to_guided_and_is_sent_there():
    """A follower that held (link lost: cmd/mode BRAKE) and hears its master again sends a
    setpoint: the bridge switches back to GUIDED and sends the newest setpoint once GUIDED shows."""
    f = FakeAutopilot()
    t = flying(f)
    f.core.set_mode(t, "BRAKE")
    f.heartbeat(t + 0.2, BRAKE, True)
    acts = f.core.setpoint(t + 1.0, (10.0, 0.0, 12.0))
    assert [int(m.param2) for m in commands(acts, SET_MODE)] == [GUIDED]
    assert sent(acts, "SET_POSITION_TARGET_GLOBAL_INT") == []
    assert sent(f.core.setpoint(t + 1.1, (20.0, 0.0, 12.0)), "SET_POSITION_TARGET_GLOBAL_INT") == []
    acts = f.heartbeat(t + 1.3, GUIDED, True)
    [m] = sent(acts, "SET_POSITION_TARGET_GLOBAL_INT")
    e = MissionFrame(*ORIGIN).wgs84_to_enu(m.lat_int * 1e-7, m.lon_int * 1e-7, ORIGIN[2])
    assert e[0] == pytest.approx(20.0, abs=0.05)      # the newest one
    assert not f.core.override
    assert sent(f.core.setpoint(t + 1.5, (21.0, 0.0, 12.0)), "SET_POSITION_TARGET_GLOBAL_INT")


def test_a_hold_the_pilot_chose_or_a_landing_is_never_undone_by_a_setpoint():
    f = FakeAutopilot()
    t = flying(f)
    f.heartbeat(t + 0.2, LOITER, True)                 # the pilot took over
    acts = f.core.setpoint(t + 1.0, (10.0, 0.0, 12.0))
    assert commands(acts, SET_MODE) == [] and sent(acts, "SET_POSITION_TARGET_GLOBAL_INT") == []
    g = FakeAutopilot()
    t = flying(g)
    g.core.set_mode(t, "BRAKE")
    g.heartbeat(t + 0.2, BRAKE, True)
    g.core.land(t + 0.5)
    acts = g.core.setpoint(t + 1.0, (10.0, 0.0, 12.0))
    assert commands(acts, SET_MODE) == [] and sent(acts, "SET_POSITION_TARGET_GLOBAL_INT") == []
