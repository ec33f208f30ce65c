"""``followme fly --vehicles mavlink``: the whole FollowMe mission with every vehicle behind its own
MAVLink bridge (:func:`run_mavlink`, reached through ``launch.run_ros(vehicles="mavlink")``).

``connect[k]`` is the autopilot of UAV ``k`` (the first is the master), system id ``k + 1`` unless
a params file says otherwise (node ``mavlink_bridge``, namespace ``/uav{k}``: any parameter of
:data:`followme_nodes.mavlink.bridge_node.PARAMETERS`).  All bridges share one node of this
process; the master and the slaves run unchanged on them (in this process, or one process each
with ``processes=True``), and the recorder writes the same bag as a simulated flight.

Who carries the radio and the clock:

* a ``followme_sim sim`` already publishing ``/clock`` (e.g. ``followme_sim sim --mavlink``, which
  also serves the autopilots), looked for during ``DISCOVERY_WAIT_S``: it is the radio medium and
  the clock, nothing more is started (run it paced, e.g. ``rtf:=10``: it does not wait for the
  nodes of another process);
* otherwise a sim node of this process: the radio medium between ``/uav{i}/protocol_tx`` and
  ``protocol_rx`` and ``/clock``.  With the params file's ``sim: mavlink: true`` it also serves
  the autopilots itself (the in-process equivalent of ``followme_sim sim --mavlink``; on the ports
  of ``connect``, or without ``connect`` on its own ``mavlink_base_port``); else the vehicles
  are elsewhere (SITL, hardware), the radio takes their positions from their odometry and the
  clock is paced at ``rtf`` (1 if 0 was asked: the autopilots run in real time).

Vehicles elsewhere (SITL, hardware) are brought up in stages, as a careful ground station does,
before any protocol node starts:

1. **link**: every bridge hears its autopilot's heartbeat and the autopilot knows where it is
   (home position, 3D fix, EKF using it), within ``ready_timeout_s``;
2. **place**: the mission origin is the master's home (or its first good fix), unless ``origin``
   is given; each vehicle's home height above it becomes its bridge's ``home_alt_m``.  A trace
   contributes sticks, never a place;
3. **parameters**: every autopilot parameter the mission assumes (:func:`mission_autopilot_params`:
   the master's LOITER speed, the slaves' WPNAV speeds and acceleration, from the mission's
   firmware profile) is set over MAVLink and read back; a mismatch ends the run before take-off;
4. **flight**: radio medium and clock, recorder, master, slaves, and the pilot.

The master's pilot: with a trace (``--trace``, or a scripted ``--pilot``) :class:`MasterRemote`
flies the master's autopilot as ArduSim's MasterRemote flew SITL: arm in LOITER with roll, pitch
and yaw centred and the throttle low (the bridge's retry and timeout policy, each pre-arm reason
reported once), then the trace's sticks as RC_CHANNELS_OVERRIDE at their recorded times, and
LAND when the pilot time is up.  Without one, nobody overrides anything: the pilot (or the
sim's own pilot) flies the master.  Either way the master node lands the swarm when the master's
vehicle comes down (LAND/RTL, touch-down or disarm, as its bridge reports in vehicle_status).
"""
from __future__ import annotations

import json
import math
import os
import pathlib
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from pymavlink.dialects.v20 import ardupilotmega as mav2
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import String
from tqdm import tqdm

from followme_core.firmware_params import firmware_params
from followme_core.geodesy import MissionFrame
from followme_core.protocol.admission import DEFAULT_MAX_AGE_S
from followme_msgs_py import qos, topics
from followme_msgs_py.env import ensure_localhost_discovery
from followme_msgs_py.ros_runtime import (
    load_params_file,
    log_text,
    make_executor,
    overrides,
    params_for,
    table_defaults,
    tear_down,
)
from followme_sim.batch import mission_record
from followme_sim.mission import Mission
from followme_sim.result import FlightResult
from followme_sim.sim_node import SimNode
from followme_sim.vehicle.params import load_profile
from followme_sim.world import make_pilot

from .launch_common import (
    Monitor,
    bag_topics,
    errors_from_bag,
    link_params,
    master_params,
    monitor_outcome,
    slave_params,
    spawn_protocol_nodes,
    spin_to_end,
    stop_children,
)
from .master_node import MasterNode
from .mavlink.ardupilot import COPTER_MODES
from .mavlink.bridge_node import PARAMETERS, MavlinkBridge, config_from_parameters
from .mavlink.common import LEADER_STREAMS
from .mavlink.connection import ConnectionError_, parse_url
from .recorder_node import RecorderNode
from .slave_node import SlaveNode

LAND_TIMEOUT_S = 240.0     # sim s after the pilot's time is up for every slave to land
SETUP_ALLOWANCE_S = 300.0  # sim s for hello / take-off / slots before the pilot starts
MASTER_LAND_WAIT_S = 60.0  # sim s to wait, once the slaves landed, for the master's vehicle to land
DISCOVERY_WAIT_S = 5.0     # wall s to look for a sim that already publishes /clock (DDS discovery takes ~3 s)
RC_SEND_PERIOD_S = 0.5     # RC_CHANNELS_OVERRIDE is repeated at least this often (RC_OVERRIDE_TIME 3 s)
COMMAND_RETRY_S = 1.0
READY_TIMEOUT_S = 180.0    # wall s for every autopilot to answer and know where it is (SITL: ~20-40 s)
PARAMS_TIMEOUT_S = 30.0    # wall s to set and read back the mission's parameters
BRIDGE_NODE = "mavlink_bridge"
# Sticks while the master arms: roll, pitch, yaw centred, throttle low (ArduCopter refuses to arm
# with "Arm: Roll (RC1) is not neutral" otherwise, and a trace's first sticks are the pilot's
# arming gesture).
ARMING_STICKS = (1500.0, 1500.0, 1000.0, 1500.0)
MASTER_PARAMS = ("LOIT_SPEED",)
SLAVE_PARAMS = ("WPNAV_SPEED", "WPNAV_ACCEL", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN")
# What every autopilot does on its own when its ground station (this process: the bridges' heartbeat
# from system 255 = SYSID_MYGCS) falls silent for FS_GCS_TIMEOUT (5 s): 4.x LAND in place (5), 3.5
# RTL (1, its only action).  Landing in place keeps the swarm's vehicles from crossing paths.
FAILSAFE_PARAMS = {"arducopter-4.7": {"FS_GCS_ENABLE": 5.0}, "arducopter-3.5": {"FS_GCS_ENABLE": 1.0}}


def _user_error(text: str) -> Exception:
    from .cli import UserError  # lazy: the command line imports this module, not the other way round

    return UserError(text)


def mission_autopilot_params(mission: Mission, master: bool) -> dict[str, float]:
    """The ArduCopter parameters (firmware names and units) that ``mission`` assumes of the
    master's (``master``) or a slave's autopilot: its firmware profile with the mission's own
    speeds on top, as the simulator flies them."""

    override: dict[str, float] = {}
    if mission.speed_mps is not None:
        override["WPNAV_SPEED"] = 100.0 * mission.speed_mps
    if mission.loit_speed_cms is not None:
        override["LOIT_SPEED"] = float(mission.loit_speed_cms)
    prof = load_profile(mission.firmware, override or None)
    out = firmware_params({k: prof.p(k) for k in (MASTER_PARAMS if master else SLAVE_PARAMS)}, mission.firmware).values
    return {**out, **FAILSAFE_PARAMS.get(mission.firmware, {})}


def replays_sticks(mission: Mission) -> bool:
    """Does the launcher fly the master from sticks?  With an explicit trace, or a scripted pilot."""
    return mission.trace is not None or mission.pilot not in ("sticks", "telemetry")


# ------------------------------------------------------------------------------ the master's pilot

class MasterRemote:
    """Replays a stick trace into the master's ArduCopter over MAVLink (what ArduSim's MasterRemote
    did with SITL), on the master bridge's link and on ``now()`` (sim or wall seconds).

    Phases: ``waiting`` → (:meth:`start`) ``arming`` (the bridge arms in LOITER with its retry
    and timeout policy; :data:`ARMING_STICKS` held) → ``flying`` (sticks_at(t − t_armed) as
    RC_CHANNELS_OVERRIDE whenever they change and every ``RC_SEND_PERIOD_S``) → ``landing`` (the
    pilot time is up: DO_SET_MODE LAND until it shows, sticks released) → ``done``.
    """

    def __init__(self, bridge: Any, pilot: Any, duration_s: float, now: Callable[[], float],
                 log: Callable[[str, str], None], ends_at: Callable[[float], float] | None = None) -> None:
        self.bridge, self.pilot, self.duration_s, self.now, self.log = bridge, pilot, float(duration_s), now, log
        # when the pilot lands, from the replay's start (default: after duration_s of sticks)
        self.ends_at = ends_at or (lambda start: start + self.duration_s)
        self.loiter, self.land = COPTER_MODES["LOITER"], COPTER_MODES["LAND"]
        self.failed = ""
        self.phase = "waiting"
        self.started_at: float | None = None   # the pilot's t = 0 (the master armed in LOITER)
        self.ended_at: float | None = None
        self.overrides_sent = 0
        self._next_cmd = -math.inf
        self._last_rc: tuple | None = None
        self._last_rc_t = -math.inf
        self._deadline = math.inf

    @property
    def core(self) -> Any:
        return self.bridge.core

    def _send(self, msg: Any) -> None:
        self.bridge.link.send(msg)

    def _sticks(self, pwm: Sequence[float], t: float, force: bool = False) -> None:
        ch = tuple(int(round(float(x))) for x in pwm[:4])
        if not force and ch == self._last_rc and t - self._last_rc_t < RC_SEND_PERIOD_S:
            return
        self._last_rc, self._last_rc_t = ch, t
        # channels 5-8 UINT16_MAX (untouched), 9-18 0 (ignored)
        self._send(mav2.MAVLink_rc_channels_override_message(
            self.core.cfg.target_system, self.core.target_component or 1, *ch, 65535, 65535, 65535, 65535,
            *([0] * 10)))
        self.overrides_sent += 1

    def _release(self) -> None:
        self._send(mav2.MAVLink_rc_channels_override_message(
            self.core.cfg.target_system, self.core.target_component or 1, 0, 0, 0, 0, 65535, 65535, 65535, 65535,
            *([0] * 10)))

    def limits_changed(self, params_json: str) -> None:
        """The master's autopilot takes new parameters (``cmd/params`` JSON, firmware names and
        units): a turning pilot replans its sticks for a new PILOT_Y_RATE (deg/s), so a 90° turn
        stays 90° at whatever yaw rate the governor allows."""
        try:
            rate = json.loads(params_json).get("PILOT_Y_RATE")
        except (ValueError, AttributeError):
            return
        if rate is not None and hasattr(self.pilot, "set_pilot_y_rate"):
            self.pilot.set_pilot_y_rate(float(rate))

    def start(self) -> None:
        if self.phase == "waiting":
            self.phase = "arming"
            self.log("info", "pilot: master armed in LOITER (sticks centred, throttle low), then the trace's "
                             "sticks as RC_CHANNELS_OVERRIDE")
            self._sticks(ARMING_STICKS, self.now(), force=True)
            self.bridge.run(self.core.arm, True, "LOITER")

    def tick(self) -> None:
        t = self.now()
        core = self.core
        if self.phase in ("waiting", "done") or not core.link_ok:
            return
        if self.phase == "arming":
            self._sticks(ARMING_STICKS, t)
            if core.armed and core.mode == self.loiter:
                self.phase = "flying"
                self.started_at = t
                self.log("info", f"pilot: master armed in LOITER at {t:.1f} s: replaying the sticks until "
                                 f"{self.ends_at(t):.1f} s")
            elif core.phase == "arm_failed":
                self.failed = f"the master did not arm: {core.fault}"
                self.log("error", f"pilot: {self.failed}")
                self._release()
                self.phase = "done"
                return
        if self.phase == "flying":
            assert self.started_at is not None
            tp = t - self.started_at
            if t >= self.ends_at(self.started_at):
                self.phase = "landing"
                self.ended_at = t
                self._release()
                self._next_cmd = -math.inf
                self.log("info", f"pilot: trace ended at {t:.1f} s: master to LAND")
            else:
                self._sticks(self.pilot.sticks_at(tp), t)
        if self.phase == "landing":
            if core.mode == self.land or not core.armed:
                self.phase = "done"
            elif t >= self._next_cmd:
                self._next_cmd = t + COMMAND_RETRY_S
                self._send(core.set_mode_msg(self.land))


# ------------------------------------------------------------------------------------ bring-up

def _bridge_host(context: Any) -> Any:
    """The node every bridge of this process attaches to (use_sim_time: stamps on the sim clock)."""

    return Node("mavlink_bridges", context=context, parameter_overrides=overrides({"use_sim_time": True}))


def _bridge_values(params: dict, k: int, url: str, mission: Mission | None, firmware: str = "") -> dict[str, Any]:
    """Bridge k's parameters; ``mission`` None: no origin yet (it comes from the vehicles);
    ``firmware``: the autopilots' firmware profile (the names its parameters go by).  The master's
    (k = 0) state streams at :data:`LEADER_STREAMS` unless the params file says otherwise."""

    vals: dict[str, Any] = table_defaults(PARAMETERS)
    vals["target_system"] = k + 1
    vals["firmware_profile"] = firmware
    vals["origin"] = [float(x) for x in mission.origin] if mission is not None else [0.0]
    if k == 0:
        vals.update({f"rate_hz.{name.lower()}": hz for name, hz in LEADER_STREAMS.items()})
    vals.update(params_for(params, BRIDGE_NODE, f"/uav{k}"))
    vals["uav_id"], vals["connection"] = k, url
    return vals


def _external_clock(node: Any, executor: Any, wait_s: float) -> bool:
    """Is some other node (a running ``followme_sim sim``) already publishing /clock?"""

    end = time.monotonic() + wait_s
    while time.monotonic() < end:
        if node.count_publishers(topics.CLOCK) > 0:
            return True
        executor.spin_once(timeout_sec=0.05)
    return False


def _spin_until(executor: Any, cond: Callable[[], bool], timeout_s: float) -> bool:
    """Spin ``executor`` until ``cond()`` or ``timeout_s`` wall seconds; returns ``cond()``."""
    end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > end:
            return False
        executor.spin_once(timeout_sec=0.05)
    return True


def locate_swarm(bridges: Sequence[Any], executor: Any, origin: Sequence[float] | None,
                 timeout_s: float) -> tuple[tuple[float, float, float], list[float]]:
    """Stages 1 and 2 (see the module doc): wait until every autopilot answers and knows where it
    is; the mission origin (``origin`` or the master's home / first good fix) and each vehicle's
    home height above it, m.  A vehicle that never gets there is one clear error."""
    ready = _spin_until(executor, lambda: all(b.core.link_ok and b.core.position_ready for b in bridges), timeout_s)
    if not ready:
        late = [f"uav{k} ({'no heartbeat' if not b.core.link_ok else 'no home position / 3D fix / EKF'})"
                for k, b in enumerate(bridges) if not (b.core.link_ok and b.core.position_ready)]
        raise _user_error(f"autopilots not ready after {timeout_s:g} s: {', '.join(late)}")
    if origin is None:
        loc = bridges[0].core.vehicle_location()
        assert loc is not None   # position_ready implies a home
        origin = loc
    o = (float(origin[0]), float(origin[1]), float(origin[2]))
    homes = [b.core.vehicle_location() for b in bridges]
    return o, [float(h[2] - o[2]) if h is not None else 0.0 for h in homes]


def set_mission_params(bridges: Sequence[Any], executor: Any, mission: Mission, timeout_s: float) -> list[str]:
    """Stage 3: set the parameters the mission assumes on every ArduPilot autopilot and read them
    back; returns one text per problem ([] when every value reads back as set)."""
    todo = [b for b in bridges if b.core.AUTOPILOT == "ardupilot"]
    for k, b in enumerate(bridges):
        if b in todo:
            b.run(b.core.set_params, mission_autopilot_params(mission, master=k == 0))
    done = _spin_until(executor, lambda: all(b.core.params.done for b in todo), timeout_s)
    problems = [f"uav{b.cfg.uav_id}: {p}" for b in todo for p in b.core.params.problems()]
    if not done:
        problems += [f"uav{b.cfg.uav_id}: parameters not confirmed in {timeout_s:g} s" for b in todo
                     if not b.core.params.done]
    return problems


def run_mavlink(mission: Mission, bag: str | os.PathLike, *, connect: Sequence[str] = (), processes: bool = False,
                rtf: float = 0.0, progress: bool = True, params_file: str | None = None,
                wall_timeout_s: float | None = None, clock_period: float = 0.1, probe: Any = None,
                origin: Sequence[float] | None = None, ready_timeout_s: float = READY_TIMEOUT_S) -> FlightResult:
    """Fly ``mission`` with MAVLink vehicles (see the module doc), record ``bag``, return the result.

    ``origin`` (WGS84 deg, deg, m): the mission origin; None: from the vehicles (the master's
    home), or the simulator's own origin when the simulator serves the vehicles."""

    n = mission.uavs
    connect = list(connect)
    if connect and len(connect) != n:
        raise _user_error(f"--connect given {len(connect)} times for {n} UAVs: one URL per vehicle, the master "
                          "first (or set --uavs)")
    for url in connect:
        try:
            parse_url(url)
        except ConnectionError_ as exc:
            raise _user_error(str(exc)) from None
    replay = replays_sticks(mission)
    if replay and mission.pilot == "telemetry":
        raise _user_error("--pilot telemetry cannot fly a MAVLink vehicle: use the stick trace (--pilot sticks)")
    params = load_params_file(params_file)
    sim_p = params_for(params, "sim", "/")
    if not connect and not sim_p.get("mavlink", False):
        raise _user_error("--vehicles mavlink without --connect is not yet supported: give one --connect URL per "
                          "vehicle, the master first (or a params file with sim: mavlink: true to fly the "
                          "simulator's own MAVLink vehicles)")

    ensure_localhost_discovery()
    bag = pathlib.Path(bag)
    wall0 = time.monotonic()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes: list = []
    children: list[subprocess.Popen] = []
    bridges: list = []
    log_dir = pathlib.Path(tempfile.mkdtemp(prefix="followme-mavlink-"))
    notes: list[str] = []
    recorder = sim = bar = executor = None
    clock_now = {"t": 0.0}
    try:
        executor = make_executor(ctx)
        mon_node = rclpy.create_node("followme_launch", context=ctx)
        nodes.append(mon_node)
        executor.add_node(mon_node)
        # a sim serving the autopilots in this process was asked for: no need to look for another one
        serve = bool(sim_p.get("mavlink", False))
        external = not serve and _external_clock(mon_node, executor, DISCOVERY_WAIT_S)
        simulated = serve or external   # the vehicles are the simulator's: they are where its mission says
        if external:
            if not connect:
                raise _user_error("a followme_sim sim is already running: give its vehicles with --connect")
            notes.append("radio medium and /clock: an already running followme_sim sim")
        elif not serve and rtf <= 0:
            rtf = 1.0
            notes.append("rtf 1: the autopilots run in real time")
        if origin is not None:
            mission = mission.with_(origin=tuple(float(x) for x in origin))

        def make_sim(m: Mission) -> Any:
            sim_over = {**sim_p, "rtf": float(rtf), "wait_subscribers": n + 2, "clock_period_s": float(clock_period),
                        "mavlink": serve, "vehicle_interface": False, "pilot": serve and not replay}
            if serve and connect:
                # the sim serves vehicle k where the k-th URL points (one endpoint per given port)
                ports = [parse_url(u).port for u in connect]
                sim_over["mavlink_base_port"] = ports[0]
                step = ports[1] - ports[0] if n > 1 else 10
                if any(p != ports[0] + step * k for k, p in enumerate(ports)) or step == 0:
                    raise _user_error("the sim serves vehicle k on base + step·k: --connect ports must be evenly "
                                      "spaced (e.g. 5760, 5770, 5780)")
                sim_over["mavlink_port_step"] = step
                sim_over["mavlink_transport"] = "udp" if parse_url(connect[0]).kind == "udpout" else "tcp"
            node = SimNode(mission=m, context=ctx, parameter_overrides=overrides(sim_over))
            nodes.append(node)
            return node

        if serve:   # the simulated autopilots must exist before their bridges connect
            sim = make_sim(mission)
            if not connect:
                connect = [sim.endpoints.url(k) for k in range(n)]
        # stage 1: the bridges (one node, absolute /uav{k}/ topics, stamps on sim time)
        bnode = _bridge_host(ctx)
        nodes.append(bnode)
        executor.add_node(bnode)

        def sim_clock() -> float:
            return bnode.get_clock().now().nanoseconds * 1e-9

        link_clock = sim_clock if simulated else time.monotonic  # simulated autopilots: sim time
        for k, url in enumerate(connect):
            vals = _bridge_values(params, k, url, mission if simulated or origin is not None else None,
                                  mission.firmware)
            cfg, url_k, period, src = config_from_parameters(vals.__getitem__)
            bridges.append(MavlinkBridge(bnode, cfg, url_k, poll_period_s=period, clock=link_clock,
                                         source_system=src))
            bnode.get_logger().info(f"uav{k}: bridge to {url_k} (system {cfg.target_system})")
        if not simulated:
            # stages 1-3: autopilots answering and located, the place, the parameters (the simulator's
            # vehicles only start once the nodes subscribe: they are brought up by the flight itself)
            place, home_alts = locate_swarm(bridges, executor, origin, ready_timeout_s)
            mission = mission.with_(origin=place)
            for b, h in zip(bridges, home_alts):
                b.core.cfg.home_alt_m = h
                b.run(lambda now, *a, b=b: b.core.set_origin(*a), *place)
            source = "given" if origin is not None else "the master's home"
            notes.append(f"mission origin {place[0]:.7f}, {place[1]:.7f}, {place[2]:.2f} m ({source})")
            problems = set_mission_params(bridges, executor, mission, PARAMS_TIMEOUT_S)
            if problems:
                raise _user_error("parameter check failed, not taking off: " + "; ".join(problems))
            sim = make_sim(mission)
            executor.add_node(sim)
        remote = None
        if replay:
            pilot = make_pilot(mission, MissionFrame(*mission.origin))
            duration = float(mission.duration_s if mission.duration_s is not None else pilot.duration_s)

            lg = bnode.get_logger()
            remote = MasterRemote(bridges[0], pilot, duration, sim_clock, lambda level, text: log_text(lg, level, text),
                                  ends_at=lambda start: mission.pilot_end_s(start, pilot.duration_s))
            bnode.create_timer(0.05, remote.tick)
        rec_over = {**params_for(params, "recorder", "/"), "bag": str(bag), "topics": bag_topics(n), "regex": [""],
                    "use_sim_time": True}

        recorder = RecorderNode(context=ctx, parameter_overrides=overrides(rec_over),
                                tapped=[topics.TF, topics.TF_STATIC])
        for b in bridges:  # the bridges' /tf and /tf_static go straight into the bag
            b.tap = recorder.write_tapped

        recorder.writer.write_mission(mission_record(mission, "ros"))
        nodes.append(recorder)
        monitor = Monitor(mon_node, n)
        monitor.attach()

        def on_clock(m: Any) -> None:
            clock_now["t"] = m.clock.sec + m.clock.nanosec * 1e-9

        mon_node.create_subscription(ClockMsg, topics.CLOCK, on_clock, qos.CLOCK_QOS)
        pilot_start = {"t": None}

        def on_master_state(m: Any) -> None:
            if m.data == "taking_off" and pilot_start["t"] is None:
                pilot_start["t"] = clock_now["t"]
                if remote is not None:
                    remote.start()

        mon_node.create_subscription(String, topics.uav_topic(0, topics.FM_STATE), on_master_state, qos.FM_STATE_QOS)

        if remote is not None:   # the governor's PILOT_Y_RATE reaches the pilot as it reaches the autopilot
            mon_node.create_subscription(String, topics.uav_topic(0, topics.CMD_PARAMS),
                                         lambda m: remote.limits_changed(m.data), qos.COMMAND_QOS)
        link = link_params(log_dir)  # an ephemeral swarm key of this flight

        link["max_age_s"] = DEFAULT_MAX_AGE_S * max(1.0, float(rtf))  # stamps are sim time, paced at rtf
        if processes:
            children.extend(spawn_protocol_nodes(mission, params_file, log_dir, link))
        else:
            mp = {**params_for(params, "master", "/uav0"), **master_params(mission), **link}
            nodes.append(MasterNode(context=ctx, parameter_overrides=overrides(mp)))
            for i in range(1, n):
                sp = {**params_for(params, "slave", f"/uav{i}"), **slave_params(mission, i), **link}
                nodes.append(SlaveNode(uav_id=i, context=ctx, parameter_overrides=overrides(sp)))
        if probe is not None:
            nodes.append(probe(ctx))
        present = set(executor.get_nodes())
        for nd in nodes:
            if nd not in present:
                executor.add_node(nd)

        pilot_len = float(mission.duration_s) if mission.duration_s is not None else (
            remote.duration_s if remote is not None else (sim.pilot_length_s if sim is not None else 600.0))
        if progress:
            bar = tqdm(total=round(pilot_len + 60.0), unit="sim s", desc=f"MAVLink flight ({n} UAVs)", leave=False)
        done = Future()
        state: dict[str, Any] = {"reason": "", "slaves_landed_at": None}
        lost: dict[int, float] = {}   # uav id -> sim time its link was lost

        def now_sim() -> float:
            return sim.world.time if sim is not None else clock_now["t"]

        def pilot_ended() -> float | None:
            if remote is not None:
                return remote.ended_at
            return sim.pilot_ended_at if sim is not None and sim.pilot_enabled else None

        def master_down() -> bool:
            st = bridges[0].last_status if bridges else None
            return bool(st) and bool(st.get("landed")) and not st.get("armed")

        def check() -> None:
            t = now_sim()
            if bar is not None:
                bar.n = min(round(t), bar.total)
                bar.refresh()
            ended = pilot_ended()
            started = pilot_start["t"]
            limit = (ended + LAND_TIMEOUT_S if ended is not None
                     else (started or 0.0) + pilot_len + SETUP_ALLOWANCE_S + LAND_TIMEOUT_S)
            reason = ""
            for k, b in enumerate(bridges):   # the ground station reports every vehicle it loses, once
                st = b.last_status or {}
                if st and not st.get("link_ok", True) and k not in lost:
                    lost[k] = t
                    text = f"uav{k} lost at {t:.1f} s: {st.get('fault') or 'no heartbeat'}"
                    notes.append(text)
                    bnode.get_logger().error(text)
            gone = [i for i in range(1, n) if i in lost and monitor.states.get(i) in ("fault", "landed")]
            if monitor.all_landed():
                if state["slaves_landed_at"] is None:
                    state["slaves_landed_at"] = t
                if master_down() or t - state["slaves_landed_at"] > MASTER_LAND_WAIT_S:
                    reason = "all slaves landed"
                    if not master_down():
                        notes.append("the master's vehicle had not landed")
            elif gone and all(monitor.states.get(i) == "landed" or i in gone for i in range(1, n)):
                reason = f"every slave landed but {', '.join(f'uav{i}' for i in gone)} (lost)"
            elif sim is not None and sim.finished:
                reason = "simulation stopped (collision or max_time)"
            elif sim is not None and mon_node.count_publishers(topics.CLOCK) > 1:
                reason = "another node publishes /clock (a followme_sim sim started late?): two radios, two clocks"
            elif t > limit:
                reason = f"sim time limit {limit:.0f} s"
            if not reason and wall_timeout_s is not None and time.monotonic() - wall0 > wall_timeout_s:
                reason = f"wall timeout {wall_timeout_s:.0f} s"
            elif not reason and processes and any(c.poll() is not None for c in children):
                reason = "a node process exited"
            if reason and not done.done():
                if sim is not None:
                    sim.finished = True
                state["reason"] = reason
                done.set_result(reason)

        mon_node.create_timer(0.1, check, clock=Clock(clock_type=ClockType.STEADY_TIME))
        spin_to_end(executor, done, state, wall_timeout_s, notes)
        t_end = time.monotonic() + (1.0 if processes else 0.2)
        while time.monotonic() < t_end:
            executor.spin_once(timeout_sec=0.05)
        sim_time = now_sim()
        land_command = pilot_ended()
        collisions = list(sim.collisions) if sim is not None else []
        final_states, counters = monitor_outcome(monitor)
        vehicle_status = {k: dict(b.last_status or {}) for k, b in enumerate(bridges)}
        autopilot_speed: dict[int, float | None] = {}
        bridge_stats = {k: dict(b.core.stats) for k, b in enumerate(bridges)}
        if remote is not None:
            notes.append(f"pilot: {remote.overrides_sent} RC_CHANNELS_OVERRIDE sent to the master")
            if remote.failed:
                notes.append(f"pilot: {remote.failed}")
        if not simulated:   # did the autopilots keep the pace the clock assumed?
            speeds = [b.core.autopilot_speed() for b in bridges]
            known = [x for x in speeds if x is not None]
            if known:
                notes.append(f"autopilot speed {min(known):.2f}-{max(known):.2f}x real time (clock rtf {rtf:g})")
            autopilot_speed = {k: x for k, x in enumerate(speeds)}
    finally:
        if bar is not None:
            bar.close()
        notes.extend(stop_children(children, log_dir))
        if recorder is not None:
            recorder.close()
        for b in bridges:
            try:
                b.close()
            except Exception:
                pass
        if sim is not None:
            sim.close()
        tear_down(executor, nodes, [ctx])
    wall = time.monotonic() - wall0
    errors, window = None, None
    try:
        errors, window = errors_from_bag(bag)
    except ValueError as exc:
        notes.append(f"no σ/ε: {exc}")
    result = FlightResult(mission=mission, bag=bag, engine="ros-mavlink" + ("-processes" if processes else ""),
                          sim_time_s=sim_time, wall_time_s=wall, final_states=final_states, counters=counters,
                          collisions=collisions, errors=errors, follow_window_s=window, notes=notes,
                          land_command_s=land_command)
    result.vehicle_status = vehicle_status  # type: ignore[attr-defined]  # last vehicle_status per UAV
    result.bridge_stats = bridge_stats      # type: ignore[attr-defined]
    result.autopilot_speed = autopilot_speed  # type: ignore[attr-defined]  # autopilot s per wall s, per UAV
    return result


__all__ = ["run_mavlink", "MasterRemote", "replays_sticks"]
