"""PX4 multicopter through OFFBOARD mode.

Differences from ArduPilot (:mod:`.ardupilot`):

* modes are PX4 custom modes: ``custom_mode = main_mode << 16 | sub_mode << 24`` (OFFBOARD = main
  6; AUTO = main 4 with sub LOITER 3, RTL 5, LAND 6 …), set with MAV_CMD_DO_SET_MODE
  (param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = main, param3 = sub).  The interface
  names map as GUIDED → OFFBOARD, LOITER/BRAKE → AUTO.LOITER, RTL → AUTO.RTL, LAND → AUTO.LAND;
* setpoints are SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED (north, east, down about
  PX4's local origin), converted from the mission ENU frame.  The local origin's place in the
  mission frame is measured from simultaneous GLOBAL_POSITION_INT and LOCAL_POSITION_NED;
* PX4 leaves (and refuses) OFFBOARD unless setpoints arrive faster than 2 Hz, so the bridge
  streams the current target at ``setpoint_rate_hz`` from before the switch (``offboard_warmup_s``)
  and for as long as it is in command; a position + velocity target is extrapolated along its
  velocity for at most ``velocity_timeout_s`` between updates;
* take-off is an OFFBOARD position target above the arming point.

A pilot switching out of OFFBOARD is a pilot override, as with ArduPilot; the stream then holds
the vehicle's current position (a "proof of life" only: PX4 ignores it outside OFFBOARD), so
selecting OFFBOARD again is accepted and holds in place until the next setpoint.
"""
from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav2

from followme_core.headings import enu_to_ned, ned_to_enu

from .common import BridgeCore, command_name, compass_of_enu_yaw, type_mask

PX4_MAIN_MODES = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6, "STABILIZED": 7,
                  "RATTITUDE": 8}
PX4_AUTO_SUB_MODES = {"READY": 1, "TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6,
                      "FOLLOW_TARGET": 8, "PRECLAND": 9}
INTERFACE_TO_PX4 = {"GUIDED": "OFFBOARD", "LOITER": "AUTO.LOITER", "BRAKE": "AUTO.LOITER", "RTL": "AUTO.RTL",
                    "LAND": "AUTO.LAND"}
PX4_TO_INTERFACE = {"OFFBOARD": "GUIDED", "AUTO.LOITER": "LOITER", "AUTO.RTL": "RTL", "AUTO.LAND": "LAND"}
_MAIN_NAMES = {v: k for k, v in PX4_MAIN_MODES.items()}
_SUB_NAMES = {v: k for k, v in PX4_AUTO_SUB_MODES.items()}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT/SET_MODE custom_mode of a PX4 main/sub mode."""
    return ((int(sub) & 0xFF) << 24) | ((int(main) & 0xFF) << 16)


def px4_split(custom_mode: int) -> tuple[int, int]:
    """(main, sub) of a PX4 custom_mode."""
    return (int(custom_mode) >> 16) & 0xFF, (int(custom_mode) >> 24) & 0xFF


class Px4Bridge(BridgeCore):
    """Bridge state machine for PX4 (see the module doc)."""

    AUTOPILOT = "px4"
    CONTROL_MODE_NAME = "OFFBOARD"

    def __init__(self, cfg) -> None:
        super().__init__(cfg)
        self.local_origin_enu: tuple[float, float, float] | None = None
        self._sp: tuple | None = None   # (t, pos_ned, vel_ned | None, yaw | None)
        self._stream_since: float | None = None
        self._stream_next = 0.0

    # ------------------------------------------------------------------ modes
    def mode_name(self, custom_mode: int | None) -> str:
        if custom_mode is None:
            return "UNKNOWN"
        main, sub = px4_split(custom_mode)
        name = _MAIN_NAMES.get(main, f"MAIN_{main}")
        if main == PX4_MAIN_MODES["AUTO"]:
            name += "." + _SUB_NAMES.get(sub, f"SUB_{sub}")
        return name

    def mode_number(self, name: str) -> int | None:
        n = str(name).strip().upper()
        n = INTERFACE_TO_PX4.get(n, n)
        main, _, sub = n.partition(".")
        if main not in PX4_MAIN_MODES:
            return None
        if main == "AUTO":
            if sub not in PX4_AUTO_SUB_MODES:
                return None
            return px4_custom_mode(PX4_MAIN_MODES["AUTO"], PX4_AUTO_SUB_MODES[sub])
        return px4_custom_mode(PX4_MAIN_MODES[main])

    def interface_mode(self) -> str:
        name = self.mode_name(self.mode)
        return PX4_TO_INTERFACE.get(name, name)

    def set_mode_msg(self, custom_mode: int) -> Any:
        main, sub = px4_split(custom_mode)
        return self.command_long(mav2.MAV_CMD_DO_SET_MODE, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    # ------------------------------------------------------------------ frames
    def _on_local_position(self, now: float) -> None:
        if self.pos_enu is None or self.lpn is None or self.gpi_boot_ms is None or self.lpn_boot_ms is None:
            return
        if abs(self.lpn_boot_ms - self.gpi_boot_ms) > 60:
            return
        local = tuple(ned_to_enu(self.lpn).tolist())
        off = tuple(p - q for p, q in zip(self.pos_enu, local))
        if self.local_origin_enu is None:
            self.local_origin_enu = off
        else:
            self.local_origin_enu = tuple(a + 0.05 * (b - a) for a, b in zip(self.local_origin_enu, off))

    def _to_local_ned(self, pos_enu: tuple) -> tuple | None:
        if self.local_origin_enu is None:
            return None
        return tuple(enu_to_ned(tuple(p - o for p, o in zip(pos_enu, self.local_origin_enu))).tolist())

    def _hold_here(self, now: float, z_ned: float | None = None) -> bool:
        if self.lpn is None:
            return False
        x, y, z = self.lpn
        self._sp = (now, (x, y, z if z_ned is None else z_ned), None, None)
        return True

    # ------------------------------------------------------------------ stream
    def _streaming(self) -> bool:
        if not self.link_ok or self.phase in ("landing", "landed"):
            return False
        return self.want_armed or (self.armed and (self.mode == self.control_mode or self.override))

    def _tick_autopilot(self, now: float) -> None:
        if not self._streaming():
            self._stream_since = None
        else:
            if self._stream_since is None:
                self._stream_since = now
                self._stream_next = now
                if self._sp is None:
                    self._hold_here(now)
            if now >= self._stream_next:
                self._stream_next = now + 1.0 / self.cfg.setpoint_rate_hz
                if self.override:
                    self._hold_here(now)
                self._emit_stream(now)
        super()._tick_autopilot(now)

    def _ready_to_arm(self, now: float) -> bool:
        return self._stream_since is not None and now - self._stream_since >= self.cfg.offboard_warmup_s

    def _emit_stream(self, now: float) -> None:
        if self._sp is None:
            return
        t, pos, vel, yaw = self._sp
        if vel is not None:
            dt = min(now - t, self.cfg.velocity_timeout_s)
            pos = tuple(p + v * dt for p, v in zip(pos, vel))
            if now - t > self.cfg.velocity_timeout_s:
                self._sp = (now, pos, None, yaw)
                vel = None
        vx, vy, vz = vel if vel is not None else (0.0, 0.0, 0.0)
        self.send(mav2.MAVLink_set_position_target_local_ned_message(
            self.boot_ms(now), self.cfg.target_system, self.target_component, mav2.MAV_FRAME_LOCAL_NED,
            type_mask(vel is not None, yaw is not None), pos[0], pos[1], pos[2], vx, vy, vz, 0.0, 0.0, 0.0,
            compass_of_enu_yaw(yaw) if yaw is not None else 0.0, 0.0))

    # ------------------------------------------------------------------ reactions
    def _after_state(self, old_mode: int | None, was_armed: bool, now: float) -> None:
        if self.armed and self.mode == self.control_mode and self.pending_takeoff is not None:
            self._do_takeoff(now)

    def _do_takeoff(self, now: float) -> None:
        alt = self.pending_takeoff
        if alt is None or self.lpn is None:
            return
        self.pending_takeoff = None
        self.takeoff_alt = alt
        self.phase = "taking_off"
        if self.local_origin_enu is not None:
            z_ned = -(alt - self.local_origin_enu[2])
        else:
            z_ned = -(alt - self.cfg.home_alt_m)
        self._hold_here(now, z_ned)
        self.log("info", f"take-off to {alt:g} m (OFFBOARD target z {z_ned:.1f} m NED)")
        self._emit_stream(now)

    def _command_accepted(self, cmd: int, now: float) -> None:
        self.log("info", f"{command_name(cmd)} accepted")

    def _do_land(self, now: float) -> None:
        land = self.mode_number("AUTO.LAND")
        assert land is not None
        self._expect_mode(land, now)
        self._sp = None
        self._send_pending(now, mav2.MAV_CMD_NAV_LAND, self.command_long(mav2.MAV_CMD_NAV_LAND), "land",
                           on_fail=lambda t: self._send_pending(t, mav2.MAV_CMD_DO_SET_MODE,
                                                                self.set_mode_msg(land), "mode AUTO.LAND"))

    def _send_setpoint(self, now: float, pos: tuple, vel: tuple | None, yaw: float | None) -> str | None:
        ned = self._to_local_ned(pos)
        if ned is None:
            return "PX4 local origin not known yet (needs GLOBAL_POSITION_INT and LOCAL_POSITION_NED)"
        self._sp = (now, ned, tuple(enu_to_ned(vel).tolist()) if vel is not None else None, yaw)
        if self.phase == "taking_off":
            self.phase = "flying"
        self._emit_stream(now)
        self._stream_next = now + 1.0 / self.cfg.setpoint_rate_hz
        return None
