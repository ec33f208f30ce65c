"""The recorder node (``followme_nodes recorder``, and inside ``followme fly``): writes topics to a
rosbag2-compatible mcap through :class:`followme_msgs_py.bag.BagWriter`.

Subscriptions are ``raw=True`` (the CDR goes to the bag untouched) with each topic's QoS: the
FollowMe profile of :mod:`followme_msgs_py.qos` for known names, otherwise what the publishers
offer.  Topics: ``topics`` (``name`` or ``name:pkg/msg/Type``, subscribed at once) plus whatever
the graph shows matching ``regex`` (checked every ``discovery_period_s`` wall seconds).  Parameters:
:data:`PARAMETERS`, turned into a :class:`RecorderConfig`.  Log times
are the node clock (sim time with ``use_sim_time``).  ``mission`` (JSON) is written as the
mission record ``{"mission": ..., "engine": ...}``.  SIGINT/SIGTERM close the bag cleanly.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from followme_msgs_py import qos, topics
from followme_msgs_py.bag import BagWriter, get_message
from followme_msgs_py.ros_runtime import Param, declare_parameters, node_main

DEFAULT_REGEX = [r"/followme/.*", r"/uav[0-9]+/.*", r"/clock"]


@dataclass(frozen=True)
class RecorderConfig:
    """What the recorder writes: the ``bag`` path, the ``topics`` subscribed at once (``name`` or
    ``name:pkg/msg/Type``), the ``regex`` es of topics found later (full match) and how often the
    graph is searched for them (wall s), and the mission record (``mission_json``, ``engine``)."""

    bag: str = "out.mcap"
    topics: tuple[str, ...] = ()
    regex: tuple[str, ...] = tuple(DEFAULT_REGEX)
    discovery_period_s: float = 0.5
    mission_json: str = ""
    engine: str = "ros"
    max_chunk_age_s: float = 0.5

    def __post_init__(self) -> None:
        if not self.discovery_period_s > 0:
            raise ValueError(f"recorder: discovery_period_s must be > 0, got {self.discovery_period_s}")


_D = RecorderConfig()
PARAMETERS: tuple[Param, ...] = (
    Param("bag", _D.bag, "output mcap file (overwritten)"),
    Param("topics", [], "topics to record at once: 'name' or 'name:pkg/msg/Type'", array_of=str),
    Param("regex", list(_D.regex), "record every topic matching one of these (full match)", array_of=str),
    Param("discovery_period_s", _D.discovery_period_s, "how often the graph is searched for new topics, wall s"),
    Param("mission", _D.mission_json, "Mission JSON written as the bag's mission record"),
    Param("engine", _D.engine, "engine name stored with the mission record"),
    Param("max_chunk_age_s", _D.max_chunk_age_s, "write a chunk once its first message is this old, wall s "
          "(a SIGKILL loses at most about 1.25 × this)"),
)


def recorder_config(values: dict[str, Any]) -> RecorderConfig:
    """The RecorderConfig of the declared values of :data:`PARAMETERS`."""
    return RecorderConfig(bag=str(values["bag"]), topics=tuple(t for t in values["topics"] if t),
                          regex=tuple(r for r in values["regex"] if r),
                          discovery_period_s=float(values["discovery_period_s"]),
                          mission_json=str(values["mission"]), engine=str(values["engine"]),
                          max_chunk_age_s=float(values["max_chunk_age_s"]))


def qos_for(topic: str) -> QoSProfile | None:
    """The FollowMe QoS profile of a topic name, or None if it is not a FollowMe topic."""
    if topic == topics.CLOCK:
        return qos.CLOCK_QOS
    if topic in (topics.DOWNLINK, topics.UPLINK):
        return qos.PROTOCOL_QOS
    if topic in (topics.ORIGIN, topics.MISSION):
        return qos.ORIGIN_QOS
    if topic == topics.TF:
        return qos.TF_QOS
    if topic == topics.TF_STATIC:
        return qos.TF_STATIC_QOS
    m = re.fullmatch(r"/uav[0-9]+/(.+)", topic)
    if not m:
        return None
    rel = m.group(1)
    if rel in (topics.PROTOCOL_TX, topics.PROTOCOL_RX):
        return qos.PROTOCOL_QOS
    if rel in (topics.ODOM, topics.FIX, topics.VEHICLE_STATUS, topics.RC):
        return qos.STATE_QOS
    if rel == topics.SETPOINT:
        return qos.SETPOINT_QOS
    if rel.startswith("cmd/"):
        return qos.COMMAND_QOS
    if rel == topics.FM_STATE:
        return qos.FM_STATE_QOS
    if rel.endswith("/counters"):
        return qos.ORIGIN_QOS
    return None


def _subscription_qos(offered: QoSProfile) -> QoSProfile:
    return qos.recorder_qos(offered)


class RecorderNode(Node):
    def __init__(self, *, node_name: str = "recorder", writer: BagWriter | None = None, tapped=(), **kwargs) -> None:
        """``tapped``: names among ``topics`` recorded without a subscription — an in-process
        publisher hands each message to :meth:`write_tapped` with its log time (same channel, same
        place in the bag's topic list)."""
        super().__init__(node_name, **kwargs)
        tapped = set(tapped)
        self.config = cfg = recorder_config(declare_parameters(self, PARAMETERS))
        self._mission_json = cfg.mission_json
        self._engine = cfg.engine
        self.writer = writer if writer is not None else BagWriter(cfg.bag, max_chunk_age_s=cfg.max_chunk_age_s)
        self._regex = [re.compile(r) for r in cfg.regex if r]
        self._subs: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self._closed = False
        if self._mission_json:
            self.writer.write_mission({"mission": json.loads(self._mission_json), "engine": self._engine})
        for spec in cfg.topics:
            if not spec:
                continue
            name, _, typ = spec.partition(":")
            self.add(name, typ or topics.type_of(name), subscribe=name not in tapped)
        self.discover()
        self.create_timer(cfg.discovery_period_s, self.discover, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def add(self, topic: str, msgtype: str, offered: QoSProfile | None = None, subscribe: bool = True) -> None:
        """Subscribe ``topic`` (absolute) of ``msgtype`` now (``subscribe=False``: only the bag channel,
        fed through :meth:`write_tapped`)."""
        if topic in self._subs or self._closed:
            return
        prof = offered or qos_for(topic)
        if prof is None:
            prof = self._offered_qos(topic)
        self.writer.add_topic(topic, msgtype, prof)
        self.counts[topic] = 0
        if not subscribe:
            self._subs[topic] = None
            return
        self._subs[topic] = self.create_subscription(get_message(msgtype), topic,
                                                     lambda data, t=topic: self._write(t, data),
                                                     _subscription_qos(prof), raw=True)

    def _offered_qos(self, topic: str) -> QoSProfile:
        infos = self.get_publishers_info_by_topic(topic)
        if not infos:
            return QoSProfile(depth=10)
        ps = [i.qos_profile for i in infos]
        rel = (ReliabilityPolicy.RELIABLE if all(p.reliability == ReliabilityPolicy.RELIABLE for p in ps)
               else ReliabilityPolicy.BEST_EFFORT)
        dur = (DurabilityPolicy.TRANSIENT_LOCAL if all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in ps)
               else DurabilityPolicy.VOLATILE)
        return QoSProfile(depth=max(p.depth for p in ps) or 10, reliability=rel, durability=dur,
                          history=ps[0].history)

    def discover(self) -> None:
        if self._closed or not self._regex:
            return
        for name, types in self.get_topic_names_and_types():
            if name in self._subs or not types or not any(r.fullmatch(name) for r in self._regex):
                continue
            if name.startswith("/rosout") or name == "/parameter_events":
                continue
            self.add(name, types[0])

    def _write(self, topic: str, data: bytes) -> None:
        if self._closed:
            return
        self.counts[topic] += 1
        self.writer.write_raw(topic, max(self.get_clock().now().nanoseconds, 0), data)

    def write_tapped(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """Record one message of a tapped topic (an in-process publisher's bytes) at ``log_time_ns``;
        a topic this recorder has no channel for is ignored."""
        if self._closed or topic not in self.counts:
            return
        self.counts[topic] += 1
        self.writer.write_raw(topic, max(int(log_time_ns), 0), data)

    def close(self) -> None:
        """Close the bag (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.writer.close()


def main(argv=None) -> int:
    return node_main(lambda **kw: RecorderNode(**kw), argv)


if __name__ == "__main__":
    raise SystemExit(main())
