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

The master's pilot: with a trace (``--trace``, or a scripted ``--pilot``) :class:`MasterRemote`
flies the master's autopilot as ArduSim's MasterRemote flew SITL: LOITER, arm, then the trace's
sticks as RC_CHANNELS_OVERRIDE at their recorded times, and LOITER → LAND when the pilot time is
up.  Without one, nobody overrides anything: the pilot (or the sim's own pilot) flies the master,
and the master node sends Land when its vehicle enters LAND (``land_on_vehicle_land``: the
pilot's LAND switch, which the bridge reports in vehicle_status).
"""
from __future__ import annotations

import math
import os
import pathlib
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from typing import Any

from followme_msgs_py.env import ensure_localhost_discovery
from followme_msgs_py.ros_runtime import load_params_file, overrides, params_for
from followme_sim.mission import Mission
from followme_sim.result import FlightResult

LAND_TIMEOUT_S = 240.0     # sim s after the pilot's time is up for every slave to land
SETUP_ALLOWANCE_S = 300.0  # sim s for hello / take-off / slots before the pilot starts
MASTER_LAND_WAIT_S = 60.0  # sim s to wait, once the slaves landed, for the master's vehicle to land
DISCOVERY_WAIT_S = 5.0     # wall s to look for a sim that already publishes /clock (DDS discovery takes ~3 s)
RC_SEND_PERIOD_S = 0.5     # RC_CHANNELS_OVERRIDE is repeated at least this often (RC_OVERRIDE_TIME 3 s)
COMMAND_RETRY_S = 1.0
ARM_TIMEOUT_S = 60.0
BRIDGE_NODE = "mavlink_bridge"


def _user_error(text: str) -> Exception:
    from .cli import UserError

    return UserError(text)


def replays_sticks(mission: Mission) -> bool:
    """Does the launcher fly the master from sticks?  With an explicit trace, or a scripted pilot."""
    return mission.trace is not None or mission.pilot not in ("sticks", "telemetry")


# ------------------------------------------------------------------------------ the master's pilot

class MasterRemote:
    """Replays a stick trace into the master's ArduCopter over MAVLink (what ArduSim's MasterRemote
    did with SITL), on the master bridge's link and on ``now()`` (sim or wall seconds).

    Phases: ``waiting`` → (:meth:`start`) ``loiter`` (DO_SET_MODE LOITER until the heartbeat shows
    it; low sticks held) → ``arming`` (arm until armed) → ``flying`` (sticks_at(t − t_armed) as
    RC_CHANNELS_OVERRIDE whenever they change and every ``RC_SEND_PERIOD_S``) → ``landing`` (the
    pilot time is up: DO_SET_MODE LAND until it shows, sticks released) → ``done``.
    """

    def __init__(self, bridge: Any, pilot: Any, duration_s: float, now: Callable[[], float],
                 log: Callable[[str, str], None]) -> None:
        from .mavlink.ardupilot import COPTER_MODES

        self.bridge, self.pilot, self.duration_s, self.now, self.log = bridge, pilot, float(duration_s), now, log
        self.loiter, self.land = COPTER_MODES["LOITER"], COPTER_MODES["LAND"]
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
        from pymavlink.dialects.v20 import ardupilotmega as mav2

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
        from pymavlink.dialects.v20 import ardupilotmega as mav2

        self._send(mav2.MAVLink_rc_channels_override_message(
            self.core.cfg.target_system, self.core.target_component or 1, 0, 0, 0, 0, 65535, 65535, 65535, 65535,
            *([0] * 10)))

    def _low_sticks(self) -> list[float]:
        first = [float(x) for x in self.pilot.sticks_at(0.0)]
        first[2] = min(first[2], 1500.0)  # never more than mid throttle before the replay starts
        return first

    def start(self) -> None:
        if self.phase == "waiting":
            self.phase = "loiter"
            self._deadline = self.now() + ARM_TIMEOUT_S
            self.log("info", "pilot: master to LOITER, arm, then the trace's sticks as RC_CHANNELS_OVERRIDE")

    def tick(self) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mav2

        t = self.now()
        core = self.core
        if self.phase in ("waiting", "done") or not core.link_ok:
            return
        if self.phase in ("loiter", "arming"):
            self._sticks(self._low_sticks(), t)
            if t > self._deadline:
                self.log("error", f"pilot: the master is not armed in LOITER after {ARM_TIMEOUT_S:g} s")
                self.phase = "done"
                return
        if self.phase == "loiter":
            if core.mode == self.loiter:
                self.phase = "arming"
                self._next_cmd = -math.inf
            elif t >= self._next_cmd:
                self._next_cmd = t + COMMAND_RETRY_S
                self._send(core.set_mode_msg(self.loiter))
        if self.phase == "arming":
            if core.armed and core.mode == self.loiter:
                self.phase = "flying"
                self.started_at = t
                self.log("info", f"pilot: master armed in LOITER at {t:.1f} s: replaying {self.duration_s:g} s "
                                 "of sticks")
            elif core.mode != self.loiter:
                self.phase = "loiter"
            elif t >= self._next_cmd:
                self._next_cmd = t + COMMAND_RETRY_S
                self._send(core.command_long(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1))
        if self.phase == "flying":
            assert self.started_at is not None
            tp = t - self.started_at
            if tp >= self.duration_s:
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
    from rclpy.node import Node

    return Node("mavlink_bridges", context=context, parameter_overrides=overrides({"use_sim_time": True}))


def _bridge_values(params: dict, k: int, url: str, mission: Mission) -> dict[str, Any]:
    from .mavlink.bridge_node import PARAMETERS

    vals: dict[str, Any] = {name: default for name, default, _ in PARAMETERS}
    vals["target_system"] = k + 1
    vals["origin"] = [float(x) for x in mission.origin]
    vals.update(params_for(params, BRIDGE_NODE, f"/uav{k}"))
    vals["uav_id"], vals["connection"] = k, url
    return vals


def _external_clock(node: Any, executor: Any, wait_s: float) -> bool:
    """Is some other node (a running ``followme_sim sim``) already publishing /clock?"""
    from followme_msgs_py import topics

    end = time.monotonic() + wait_s
    while time.monotonic() < end:
        if node.count_publishers(topics.CLOCK) > 0:
            return True
        executor.spin_once(timeout_sec=0.05)
    return False


def run_mavlink(mission: Mission, bag: str | os.PathLike, *, connect: Sequence[str] = (), processes: bool = False,
                rtf: float = 0.0, progress: bool = True, params_file: str | None = None,
                wall_timeout_s: float | None = None, clock_period: float = 0.1, probe: Any = None) -> FlightResult:
    """Fly ``mission`` with MAVLink vehicles (see the module doc), record ``bag``, return the result."""
    from .launch import (
        _Monitor,
        bag_topics,
        destroy_nodes,
        errors_from_bag,
        master_params,
        monitor_outcome,
        slave_params,
        spawn_protocol_nodes,
        spin_to_end,
        stop_children,
    )
    from .mavlink.connection import ConnectionError_, parse_url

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
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.task import Future

    from followme_msgs_py.ros_runtime import make_executor
    from followme_sim.sim_node import SimNode

    from .master_node import MasterNode
    from .mavlink.bridge_node import MavlinkBridge, config_from_parameters
    from .recorder_node import RecorderNode
    from .slave_node import SlaveNode

    bag = pathlib.Path(bag)
    wall0 = time.monotonic()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes: list = []
    children: list[subprocess.Popen] = []
    bridges: list = []
    log_dir = pathlib.Path(tempfile.mkdtemp(prefix="followme-mavlink-"))
    notes: list[str] = []
    recorder = sim = bar = None
    clock_now = {"t": 0.0}
    try:
        executor = make_executor(ctx)
        mon_node = rclpy.create_node("followme_launch", context=ctx)
        nodes.append(mon_node)
        executor.add_node(mon_node)
        # a sim serving the autopilots in this process was asked for: no need to look for another one
        external = not sim_p.get("mavlink", False) and _external_clock(mon_node, executor, DISCOVERY_WAIT_S)
        serve = False
        if external:
            if not connect:
                raise _user_error("a followme_sim sim is already running: give its vehicles with --connect")
            notes.append("radio medium and /clock: an already running followme_sim sim")
        else:
            serve = bool(sim_p.get("mavlink", False))
            if not serve and rtf <= 0:
                rtf = 1.0
                notes.append("rtf 1: the autopilots run in real time")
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
            sim = SimNode(mission=mission, context=ctx, parameter_overrides=overrides(sim_over))
            nodes.append(sim)
            if serve and not connect:
                connect = [sim.endpoints.url(k) for k in range(n)]
        # the bridges: one node, every bridge on it (absolute /uav{k}/ topics), stamps on sim time
        bnode = _bridge_host(ctx)
        nodes.append(bnode)

        def sim_clock() -> float:
            return bnode.get_clock().now().nanoseconds * 1e-9

        link_clock = sim_clock if (serve or external) else time.monotonic  # simulated autopilots: sim time
        for k, url in enumerate(connect):
            vals = _bridge_values(params, k, url, mission)
            cfg, url_k, period, src = config_from_parameters(vals.__getitem__)
            bridges.append(MavlinkBridge(bnode, cfg, url_k, poll_period_s=period, clock=link_clock,
                                         source_system=src))
            bnode.get_logger().info(f"uav{k}: bridge to {url_k} (system {cfg.target_system})")
        remote = None
        if replay:
            from followme_core.geodesy import MissionFrame
            from followme_sim.world import make_pilot

            pilot = make_pilot(mission, MissionFrame(*mission.origin))
            duration = float(mission.duration_s if mission.duration_s is not None else pilot.duration_s)
            from followme_msgs_py.ros_runtime import log_text

            lg = bnode.get_logger()
            remote = MasterRemote(bridges[0], pilot, duration, sim_clock, lambda level, text: log_text(lg, level, text))
            bnode.create_timer(0.05, remote.tick)
        rec_over = {**params_for(params, "recorder", "/"), "bag": str(bag), "topics": bag_topics(n), "regex": [""],
                    "use_sim_time": True}
        recorder = RecorderNode(context=ctx, parameter_overrides=overrides(rec_over))
        from followme_sim.batch import mission_record

        recorder.writer.write_mission(mission_record(mission, "ros"))
        nodes.append(recorder)
        monitor = _Monitor(mon_node, n)
        monitor.attach()
        from rosgraph_msgs.msg import Clock as ClockMsg
        from std_msgs.msg import String

        from followme_msgs_py import qos, topics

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
        if processes:
            children.extend(spawn_protocol_nodes(mission, params_file, log_dir))
        else:
            mp = {**params_for(params, "master", "/uav0"), **master_params(mission)}
            nodes.append(MasterNode(context=ctx, parameter_overrides=overrides(mp)))
            for i in range(1, n):
                sp = {**params_for(params, "slave", f"/uav{i}"), **slave_params(mission, i)}
                nodes.append(SlaveNode(uav_id=i, context=ctx, parameter_overrides=overrides(sp)))
        if probe is not None:
            nodes.append(probe(ctx))
        for nd in nodes[1:]:
            executor.add_node(nd)

        pilot_len = float(mission.duration_s) if mission.duration_s is not None else (
            remote.duration_s if remote is not None else (sim.pilot_length_s if sim is not None else 600.0))
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=round(pilot_len + 60.0), unit="sim s", desc=f"MAVLink flight ({n} UAVs)", leave=False)
        done = Future()
        state: dict[str, Any] = {"reason": "", "slaves_landed_at": None}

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
            if monitor.all_landed():
                if state["slaves_landed_at"] is None:
                    state["slaves_landed_at"] = t
                if master_down() or t - state["slaves_landed_at"] > MASTER_LAND_WAIT_S:
                    reason = "all slaves landed"
                    if not master_down():
                        notes.append("the master's vehicle had not landed")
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
        collisions = list(sim.collisions) if sim is not None else []
        final_states, counters = monitor_outcome(monitor)
        vehicle_status = {k: dict(b.last_status or {}) for k, b in enumerate(bridges)}
        bridge_stats = {k: dict(b.core.stats) for k, b in enumerate(bridges)}
        if remote is not None:
            notes.append(f"pilot: {remote.overrides_sent} RC_CHANNELS_OVERRIDE sent to the master")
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
        destroy_nodes(nodes)
        ctx.try_shutdown()
    wall = time.monotonic() - wall0
    errors, window = None, None
    try:
        errors, window = errors_from_bag(bag)
    except ValueError as exc:
        notes.append(f"no σ/ε: {exc}")
    result = FlightResult(mission=mission, bag=bag, engine="ros-mavlink" + ("-processes" if processes else ""),
                          sim_time_s=sim_time, wall_time_s=wall, final_states=final_states, counters=counters,
                          collisions=collisions, errors=errors, follow_window_s=window, notes=notes)
    result.vehicle_status = vehicle_status  # type: ignore[attr-defined]  # last vehicle_status per UAV
    result.bridge_stats = bridge_stats      # type: ignore[attr-defined]
    return result


__all__ = ["run_mavlink", "MasterRemote", "replays_sticks"]
