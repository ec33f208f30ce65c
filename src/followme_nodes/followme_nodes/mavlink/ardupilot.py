"""ArduPilot Copter as a companion computer drives it.

Sequence (each step an event/action pair of :class:`ArduPilotBridge`):

1. wait for the autopilot's HEARTBEAT; then ask for telemetry with MAV_CMD_SET_MESSAGE_INTERVAL
   (GLOBAL_POSITION_INT, ATTITUDE, LOCAL_POSITION_NED, RC_CHANNELS, HEARTBEAT, EXTENDED_SYS_STATE),
   re-asking for any stream that does not arrive;
2. arm (``cmd/arm`` or ``cmd/takeoff``): every ``arm_retry_s`` send GUIDED (MAV_CMD_DO_SET_MODE)
   *and* MAV_CMD_COMPONENT_ARM_DISARM until the heartbeat shows it armed: pre-arm checks fail
   for a while after boot, and the mode can reset during boot, so GUIDED is re-sent each time
   (and at once when a heartbeat shows the mode was reset);
3. take off straight after arming (MAV_CMD_NAV_TAKEOFF, altitude above home), before the
   autopilot's auto-disarm;
4. setpoints: SET_POSITION_TARGET_GLOBAL_INT in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, type_mask
   3576 (position) or 3520 (position + velocity feed-forward), yaw-ignore bit cleared when a
   yaw is given;
5. land: MAV_CMD_NAV_LAND (LAND mode if it is refused), then watch for the disarm.

If the pilot changes mode away from GUIDED (RC mode switch, GCS) while the bridge is in command,
it stops commanding (setpoints and commands from ROS are dropped), says so in vehicle_status
(``override: true``, ``commanding: false``) and in the log; when the pilot selects GUIDED again
it resumes.
"""
from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav2

from followme_core.headings import enu_to_ned

from .common import BridgeCore, command_name, compass_of_enu_yaw, type_mask

# ArduCopter flight modes (HEARTBEAT custom_mode).
COPTER_MODES: dict[str, int] = {
    "STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "CIRCLE": 7,
    "LAND": 9, "DRIFT": 11, "SPORT": 13, "FLIP": 14, "AUTOTUNE": 15, "POSHOLD": 16, "BRAKE": 17, "THROW": 18,
    "AVOID_ADSB": 19, "GUIDED_NOGPS": 20, "SMART_RTL": 21, "FLOWHOLD": 22, "FOLLOW": 23, "ZIGZAG": 24,
    "SYSTEMID": 25, "AUTOROTATE": 26, "AUTO_RTL": 27, "TURTLE": 28,
}
COPTER_MODE_NAMES = {v: k for k, v in COPTER_MODES.items()}


class ArduPilotBridge(BridgeCore):
    """Bridge state machine for ArduPilot Copter (see the module doc)."""

    AUTOPILOT = "ardupilot"
    CONTROL_MODE_NAME = "GUIDED"

    def __init__(self, cfg) -> None:
        super().__init__(cfg)
        self._guided_sent_t = -math.inf

    def mode_name(self, custom_mode: int | None) -> str:
        if custom_mode is None:
            return "UNKNOWN"
        return COPTER_MODE_NAMES.get(int(custom_mode), f"MODE_{int(custom_mode)}")

    def mode_number(self, name: str) -> int | None:
        return COPTER_MODES.get(str(name).strip().upper())

    def set_mode_msg(self, custom_mode: int) -> Any:
        if self.mode_by_message:   # ArduCopter 3.5 knows no MAV_CMD_DO_SET_MODE
            return mav2.MAVLink_set_mode_message(self.cfg.target_system, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                 custom_mode)
        return self.command_long(mav2.MAV_CMD_DO_SET_MODE, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode)

    def _send_mode(self, now: float, mode: int) -> None:
        self._guided_sent_t = now
        self.send(self.set_mode_msg(mode))
        self._expect_mode(mode, now)

    def _send_arm_attempt(self, now: float) -> None:
        self._guided_sent_t = now
        super()._send_arm_attempt(now)

    # ------------------------------------------------------------------ reactions
    def _after_state(self, old_mode: int | None, was_armed: bool, now: float) -> None:
        guided = self.control_mode
        arming = self.want_armed and not self.armed
        taking_off_soon = self.armed and self.pending_takeoff is not None
        wanted = self.arming_mode if arming else guided
        if (arming or taking_off_soon) and self.mode != wanted and not self.override:
            if old_mode is not None and old_mode != self.mode:
                self.stats["mode_resets"] += 1
                self.log("warn", f"mode reset to {self.mode_name(self.mode)} during boot: re-sending "
                                 f"{self.mode_name(wanted)}")
            if now - self._guided_sent_t >= 0.5:
                self._send_mode(now, wanted)
        if self.armed and self.mode == guided and self.pending_takeoff is not None:
            self._do_takeoff(now)

    def _on_arm_ack(self, res: int, now: float) -> None:
        super()._on_arm_ack(res, now)
        if res == mav2.MAV_RESULT_ACCEPTED and self.pending_takeoff is not None and self.mode == self.control_mode:
            self._do_takeoff(now)

    def _do_takeoff(self, now: float) -> None:
        alt = self.pending_takeoff
        if alt is None:
            return
        self.pending_takeoff = None
        self.takeoff_alt = alt
        self.phase = "taking_off"
        rel = alt - self.cfg.home_alt_m
        self.log("info", f"take-off to {alt:g} m ({rel:g} m above home)")
        self._send_pending(now, mav2.MAV_CMD_NAV_TAKEOFF,
                           self.command_long(mav2.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, rel), "take-off")

    def _command_accepted(self, cmd: int, now: float) -> None:
        self.log("info", f"{command_name(cmd)} accepted")

    def _do_land(self, now: float) -> None:
        land = self.mode_number("LAND")
        assert land is not None
        self._expect_mode(land, now)

        def fallback(t: float) -> None:
            self.log("warn", "NAV_LAND refused: switching to LAND mode")
            self._expect_mode(land, t)
            self._send_pending(t, mav2.MAV_CMD_DO_SET_MODE, self.set_mode_msg(land), "mode LAND")

        self._send_pending(now, mav2.MAV_CMD_NAV_LAND, self.command_long(mav2.MAV_CMD_NAV_LAND), "land",
                           on_fail=fallback)

    def _on_command_ack(self, m: Any, now: float) -> None:
        if int(m.command) == mav2.MAV_CMD_NAV_LAND and int(m.result) not in (
                mav2.MAV_RESULT_ACCEPTED, mav2.MAV_RESULT_IN_PROGRESS):
            p = self._pending.pop(mav2.MAV_CMD_NAV_LAND, None)
            if p is not None and p.on_fail is not None:
                p.on_fail(now)
            return
        super()._on_command_ack(m, now)

    def _send_setpoint(self, now: float, pos: tuple, vel: tuple | None, yaw: float | None) -> str | None:
        assert self.frame is not None
        lat, lon, _ = self.frame.enu_to_wgs84([pos[0], pos[1], pos[2]])
        vn, ve, vd = enu_to_ned(vel).tolist() if vel is not None else (0.0, 0.0, 0.0)
        self.send(mav2.MAVLink_set_position_target_global_int_message(
            self.boot_ms(now), self.cfg.target_system, self.target_component,
            mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, type_mask(vel is not None, yaw is not None),
            int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), pos[2] - self.cfg.home_alt_m,
            vn, ve, vd, 0.0, 0.0, 0.0, compass_of_enu_yaw(yaw) if yaw is not None else 0.0, 0.0))
        return None
