"""What every autopilot bridge shares: configuration, actions, frame conversions and the core
state machine (link supervision, telemetry, command retries, parameter set-and-read-back,
readiness and pre-arm reporting, pilot-override detection).  The autopilot itself is chosen
outside this module (:mod:`.autopilots`).

The core is pure: :meth:`BridgeCore.handle` (a decoded MAVLink message), :meth:`BridgeCore.tick`
(the clock) and the command methods (from ROS) each return the list of actions to carry out.
Times are seconds on any monotonic clock the caller chooses (wall or simulated).

Frames: the mission frame ``map`` is ENU metres about the mission origin; ``z`` is height above
the origin, taken as ``relative_alt + home_alt_m`` (the vehicle's home is ``home_alt_m`` above
the origin, 0 when the swarm takes off from the origin's level), so geoid/ellipsoid differences
between the autopilot's AMSL and the origin's altitude never enter.  MAVLink is NED with compass
yaw; ROS quaternions are ENU yaw (``enu = pi/2 - compass``).
"""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav2

from followme_core.firmware_params import firmware_params
from followme_core.geodesy import MissionFrame
from followme_core.headings import enu_yaw_to_compass, ned_euler_to_enu_quaternion, ned_to_enu, wrap_pi

from .params import ParamSync

# --------------------------------------------------------------------------------------- actions


@dataclass(frozen=True)
class Send:
    """Send this pymavlink message to the autopilot."""

    msg: Any


@dataclass(frozen=True)
class Odom:
    """Publish odometry: ENU position (m) and velocity (m/s), ENU/FLU orientation quaternion
    (x, y, z, w) and body FLU angular rates (rad/s)."""

    pos_enu: tuple[float, float, float]
    vel_enu: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]
    ang_vel_flu: tuple[float, float, float]
    boot_s: float = 0.0   # the sample's own time: the autopilot's time since boot, s


@dataclass(frozen=True)
class Fix:
    """Publish a WGS84 fix (deg, deg, m as the autopilot reports it)."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    ok: bool


@dataclass(frozen=True)
class Rc:
    """Publish the pilot's sticks: axes ``(pwm - 1500) / 500`` in [-1, 1], buttons raw PWM µs."""

    axes: tuple[float, ...]
    buttons: tuple[int, ...]


@dataclass(frozen=True)
class Status:
    """Publish vehicle_status (JSON object)."""

    fields: dict


@dataclass(frozen=True)
class Log:
    """Write a log line; level is debug, info, warn or error."""

    level: str
    text: str


Action = Any

# ------------------------------------------------------------------------------- configuration

# Telemetry the bridge asks for, Hz (MAV_CMD_SET_MESSAGE_INTERVAL).
DEFAULT_STREAMS: dict[str, float] = {
    "GLOBAL_POSITION_INT": 10.0,
    "ATTITUDE": 10.0,
    "LOCAL_POSITION_NED": 10.0,
    "RC_CHANNELS": 5.0,
    "HEARTBEAT": 1.0,
    "EXTENDED_SYS_STATE": 1.0,
    "GPS_RAW_INT": 2.0,
    "EKF_STATUS_REPORT": 1.0,
}
# The master's state, faster: it leaves in every Coordinates, and a slave acts on news as old as
# the newest sample its master's bridge had (up to 0.1 s at 10 Hz, 0.04 s at 25 Hz).  A bridge on
# the vehicle's own companion computer reads its autopilot over a wire, not the radio.
LEADER_STREAMS: dict[str, float] = {"GLOBAL_POSITION_INT": 25.0, "ATTITUDE": 25.0, "LOCAL_POSITION_NED": 25.0}
# Streams some firmware does not have (ArduCopter 3.5 sends no EXTENDED_SYS_STATE, PX4 no
# EKF_STATUS_REPORT): never re-requested, a refusal is no warning.
OPTIONAL_STREAMS = frozenset({"EXTENDED_SYS_STATE", "EKF_STATUS_REPORT"})
# Firmware without MAV_CMD_SET_MESSAGE_INTERVAL (ArduCopter 3.5) gets REQUEST_DATA_STREAM: the
# group that carries each stream (ArduPilot's grouping).
LEGACY_STREAM_GROUPS = {
    "GLOBAL_POSITION_INT": mav2.MAV_DATA_STREAM_POSITION, "LOCAL_POSITION_NED": mav2.MAV_DATA_STREAM_POSITION,
    "ATTITUDE": mav2.MAV_DATA_STREAM_EXTRA1, "RC_CHANNELS": mav2.MAV_DATA_STREAM_RC_CHANNELS,
    "GPS_RAW_INT": mav2.MAV_DATA_STREAM_EXTENDED_STATUS, "EKF_STATUS_REPORT": mav2.MAV_DATA_STREAM_EXTRA3,
}
EKF_POS_HORIZ_ABS = 16   # EKF_STATUS_REPORT flag: absolute horizontal position (GPS) in use
GPS_FIX_3D = 3

AUTOPILOTS = ("ardupilot", "px4")


@dataclass
class BridgeConfig:
    """Everything one bridge needs; the ROS parameters of the bridge node map onto these fields."""

    uav_id: int = 1
    target_system: int = 1
    target_component: int = 1          # 0: take it from the autopilot's heartbeat
    autopilot: str = "ardupilot"
    stream_rates_hz: dict = field(default_factory=lambda: dict(DEFAULT_STREAMS))
    heartbeat_timeout_s: float = 3.0   # no autopilot HEARTBEAT for this long: link lost
    heartbeat_period_s: float = 1.0    # our own (companion computer) HEARTBEAT
    status_period_s: float = 1.0
    command_retry_s: float = 1.0       # un-acknowledged command (mode, takeoff, land, parameter) resent after
    command_attempts: int = 5
    arm_retry_s: float = 2.0           # arming retried this often while pre-arm checks fail
    arm_timeout_s: float = 60.0
    stream_check_s: float = 3.0        # a requested stream not seen for this long is re-requested
    origin: tuple[float, float, float] | None = None   # WGS84 deg, deg, m; None: wait for it
    home_alt_m: float = 0.0            # the vehicle's home height above the mission origin, m
    takeoff_reached_frac: float = 0.95
    setpoint_rate_hz: float = 10.0     # PX4 OFFBOARD stream (must stay above 2 Hz)
    offboard_warmup_s: float = 1.0     # PX4: stream this long before asking for OFFBOARD
    velocity_timeout_s: float = 3.0    # PX4: velocity feed-forward extrapolated at most this long
    firmware_profile: str = ""         # the autopilot's parameter names (firmware_params); "": 4.x

    def __post_init__(self) -> None:
        if self.autopilot not in AUTOPILOTS:
            raise ValueError(f"autopilot must be one of {AUTOPILOTS}, got {self.autopilot!r}")
        if not 1 <= int(self.target_system) <= 255:
            raise ValueError(f"target_system must be 1..255, got {self.target_system}")
        if self.heartbeat_timeout_s <= 0:
            raise ValueError("heartbeat_timeout_s must be positive")
        if self.autopilot == "px4" and self.setpoint_rate_hz <= 2.0:
            raise ValueError("PX4 OFFBOARD needs setpoints streamed faster than 2 Hz")
        for name, hz in self.stream_rates_hz.items():
            if not hasattr(mav2, f"MAVLINK_MSG_ID_{name}"):
                raise ValueError(f"unknown MAVLink message in stream rates: {name}")
            if not (math.isfinite(hz) and hz >= 0):
                raise ValueError(f"stream rate of {name} must be >= 0 Hz")


class Malformed(ValueError):
    """A message whose fields make no sense (counted and ignored)."""


# ----------------------------------------------------------------------------------- helpers

TYPEMASK_POSITION = 3576           # x, y, z only (velocity, acceleration, yaw, yaw rate ignored)
TYPEMASK_POSITION_VELOCITY = 3520  # x, y, z + velocity feed-forward
TYPEMASK_IGNORE_YAW = 1024
TYPEMASK_IGNORE_YAW_RATE = 2048

RESULT_NAMES = {v.name.replace("MAV_RESULT_", ""): k for k, v in mav2.enums["MAV_RESULT"].items()}
_RESULT_BY_VALUE = {k: v.name.replace("MAV_RESULT_", "") for k, v in mav2.enums["MAV_RESULT"].items()}


def result_name(result: int) -> str:
    return _RESULT_BY_VALUE.get(int(result), str(result))


def command_name(cmd: int) -> str:
    e = mav2.enums["MAV_CMD"].get(int(cmd))
    return e.name.replace("MAV_CMD_", "") if e is not None else str(cmd)


def type_mask(with_velocity: bool, with_yaw: bool) -> int:
    """SET_POSITION_TARGET_* type_mask: 3576 position only, 3520 with velocity; yaw clears bit 10."""
    mask = TYPEMASK_POSITION_VELOCITY if with_velocity else TYPEMASK_POSITION
    if with_yaw:
        mask &= ~TYPEMASK_IGNORE_YAW
    return mask


def compass_of_enu_yaw(yaw_enu: float) -> float:
    """ENU yaw to a MAVLink yaw (compass, wrapped to [-pi, pi))."""
    return float(wrap_pi(enu_yaw_to_compass(yaw_enu)))


def msg_id(name: str) -> int:
    return int(getattr(mav2, f"MAVLINK_MSG_ID_{name}"))


def _finite(*vals: float) -> bool:
    return all(math.isfinite(float(v)) for v in vals)


@dataclass
class _Pending:
    """A command resent until acknowledged (or until the vehicle shows its effect)."""

    msg: Any
    next_t: float
    attempts: int
    label: str
    on_fail: Callable[[float], None] | None = None


LOG_LEVEL_OF_SEVERITY = {0: "error", 1: "error", 2: "error", 3: "error", 4: "warn", 5: "info", 6: "info",
                         7: "debug"}


# --------------------------------------------------------------------------------------- core


class BridgeCore:
    """State machine shared by the ArduPilot and PX4 bridges (see the subclasses)."""

    AUTOPILOT = ""
    CONTROL_MODE_NAME = ""   # the autopilot mode in which the companion computer commands

    def __init__(self, cfg: BridgeConfig) -> None:
        self.cfg = cfg
        self.frame: MissionFrame | None = MissionFrame(*cfg.origin) if cfg.origin else None
        self.stats: Counter = Counter()
        self.ignored_types: Counter = Counter()
        self._out: list[Action] = []
        # link
        self.link_ok = False
        self.ever_linked = False
        self.last_hb: float | None = None
        self.target_component = int(cfg.target_component)
        self._hb_next = -math.inf
        self._stream_req_t: float | None = None
        self._stream_tries = 0
        self._last_rx: dict[str, float] = {}
        self.legacy_streams = False        # SET_MESSAGE_INTERVAL unsupported: REQUEST_DATA_STREAM
        self._streams_warned: set[str] = set()
        self.mode_by_message = False       # MAV_CMD_DO_SET_MODE unsupported: the SET_MODE message
        self._home_req_next = -math.inf
        # readiness (a careful ground station arms only once the autopilot knows where it is)
        self.home: tuple[float, float, float] | None = None   # HOME_POSITION: deg, deg, m AMSL
        self.first_fix: tuple[float, float, float] | None = None  # first good 3D-fix position
        self.gps_fix_type: int | None = None
        self.ekf_flags: int | None = None
        self.params = ParamSync(cfg.target_system, cfg.command_retry_s, cfg.command_attempts)
        # the autopilot's clock against ours (how fast a SITL really runs): (now, boot s) first and last
        self.clock_first: tuple[float, float] | None = None
        self.clock_last: tuple[float, float] | None = None
        # vehicle state
        self.mode: int | None = None
        self.armed = False
        self.landed = True
        self._landed_state: int | None = None
        self.fault: str | None = None
        # our intent
        self.want_armed = False
        self._arm_deadline = 0.0
        self._arm_next = -math.inf
        self._arm_tries = 0
        self._arm_acked = False
        self.arm_mode: int | None = None   # the mode to arm in (None: the control mode)
        self._arm_reasons: set[str] = set()   # pre-arm texts already reported in this arming
        self._arm_last_reason = ""
        self._ready_logged = False
        self._params_reported = True
        self.pending_takeoff: float | None = None
        self.takeoff_alt: float | None = None
        self.phase = "waiting_heartbeat"
        self.override = False
        self._in_command = False
        # the protocol asked us to hold (BRAKE): a setpoint means "follow again", back to the
        # control mode, the newest setpoint sent once the autopilot shows that mode
        self._held = False
        self._resume: tuple | None = None
        self._expected_mode: int | None = None
        self._expected_until = 0.0
        self._pending: dict[int, _Pending] = {}
        # telemetry
        self.att: tuple[float, ...] | None = None
        self.lpn: tuple[float, ...] | None = None      # x, y, z (NED, m) of the last LOCAL_POSITION_NED
        self.lpn_boot_ms: int | None = None
        self.pos_enu: tuple[float, float, float] | None = None
        self.rel_alt: float | None = None
        self.gpi_boot_ms: int | None = None
        self._status_next = -math.inf
        self._status_key: tuple | None = None
        self._drop_log_next = -math.inf
        self._handlers = {
            "HEARTBEAT": self._on_heartbeat,
            "GLOBAL_POSITION_INT": self._on_global_position_int,
            "ATTITUDE": self._on_attitude,
            "LOCAL_POSITION_NED": self._on_local_position_ned,
            "RC_CHANNELS": self._on_rc_channels,
            "STATUSTEXT": self._on_statustext,
            "COMMAND_ACK": self._on_command_ack,
            "EXTENDED_SYS_STATE": self._on_extended_sys_state,
            "HOME_POSITION": self._on_home_position,
            "GPS_RAW_INT": self._on_gps_raw_int,
            "EKF_STATUS_REPORT": self._on_ekf_status_report,
            "PARAM_VALUE": self._on_param_value,
        }

    # ------------------------------------------------------------------ autopilot specifics
    def mode_name(self, custom_mode: int | None) -> str:
        raise NotImplementedError

    def mode_number(self, name: str) -> int | None:
        raise NotImplementedError

    def set_mode_msg(self, custom_mode: int) -> Any:
        raise NotImplementedError

    @property
    def control_mode(self) -> int:
        n = self.mode_number(self.CONTROL_MODE_NAME)
        assert n is not None
        return n

    # ------------------------------------------------------------------ plumbing
    def _take(self) -> list[Action]:
        out, self._out = self._out, []
        return out

    def send(self, msg: Any) -> None:
        self._out.append(Send(msg))

    def log(self, level: str, text: str) -> None:
        self._out.append(Log(level, f"uav{self.cfg.uav_id}: {text}"))

    def boot_ms(self, now: float) -> int:
        return int(now * 1000.0) & 0xFFFFFFFF

    def command_long(self, command: int, *params: float) -> Any:
        p = list(params) + [0.0] * (7 - len(params))
        return mav2.MAVLink_command_long_message(self.cfg.target_system, self.target_component, int(command), 0,
                                                 *[float(x) for x in p])

    def _send_pending(self, now: float, key: int, msg: Any, label: str,
                      on_fail: Callable[[float], None] | None = None) -> None:
        self.send(msg)
        self._pending[key] = _Pending(msg, now + self.cfg.command_retry_s, self.cfg.command_attempts - 1, label,
                                      on_fail)

    def _expect_mode(self, mode: int, now: float) -> None:
        self._expected_mode = mode
        self._expected_until = now + max(5.0, self.cfg.command_retry_s * self.cfg.command_attempts + 2.0)

    @property
    def commanding(self) -> bool:
        """True while setpoints from ROS reach the autopilot."""
        return self.link_ok and not self.override and self.mode == self.control_mode and self.armed

    def status(self) -> dict:
        return {"mode": self.interface_mode(), "armed": bool(self.armed), "landed": bool(self.landed),
                "link_ok": bool(self.link_ok), "commanding": self.commanding, "override": self.override,
                "phase": self.phase, "fault": self.fault, "autopilot": self.AUTOPILOT,
                "autopilot_mode": self.mode_name(self.mode), "uav_id": int(self.cfg.uav_id),
                "ready": self.position_ready, "params": self.params.state,
                "ignored": int(self.stats["ignored"] + self.stats["other_system"] + self.stats["bad_data"]
                               + self.stats["malformed"])}

    def interface_mode(self) -> str:
        return self.mode_name(self.mode)

    def _maybe_status(self, now: float, force: bool = False) -> None:
        st = self.status()
        key = tuple(v for k, v in st.items() if k != "ignored")
        if force or key != self._status_key or now >= self._status_next:
            self._status_key = key
            self._status_next = now + self.cfg.status_period_s
            self._out.append(Status(st))

    # ------------------------------------------------------------------ inputs: MAVLink
    def handle(self, msg: Any, now: float) -> list[Action]:
        """One decoded message from the link.  Anything unexpected is counted and ignored."""
        self.stats["rx"] += 1
        try:
            mtype = msg.get_type()
            if mtype == "BAD_DATA" or mtype.startswith("UNKNOWN"):
                self.stats["bad_data"] += 1
                return self._take()
            if msg.get_srcSystem() != self.cfg.target_system:
                self.stats["other_system"] += 1
                return self._take()
            h = self._handlers.get(mtype)
            if h is None:
                self.stats["ignored"] += 1
                self.ignored_types[mtype] += 1
                return self._take()
            h(msg, now)
            self._last_rx[mtype] = now
        except Exception as exc:  # noqa: BLE001 - a message must never crash the bridge
            self.stats["malformed"] += 1
            self._out.append(Log("debug", f"uav{self.cfg.uav_id}: ignored malformed "
                                          f"{getattr(msg, 'get_type', lambda: '?')()}: {exc}"))
        return self._take()

    def _on_heartbeat(self, m: Any, now: float) -> None:
        if m.type in (mav2.MAV_TYPE_GCS, mav2.MAV_TYPE_ONBOARD_CONTROLLER) or m.autopilot == mav2.MAV_AUTOPILOT_INVALID:
            self.stats["other_component"] += 1
            return
        comp = m.get_srcComponent()
        if self.target_component == 0:
            self.target_component = comp
        elif comp != self.target_component:
            self.stats["other_component"] += 1
            return
        self.last_hb = now
        if not self.link_ok:
            self.link_ok = True
            self.fault = None
            self.log("info", ("heartbeat regained" if self.ever_linked else "heartbeat") +
                     f" from system {self.cfg.target_system} ({self.AUTOPILOT}): requesting streams")
            self.ever_linked = True
            if self.phase in ("waiting_heartbeat", "link_lost"):
                self.phase = "idle"
            self._request_streams(now)
        self._vehicle_state(int(m.custom_mode), bool(m.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED), now)

    def _request_streams(self, now: float) -> None:
        if self.legacy_streams:
            groups: dict[int, float] = {}
            for name, hz in self.cfg.stream_rates_hz.items():
                g = LEGACY_STREAM_GROUPS.get(name)
                if g is not None and hz > 0:
                    groups[g] = max(groups.get(g, 0.0), hz)
            for g, hz in groups.items():
                self.send(mav2.MAVLink_request_data_stream_message(self.cfg.target_system, self.target_component,
                                                                   g, max(1, int(round(hz))), 1))
        else:
            for name, hz in self.cfg.stream_rates_hz.items():
                interval = 1e6 / hz if hz > 0 else -1
                self.send(self.command_long(mav2.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id(name), interval))
        self._stream_req_t = now
        self._stream_tries += 1

    def _request_home(self, now: float) -> None:
        """HOME_POSITION until it arrives (MAV_CMD_REQUEST_MESSAGE; 3.5 knows only GET_HOME_POSITION)."""
        if self.home is not None or now < self._home_req_next:
            return
        self._home_req_next = now + max(self.cfg.command_retry_s, 2.0)
        cmd = mav2.MAV_CMD_GET_HOME_POSITION if self.legacy_streams else mav2.MAV_CMD_REQUEST_MESSAGE
        self.send(self.command_long(cmd, msg_id("HOME_POSITION")) if cmd == mav2.MAV_CMD_REQUEST_MESSAGE
                  else self.command_long(cmd))

    # ------------------------------------------------------------------ readiness
    @property
    def position_ready(self) -> bool:
        """The autopilot knows where it is: home set, and (where reported) a 3D GPS fix and an EKF
        using absolute position."""
        return (self.home is not None
                and (self.gps_fix_type is None or self.gps_fix_type >= GPS_FIX_3D)
                and (self.ekf_flags is None or bool(self.ekf_flags & EKF_POS_HORIZ_ABS)))

    def vehicle_location(self) -> tuple[float, float, float] | None:
        """Where the vehicle is, WGS84 deg, deg, m AMSL: its home, else its first good GPS fix."""
        return self.home if self.home is not None else self.first_fix

    def autopilot_speed(self) -> float | None:
        """How fast the autopilot's clock ran against ours since the first sample (1 = real time
        on a wall clock), from GLOBAL_POSITION_INT's time_boot_ms; None before two samples."""
        if self.clock_first is None or self.clock_last is None:
            return None
        dt = self.clock_last[0] - self.clock_first[0]
        return (self.clock_last[1] - self.clock_first[1]) / dt if dt > 1.0 else None

    def _on_home_position(self, m: Any, now: float) -> None:
        if not (abs(m.latitude) <= 900000000 and abs(m.longitude) <= 1800000000):
            raise Malformed(f"home lat/lon out of range: {m.latitude}, {m.longitude}")
        home = (m.latitude * 1e-7, m.longitude * 1e-7, m.altitude / 1000.0)
        if home != self.home:
            if m.latitude == 0 and m.longitude == 0:
                return
            if self.home is not None:
                # ArduPilot sets home again where it arms: relative_alt is measured from the new one
                self.cfg.home_alt_m += home[2] - self.home[2]
            self.log("info", f"home {'moved to' if self.home else 'at'} {home[0]:.7f}, {home[1]:.7f}, "
                             f"{home[2]:.2f} m AMSL")
            self.home = home

    def _on_gps_raw_int(self, m: Any, now: float) -> None:
        self.gps_fix_type = int(m.fix_type)

    def _on_ekf_status_report(self, m: Any, now: float) -> None:
        self.ekf_flags = int(m.flags)

    def _on_param_value(self, m: Any, now: float) -> None:
        for msg in self.params.on_value(m, now):
            self.send(msg)
        self._report_params()

    # ------------------------------------------------------------------ parameters
    def set_params(self, now: float, values: dict[str, float]) -> list[Action]:
        """Set autopilot parameters and read each back; the outcome is ``params`` in
        vehicle_status and one log line.  ``values`` are in ArduCopter 4.x names and units (the
        model's and the governor's) or the firmware's own: they are set under the names the
        autopilot's firmware gives them (``cfg.firmware_profile``, :func:`firmware_params`), and
        one it has no equivalent for is left out, and one below the firmware's floor raised to it,
        each with a log line."""
        fw = firmware_params(values, self.cfg.firmware_profile)
        for note in fw.notes(self.cfg.firmware_profile):
            self.log("info", note)
        values = fw.values
        if values:
            self.params.target_component = self.target_component or 1
            self._params_reported = False
            self.log("info", "setting " + ", ".join(f"{k}={v:g}" for k, v in values.items()))
            for msg in self.params.request(now, values):
                self.send(msg)
        return self._take()

    def _report_params(self) -> None:
        if not self.params.done or getattr(self, "_params_reported", True):
            return
        self._params_reported = True
        problems = self.params.problems()
        if problems:
            self.log("error", "parameter check failed: " + "; ".join(problems))
        else:
            self.log("info", "parameters read back: " + ", ".join(
                f"{j.name}={j.got:g}" for j in self.params.jobs.values()))

    def _vehicle_state(self, mode: int, armed: bool, now: float) -> None:
        old_mode, was_armed = self.mode, self.armed
        self.mode, self.armed = mode, armed
        ctrl = self.control_mode
        if old_mode is not None and mode != old_mode:
            self.log("info", f"mode {self.mode_name(old_mode)} -> {self.mode_name(mode)}")
        if self._expected_mode is not None and (mode == self._expected_mode or now > self._expected_until):
            if mode == self._expected_mode:
                self._pending.pop(mav2.MAV_CMD_DO_SET_MODE, None)
            self._expected_mode, expected = None, self._expected_mode
        else:
            expected = self._expected_mode
        if mode != old_mode and old_mode is not None:
            if mode == ctrl and self.override:
                self.override = False
                self._in_command = True
                self.fault = None
                self.log("warn", f"pilot returned to {self.CONTROL_MODE_NAME}: commanding again")
            elif (self._in_command and armed and mode != ctrl and mode != expected
                  and not (self.want_armed and not was_armed)):
                self.override = True
                self._in_command = False
                self.pending_takeoff = None
                self._pending.clear()
                self.phase = "override"
                self.fault = f"pilot override: mode {self.mode_name(mode)}"
                self.log("warn", f"pilot changed mode to {self.mode_name(mode)}: "
                                 f"bridge stops commanding until {self.CONTROL_MODE_NAME} is selected again")
        if armed and mode == ctrl:
            self._in_command = True if not self.override else self._in_command
            if self._resume is not None and not self.override and self.frame is not None:
                target, self._resume = self._resume, None
                if self._send_setpoint(now, *target) is None:
                    self.stats["setpoints_sent"] += 1
        if armed and not was_armed:
            self._on_armed(now)
        if was_armed and not armed:
            self._on_disarmed(now)
        if self.want_armed and not armed and mode == self.arming_mode and mode != old_mode:
            self._arm_next = -math.inf   # the mode to arm in is there: arm at the next tick
        self._after_state(old_mode, was_armed, now)

    def _on_armed(self, now: float) -> None:
        self.log("info", "armed")
        if self.want_armed:
            self.want_armed = False
            if self.phase == "arming":
                self.phase = "armed"
        self._pending.pop(mav2.MAV_CMD_COMPONENT_ARM_DISARM, None)

    def _on_disarmed(self, now: float) -> None:
        landing = self.phase == "landing"
        self.phase = "landed" if landing else "idle"
        self._in_command = False
        self.pending_takeoff = None
        self.takeoff_alt = None
        if self._landed_state is None:
            self.landed = True
        self.log("info", "landed and disarmed" if landing else "disarmed")

    def _after_state(self, old_mode: int | None, was_armed: bool, now: float) -> None:
        """Autopilot-specific reaction to a heartbeat."""

    def _on_global_position_int(self, m: Any, now: float) -> None:
        if not (abs(m.lat) <= 900000000 and abs(m.lon) <= 1800000000):
            raise Malformed(f"lat/lon out of range: {m.lat}, {m.lon}")
        if self.gpi_boot_ms is not None and int(m.time_boot_ms) == self.gpi_boot_ms:
            self.stats["repeated_samples"] += 1   # the same sample again: no second odometry
            return
        lat, lon = m.lat * 1e-7, m.lon * 1e-7
        ok = not (m.lat == 0 and m.lon == 0) and (self.gps_fix_type is None or self.gps_fix_type >= GPS_FIX_3D)
        self._out.append(Fix(lat, lon, m.alt / 1000.0, ok))
        self.rel_alt = m.relative_alt / 1000.0
        self.gpi_boot_ms = int(m.time_boot_ms)
        boot_s = m.time_boot_ms / 1000.0
        self.clock_last = (now, boot_s)
        if self.clock_first is None or boot_s < self.clock_first[1]:
            self.clock_first = self.clock_last
        if ok and self.first_fix is None and self.gps_fix_type is not None:
            self.first_fix = (lat, lon, m.alt / 1000.0)
        self._infer_landed()
        if not ok or self.frame is None:
            return
        z = self.rel_alt + self.cfg.home_alt_m
        e = self.frame.wgs84_to_enu(lat, lon, self.frame.alt_m + z)
        self.pos_enu = (float(e[0]), float(e[1]), z)
        # the velocity of this very sample: ArduPilot sends LOCAL_POSITION_NED just after
        # GLOBAL_POSITION_INT, so the last one held here is one stream period (0.1 s) older
        vel = tuple(ned_to_enu((m.vx / 100.0, m.vy / 100.0, m.vz / 100.0)).tolist())
        if self.att is not None:
            roll, pitch, yaw, p, q, r = self.att
            quat = tuple(ned_euler_to_enu_quaternion(roll, pitch, yaw).tolist())
            rates = (p, -q, -r)
        else:
            yaw = math.radians(m.hdg / 100.0) if m.hdg != 65535 else 0.0
            quat = tuple(ned_euler_to_enu_quaternion(0.0, 0.0, yaw).tolist())
            rates = (0.0, 0.0, 0.0)
        self._out.append(Odom(self.pos_enu, vel, quat, rates, boot_s))
        self._on_position(now)

    def _on_position(self, now: float) -> None:
        if self.phase == "taking_off" and self.takeoff_alt is not None and self.pos_enu is not None:
            if self.pos_enu[2] >= self.cfg.takeoff_reached_frac * self.takeoff_alt:
                self.phase = "flying"
                self.log("info", f"reached take-off altitude {self.pos_enu[2]:.1f} m")

    def _infer_landed(self) -> None:
        if self._landed_state is not None:
            return
        if not self.armed:
            self.landed = True
        elif self.rel_alt is not None and self.rel_alt > 0.5:
            self.landed = False

    def _on_attitude(self, m: Any, now: float) -> None:
        vals = (m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed)
        if not _finite(*vals):
            raise Malformed("non-finite attitude")
        self.att = tuple(float(v) for v in vals)

    def _on_local_position_ned(self, m: Any, now: float) -> None:
        vals = (m.x, m.y, m.z, m.vx, m.vy, m.vz)
        if not _finite(*vals):
            raise Malformed("non-finite local position")
        self.lpn = tuple(float(v) for v in vals[:3])
        self.lpn_boot_ms = int(m.time_boot_ms)
        self._on_local_position(now)

    def _on_local_position(self, now: float) -> None:
        """Autopilot-specific use of LOCAL_POSITION_NED."""

    def _on_rc_channels(self, m: Any, now: float) -> None:
        n = int(m.chancount)
        if not 0 <= n <= 18:
            raise Malformed(f"chancount {n}")
        raw = [int(getattr(m, f"chan{k}_raw")) for k in range(1, n + 1)]
        axes = tuple(0.0 if v in (0, 65535) else max(-1.0, min(1.0, (v - 1500) / 500.0)) for v in raw)
        buttons = tuple(0 if v == 65535 else v for v in raw)
        self._out.append(Rc(axes, buttons))

    def _on_statustext(self, m: Any, now: float) -> None:
        text = m.text
        if isinstance(text, bytes):
            text = text.decode("utf-8", "replace")
        text = text.rstrip("\x00").strip()
        if text.startswith(("PreArm:", "Arm:")) or text.lower().startswith("arming check"):
            self._arm_reason(text)
            return
        self._out.append(Log(LOG_LEVEL_OF_SEVERITY.get(int(m.severity), "info"),
                             f"uav{self.cfg.uav_id} autopilot: {text}"))

    def _arm_reason(self, text: str) -> None:
        """A pre-arm failure: one line per distinct reason while arming, the repeats in debug."""
        self.stats["prearm_texts"] += 1
        self._arm_last_reason = text
        if self.want_armed and text not in self._arm_reasons:
            self._arm_reasons.add(text)
            self.log("warn", f"cannot arm yet: autopilot says \"{text}\" (retrying every "
                             f"{self.cfg.arm_retry_s:g} s, for at most {self.cfg.arm_timeout_s:g} s)")
        else:
            self._out.append(Log("debug", f"uav{self.cfg.uav_id} autopilot: {text}"))

    def _on_extended_sys_state(self, m: Any, now: float) -> None:
        ls = int(m.landed_state)
        if ls == mav2.MAV_LANDED_STATE_UNDEFINED:
            return
        self._landed_state = ls
        self.landed = ls == mav2.MAV_LANDED_STATE_ON_GROUND

    def _on_command_ack(self, m: Any, now: float) -> None:
        cmd, res = int(m.command), int(m.result)
        if res == mav2.MAV_RESULT_IN_PROGRESS:
            return
        if cmd == mav2.MAV_CMD_DO_SET_MODE and res == mav2.MAV_RESULT_UNSUPPORTED and not self.mode_by_message:
            self.mode_by_message = True
            self.log("info", "MAV_CMD_DO_SET_MODE unsupported (older firmware): SET_MODE instead")
            if self._expected_mode is not None:
                self.send(self.set_mode_msg(self._expected_mode))
            p = self._pending.get(cmd)
            if p is not None:
                p.msg = self.set_mode_msg(self._expected_mode if self._expected_mode is not None else self.arming_mode)
            return
        if cmd == mav2.MAV_CMD_COMPONENT_ARM_DISARM:
            self._on_arm_ack(res, now)
            return
        if cmd == mav2.MAV_CMD_SET_MESSAGE_INTERVAL:
            if res == mav2.MAV_RESULT_UNSUPPORTED and not self.legacy_streams:
                self.legacy_streams = True
                self.log("info", "SET_MESSAGE_INTERVAL unsupported (older firmware): REQUEST_DATA_STREAM instead")
                self._request_streams(now)
            elif res not in (mav2.MAV_RESULT_ACCEPTED, mav2.MAV_RESULT_UNSUPPORTED):
                self.stats["stream_refused"] += 1
            return
        if cmd in (mav2.MAV_CMD_REQUEST_MESSAGE, mav2.MAV_CMD_GET_HOME_POSITION):
            return
        p = self._pending.get(cmd)
        if p is None:
            return
        if res == mav2.MAV_RESULT_ACCEPTED:
            self._pending.pop(cmd, None)
            self._command_accepted(cmd, now)
        else:
            self.log("warn", f"{p.label} rejected: {result_name(res)}"
                     + (f", retrying ({p.attempts} left)" if p.attempts > 0 else ""))

    def _command_accepted(self, cmd: int, now: float) -> None:
        """Autopilot-specific reaction to an accepted command."""

    def _on_arm_ack(self, res: int, now: float) -> None:
        if res == mav2.MAV_RESULT_ACCEPTED:
            self._arm_acked = True
            return
        if self.want_armed:
            self.stats["arm_rejected"] += 1
            key = f"refused:{result_name(res)}"
            if key not in self._arm_reasons:   # once per arming: the texts say why
                self._arm_reasons.add(key)
                self.log("info", f"arming refused ({result_name(res)}): retrying every {self.cfg.arm_retry_s:g} s")

    # ------------------------------------------------------------------ inputs: clock
    def tick(self, now: float) -> list[Action]:
        """Advance the clock: heartbeats out, link supervision, retries, streams, status."""
        if now >= self._hb_next:
            self._hb_next = now + self.cfg.heartbeat_period_s
            self.send(mav2.MAVLink_heartbeat_message(mav2.MAV_TYPE_ONBOARD_CONTROLLER, mav2.MAV_AUTOPILOT_INVALID,
                                                     0, 0, mav2.MAV_STATE_ACTIVE, 3))
        if self.link_ok and self.last_hb is not None and now - self.last_hb > self.cfg.heartbeat_timeout_s:
            self.link_ok = False
            self.stats["link_lost"] += 1
            self.fault = f"heartbeat lost ({now - self.last_hb:.1f} s)"
            self.phase = "link_lost"
            self._stream_tries = 0
            self.log("error", f"{self.fault}: vehicle link down")
        if self.link_ok:
            self._check_streams(now)
            self._request_home(now)
            for msg in self.params.tick(now):
                self.send(msg)
            self._report_params()
            self._retry_pending(now)
            self._tick_autopilot(now)
        self._maybe_status(now)
        return self._take()

    def _check_streams(self, now: float) -> None:
        if self._stream_req_t is None or now - self._stream_req_t < self.cfg.stream_check_s:
            return
        if self._stream_tries >= 5:
            return
        missing = [n for n, hz in self.cfg.stream_rates_hz.items()
                   if hz > 0 and n not in OPTIONAL_STREAMS
                   and not (self.legacy_streams and n not in LEGACY_STREAM_GROUPS and n != "HEARTBEAT")
                   and now - self._last_rx.get(n, -math.inf) > max(self.cfg.stream_check_s, 2.0 / hz)]
        if missing:
            new = [n for n in missing if n not in self._streams_warned]
            self._streams_warned.update(missing)
            text = f"streams not arriving ({', '.join(missing)}): requesting again"
            if new:
                self.log("warn", text)
            else:   # said once per stream; an autopilot still booting is slow to start some
                self._out.append(Log("debug", f"uav{self.cfg.uav_id}: {text}"))
            self._request_streams(now)

    def _retry_pending(self, now: float) -> None:
        for key, p in list(self._pending.items()):
            if now < p.next_t:
                continue
            if p.attempts <= 0:
                del self._pending[key]
                self.log("error", f"{p.label}: no success after {self.cfg.command_attempts} attempts")
                if p.on_fail is not None:
                    p.on_fail(now)
                continue
            p.attempts -= 1
            p.next_t = now + self.cfg.command_retry_s
            self.send(p.msg)

    def _tick_autopilot(self, now: float) -> None:
        if self.want_armed and not self.armed:
            if now > self._arm_deadline:
                self.want_armed = False
                self.pending_takeoff = None
                self.phase = "arm_failed"
                why = (f": the autopilot's last reason: \"{self._arm_last_reason}\"" if self._arm_last_reason
                       else "" if self.position_ready else ": it never reported a home position and a 3D fix")
                self.fault = f"could not arm in {self.cfg.arm_timeout_s:g} s ({self._arm_tries} attempts){why}"
                self.log("error", self.fault)
            elif now >= self._arm_next and not self.position_ready:
                if not self._ready_logged:
                    self._ready_logged = True
                    self.log("info", "waiting for the autopilot's home position, 3D GPS fix and EKF before arming")
            elif now >= self._arm_next and self._ready_to_arm(now):
                self._arm_next = now + self.cfg.arm_retry_s
                if self.mode != self.arming_mode:
                    # the mode first: an autopilot that arms in any mode would arm in the wrong one;
                    # the heartbeat that shows the mode brings the arming forward
                    self.send(self.set_mode_msg(self.arming_mode))
                    self._expect_mode(self.arming_mode, now)
                else:
                    self._arm_tries += 1
                    self._send_arm_attempt(now)

    def _ready_to_arm(self, now: float) -> bool:
        return True

    @property
    def arming_mode(self) -> int:
        """The mode the vehicle is armed in: the control mode, or the one :meth:`arm` was given."""
        return self.control_mode if self.arm_mode is None else self.arm_mode

    def _send_arm_attempt(self, now: float) -> None:
        # the mode can reset while the autopilot boots: ask for it with every attempt
        self.send(self.set_mode_msg(self.arming_mode))
        self._expect_mode(self.arming_mode, now)
        self.send(self.command_long(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1))
        if self._arm_tries > 1:
            self._out.append(Log("debug", f"uav{self.cfg.uav_id}: arming attempt {self._arm_tries}"))

    # ------------------------------------------------------------------ inputs: ROS commands
    def _refuse(self, what: str) -> bool:
        if self.override:
            self.stats["refused_override"] += 1
            self.log("warn", f"{what} ignored: the pilot has control (mode {self.mode_name(self.mode)})")
            return True
        if not self.link_ok:
            self.stats["refused_link"] += 1
            self.log("warn", f"{what} ignored: no heartbeat from the autopilot")
            return True
        return False

    def arm(self, now: float, arm: bool = True, mode: str | None = None) -> list[Action]:
        """Arm (in the control mode, or in ``mode``: LOITER for a pilot-flown master) with the
        retry and timeout policy, or disarm."""
        if self._refuse("arm" if arm else "disarm"):
            return self._take()
        if arm:
            num = self.control_mode if mode is None else self.mode_number(mode)
            if num is None:
                self.log("warn", f"unknown mode {mode!r} for {self.AUTOPILOT}")
                return self._take()
            self.arm_mode = None if num == self.control_mode else num
            self._start_arming(now)
        else:
            self.want_armed = False
            self.pending_takeoff = None
            self.send(self.command_long(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 0))
        return self._take()

    def _start_arming(self, now: float) -> None:
        if self.armed:
            return
        if not self.want_armed:
            self.want_armed = True
            self._arm_deadline = now + self.cfg.arm_timeout_s
            self._arm_next = -math.inf
            self._arm_tries = 0
            self._arm_acked = False
            self._arm_reasons = set()
            self._arm_last_reason = ""
            self._ready_logged = False
            self.phase = "arming"
            self.log("info", f"arming in {self.mode_name(self.arming_mode)}")
        self._tick_autopilot(now)

    def takeoff(self, now: float, altitude_m: float) -> list[Action]:
        """Take off to ``altitude_m`` above the mission origin, arming first if needed."""
        if not math.isfinite(altitude_m) or altitude_m <= 0:
            self.log("warn", f"take-off altitude {altitude_m} ignored")
            return self._take()
        if self._refuse("take-off"):
            return self._take()
        self.arm_mode = None
        self.pending_takeoff = float(altitude_m)
        if self.armed and self.mode == self.control_mode:
            self._do_takeoff(now)
        else:
            self._start_arming(now)
        return self._take()

    def _do_takeoff(self, now: float) -> None:
        raise NotImplementedError

    def land(self, now: float) -> list[Action]:
        if self._refuse("land"):
            return self._take()
        self.want_armed = False
        self.pending_takeoff = None
        self.phase = "landing"
        self._held, self._resume = False, None   # landing ends any hold: no setpoint flies it again
        self._do_land(now)
        return self._take()

    def _do_land(self, now: float) -> None:
        raise NotImplementedError

    def set_mode(self, now: float, name: str) -> list[Action]:
        num = self.mode_number(name)
        if num is None:
            self.log("warn", f"unknown mode {name!r} for {self.AUTOPILOT}")
            return self._take()
        if self._refuse(f"mode {name}"):
            return self._take()
        self._held = name.upper() == "BRAKE"
        self._resume = None
        self._expect_mode(num, now)
        if num == self.mode_number("LAND"):
            self.phase = "landing"
        self._send_pending(now, mav2.MAV_CMD_DO_SET_MODE, self.set_mode_msg(num), f"mode {name}")
        return self._take()

    def setpoint(self, now: float, pos_enu: Sequence[float], vel_enu: Sequence[float] | None = None,
                 yaw_enu: float | None = None) -> list[Action]:
        """A GUIDED/OFFBOARD target: ENU position (m), optional ENU velocity feed-forward (m/s) and
        optional ENU yaw (rad)."""
        vals = list(pos_enu) + (list(vel_enu) if vel_enu is not None else []) + \
            ([yaw_enu] if yaw_enu is not None else [])
        if len(pos_enu) != 3 or (vel_enu is not None and len(vel_enu) != 3) or not _finite(*vals):
            self.stats["setpoints_invalid"] += 1
            return self._take()
        reason = None
        if self.frame is None:
            reason = "no mission origin yet"
        elif not self.commanding:
            reason = ("the pilot has control" if self.override else
                      "no heartbeat" if not self.link_ok else
                      f"mode {self.mode_name(self.mode)}" if self.mode != self.control_mode else "disarmed")
        target = (tuple(map(float, pos_enu)), None if vel_enu is None else tuple(map(float, vel_enu)),
                  None if yaw_enu is None else float(yaw_enu))
        if reason is not None and self._held and self.link_ok and self.armed and not self.override:
            # the hold was the protocol's: the follower follows again
            self.log("info", f"setpoint after a hold: back to {self.CONTROL_MODE_NAME}")
            acts = self.set_mode(now, self.CONTROL_MODE_NAME)
            self._resume = target
            return acts + self._take()
        if reason is not None and self._resume is not None:
            self._resume = target   # still switching back: the newest goes out when the mode is in
            return self._take()
        if reason is None:
            reason = self._send_setpoint(now, *target)
        if reason is None:
            self.stats["setpoints_sent"] += 1
        else:
            self.stats["setpoints_dropped"] += 1
            if now >= self._drop_log_next:
                self._drop_log_next = now + 5.0
                self.log("warn", f"setpoint not sent: {reason}")
        return self._take()

    def _send_setpoint(self, now: float, pos: tuple, vel: tuple | None, yaw: float | None) -> str | None:
        raise NotImplementedError

    def set_origin(self, lat_deg: float, lon_deg: float, alt_m: float) -> list[Action]:
        """The mission origin (e.g. from /followme/origin); needed for odom and setpoints."""
        frame = MissionFrame(float(lat_deg), float(lon_deg), float(alt_m))
        if self.frame is None or (frame.lat_deg, frame.lon_deg, frame.alt_m) != \
                (self.frame.lat_deg, self.frame.lon_deg, self.frame.alt_m):
            self.frame = frame
            self.log("info", f"mission origin {lat_deg:.7f}, {lon_deg:.7f}, {alt_m:.2f} m")
        return self._take()

