"""What a flight writes to its bag, the same for the batch engine and the ROS recorder's layout.

Vehicle states are buffered at ``record_rate_hz`` and written in blocks with the vectorised
Odometry encoder; the same buffer keeps the true tracks for the σ/ε computation.  Topics and
types come from :mod:`followme_msgs_py.topics`; QoS from :mod:`followme_msgs_py.qos`.
"""
from __future__ import annotations

import pathlib
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from followme_core.headings import compass_to_enu_yaw
from followme_msgs_py import qos, topics
from followme_msgs_py.bag import BagWriter
from followme_msgs_py.bag.qos_yaml import dump_qos, qos_dict_from_profile
from followme_msgs_py.bag.cdr import (encode_clock, encode_navsatfix, encode_setpoint, encode_string,
                                      encode_uint8_multiarray)

from followme_core.control import Setpoint

FIX_RATE_HZ = 1.0
BLOCK_S = 30.0


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def setpoint_cdr(t: float, sp: Setpoint) -> bytes:
    """The vehicle-interface setpoint (MultiDOFJointTrajectory) for a core Setpoint."""
    yaw = 0.0 if sp.yaw is None else float(compass_to_enu_yaw(sp.yaw))
    q = (0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))
    vel = None if sp.velocity is None else tuple(float(v) for v in sp.velocity)
    return encode_setpoint(_ns(t), "map", tuple(float(x) for x in sp.position), q, vel)


@dataclass
class TrackLog:
    """True tracks at the record rate: ``t`` (T,) s, ``pos`` (T, n, 3) ENU m, ``heading`` (T, n) compass rad."""

    t: NDArray[np.float64]
    pos: NDArray[np.float64]
    heading: NDArray[np.float64]


@dataclass
class FlightRecorder:
    """Writes one flight into a rosbag2-compatible mcap."""

    path: pathlib.Path
    n: int
    record_rate_hz: float = 10.0
    frame: object | None = None  # MissionFrame, for NavSatFix
    writer: BagWriter = field(init=False)
    _t: list = field(default_factory=list)
    _pos: list = field(default_factory=list)
    _vel: list = field(default_factory=list)
    _head: list = field(default_factory=list)
    _rate: list = field(default_factory=list)
    _flushed: int = 0
    _next_sample: float = 0.0
    _next_fix: float = 0.0

    def __post_init__(self) -> None:
        # a chunk holds ~1 s of a big swarm's odometry: fewer, larger chunks keep the per-chunk,
        # per-channel index work down; the writer still flushes any chunk older than 1 s
        self.writer = BagWriter(str(self.path), chunk_size=max(768 * 1024, 8 * 1024 * self.n))
        w = self.writer
        names = ("STATE_QOS", "ORIGIN_QOS", "FM_STATE_QOS", "PROTOCOL_QOS", "SETPOINT_QOS", "CLOCK_QOS")
        q = {name: dump_qos([qos_dict_from_profile(getattr(qos, name))]) for name in names}
        self._odom = [topics.uav_topic(i, topics.ODOM) for i in range(self.n)]
        for i in range(self.n):
            w.add_topic(self._odom[i], topics.TYPES[topics.ODOM], q["STATE_QOS"])
            w.add_topic(topics.uav_topic(i, topics.FIX), topics.TYPES[topics.FIX], q["STATE_QOS"])
            w.add_topic(topics.uav_topic(i, topics.FM_STATE), topics.TYPES[topics.FM_STATE], q["FM_STATE_QOS"])
            w.add_topic(topics.uav_topic(i, topics.PROTOCOL_TX), topics.TYPES[topics.PROTOCOL_TX], q["PROTOCOL_QOS"])
            w.add_topic(topics.uav_topic(i, topics.PROTOCOL_RX), topics.TYPES[topics.PROTOCOL_RX], q["PROTOCOL_QOS"])
            if i:
                w.add_topic(topics.uav_topic(i, topics.SETPOINT), topics.TYPES[topics.SETPOINT], q["SETPOINT_QOS"])
        w.add_topic(topics.CLOCK, topics.TYPES[topics.CLOCK], q["CLOCK_QOS"])
        w.add_topic(topics.ORIGIN, topics.TYPES[topics.ORIGIN], q["ORIGIN_QOS"])

    # --- continuous state ------------------------------------------------------------------
    def next_sample_time(self) -> float:
        return self._next_sample

    def sample(self, t: float, pos: NDArray, vel: NDArray, heading: NDArray, yaw_rate: NDArray) -> None:
        """Offer the state at time ``t``; kept if a record-rate sample is due."""
        if t + 1e-9 < self._next_sample:
            return
        self._next_sample = t + 1.0 / self.record_rate_hz
        self._t.append(t)
        self._pos.append(np.array(pos, dtype=float))
        self._vel.append(np.array(vel, dtype=float))
        self._head.append(np.mod(np.array(heading, dtype=float), 2 * np.pi))
        self._rate.append(np.array(yaw_rate, dtype=float))
        self.writer.write_raw(topics.CLOCK, _ns(t), encode_clock(_ns(t)))
        if self.frame is not None and t + 1e-9 >= self._next_fix:
            self._next_fix = t + 1.0 / FIX_RATE_HZ
            lat, lon, alt = self.frame.enu_to_wgs84(np.asarray(pos, float))
            for i in range(self.n):
                self.writer.write_raw(topics.uav_topic(i, topics.FIX), _ns(t),
                                      encode_navsatfix(_ns(t), f"uav{i}/gps", float(lat[i]), float(lon[i]),
                                                       float(alt[i])))
        if t - self._t[self._flushed] >= BLOCK_S:
            self._flush_block()

    def _flush_block(self) -> None:
        lo, hi = self._flushed, len(self._t)
        if hi <= lo:
            return
        t = np.asarray(self._t[lo:hi])
        pos = np.stack(self._pos[lo:hi], axis=1)      # (n, T, 3)
        vel = np.stack(self._vel[lo:hi], axis=1)
        head = np.stack(self._head[lo:hi], axis=1)    # (n, T)
        rate = np.stack(self._rate[lo:hi], axis=1)
        ang = np.zeros(vel.shape)
        ang[..., 2] = -rate  # compass rate (clockwise) → ENU yaw rate (counter-clockwise)
        self.writer.write_odometry_batch(self._odom, (t * 1e9).round().astype(np.int64), pos, heading=head,
                                         velocity=vel, angular_velocity=ang)
        self._flushed = hi

    # --- events ----------------------------------------------------------------------------
    def fm_state(self, t: float, uav: int, state: str) -> None:
        self.writer.write_raw(topics.uav_topic(uav, topics.FM_STATE), _ns(t), encode_string(state))

    def protocol(self, t: float, uav: int, direction: str, cdr: bytes) -> None:
        """``direction`` is ``tx`` or ``rx``; ``cdr`` the carrier already CDR-encoded."""
        name = topics.PROTOCOL_TX if direction == "tx" else topics.PROTOCOL_RX
        self.writer.write_raw(topics.uav_topic(uav, name), _ns(t), cdr)

    def setpoint(self, t: float, uav: int, sp: Setpoint) -> None:
        self.writer.write_raw(topics.uav_topic(uav, topics.SETPOINT), _ns(t), setpoint_cdr(t, sp))

    def origin(self, lat: float, lon: float, alt: float) -> None:
        self.writer.write_raw(topics.ORIGIN, 0, encode_navsatfix(0, "map", lat, lon, alt))

    @staticmethod
    def carrier(frame: bytes) -> bytes:
        return encode_uint8_multiarray(frame)

    def tracks(self) -> TrackLog:
        return TrackLog(np.asarray(self._t), np.stack(self._pos), np.stack(self._head))

    def mission(self, record: dict) -> None:
        """Write the mission record first, so even a killed run's bag says what it was."""
        self.writer.write_mission(record)

    def close(self, result: dict[str, str] | None = None) -> None:
        self._flush_block()
        if result:
            self.writer.write_metadata("followme_result", result)
        self.writer.close()
