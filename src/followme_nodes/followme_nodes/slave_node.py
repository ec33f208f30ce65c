"""The slave node: one per follower, namespace ``/uav{uav_id}``, node name ``slave``.

ROS callbacks → :class:`followme_core.protocol.SlaveMachine` events; its actions → publishes on
the vehicle interface (:mod:`followme_msgs_py.topics`).  Each setpoint is sent at once, inside the
``protocol_rx`` callback that delivered the Coordinates (the paper's SlaveListener).

* sub ``odom`` (raw CDR) → VehicleReady (first one), VehicleState; ``vehicle_status`` (JSON) gives
  landed / armed; ``protocol_rx`` → Received once its tag verifies with the swarm key (``key_file``;
  refused frames are counted by reason: ``malformed``, ``unsigned``, ``bad_tag``, and their total in
  ``dropped_frames``; never a crash); ``insecure:=true`` neither signs nor verifies;
* pub ``setpoint`` ← GoTo; ``cmd/arm`` ← Arm; ``cmd/takeoff`` ← TakeOffTo; ``cmd/land`` ← LandNow;
  ``cmd/mode`` ← Hold (BRAKE) / ReturnToLaunch (RTL); ``protocol_tx`` ← Send;
  ``fm_state`` (latched) ← StateChanged; ``~/counters`` (JSON, latched) on every state change and
  every ``counters_period`` s: the machine's counters (``coordinates_missed`` …) + ``dropped_frames``.

The follower itself is a :class:`SlaveUnit` (machine + endpoints on a given node), so one node can
host many of them with the same per-vehicle topics (:class:`followme_nodes.slave_group.SlaveGroupNode`).

Real swarm: ``protocol_tx:=/followme/uplink protocol_rx:=/followme/downlink``.
"""
from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

from nav_msgs.msg import Odometry
from rclpy.node import Node
from std_msgs.msg import Bool, Empty, Float64, String, UInt8MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

from followme_core.protocol import (
    Arm,
    GoTo,
    Hold,
    LandNow,
    Log,
    Received,
    ReturnToLaunch,
    Send,
    SlaveConfig,
    SlaveMachine,
    StateChanged,
    TakeOffTo,
    Tick,
    VehicleFault,
)
from followme_msgs_py import qos, topics
from followme_msgs_py.auth import VERIFY_REASONS, Refused, Signer, Verifier, link_key
from followme_msgs_py.bag.cdr import encode_string, encode_uint8_multiarray
from followme_msgs_py.carrier import carrier_payload
from followme_msgs_py.codec import encode
from followme_msgs_py.ros_runtime import Param, config_fields, declare_parameters, log_text, node_main, parameters_of
from followme_msgs_py.vehicle_io import VehicleStatus, odometry_events, setpoint_cdr
from followme_sim.mission import control_law

from .clock_ticks import NodeTime

_D = SlaveConfig(uav_id=1)
UAV_ID = Param("uav_id", 0, "this UAV's id (1..65535), required")
# every follower parameter but uav_id (a SlaveGroupNode hosts many followers with one set of them)
PARAMETERS: tuple[Param, ...] = (
    Param("controller", "paper", "follower control law: paper, predictive or formation (recommended)",
          field="controller"),
    Param("lead_time_s", 0.0, "predictive and formation laws: extra prediction horizon, s", field="lead_time_s"),
    Param("hello_period_s", _D.hello_period_s, "Hello repeat period, s", field="hello_period_s"),
    Param("ready_period_s", _D.ready_period_s, "Ready repeat period, s", field="ready_period_s"),
    Param("link_timeout_s", _D.link_timeout_s, "no Coordinates this long → hold (link lost), s",
          field="link_timeout_s"),
    Param("abort_timeout_s", _D.abort_timeout_s, "link lost this long → abort action, s", field="abort_timeout_s"),
    Param("abort_action", _D.abort_action, "after abort_timeout_s: land, rtl or hold", field="abort_action"),
    Param("slot_tolerance_m", _D.slot_tolerance_m, "horizontal slot reach tolerance, m", field="slot_tolerance_m"),
    Param("altitude_tolerance_m", _D.altitude_tolerance_m, "altitude reach tolerance, m",
          field="altitude_tolerance_m"),
    Param("resend_period_s", 0.0, "re-evaluate the control law between Coordinates this often, s "
          "(0: the law's own period, none for paper and predictive)", field="resend_period_s", none=0.0),
    Param("max_age_s", _D.max_age_s, "refuse a master message stamped further than this from now, s",
          field="max_age_s"),
    Param("replay_window", _D.replay_window, "anti-replay window, sequence numbers (count)", field="replay_window"),
    Param("status_period_s", 0.0, "broadcast a Status (position, velocity, state) this often in flight, s "
          "(0: never, the paper's silent slave)", field="status_period_s", none=0.0),
    Param("follow_altitude_m", 0.0, "the master's follow altitude when it sends Coordinates while it climbs: one "
          "from below it places this slave horizontally, at its flight altitude (0: every Coordinates starts "
          "Following), m", field="follow_altitude_m", none=0.0),
    Param("separation_fraction", 0.0, "keep the target this × the formation distance from every other slave "
          "heard (their Status; 0: no slave-to-slave guard), ratio", field="separation_fraction", none=0.0),
    Param("transit_speed_mps", _D.transit_speed_mps, "joining late: peak horizontal speed into the slot, m/s",
          field="transit_speed_mps"),
    Param("transit_climb_mps", _D.transit_climb_mps, "joining late: peak vertical speed to and from the "
          "crossing layer, m/s", field="transit_climb_mps"),
    Param("tick_period_s", 0.1, "how often time is passed to the state machine (Tick), s"),
    Param("counters_period_s", 1.0, "how often ~/counters is republished, s"),
    Param("key_file", "", "swarm key file (followme keys new FILE; mode 0600)"),
    Param("insecure", False, "no authentication: frames neither signed nor verified"),
)


def make_slave_machine(uav_id: int, values: dict[str, Any]) -> SlaveMachine:
    """The core machine of follower ``uav_id`` (its SlaveConfig and control law) from the declared
    values of :data:`PARAMETERS`."""
    f = config_fields(PARAMETERS, values)
    law = control_law(str(f.pop("controller")), float(f.pop("lead_time_s")))
    if f["resend_period_s"] is None:  # 0: the law's own period (the formation law re-evaluates between messages)
        f["resend_period_s"] = getattr(law, "resend_period_s", None)
    return SlaveMachine(SlaveConfig(uav_id=int(uav_id), **f), law=law)


def slave_parameters(fields: dict[str, Any]) -> dict[str, Any]:
    """Parameter values for some follower settings (e.g. :meth:`followme_sim.mission.Mission.slave_fields`)."""
    return parameters_of(PARAMETERS, fields)


def make_verifier(values: dict[str, Any]) -> Verifier:
    """The frame verifier of the parameter values (the key loaded once; shared by the followers of
    one node, whose cache then opens each broadcast once: decoding a TakeOff, which validates every
    slave id, once per follower would cost N² at setup)."""
    return Verifier(link_key(str(values["key_file"]), bool(values["insecure"])))


class SlaveUnit:
    """One follower: its SlaveMachine and its endpoints, created on ``node``.

    ``ns``: "" → topic names relative to the node's namespace (a :class:`SlaveNode`), else the
    vehicle's namespace ``/uav{id}`` (a node hosting many followers).  ``counters_topic=False``:
    no ``counters`` publisher (whoever runs the unit reads :attr:`counters`).  ``tap(topic, cdr)``:
    called with every ``fm_state`` published (an in-process recorder).  ``log_transitions``: state
    changes logged (else not: the ``fm_state`` topic has them).  ``verifier``: the frame
    verifier (:func:`make_verifier`, shared by the followers of one node).
    """

    def __init__(self, node, uav_id: int, values: dict[str, Any], *, ns: str = "", counters_topic: bool = True,
                 tap: Callable[[str, bytes], None] | None = None, log_transitions: bool = True,
                 verifier: Verifier | None = None) -> None:
        self.node = node
        self.uav_id = int(uav_id)
        self.machine = make_slave_machine(self.uav_id, values)
        self.config = self.machine.config
        self.tick_period = float(values["tick_period_s"])
        self.counters_period = float(values["counters_period_s"])
        self.dropped_frames = 0
        self.refused = dict.fromkeys(VERIFY_REASONS, 0)
        self.setpoints_sent = 0
        self._status: VehicleStatus | None = None
        self._ready_sent = False
        self._time = NodeTime(node.get_clock())  # between the steps of a stepped /clock
        self._logger = node.get_logger() if not ns else node.get_logger().get_child(ns.strip("/"))
        self._log_transitions = log_transitions
        self.tap = tap
        self._verifier = verifier or make_verifier(values)
        self._encode = Signer(self._verifier.key).encode if self._verifier.secure else encode
        p = f"{ns}/" if ns else ""
        self.fm_state_topic = node.resolve_topic_name(p + topics.FM_STATE)
        self._tx = node.create_publisher(UInt8MultiArray, p + topics.PROTOCOL_TX, qos.PROTOCOL_QOS)
        self._sp = node.create_publisher(MultiDOFJointTrajectory, p + topics.SETPOINT, qos.SETPOINT_QOS)
        self._arm = node.create_publisher(Bool, p + topics.CMD_ARM, qos.COMMAND_QOS)
        self._takeoff = node.create_publisher(Float64, p + topics.CMD_TAKEOFF, qos.COMMAND_QOS)
        self._land = node.create_publisher(Empty, p + topics.CMD_LAND, qos.COMMAND_QOS)
        self._mode = node.create_publisher(String, p + topics.CMD_MODE, qos.COMMAND_QOS)
        self._state_pub = node.create_publisher(String, p + topics.FM_STATE, qos.FM_STATE_QOS)
        self._counters_pub = (node.create_publisher(String, f"{ns}/slave/counters" if ns else "~/counters",
                                                    qos.ORIGIN_QOS) if counters_topic else None)
        node.create_subscription(Odometry, p + topics.ODOM, self._on_odom, qos.STATE_QOS, raw=True)
        node.create_subscription(String, p + topics.VEHICLE_STATUS, self._on_status, qos.STATE_QOS)
        node.create_subscription(UInt8MultiArray, p + topics.PROTOCOL_RX, self._on_rx, qos.DOWNLINK_RX_QOS, raw=True)
        self._publish_state(self.machine.state.value)

    def _now(self) -> float:
        return self._time.now_s()

    @property
    def counters(self) -> dict:
        return dict(self.machine.counters, **self.refused, dropped_frames=self.dropped_frames,
                    setpoints_sent=self.setpoints_sent)

    def tick(self, now: float | None = None) -> None:
        """Pass the time to the machine (a Tick), skipped while no deadline of the machine is due:
        a Tick before ``next_deadline()`` produces nothing (the core's scheduling hint).  ``now``:
        this node's clock time, if the caller already read it (a shared driver of many units)."""
        if now is None:
            now = self._now()
        if now >= self.machine.next_deadline() - 1e-6:
            self._handle(Tick(now=now))

    def publish_counters(self) -> None:
        if self._counters_pub is not None:
            self._counters_pub.publish(String(data=json.dumps(dict(self.counters, state=self.machine.state.value))))

    def _publish_state(self, state: str) -> None:
        data = encode_string(state)
        self._state_pub.publish(data)
        if self.tap is not None:
            self.tap(self.fm_state_topic, data)
        self.publish_counters()

    def _handle(self, event) -> None:
        for a in self.machine.handle(event):
            if isinstance(a, GoTo):
                self._sp.publish(setpoint_cdr(event.now, a.setpoint))
                self.setpoints_sent += 1
            elif isinstance(a, Send):
                self._tx.publish(encode_uint8_multiarray(self._encode(a.msg)))
            elif isinstance(a, StateChanged):
                if self._log_transitions:
                    self._logger.info(f"{a.old} → {a.new} at {a.now:.2f} s")
                self._publish_state(a.new)
            elif isinstance(a, Arm):
                self._arm.publish(Bool(data=True))
            elif isinstance(a, TakeOffTo):
                self._takeoff.publish(Float64(data=float(a.altitude_m)))
            elif isinstance(a, LandNow):
                self._land.publish(Empty())
            elif isinstance(a, Hold):
                self._mode.publish(String(data="BRAKE"))
            elif isinstance(a, ReturnToLaunch):
                self._mode.publish(String(data="RTL"))
            elif isinstance(a, Log):
                log_text(self._logger, a.level, a.text)

    # --- callbacks ----------------------------------------------------------------------------
    def _on_odom(self, data: bytes) -> None:
        if self._ready_sent and not self.machine.needs_vehicle_state:
            return  # a VehicleState would change nothing in this state: skip decoding it
        for event in odometry_events(data, self._now(), self._ready_sent, self._status, self._logger):
            self._ready_sent = True
            self._handle(event)

    def _on_status(self, msg: String) -> None:
        try:
            st = VehicleStatus.from_json(msg.data)
        except (ValueError, TypeError, AttributeError):
            return
        # a fault is losing a link that was up: an autopilot bridge reports link_ok false until the
        # first heartbeat, and that must not fault a follower that has not started yet
        if not st.link_ok and self._status is not None and self._status.link_ok:
            self._handle(VehicleFault(now=self._now(), reason="vehicle link lost"))
        self._status = st

    def _on_rx(self, data: bytes) -> None:
        try:
            opened = self._verifier.open(carrier_payload(data))
        except Refused as exc:
            self._refuse(exc.reason)
            return
        except Exception:  # not even a valid carrier: still a counted drop, never a crash
            self._refuse("malformed")
            return
        self._handle(Received(now=self._now(), msg=opened.msg, epoch=opened.epoch))

    def _refuse(self, reason: str) -> None:
        self.refused[reason] += 1
        self.dropped_frames += 1


class SlaveNode(Node):
    def __init__(self, *, uav_id: int | None = None, node_name: str = "slave", namespace: str | None = None,
                 own_timers: bool = True, tap: Callable[[str, bytes], None] | None = None, **kwargs) -> None:
        """``own_timers=False``: no Tick / counters timers; whoever runs the node calls :meth:`tick`
        every ``tick_period`` and :meth:`publish_counters` every ``counters_period``.  ``tap``: see
        :class:`SlaveUnit`."""
        # the namespace follows uav_id; uav_id may come from parameter overrides / --ros-args
        super().__init__(node_name, namespace=namespace or (f"/uav{uav_id}" if uav_id is not None else None),
                         **kwargs)
        values = declare_parameters(self, (UAV_ID, *PARAMETERS), {"uav_id": int(uav_id or 0)})
        uid = int(values["uav_id"])
        if uid < 1:
            raise ValueError("slave: parameter uav_id must be ≥ 1 (e.g. -p uav_id:=3 -r __ns:=/uav3)")
        self.unit = SlaveUnit(self, int(uid), values, tap=tap)
        self.uav_id = self.unit.uav_id
        self.config = self.unit.config
        self.machine = self.unit.machine
        self.tick_period = self.unit.tick_period
        self.counters_period = self.unit.counters_period
        self.tick = self.unit.tick
        self.publish_counters = self.unit.publish_counters
        if own_timers:
            self.create_timer(self.tick_period, self.tick)
            self.create_timer(self.counters_period, self.publish_counters)

    @property
    def counters(self) -> dict:
        return self.unit.counters

    @property
    def dropped_frames(self) -> int:
        return self.unit.dropped_frames

    @property
    def setpoints_sent(self) -> int:
        return self.unit.setpoints_sent


def main(argv=None) -> int:
    return node_main(lambda **kw: SlaveNode(**kw), argv)


if __name__ == "__main__":
    raise SystemExit(main())
