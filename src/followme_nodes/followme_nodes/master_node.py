"""The master node: ROS callbacks → :class:`followme_core.protocol.MasterMachine` events, its
actions → publishes.  No protocol logic lives here.

Namespace ``/uav{id}`` (default ``/uav0``), node name ``master``.  It never flies its own vehicle:
it only reads ``odom`` and ``vehicle_status``.

Topics (relative, so a namespace and remaps place them):

* sub ``odom`` (nav_msgs/Odometry, raw CDR) → VehicleReady (first one) and VehicleState;
* sub ``vehicle_status`` (String JSON) → VehicleLanded when the vehicle enters LAND or RTL (the
  pilot's switch; in simulation the sim node switches the master to LAND when the pilot trace
  ends); its armed and landed flags go with each VehicleState, from which the master machine sees
  a touch-down after flying or a disarm (the pilot landed with the sticks).  Either way the
  machine lands the swarm — parameter ``land_on_vehicle_land``;
* sub ``protocol_rx`` (UInt8MultiArray) → Received once its tag verifies with the swarm key
  (``key_file``) and it is fresh (stamp within ``max_age_s``, sequence inside the anti-replay window,
  current epoch); refused frames are counted by reason and dropped (``insecure:=true``: no tags);
* sub ``~/land``, ``~/setup``, ``~/start``, ``~/proceed`` (std_msgs/Empty) → the operator's buttons;
* parameters ``formation`` / ``distance_m`` / ``custom_offsets_m`` set on the running node (``ros2
  param set``, ``followme formation set``) → OperatorReform: before setup they replace the
  formation, in Follow me the swarm moves to the new one (refused with the reason otherwise);
* pub ``protocol_tx`` (UInt8MultiArray) ← Send; ``fm_state`` (String, latched) ← StateChanged;
  ``~/counters`` (String JSON, latched) ← the machine's counters plus ``dropped_frames``;
  ``formation`` (String JSON, latched) ← the formation flown: ``revision``, ``formation``,
  ``distance_m``, ``slots`` (slave id per slot, null for a free one) and ``lost`` (slaves reported
  lost: no Status for ``status_timeout_s``, or a Status saying that they are landing).

Parameters: :data:`PARAMETERS` (turned into the core's MasterConfig by :func:`master_config`).

Real swarm: ``protocol_tx:=/followme/downlink protocol_rx:=/followme/uplink``.
"""
from __future__ import annotations

import json
from typing import Any

from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from std_msgs.msg import Empty, String, UInt8MultiArray

from followme_core.governor import GovernorConfig, SlaveLimits
from followme_core.protocol import (
    FormationChanged,
    LimitPilot,
    Log,
    MasterConfig,
    MasterMachine,
    MissingSlaves,
    OperatorLand,
    OperatorProceed,
    OperatorReform,
    OperatorSetup,
    OperatorStart,
    Received,
    Send,
    SlaveLost,
    StateChanged,
    Tick,
    VehicleFault,
    VehicleLanded,
)
from followme_core.protocol.admission import DEFAULT_MAX_AGE_S, DEFAULT_WINDOW, Admission
from followme_msgs_py import qos, topics
from followme_msgs_py.auth import VERIFY_REASONS, Refused, Signer, Verifier, link_key
from followme_msgs_py.bag.cdr import encode_string, encode_uint8_multiarray
from followme_msgs_py.carrier import carrier_payload
from followme_msgs_py.codec import encode
from followme_msgs_py.ros_runtime import Param, config_fields, declare_parameters, log_text, node_main, parameters_of
from followme_msgs_py.vehicle_io import VehicleStatus, odometry_events

from .clock_ticks import NodeTime

_D = MasterConfig()
PARAMETERS: tuple[Param, ...] = (
    Param("uav_id", 0, "this UAV's id (the master is conventionally 0)", field="uav_id"),
    Param("formation", _D.formation, "formation: linear, matrix, circle or custom", field="formation"),
    Param("distance_m", _D.distance_m, "formation distance d between neighbours, m", field="distance_m"),
    Param("altitude_m", _D.altitude_m, "the slaves' take-off / flight altitude, m above the origin",
          field="altitude_m"),
    Param("follow_altitude_m", 0.0, "master altitude at which Follow me starts, m (0: 90 % of altitude_m)",
          field="follow_altitude_m", none=0.0),
    Param("period_s", _D.period_s, "Coordinates broadcast period, s", field="period_s"),
    Param("setup_period_s", _D.setup_period_s, "TakeOff repeat period, s", field="setup_period_s"),
    Param("land_period_s", _D.land_period_s, "Land repeat period, s", field="land_period_s"),
    Param("land_repeats", _D.land_repeats, "how many times Land is sent", field="land_repeats"),
    Param("slave_timeout_s", _D.slave_timeout_s, "a slave silent this long during setup is reported missing, s",
          field="slave_timeout_s"),
    Param("auto_setup", False, "start the setup by itself (once expected_slaves said Hello, or after "
          "discovery_timeout_s); off: wait for ~/setup", field="auto_setup"),
    Param("expected_slaves", 0, "with auto_setup: start the setup once this many slaves said Hello (0: no count)",
          field="expected_slaves", none=0),
    Param("discovery_timeout_s", 0.0, "with auto_setup: go on with the slaves heard after this long, s "
          "(0: wait for expected_slaves)", field="discovery_timeout_s", none=0.0),
    Param("auto_start", _D.auto_start, "start Taking off as soon as every slave is Ready", field="auto_start"),
    Param("origin", [0.0, 0.0, 0.0], "mission origin WGS84 [lat deg, lon deg, alt m]", field="origin"),
    Param("custom_offsets_m", [], "custom formation: flat [x0, y0, x1, y1, ...] body offsets (x right, "
          "y forward), m", field="custom_offsets", array_of=float),
    Param("send_motion", _D.send_motion, "Coordinates carry the master's filtered acceleration and yaw rate "
          "(what the formation law uses)", field="send_motion"),
    Param("early_update_m", 0.0, "send Coordinates early once the slaves' extrapolation is this far off, m "
          "(0: never)", field="update_threshold_m", none=0.0),
    Param("transient_repeat_s", 0.0, "repeat a Coordinates sent early or while accelerating this much later, s "
          "(0: never)", field="transient_repeat_s", none=0.0),
    Param("climb_coordinates", _D.climb_coordinates, "send Coordinates from lift-off, while the master climbs "
          "to the follow altitude (the waiting slaves take their places about its heading)",
          field="climb_coordinates"),
    Param("transient_accel_mps2", _D.transient_accel_mps2, "the master's horizontal acceleration from which a "
          "Coordinates is a transient one, m/s²", field="transient_accel_mps2"),
    Param("status_timeout_s", 0.0, "in Follow me, report a slave lost after this long without its Status, s "
          "(0: never; the slaves need status_period_s)", field="status_timeout_s", none=0.0),
    Param("accept_joins", _D.accept_joins, "give a slave that says Hello in Follow me a free slot",
          field="accept_joins"),
    Param("reform_speed_mps", _D.reform_speed_mps, "formation change: peak horizontal speed of a slot move, m/s",
          field="reform_speed_mps"),
    Param("reform_climb_mps", _D.reform_climb_mps, "formation change: peak vertical speed to and from a "
          "crossing layer, m/s", field="reform_climb_mps"),
    Param("governor", False, "bound the pilot to what the formation can follow (cmd/params)"),
    Param("governor_slave_speed_mps", 10.0, "governor: the slaves' speed (WPNAV_SPEED), m/s"),
    Param("governor_slave_accel_mps2", 2.5, "governor: the slaves' acceleration (WPNAV_ACCEL), m/s²"),
    Param("governor_max_speed_mps", 5.0, "governor: the master's own speed limit (LOIT_SPEED), m/s"),
    Param("tick_period_s", 0.05, "how often time is passed to the state machine (Tick), s"),
    Param("land_on_vehicle_land", _D.land_on_vehicle_land, "land the swarm when the master's vehicle comes "
          "down: LAND or RTL mode, touch-down after flying, or disarm", field="land_on_vehicle_land"),
    Param("key_file", "", "swarm key file (followme keys new FILE; mode 0600)"),
    Param("insecure", False, "no authentication: frames neither signed nor verified"),
    Param("max_age_s", DEFAULT_MAX_AGE_S, "refuse an uplink message stamped further than this from now, s"),
    Param("replay_window", DEFAULT_WINDOW, "anti-replay window, sequence numbers (count)"),
)


def master_config(values: dict[str, Any]) -> MasterConfig:
    """The core's MasterConfig from the declared parameter values of :data:`PARAMETERS`."""
    f = config_fields(PARAMETERS, values)
    flat = [float(v) for v in f["custom_offsets"]]
    f["custom_offsets"] = tuple((flat[i], flat[i + 1]) for i in range(0, len(flat) - 1, 2))
    f["origin"] = tuple(float(x) for x in f["origin"])
    if values["governor"]:
        f["governor"] = GovernorConfig(slave=SlaveLimits(float(values["governor_slave_speed_mps"]),
                                                         float(values["governor_slave_accel_mps2"])),
                                       max_speed_mps=float(values["governor_max_speed_mps"]))
    return MasterConfig(**f)


def master_parameters(fields: dict[str, Any]) -> dict[str, Any]:
    """Parameter values for some MasterConfig ``fields`` (e.g. :meth:`followme_sim.mission.Mission.master_fields`)."""
    fields = dict(fields)
    flat = [float(c) for off in fields.pop("custom_offsets", ()) for c in off]
    if flat:  # none: the declared (typed) empty default; an empty override would have no type
        fields["custom_offsets"] = flat
    out = parameters_of(PARAMETERS, fields)
    if "governor" in fields:
        g = fields["governor"]
        out["governor"] = g is not None
        if g is not None:
            out.update(governor_slave_speed_mps=float(g.slave.speed_mps),
                       governor_slave_accel_mps2=float(g.slave.accel_mps2),
                       governor_max_speed_mps=float(g.max_speed_mps))
    return out


class MasterNode(Node):
    def __init__(self, *, node_name: str = "master", namespace: str | None = None, tap=None, **kwargs) -> None:
        """``tap(topic, cdr)``: called with every ``fm_state`` and ``formation`` published (an in-process recorder)."""
        super().__init__(node_name, namespace=namespace or "/uav0", **kwargs)
        self.tap = tap
        values = declare_parameters(self, PARAMETERS)
        self._time = NodeTime(self.get_clock())  # between the steps of a stepped /clock
        tick = float(values["tick_period_s"])
        self._verifier = Verifier(link_key(str(values["key_file"]), bool(values["insecure"])))
        self._encode = Signer(self._verifier.key).encode if self._verifier.secure else encode
        self.admission = Admission(float(values["max_age_s"]), int(values["replay_window"]), counters={})
        self.refused = dict.fromkeys(VERIFY_REASONS, 0)
        if not self._verifier.secure:
            self.get_logger().warning("INSECURE: protocol frames are neither signed nor verified")
        self.config = master_config(values)
        self.machine = MasterMachine(self.config)
        self._params_pub = self.create_publisher(String, topics.CMD_PARAMS, qos.COMMAND_QOS)
        self._fm_state_topic = self.resolve_topic_name(topics.FM_STATE)
        self.dropped_frames = 0
        self._status: VehicleStatus | None = None
        self._ready_sent = False
        self._tx = self.create_publisher(UInt8MultiArray, topics.PROTOCOL_TX, qos.PROTOCOL_QOS)
        self._state_pub = self.create_publisher(String, topics.FM_STATE, qos.FM_STATE_QOS)
        self._counters_pub = self.create_publisher(String, "~/counters", qos.ORIGIN_QOS)
        self._formation_pub = self.create_publisher(String, topics.FORMATION, qos.FM_STATE_QOS)
        self._formation_topic = self.resolve_topic_name(topics.FORMATION)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_subscription(Odometry, topics.ODOM, self._on_odom, qos.STATE_QOS, raw=True)
        self.create_subscription(String, topics.VEHICLE_STATUS, self._on_status, qos.STATE_QOS)
        # Every slave's Hello/Ready can arrive in one burst: PROTOCOL_QOS with its depth raised to the
        # swarm size, else a keep-last-10 history drops all but 10 of them (the same 10 every time).
        rx_qos = qos.uplink_rx_qos(self.config.expected_slaves or 0)
        self.create_subscription(UInt8MultiArray, topics.PROTOCOL_RX, self._on_rx, rx_qos, raw=True)
        for name, event in (("~/land", OperatorLand), ("~/setup", OperatorSetup), ("~/start", OperatorStart),
                            ("~/proceed", OperatorProceed)):
            self.create_subscription(Empty, name, lambda _m, ev=event: self._handle(ev(now=self._now())),
                                     qos.COMMAND_QOS)
        self.create_timer(float(tick), lambda: self._handle(Tick(now=self._now())))
        self._publish_state(self.machine.state.value)
        self.publish_formation()

    # --- plumbing -----------------------------------------------------------------------------
    def _now(self) -> float:
        return self._time.now_s()

    def _publish_state(self, state: str) -> None:
        data = encode_string(state)
        self._state_pub.publish(data)
        if self.tap is not None:
            self.tap(self._fm_state_topic, data)
        self.publish_counters()

    def publish_counters(self) -> None:
        c = dict(self.counters, state=self.machine.state.value)
        self._counters_pub.publish(String(data=json.dumps(c)))

    def _handle(self, event) -> None:
        self._carry_out(self.machine.handle(event))

    def _carry_out(self, actions: list) -> None:
        for a in actions:
            if isinstance(a, Send):
                self._tx.publish(encode_uint8_multiarray(self._encode(a.msg)))
            elif isinstance(a, StateChanged):
                self.get_logger().info(f"{a.old} → {a.new} at {a.now:.2f} s")
                self._publish_state(a.new)
            elif isinstance(a, MissingSlaves):
                self.get_logger().warning(f"slaves not answering: {list(a.ids)}")
            elif isinstance(a, (SlaveLost, FormationChanged)):
                self.publish_formation()
                self.publish_counters()
            elif isinstance(a, Log):
                log_text(self.get_logger(), a.level, a.text)
            elif isinstance(a, LimitPilot):  # the governor's bounds, for the vehicle interface to set
                self._params_pub.publish(String(data=json.dumps(a.params)))
            else:  # the master never flies its vehicle
                self.get_logger().debug(f"ignoring vehicle action {a}")

    def publish_formation(self) -> None:
        data = encode_string(json.dumps(self.machine.formation_report()))
        self._formation_pub.publish(data)
        if self.tap is not None:
            self.tap(self._formation_topic, data)

    def _on_set_parameters(self, params) -> SetParametersResult:
        """A formation or distance set on the running node: the operator's formation change."""
        new = {p.name: p.value for p in params}
        if not new.keys() & {"formation", "distance_m", "custom_offsets_m"}:
            return SetParametersResult(successful=True)
        m = self.machine
        kind_now, distance_now = m.current_formation
        kind = str(new.get("formation", kind_now))
        distance = float(new.get("distance_m", distance_now))
        flat = [float(x) for x in new.get("custom_offsets_m", [])]
        custom = tuple((flat[i], flat[i + 1]) for i in range(0, len(flat) - 1, 2))
        actions = m.handle(OperatorReform(now=self._now(), formation=kind, distance_m=distance, custom_offsets=custom))
        refused = next((a.text for a in actions if isinstance(a, Log) and a.level in ("error", "warn")), None)
        self._carry_out(actions)
        if refused is None:
            self.publish_formation()
        # a refused change leaves the parameters as they were (the reason goes back to the caller)
        return SetParametersResult(successful=refused is None, reason=refused or "")

    # --- callbacks ----------------------------------------------------------------------------
    def _on_odom(self, data: bytes) -> None:
        for event in odometry_events(data, self._now(), self._ready_sent, self._status, self.get_logger()):
            self._ready_sent = True
            self._handle(event)

    def _on_status(self, msg: String) -> None:
        try:
            st = VehicleStatus.from_json(msg.data)
        except (ValueError, TypeError, AttributeError):
            return
        prev = self._status
        self._status = st
        if prev is not None and prev.link_ok and not st.link_ok:
            self._handle(VehicleFault(now=self._now(), reason="vehicle link lost"))
        if self.config.land_on_vehicle_land and entered_landing_mode(prev, st):
            self._handle(VehicleLanded(now=self._now(), reason=f"{st.mode} mode"))

    @property
    def counters(self) -> dict:
        """The machine's counters, the refused frames by reason and their total ``dropped_frames``."""
        return dict(self.machine.counters, **self.refused, **self.admission.counters,
                    dropped_frames=self.dropped_frames)

    def _on_rx(self, data: bytes) -> None:
        try:
            opened = self._verifier.open(carrier_payload(data))
        except Refused as exc:
            self._refuse(exc.reason)
            return
        except Exception:  # not even a valid carrier: still a counted drop, never a crash
            self._refuse("malformed")
            return
        msg, now = opened.msg, self._now()
        if opened.epoch is not None and self.admission.check(msg.sender, msg.seq, msg.stamp, opened.epoch, now):
            return  # counted by reason in the admission's counters
        self._handle(Received(now=now, msg=msg, epoch=opened.epoch))

    def _refuse(self, reason: str) -> None:
        self.refused[reason] += 1
        self.dropped_frames += 1


def entered_landing_mode(prev: VehicleStatus | None, st: VehicleStatus) -> bool:
    """Whether the vehicle just switched to LAND or RTL (a touch-down or a disarm is the master
    machine's to see, from its VehicleState)."""
    return st.mode in ("LAND", "RTL") and (prev is None or prev.mode != st.mode)


def main(argv=None) -> int:
    return node_main(lambda **kw: MasterNode(**kw), argv)


if __name__ == "__main__":
    raise SystemExit(main())
