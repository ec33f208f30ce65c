"""Every simulated vehicle speaks MAVLink 2 on its own loopback port, like ArduCopter SITL.

:class:`MavlinkEndpoints` serves vehicle ``i`` of a :class:`~followme_sim.world.World` (or a bare
:class:`~followme_sim.vehicle.SwarmModel` plus its :class:`~followme_core.geodesy.MissionFrame`)
on ``127.0.0.1:base_port + port_step * i`` (TCP 5760, 5770, … as SITL instances do, or UDP), with
system id ``sysid_base + i``.  It is stepped from the simulation loop: :meth:`MavlinkEndpoints.poll`
accepts connections, reads whatever arrived (non-blocking), applies the commands to the model and
sends the telemetry that is due, all on the model's simulated clock::

    eps = MavlinkEndpoints(world)          # TCP 127.0.0.1:5760 + 10 i, sysid 1 + i
    while running:
        world.step()
        eps.poll()

The ArduCopter subset served:

* out: HEARTBEAT (1 Hz, ArduCopter ``custom_mode`` numbers, armed flag), and on request
  (MAV_CMD_SET_MESSAGE_INTERVAL / MAV_CMD_REQUEST_MESSAGE) GLOBAL_POSITION_INT, ATTITUDE,
  LOCAL_POSITION_NED (about home), RC_CHANNELS (the model's sticks: for the master, the pilot
  trace), EXTENDED_SYS_STATE, GPS_RAW_INT and EKF_STATUS_REPORT (a 3D fix and an absolute
  position once ``prearm_delay_s`` has passed), HOME_POSITION (the vehicle's start point);
  COMMAND_ACK for every command; STATUSTEXT on refusals;
* parameters: PARAM_SET and PARAM_REQUEST_READ answer PARAM_VALUE from a table that starts as
  the model's firmware profile (ArduCopter names and units).  A value set is stored and read
  back, but the physics keep the values the model was built with (a World applies its
  mission's parameters itself), and the failsafe parameters (:data:`EXTRA_PARAMS`) do nothing;
* in: MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_NAV_TAKEOFF (GUIDED, armed, altitude above home),
  MAV_CMD_NAV_LAND, MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_DO_SET_MODE and SET_MODE,
  SET_POSITION_TARGET_GLOBAL_INT (position, or position + velocity, optional yaw: type masks
  3576/3520 and the yaw variants), RC_CHANNELS_OVERRIDE (released after 3 s, as
  RC_OVERRIDE_TIME), MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_MESSAGE, as COMMAND_LONG or
  COMMAND_INT.

Like ArduCopter, a vehicle armed through MAVLink that stays on the ground disarms after
``disarm_delay_s``; ``prearm_delay_s`` makes arming fail ("PreArm: …") for that long after
start, and ``boot_mode_reset_s`` resets the mode to STABILIZE once at that time, as a booting
autopilot does.  Sockets bind to loopback unless ``host`` is given.
"""
from __future__ import annotations

import math
import socket
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from followme_core.geodesy import MissionFrame
from followme_core.headings import map_to_body

from .vehicle import Mode, SwarmModel

LOOPBACK = "127.0.0.1"
FORCE_DISARM_MAGIC = 21196
RC_OVERRIDE_TIME_S = 3.0
_NOT_ARMABLE = {int(Mode.RTL), int(Mode.LAND)}
_SUPPORTED_MODES = {int(m) for m in Mode}
_STREAMABLE = ("HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "LOCAL_POSITION_NED", "RC_CHANNELS",
               "EXTENDED_SYS_STATE", "GPS_RAW_INT", "EKF_STATUS_REPORT", "HOME_POSITION")
_STREAM_IDS = {int(getattr(mav2, f"MAVLINK_MSG_ID_{n}")): n for n in _STREAMABLE}
_DEFAULT_INTERVALS = {"HEARTBEAT": 1.0}
_MAX_OUT_BUFFER = 1 << 20
# ArduCopter parameters a ground station sets that the vehicle model has no use for (their defaults);
# the emulator stores them but has no failsafes.
EXTRA_PARAMS = {"FS_GCS_ENABLE": 0.0, "FS_GCS_TIMEOUT": 5.0, "SYSID_MYGCS": 255.0}


@dataclass
class _Client:
    sock: socket.socket
    parser: Any
    out: bytearray = field(default_factory=bytearray)


@dataclass
class _Vehicle:
    index: int
    sysid: int
    port: int
    enc: Any
    server: socket.socket
    clients: list = field(default_factory=list)
    udp_peer: tuple | None = None
    udp_parser: Any = None
    intervals: dict = field(default_factory=lambda: dict(_DEFAULT_INTERVALS))
    next_due: dict = field(default_factory=dict)
    armed_by_mavlink: bool = False
    ground_since: float | None = None
    rc_override: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))
    rc_override_t: float = -math.inf
    boot_reset_done: bool = False
    stats: dict = field(default_factory=lambda: {"rx": 0, "bad": 0, "ignored": 0, "setpoints": 0})
    params: dict = field(default_factory=dict)


class MavlinkEndpoints:
    """MAVLink 2 endpoints for the vehicles of a simulation (see the module doc).

    Args:
        sim: a World (its model and mission frame are used) or a SwarmModel (then ``frame`` is
            required).
        frame: mission frame, if ``sim`` is a bare model.
        indices: vehicle indices to serve (default all).
        transport: ``tcp`` (a server per vehicle, like SITL's serial0) or ``udp`` (bound port;
            replies go to the last sender).
        host, base_port, port_step: vehicle ``i`` listens on ``host:base_port + port_step * i``;
            ``base_port=0`` picks free ports (see :attr:`ports`).
        sysid_base: vehicle ``i`` is MAVLink system ``sysid_base + i``.
    """

    def __init__(self, sim: Any, frame: MissionFrame | None = None, indices: list[int] | None = None,
                 transport: str = "tcp", host: str = LOOPBACK, base_port: int = 5760, port_step: int = 10,
                 sysid_base: int = 1, prearm_delay_s: float = 0.0, boot_mode_reset_s: float | None = None,
                 disarm_delay_s: float = 10.0) -> None:
        if isinstance(sim, SwarmModel):
            self.model = sim
            if frame is None:
                raise ValueError("a bare SwarmModel needs its MissionFrame")
            self.frame = frame
        else:
            self.model = sim.model
            self.frame = frame if frame is not None else sim.frame
        if transport not in ("tcp", "udp"):
            raise ValueError(f"transport must be tcp or udp, got {transport!r}")
        self.transport = transport
        self.host = host
        self.prearm_delay_s = float(prearm_delay_s)
        self.boot_mode_reset_s = boot_mode_reset_s
        self.disarm_delay_s = float(disarm_delay_s)
        self.boot_t = float(self.model.time)
        idx = list(range(self.model.n)) if indices is None else [int(i) for i in indices]
        self.vehicles: list[_Vehicle] = []
        try:
            for i in idx:
                sysid = sysid_base + i
                if not 1 <= sysid <= 255:
                    raise ValueError(f"vehicle {i}: system id {sysid} is outside 1..255")
                port = base_port + port_step * i if base_port else 0
                server = self._open(port)
                enc = mav2.MAVLink(None, srcSystem=sysid, srcComponent=mav2.MAV_COMP_ID_AUTOPILOT1)
                v = _Vehicle(i, sysid, server.getsockname()[1], enc, server,
                             params={**EXTRA_PARAMS, **{k: float(x) for k, x in self.model.profile.params.items()}})
                if transport == "udp":
                    v.udp_parser = self._parser(sysid)
                self.vehicles.append(v)
        except Exception:
            self.close()
            raise

    # ------------------------------------------------------------------ sockets
    def _open(self, port: int) -> socket.socket:
        if self.transport == "tcp":
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((self.host, port))
            s.listen(4)
        else:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind((self.host, port))
        s.setblocking(False)
        return s

    @staticmethod
    def _parser(sysid: int) -> Any:
        p = mav2.MAVLink(None, srcSystem=sysid, srcComponent=mav2.MAV_COMP_ID_AUTOPILOT1)
        p.robust_parsing = True
        return p

    @property
    def ports(self) -> list[int]:
        """The port of each served vehicle, in order."""
        return [v.port for v in self.vehicles]

    def url(self, k: int = 0) -> str:
        """The pymavlink URL a bridge uses to reach served vehicle ``k``."""
        v = self.vehicles[k]
        return f"tcp:{self.host}:{v.port}" if self.transport == "tcp" else f"udpout:{self.host}:{v.port}"

    def close(self) -> None:
        for v in getattr(self, "vehicles", []):
            for c in v.clients:
                c.sock.close()
            v.clients.clear()
            v.server.close()

    def __enter__(self) -> MavlinkEndpoints:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    @property
    def now(self) -> float:
        return float(self.model.time)

    # ------------------------------------------------------------------ stepping
    def poll(self) -> None:
        """One simulation step's worth of I/O: accept, read and apply, then send what is due."""
        now = self.now
        for v in self.vehicles:
            for msg in self._receive(v):
                self._handle(v, msg, now)
            self._supervise(v, now)
            self._stream(v, now)
            self._flush(v)

    def _receive(self, v: _Vehicle) -> list:
        msgs: list = []
        if self.transport == "tcp":
            while True:
                try:
                    sock, _ = v.server.accept()
                except (BlockingIOError, InterruptedError):
                    break
                sock.setblocking(False)
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                v.clients.append(_Client(sock, self._parser(v.sysid)))
            for c in list(v.clients):
                while True:
                    try:
                        data = c.sock.recv(65536)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        data = b""
                    if not data:
                        c.sock.close()
                        v.clients.remove(c)
                        break
                    msgs += self._parse(v, c.parser, data)
        else:
            while True:
                try:
                    data, addr = v.server.recvfrom(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                v.udp_peer = addr
                msgs += self._parse(v, v.udp_parser, data)
        return msgs

    def _parse(self, v: _Vehicle, parser: Any, data: bytes) -> list:
        try:
            out = parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - garbage on the wire must not stop the simulation
            v.stats["bad"] += 1
            return []
        good = []
        for m in out:
            if m.get_type() == "BAD_DATA":
                v.stats["bad"] += 1
            else:
                good.append(m)
        return good

    def _emit(self, v: _Vehicle, msg: Any) -> None:
        data = msg.pack(v.enc)
        v.enc.seq = (v.enc.seq + 1) % 256
        if self.transport == "tcp":
            for c in v.clients:
                c.out += data
        elif v.udp_peer is not None:
            try:
                v.server.sendto(data, v.udp_peer)
            except OSError:
                pass

    def _flush(self, v: _Vehicle) -> None:
        for c in list(v.clients):
            if not c.out:
                continue
            try:
                n = c.sock.send(c.out)
                del c.out[:n]
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                c.out.clear()
            if len(c.out) > _MAX_OUT_BUFFER:   # a client that does not read is dropped
                c.sock.close()
                v.clients.remove(c)

    # ------------------------------------------------------------------ vehicle behaviour
    def _ms(self, now: float) -> int:
        return int((now - self.boot_t) * 1000.0) & 0xFFFFFFFF

    def _text(self, v: _Vehicle, severity: int, text: str) -> None:
        self._emit(v, mav2.MAVLink_statustext_message(severity, text.encode()[:50]))

    def _ack(self, v: _Vehicle, cmd: int, result: int) -> None:
        self._emit(v, mav2.MAVLink_command_ack_message(cmd, result))

    def _supervise(self, v: _Vehicle, now: float) -> None:
        i, m = v.index, self.model
        if (self.boot_mode_reset_s is not None and not v.boot_reset_done
                and now - self.boot_t >= self.boot_mode_reset_s):
            v.boot_reset_done = True
            if m.landed[i] and not m.armed[i]:
                m.set_mode(i, Mode.STABILIZE)
        if m.armed[i] and m.landed[i] and v.armed_by_mavlink:
            if v.ground_since is None:
                v.ground_since = now
            elif now - v.ground_since > self.disarm_delay_s:
                m.disarm(i)
                self._text(v, mav2.MAV_SEVERITY_INFO, "Disarming: landed")
        else:
            v.ground_since = None
        if not m.armed[i]:
            v.armed_by_mavlink = False
        if not np.isnan(v.rc_override).all():
            if now - v.rc_override_t > RC_OVERRIDE_TIME_S:
                v.rc_override[:] = np.nan
                m.set_rc(i, np.full((1, 4), 1500.0))
            else:
                pwm = np.where(np.isnan(v.rc_override), m.rc[i], v.rc_override)
                m.set_rc(i, pwm[None, :])

    def _handle(self, v: _Vehicle, msg: Any, now: float) -> None:
        v.stats["rx"] += 1
        try:
            t = msg.get_type()
            if t in ("COMMAND_LONG", "COMMAND_INT"):
                if msg.target_system not in (0, v.sysid):
                    return
                if t == "COMMAND_LONG":
                    p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
                else:
                    p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z]
                self._command(v, int(msg.command), p, now)
            elif t == "SET_MODE":
                if msg.target_system == v.sysid and msg.base_mode & mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                    self._set_mode(v, int(msg.custom_mode))
            elif t == "SET_POSITION_TARGET_GLOBAL_INT":
                if msg.target_system in (0, v.sysid):
                    self._position_target(v, msg)
            elif t == "RC_CHANNELS_OVERRIDE":
                if msg.target_system in (0, v.sysid):
                    raw = [msg.chan1_raw, msg.chan2_raw, msg.chan3_raw, msg.chan4_raw]
                    for k, val in enumerate(raw):
                        if val == 65535:
                            continue
                        v.rc_override[k] = np.nan if val == 0 else float(val)
                    v.rc_override_t = now
            elif t in ("PARAM_SET", "PARAM_REQUEST_READ"):
                if msg.target_system in (0, v.sysid):
                    self._param(v, msg)
            elif t == "HEARTBEAT":
                pass
            else:
                v.stats["ignored"] += 1
        except Exception:  # noqa: BLE001 - a bad message is ignored, as the firmware does
            v.stats["bad"] += 1

    def _param(self, v: _Vehicle, msg: Any) -> None:
        name = msg.param_id.decode() if isinstance(msg.param_id, bytes) else str(msg.param_id)
        name = name.rstrip("\x00")
        if name not in v.params:   # as ArduPilot: an unknown name gets no answer
            v.stats["ignored"] += 1
            return
        if msg.get_type() == "PARAM_SET":
            if not math.isfinite(msg.param_value):
                v.stats["bad"] += 1
                return
            v.params[name] = float(msg.param_value)
        names = list(v.params)
        self._emit(v, mav2.MAVLink_param_value_message(name.encode(), v.params[name], mav2.MAV_PARAM_TYPE_REAL32,
                                                       len(names), names.index(name)))

    def _set_mode(self, v: _Vehicle, mode: int) -> bool:
        if mode not in _SUPPORTED_MODES:
            self._text(v, mav2.MAV_SEVERITY_WARNING, f"Mode change to {mode} failed: unsupported")
            return False
        if int(self.model.mode[v.index]) != mode:
            self.model.set_mode(v.index, mode)
        return True

    def _command(self, v: _Vehicle, cmd: int, p: list, now: float) -> None:
        i, m = v.index, self.model
        ok, failed = mav2.MAV_RESULT_ACCEPTED, mav2.MAV_RESULT_FAILED
        if cmd == mav2.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] >= 0.5:
                if m.armed[i]:
                    self._ack(v, cmd, ok)
                elif now - self.boot_t < self.prearm_delay_s:
                    self._text(v, mav2.MAV_SEVERITY_CRITICAL, "PreArm: EKF3 still initialising")
                    self._ack(v, cmd, failed)
                elif int(m.mode[i]) in _NOT_ARMABLE:
                    self._text(v, mav2.MAV_SEVERITY_CRITICAL, "Arm: Mode not armable")
                    self._ack(v, cmd, failed)
                else:
                    m.arm(i)
                    v.armed_by_mavlink = True
                    v.ground_since = now
                    self._ack(v, cmd, ok)
            else:
                if m.landed[i] or int(p[1]) == FORCE_DISARM_MAGIC:
                    m.disarm(i)
                    self._ack(v, cmd, ok)
                else:
                    self._text(v, mav2.MAV_SEVERITY_CRITICAL, "Disarm: vehicle is flying")
                    self._ack(v, cmd, failed)
        elif cmd == mav2.MAV_CMD_NAV_TAKEOFF:
            if int(m.mode[i]) != int(Mode.GUIDED) or not m.armed[i] or not m.landed[i]:
                self._ack(v, cmd, failed)
            else:
                alt = float(p[6])
                m.takeoff(i, alt + float(m.home[i, 2] - m.ground_z[i]))
                v.ground_since = None
                self._ack(v, cmd, ok)
        elif cmd == mav2.MAV_CMD_NAV_LAND:
            m.land(i)
            self._ack(v, cmd, ok)
        elif cmd == mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            m.set_mode(i, Mode.RTL)
            self._ack(v, cmd, ok)
        elif cmd == mav2.MAV_CMD_DO_SET_MODE:
            good = int(p[0]) & mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and self._set_mode(v, int(p[1]))
            self._ack(v, cmd, ok if good else failed)
        elif cmd == mav2.MAV_CMD_SET_MESSAGE_INTERVAL:
            name = _STREAM_IDS.get(int(p[0]))
            if name is None:
                self._ack(v, cmd, mav2.MAV_RESULT_UNSUPPORTED)
                return
            us = float(p[1])
            if us < 0:
                v.intervals.pop(name, None)
            elif us == 0:
                if name in _DEFAULT_INTERVALS:
                    v.intervals[name] = _DEFAULT_INTERVALS[name]
                else:
                    v.intervals.pop(name, None)
            else:
                v.intervals[name] = us / 1e6
            v.next_due[name] = now
            self._ack(v, cmd, ok)
        elif cmd == mav2.MAV_CMD_GET_HOME_POSITION:
            self._ack(v, cmd, ok)
            self._emit(v, self._telemetry(v, "HOME_POSITION", now))
        elif cmd == mav2.MAV_CMD_REQUEST_MESSAGE:
            name = _STREAM_IDS.get(int(p[0]))
            if name is None:
                self._ack(v, cmd, mav2.MAV_RESULT_UNSUPPORTED)
            else:
                self._ack(v, cmd, ok)
                self._emit(v, self._telemetry(v, name, now))
        else:
            self._ack(v, cmd, mav2.MAV_RESULT_UNSUPPORTED)

    def _position_target(self, v: _Vehicle, msg: Any) -> None:
        i, m = v.index, self.model
        mask = int(msg.type_mask)
        if mask & 0b111:          # position ignored: velocity/acceleration-only targets not modelled
            v.stats["ignored"] += 1
            return
        frame = int(msg.coordinate_frame)
        if frame in (mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT):
            z = float(m.home[i, 2]) + msg.alt
        elif frame in (mav2.MAV_FRAME_GLOBAL_INT, mav2.MAV_FRAME_GLOBAL):
            z = msg.alt - self.frame.alt_m
        elif frame in (mav2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, mav2.MAV_FRAME_GLOBAL_TERRAIN_ALT):
            z = float(m.ground_z[i]) + msg.alt
        else:
            v.stats["ignored"] += 1
            return
        lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
        if not (abs(lat) <= 90 and abs(lon) <= 180 and math.isfinite(z)):
            v.stats["bad"] += 1
            return
        e = self.frame.wgs84_to_enu(lat, lon, self.frame.alt_m + z)
        pos = np.array([[float(e[0]), float(e[1]), z]])
        vel = None
        if not mask & 0b111000:
            vel = np.array([[msg.vy, msg.vx, -msg.vz]], float)
        yaw = None if mask & 1024 else np.array([float(msg.yaw) % (2 * math.pi)])
        if not np.isfinite(pos).all() or (vel is not None and not np.isfinite(vel).all()) or \
                (yaw is not None and not np.isfinite(yaw).all()):
            v.stats["bad"] += 1
            return
        m.set_position_target(i, pos, vel, yaw)
        v.stats["setpoints"] += 1

    # ------------------------------------------------------------------ telemetry
    def _stream(self, v: _Vehicle, now: float) -> None:
        for name, interval in list(v.intervals.items()):
            due = v.next_due.get(name, now)
            if now + 1e-9 >= due:
                self._emit(v, self._telemetry(v, name, now))
                # keep the rate on average, but never burst after a stall
                v.next_due[name] = max(due + interval, now)

    def _telemetry(self, v: _Vehicle, name: str, now: float) -> Any:
        i, m = v.index, self.model
        ms = self._ms(now)
        mode = int(m.mode[i])
        armed = bool(m.armed[i])
        if name == "HEARTBEAT":
            base = (mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav2.MAV_MODE_FLAG_STABILIZE_ENABLED
                    | mav2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
            if mode == int(Mode.GUIDED):
                base |= mav2.MAV_MODE_FLAG_GUIDED_ENABLED
            if armed:
                base |= mav2.MAV_MODE_FLAG_SAFETY_ARMED
            return mav2.MAVLink_heartbeat_message(mav2.MAV_TYPE_QUADROTOR, mav2.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
                                                  mode, mav2.MAV_STATE_ACTIVE if armed else mav2.MAV_STATE_STANDBY, 3)
        pos = m.measured_pos()[i]
        vel = m.vel[i]
        if name == "GLOBAL_POSITION_INT":
            lat, lon, alt = self.frame.enu_to_wgs84(pos)
            hdg = int(round(math.degrees(float(m.yaw[i])) * 100)) % 36000
            return mav2.MAVLink_global_position_int_message(
                ms, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                int(round((self.frame.alt_m + pos[2]) * 1000)), int(round((pos[2] - m.home[i, 2]) * 1000)),
                _i16(vel[1] * 100), _i16(vel[0] * 100), _i16(-vel[2] * 100), hdg)
        if name == "ATTITUDE":
            ax, ay = m._acc_thr[i]   # horizontal thrust acceleration, ENU: the tilt
            yaw = float(m.yaw[i])
            right, fwd = (float(x) for x in map_to_body((ax, ay), yaw))
            g = 9.80665
            yaw_w = yaw - 2 * math.pi if yaw > math.pi else yaw
            return mav2.MAVLink_attitude_message(ms, math.atan2(right, g), -math.atan2(fwd, g), yaw_w,
                                                 0.0, 0.0, float(m.yaw_rate[i]))
        if name == "LOCAL_POSITION_NED":
            d = pos - m.home[i]
            return mav2.MAVLink_local_position_ned_message(ms, float(d[1]), float(d[0]), float(-d[2]),
                                                           float(vel[1]), float(vel[0]), float(-vel[2]))
        if name == "RC_CHANNELS":
            rc = [int(round(x)) for x in m.rc[i]] + [1500] * 4 + [65535] * 10
            return mav2.MAVLink_rc_channels_message(ms, 8, *rc, 255)
        ready = now - self.boot_t >= self.prearm_delay_s
        if name == "GPS_RAW_INT":
            lat, lon, alt = self.frame.enu_to_wgs84(pos)
            return mav2.MAVLink_gps_raw_int_message(
                int(now * 1e6), 3 if ready else 1, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                int(round((self.frame.alt_m + pos[2]) * 1000)), 80, 120, int(np.hypot(vel[0], vel[1]) * 100), 65535,
                10)
        if name == "EKF_STATUS_REPORT":
            flags = 0x3FF if ready else 0x0B   # attitude, velocity, vertical only until "GPS" is in use
            return mav2.MAVLink_ekf_status_report_message(flags, 0.1, 0.1, 0.1, 0.1, 0.0)
        if name == "HOME_POSITION":
            lat, lon, alt = self.frame.enu_to_wgs84(m.home[i])
            return mav2.MAVLink_home_position_message(
                int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), int(round(float(alt) * 1000)),
                0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)
        if name == "EXTENDED_SYS_STATE":
            if m.landed[i]:
                ls = mav2.MAV_LANDED_STATE_ON_GROUND
            elif mode == int(Mode.LAND):
                ls = mav2.MAV_LANDED_STATE_LANDING
            elif mode == int(Mode.GUIDED) and int(m.sub[i]) == 1:
                ls = mav2.MAV_LANDED_STATE_TAKEOFF
            else:
                ls = mav2.MAV_LANDED_STATE_IN_AIR
            return mav2.MAVLink_extended_sys_state_message(mav2.MAV_VTOL_STATE_UNDEFINED, ls)
        raise KeyError(name)


def _i16(x: float) -> int:
    return int(max(-32768, min(32767, round(float(x)))))


def serve(sim: Any, **kwargs: Any) -> MavlinkEndpoints:
    """Shorthand for :class:`MavlinkEndpoints` (``followme_sim`` ``--mavlink`` uses it)."""
    return MavlinkEndpoints(sim, **kwargs)


__all__ = ["MavlinkEndpoints", "serve", "LOOPBACK"]
