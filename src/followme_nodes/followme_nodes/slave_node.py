"""The slave node: one per follower, namespace ``/uav{uav_id}``, node name ``slave``.

ROS callbacks → :class:`followme_core.protocol.SlaveMachine` events; its actions → publishes on
the vehicle interface (:mod:`followme_msgs_py.topics`).  Each setpoint is sent at once, inside the
``protocol_rx`` callback that delivered the Coordinates (the paper's SlaveListener).

* sub ``odom`` (raw CDR) → VehicleReady (first one), VehicleState; ``vehicle_status`` (JSON) gives
  landed / armed; ``protocol_rx`` → Received (undecodable: ``dropped_frames`` += 1, never a crash);
* pub ``setpoint`` ← GoTo; ``cmd/arm`` ← Arm; ``cmd/takeoff`` ← TakeOffTo; ``cmd/land`` ← LandNow;
  ``cmd/mode`` ← Hold (BRAKE) / ReturnToLaunch (RTL); ``protocol_tx`` ← Send;
  ``fm_state`` (latched) ← StateChanged; ``~/counters`` (JSON, latched) on every state change and
  every ``counters_period`` s: the machine's counters (``coordinates_missed`` …) + ``dropped_frames``.

Real swarm: ``protocol_tx:=/followme/uplink protocol_rx:=/followme/downlink``.
"""
from __future__ import annotations

import json

from rclpy.node import Node
from std_msgs.msg import Bool, Empty, Float64, String

from followme_core.control import make_control_law
from followme_core.protocol import (Arm, GoTo, Hold, LandNow, Log, Received, ReturnToLaunch, Send, SlaveConfig,
                                    SlaveMachine, StateChanged, TakeOffTo, Tick, VehicleFault, VehicleReady)
from followme_msgs_py import qos, topics
from followme_msgs_py.bag.cdr import encode_uint8_multiarray
from followme_msgs_py.codec import DecodeError, decode, encode

from .executors import carrier_payload, declare, log_text, node_main
from .vehicle_io import VehicleStatus, parse_odometry_cdr, setpoint_cdr, vehicle_state


class SlaveNode(Node):
    def __init__(self, *, uav_id: int | None = None, node_name: str = "slave", namespace: str | None = None,
                 own_timers: bool = True, **kwargs) -> None:
        """``own_timers=False``: no Tick / counters timers; whoever runs the node calls :meth:`tick`
        every ``tick_period`` and :meth:`publish_counters` every ``counters_period`` (one shared
        timer for every in-process slave, :func:`followme_nodes.launch.run_ros`)."""
        # the namespace follows uav_id; uav_id may come from parameter overrides / --ros-args
        super().__init__(node_name, namespace=namespace or (f"/uav{uav_id}" if uav_id is not None else None),
                         **kwargs)
        d = SlaveConfig(uav_id=1)
        uid = declare(self, "uav_id", -1 if uav_id is None else int(uav_id), "this UAV's id (1..65535), required")
        if uid < 1:
            raise ValueError("slave: parameter uav_id must be ≥ 1 (e.g. -p uav_id:=3 -r __ns:=/uav3)")
        controller = declare(self, "controller", "paper", "follower control law: paper or predictive")
        lead = declare(self, "lead_time", 0.0, "predictive law: extra prediction horizon, s")
        hello = declare(self, "hello_period", d.hello_period_s, "Hello repeat period, s")
        ready = declare(self, "ready_period", d.ready_period_s, "Ready repeat period, s")
        link = declare(self, "link_timeout", d.link_timeout_s, "no Coordinates this long → hold (link lost), s")
        abort = declare(self, "abort_timeout", d.abort_timeout_s, "link lost this long → abort action, s")
        abort_action = declare(self, "abort_action", d.abort_action, "after abort_timeout: land, rtl or hold")
        slot_tol = declare(self, "slot_tolerance", d.slot_tolerance_m, "horizontal slot reach tolerance, m")
        alt_tol = declare(self, "altitude_tolerance", d.altitude_tolerance_m, "altitude reach tolerance, m")
        resend = declare(self, "resend_period", 0.0,
                         "re-evaluate the control law between Coordinates this often, s (0: only on Coordinates)")
        tick = declare(self, "tick_period", 0.1, "how often time is passed to the state machine (Tick), s")
        counters_period = declare(self, "counters_period", 1.0, "how often ~/counters is republished, s")
        self.uav_id = int(uid)
        law_kwargs = {"lead_time_s": float(lead)} if controller == "predictive" else {}
        self.config = SlaveConfig(uav_id=self.uav_id, hello_period_s=float(hello), ready_period_s=float(ready),
                                  link_timeout_s=float(link), abort_timeout_s=float(abort),
                                  abort_action=str(abort_action), slot_tolerance_m=float(slot_tol),
                                  altitude_tolerance_m=float(alt_tol), resend_period_s=float(resend) or None)
        self.machine = SlaveMachine(self.config, law=make_control_law(str(controller), **law_kwargs))
        self.dropped_frames = 0
        self.setpoints_sent = 0
        self._status: VehicleStatus | None = None
        self._ready_sent = False
        from nav_msgs.msg import Odometry
        from std_msgs.msg import UInt8MultiArray
        from trajectory_msgs.msg import MultiDOFJointTrajectory

        self._tx = self.create_publisher(UInt8MultiArray, topics.PROTOCOL_TX, qos.PROTOCOL_QOS)
        self._sp = self.create_publisher(MultiDOFJointTrajectory, topics.SETPOINT, qos.SETPOINT_QOS)
        self._arm = self.create_publisher(Bool, topics.CMD_ARM, qos.COMMAND_QOS)
        self._takeoff = self.create_publisher(Float64, topics.CMD_TAKEOFF, qos.COMMAND_QOS)
        self._land = self.create_publisher(Empty, topics.CMD_LAND, qos.COMMAND_QOS)
        self._mode = self.create_publisher(String, topics.CMD_MODE, qos.COMMAND_QOS)
        self._state_pub = self.create_publisher(String, topics.FM_STATE, qos.FM_STATE_QOS)
        self._counters_pub = self.create_publisher(String, "~/counters", qos.ORIGIN_QOS)
        self.create_subscription(Odometry, topics.ODOM, self._on_odom, qos.STATE_QOS, raw=True)
        self.create_subscription(String, topics.VEHICLE_STATUS, self._on_status, qos.STATE_QOS)
        self.create_subscription(UInt8MultiArray, topics.PROTOCOL_RX, self._on_rx, qos.PROTOCOL_QOS, raw=True)
        self.tick_period = float(tick)
        self.counters_period = float(counters_period)
        if own_timers:
            self.create_timer(self.tick_period, self.tick)
            self.create_timer(self.counters_period, self.publish_counters)
        self._publish_state(self.machine.state.value)

    # --- plumbing -----------------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    @property
    def counters(self) -> dict:
        return dict(self.machine.counters, dropped_frames=self.dropped_frames, setpoints_sent=self.setpoints_sent)

    def tick(self, now: float | None = None) -> None:
        """Pass the time to the machine (a Tick), skipped while no deadline of the machine is due:
        a Tick before ``next_deadline()`` produces nothing (the core's scheduling hint).  ``now``:
        this node's clock time, if the caller already read it (a shared driver of many nodes)."""
        if now is None:
            now = self._now()
        if now >= self.machine.next_deadline() - 1e-6:
            self._handle(Tick(now=now))

    def publish_counters(self) -> None:
        self._counters_pub.publish(String(data=json.dumps(dict(self.counters, state=self.machine.state.value))))

    def _publish_state(self, state: str) -> None:
        self._state_pub.publish(String(data=state))
        self.publish_counters()

    def _handle(self, event) -> None:
        for a in self.machine.handle(event):
            if isinstance(a, GoTo):
                self._sp.publish(setpoint_cdr(event.now, a.setpoint))
                self.setpoints_sent += 1
            elif isinstance(a, Send):
                self._tx.publish(encode_uint8_multiarray(encode(a.msg)))
            elif isinstance(a, StateChanged):
                self.get_logger().info(f"{a.old} → {a.new} at {a.now:.2f} s")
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
                log_text(self.get_logger(), a.level, a.text)

    # --- callbacks ----------------------------------------------------------------------------
    def _on_odom(self, data: bytes) -> None:
        if self._ready_sent and not self.machine.needs_vehicle_state:
            return  # a VehicleState would change nothing in this state: skip decoding it
        try:
            odom = parse_odometry_cdr(data)
        except (ValueError, IndexError) as exc:
            self.get_logger().warning(f"bad odometry: {exc}")
            return
        now = self._now()
        if not self._ready_sent:
            self._ready_sent = True
            self._handle(VehicleReady(now=now))
        self._handle(vehicle_state(now, odom, self._status))

    def _on_status(self, msg: String) -> None:
        try:
            st = VehicleStatus.from_json(msg.data)
        except (ValueError, TypeError, AttributeError):
            return
        if not st.link_ok and (self._status is None or self._status.link_ok):
            self._handle(VehicleFault(now=self._now(), reason="vehicle link lost"))
        self._status = st

    def _on_rx(self, data: bytes) -> None:
        try:
            msg = decode(carrier_payload(data))
        except DecodeError:
            self.dropped_frames += 1
            return
        except Exception:  # not even a valid carrier: still a counted drop, never a crash
            self.dropped_frames += 1
            return
        self._handle(Received(now=self._now(), msg=msg))


def main(argv=None) -> int:
    return node_main(lambda **kw: SlaveNode(**kw), argv)


if __name__ == "__main__":
    raise SystemExit(main())
