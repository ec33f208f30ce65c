"""What a flight writes to its bag, the same for the batch engine and the ROS recorder's layout.

Vehicle states are buffered at ``record_rate_hz`` and written in blocks with the vectorised
Odometry encoder; the same buffer keeps the true tracks for the σ/ε computation.  Topics and
types come from :mod:`followme_msgs_py.topics`; QoS from :mod:`followme_msgs_py.qos`.
"""
from __future__ import annotations

import pathlib
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from followme_core.headings import compass_to_enu_yaw
from followme_msgs_py import qos, topics
from followme_msgs_py.bag import BagWriter
from followme_msgs_py.bag.qos_yaml import dump_qos, qos_dict_from_profile
from followme_msgs_py.bag.cdr import (encode_clock_batch, encode_navsatfix, encode_navsatfix_batch, encode_setpoint,
                                      encode_setpoint_batch, encode_string, encode_uint8_multiarray)

from followme_core.control import Setpoint, SetpointBatch

if TYPE_CHECKING:
    from .vehicle.drive import Snapshots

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
    # samples in blocks (one per world advance): t (S,), pos/vel (S, n, 3), head/rate (S, n), fix (S,)
    _t: list = field(default_factory=list)
    _pos: list = field(default_factory=list)
    _vel: list = field(default_factory=list)
    _head: list = field(default_factory=list)
    _rate: list = field(default_factory=list)
    _fix: list = field(default_factory=list)
    _flushed: int = 0           # blocks already written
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
        self._fix_topics = [topics.uav_topic(i, topics.FIX) for i in range(self.n)]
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

    @property
    def period_s(self) -> float:
        """Seconds between record samples."""
        return 1.0 / self.record_rate_hz

    def sample(self, t: float, pos: NDArray, vel: NDArray, heading: NDArray, yaw_rate: NDArray) -> None:
        """Offer the state at time ``t``; kept if a record-rate sample is due."""
        if t + 1e-9 < self._next_sample:
            return
        self._next_sample = t + self.period_s
        self._keep(np.array([t]), np.array(pos, dtype=float)[None], np.array(vel, dtype=float)[None],
                   np.array(heading, dtype=float)[None], np.array(yaw_rate, dtype=float)[None])

    def take(self, snaps: "Snapshots", next_time: float) -> None:
        """Keep the record samples taken during a world advance (already on this recorder's
        schedule: :attr:`period_s` from :meth:`next_sample_time`); the next is due at ``next_time``."""
        if len(snaps):
            self._keep(snaps.t, snaps.pos, snaps.vel, snaps.yaw, snaps.yaw_rate)
        self._next_sample = next_time

    def _keep(self, t: NDArray, pos: NDArray, vel: NDArray, heading: NDArray, yaw_rate: NDArray) -> None:
        """Append a block of S samples (arrays owned by the recorder from now on)."""
        self._t.append(t)
        self._pos.append(pos)
        self._vel.append(vel)
        self._head.append(np.mod(heading, 2 * np.pi))
        self._rate.append(yaw_rate)
        fix = np.zeros(len(t), bool)
        if self.frame is not None:
            for s, ts in enumerate(t.tolist()):
                if ts + 1e-9 >= self._next_fix:
                    self._next_fix = ts + 1.0 / FIX_RATE_HZ
                    fix[s] = True
        self._fix.append(fix)
        if float(t[-1]) - float(self._t[self._flushed][0]) >= BLOCK_S:
            self._flush_block()

    def _flush_block(self) -> None:
        """Write the buffered samples: /clock, the 1 Hz NavSatFix and the Odometry, vectorised."""
        lo, hi = self._flushed, len(self._t)
        if hi <= lo:
            return
        t = np.concatenate(self._t[lo:hi])
        t_ns = (t * 1e9).round().astype(np.int64)
        w = self.writer
        w.write_batch([topics.CLOCK], t_ns, [encode_clock_batch(t_ns)])
        pos = np.concatenate(self._pos[lo:hi]).swapaxes(0, 1)     # (n, T, 3)
        fix = np.flatnonzero(np.concatenate(self._fix[lo:hi]))
        if fix.size:
            lat, lon, alt = self.frame.enu_to_wgs84(pos[:, fix].reshape(-1, 3))
            shape = (self.n, fix.size)
            lat, lon, alt = lat.reshape(shape), lon.reshape(shape), alt.reshape(shape)
            w.write_batch(self._fix_topics, t_ns[fix],
                          [encode_navsatfix_batch(t_ns[fix], f"uav{i}/gps", lat[i], lon[i], alt[i])
                           for i in range(self.n)])
        vel = np.concatenate(self._vel[lo:hi]).swapaxes(0, 1)
        head = np.concatenate(self._head[lo:hi]).T    # (n, T)
        rate = np.concatenate(self._rate[lo:hi]).T
        ang = np.zeros(vel.shape)
        ang[..., 2] = -rate  # compass rate (clockwise) → ENU yaw rate (counter-clockwise)
        w.write_odometry_batch(self._odom, t_ns, pos, heading=head, velocity=vel, angular_velocity=ang)
        self._flushed = hi

    # --- events ----------------------------------------------------------------------------
    def fm_state(self, t: float, uav: int, state: str) -> None:
        self.writer.write_raw(topics.uav_topic(uav, topics.FM_STATE), _ns(t), encode_string(state))

    def protocol(self, t: float, uav: int, direction: str, cdr: bytes) -> None:
        """``direction`` is ``tx`` or ``rx``; ``cdr`` the carrier already CDR-encoded."""
        name = topics.PROTOCOL_TX if direction == "tx" else topics.PROTOCOL_RX
        self.writer.write_raw(topics.uav_topic(uav, name), _ns(t), cdr)

    def protocol_many(self, t: float, uavs: list[int], direction: str, cdr: bytes) -> None:
        """The same carrier ``cdr`` on each of ``uavs``' protocol topics (a broadcast received)."""
        name = topics.PROTOCOL_TX if direction == "tx" else topics.PROTOCOL_RX
        rows = np.broadcast_to(np.frombuffer(cdr, np.uint8), (len(uavs), len(cdr)))
        self.writer.write_fanout([topics.uav_topic(i, name) for i in uavs], _ns(t), rows)

    def setpoints(self, t: float, uavs: list[int], batch: SetpointBatch) -> None:
        """The setpoints of ``uavs`` at ``t`` (one row of ``batch`` each), as :meth:`setpoint`."""
        yaw = np.zeros(len(uavs)) if batch.yaw is None else compass_to_enu_yaw(batch.yaw)
        q = np.zeros((len(uavs), 4))
        q[:, 2], q[:, 3] = np.sin(yaw / 2), np.cos(yaw / 2)
        rows = encode_setpoint_batch(_ns(t), "map", batch.position, q, batch.velocity)
        self.writer.write_fanout([topics.uav_topic(i, topics.SETPOINT) for i in uavs], _ns(t), rows)

    def setpoint(self, t: float, uav: int, sp: Setpoint) -> None:
        self.writer.write_raw(topics.uav_topic(uav, topics.SETPOINT), _ns(t), setpoint_cdr(t, sp))

    def origin(self, lat: float, lon: float, alt: float) -> None:
        self.writer.write_raw(topics.ORIGIN, 0, encode_navsatfix(0, "map", lat, lon, alt))

    @staticmethod
    def carrier(frame: bytes) -> bytes:
        return encode_uint8_multiarray(frame)

    def tracks(self) -> TrackLog:
        if not self._t:
            return TrackLog(np.zeros(0), np.zeros((0, self.n, 3)), np.zeros((0, self.n)))
        return TrackLog(np.concatenate(self._t), np.concatenate(self._pos), np.concatenate(self._head))

    def mission(self, record: dict) -> None:
        """Write the mission record first, so even a killed run's bag says what it was."""
        self.writer.write_mission(record)

    def close(self, result: dict[str, str] | None = None) -> None:
        self._flush_block()
        if result:
            self.writer.write_metadata("followme_result", result)
        self.writer.close()
