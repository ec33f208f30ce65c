"""The master node: ROS callbacks → :class:`followme_core.protocol.MasterMachine` events, its
actions → publishes.  No protocol logic lives here.

Namespace ``/uav{id}`` (default ``/uav0``), node name ``master``.  It never flies its own vehicle:
it only reads ``odom`` and ``vehicle_status``.

Topics (relative, so a namespace and remaps place them):

* sub ``odom`` (nav_msgs/Odometry, raw CDR) → VehicleReady (first one) and VehicleState;
* sub ``vehicle_status`` (String JSON) → VehicleLanded when the vehicle comes down: it enters LAND
  or RTL (the pilot's switch; in simulation the sim node switches the master to LAND when the
  pilot trace ends), touches down after flying, or disarms (the pilot landed with the sticks);
  the master machine then lands the swarm — parameter ``land_on_vehicle_land``;
* sub ``protocol_rx`` (UInt8MultiArray) → Received once its tag verifies with the swarm key
  (``key_file``) and it is fresh (stamp within ``max_age``, sequence inside the anti-replay window,
  current epoch); refused frames are counted by reason and dropped (``insecure:=true``: no tags);
* sub ``~/land``, ``~/setup``, ``~/start``, ``~/proceed`` (std_msgs/Empty) → the operator's buttons;
* pub ``protocol_tx`` (UInt8MultiArray) ← Send; ``fm_state`` (String, latched) ← StateChanged;
  ``~/counters`` (String JSON, latched) ← the machine's counters plus ``dropped_frames``.

Real swarm: ``protocol_tx:=/followme/downlink protocol_rx:=/followme/uplink``.
"""
from __future__ import annotations

import json

from rclpy.node import Node
from std_msgs.msg import Empty, String

from followme_core.governor import GovernorConfig, SlaveLimits
from followme_core.protocol import (
    LimitPilot,
    Log,
    MasterConfig,
    MasterMachine,
    MissingSlaves,
    OperatorLand,
    OperatorProceed,
    OperatorSetup,
    OperatorStart,
    Received,
    Send,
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
from followme_msgs_py.ros_runtime import declare, log_text, node_main
from followme_msgs_py.vehicle_io import VehicleStatus, odometry_events


class MasterNode(Node):
    def __init__(self, *, node_name: str = "master", namespace: str | None = None, tap=None, **kwargs) -> None:
        """``tap(topic, cdr)``: called with every ``fm_state`` published (an in-process recorder)."""
        super().__init__(node_name, namespace=namespace or "/uav0", **kwargs)
        self.tap = tap
        d = MasterConfig()
        uav_id = declare(self, "uav_id", 0, "this UAV's id (the master is conventionally 0)")
        formation = declare(self, "formation", d.formation, "formation: linear, matrix, circle or custom")
        distance = declare(self, "distance", d.distance_m, "formation distance d between neighbours, m")
        altitude = declare(self, "altitude", d.altitude_m, "the slaves' take-off / flight altitude, m above the origin")
        follow_alt = declare(self, "follow_altitude", -1.0,
                             "master altitude (m) at which Follow me starts; < 0: 90% of altitude")
        period = declare(self, "period", d.period_s, "Coordinates broadcast period, s")
        setup_period = declare(self, "setup_period", d.setup_period_s, "TakeOff repeat period, s")
        land_period = declare(self, "land_period", d.land_period_s, "Land repeat period, s")
        land_repeats = declare(self, "land_repeats", d.land_repeats, "how many times Land is sent")
        slave_timeout = declare(self, "slave_timeout", d.slave_timeout_s,
                                "a slave silent this long during setup is reported missing, s")
        expected = declare(self, "expected_slaves", -1,
                           "start the setup automatically once this many slaves said Hello (< 0: wait for ~/setup)")
        discovery = declare(self, "discovery_timeout", -1.0,
                            "with expected_slaves: go on with the slaves heard after this long, s (< 0: wait)")
        auto_start = declare(self, "auto_start", True, "start Taking off as soon as every slave is Ready")
        origin = declare(self, "origin", [0.0, 0.0, 0.0], "mission origin WGS84 [lat deg, lon deg, alt m]")
        custom = declare(self, "custom_offsets", [0.0], "custom formation: flat [x0, y0, x1, y1, ...] body offsets, m")
        tick = declare(self, "tick_period", 0.05, "how often time is passed to the state machine (Tick), s")
        send_motion = declare(self, "send_motion", False,
                              "Coordinates carry the filtered acceleration and yaw rate (formation law)")
        early = declare(self, "early_update", -1.0,
                        "send Coordinates early once the slaves' extrapolation is this far off, m (< 0: never)")
        governor = declare(self, "governor", False, "bound the pilot to what the formation can follow (cmd/params)")
        gov_speed = declare(self, "governor_slave_speed", 10.0, "governor: the slaves' speed (WPNAV_SPEED), m/s")
        gov_accel = declare(self, "governor_slave_accel", 2.5, "governor: the slaves' acceleration (WPNAV_ACCEL), m/s²")
        gov_max = declare(self, "governor_max_speed", 5.0, "governor: the master's own speed limit (LOIT_SPEED), m/s")
        self._land_on_vehicle = declare(self, "land_on_vehicle_land", True,
                                        "land the swarm when the master's vehicle comes down: LAND or RTL mode, "
                                        "touch-down after flying, or disarm")
        key_file = declare(self, "key_file", "", "swarm key file (followme keys new FILE; mode 0600)")
        insecure = declare(self, "insecure", False, "no authentication: frames neither signed nor verified")
        max_age = declare(self, "max_age", DEFAULT_MAX_AGE_S,
                          "refuse an uplink message stamped further than this from now, s")
        window = declare(self, "replay_window", DEFAULT_WINDOW, "anti-replay window, sequence numbers (count)")
        self._verifier = Verifier(link_key(str(key_file), bool(insecure)))
        self._encode = Signer(self._verifier.key).encode if self._verifier.secure else encode
        self.admission = Admission(float(max_age), int(window), counters={})
        self.refused = dict.fromkeys(VERIFY_REASONS, 0)
        if not self._verifier.secure:
            self.get_logger().warning("INSECURE: protocol frames are neither signed nor verified")
        offsets = tuple((float(custom[i]), float(custom[i + 1])) for i in range(0, len(custom) - 1, 2))
        self.config = MasterConfig(
            uav_id=int(uav_id), formation=str(formation), distance_m=float(distance), altitude_m=float(altitude),
            period_s=float(period), setup_period_s=float(setup_period), land_period_s=float(land_period),
            land_repeats=int(land_repeats), slave_timeout_s=float(slave_timeout),
            expected_slaves=None if expected < 0 else int(expected), auto_setup=expected >= 0,
            discovery_timeout_s=None if discovery <= 0 else float(discovery),
            auto_start=bool(auto_start), follow_altitude_m=None if follow_alt < 0 else float(follow_alt),
            origin=tuple(float(x) for x in origin), custom_offsets=offsets, send_motion=bool(send_motion),
            update_threshold_m=None if early < 0 else float(early),
            governor=GovernorConfig(slave=SlaveLimits(float(gov_speed), float(gov_accel)),
                                    max_speed_mps=float(gov_max)) if governor else None)
        self.machine = MasterMachine(self.config)
        self._params_pub = self.create_publisher(String, topics.CMD_PARAMS, qos.COMMAND_QOS)
        self._fm_state_topic = self.resolve_topic_name(topics.FM_STATE)
        self.dropped_frames = 0
        self._status: VehicleStatus | None = None
        self._ready_sent = False
        self._tx = self.create_publisher(_carrier_type(), topics.PROTOCOL_TX, qos.PROTOCOL_QOS)
        self._state_pub = self.create_publisher(String, topics.FM_STATE, qos.FM_STATE_QOS)
        self._counters_pub = self.create_publisher(String, "~/counters", qos.ORIGIN_QOS)
        self.create_subscription(_odom_type(), topics.ODOM, self._on_odom, qos.STATE_QOS, raw=True)
        self.create_subscription(String, topics.VEHICLE_STATUS, self._on_status, qos.STATE_QOS)
        # Every slave's Hello/Ready can arrive in one burst: PROTOCOL_QOS with its depth raised to the
        # swarm size, else a keep-last-10 history drops all but 10 of them (the same 10 every time).
        rx_qos = qos.uplink_rx_qos(self.config.expected_slaves or 0)
        self.create_subscription(_carrier_type(), topics.PROTOCOL_RX, self._on_rx, rx_qos, raw=True)
        for name, event in (("~/land", OperatorLand), ("~/setup", OperatorSetup), ("~/start", OperatorStart),
                            ("~/proceed", OperatorProceed)):
            self.create_subscription(Empty, name, lambda _m, ev=event: self._handle(ev(now=self._now())),
                                     qos.COMMAND_QOS)
        self.create_timer(float(tick), lambda: self._handle(Tick(now=self._now())))
        self._publish_state(self.machine.state.value)

    # --- plumbing -----------------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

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
        for a in self.machine.handle(event):
            if isinstance(a, Send):
                self._tx.publish(encode_uint8_multiarray(self._encode(a.msg)))
            elif isinstance(a, StateChanged):
                self.get_logger().info(f"{a.old} → {a.new} at {a.now:.2f} s")
                self._publish_state(a.new)
            elif isinstance(a, MissingSlaves):
                self.get_logger().warning(f"slaves not answering: {list(a.ids)}")
            elif isinstance(a, Log):
                log_text(self.get_logger(), a.level, a.text)
            elif isinstance(a, LimitPilot):  # the governor's bounds, for the vehicle interface to set
                self._params_pub.publish(String(data=json.dumps(a.params)))
            else:  # the master never flies its vehicle
                self.get_logger().debug(f"ignoring vehicle action {a}")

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
        if self._land_on_vehicle:
            reason = vehicle_down(prev, st)
            if reason:
                self._handle(VehicleLanded(now=self._now(), reason=reason))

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


def vehicle_down(prev: VehicleStatus | None, st: VehicleStatus) -> str:
    """Why two successive vehicle statuses mean the vehicle came down ('' if they do not)."""
    if st.mode in ("LAND", "RTL") and (prev is None or prev.mode != st.mode):
        return f"{st.mode} mode"
    if prev is None:
        return ""
    if prev.armed and not st.armed:
        return "disarmed"
    if not prev.landed and st.landed:
        return "touched down"
    return ""


def _carrier_type():
    from std_msgs.msg import UInt8MultiArray

    return UInt8MultiArray


def _odom_type():
    from nav_msgs.msg import Odometry

    return Odometry


def main(argv=None) -> int:
    return node_main(lambda **kw: MasterNode(**kw), argv)


if __name__ == "__main__":
    raise SystemExit(main())
