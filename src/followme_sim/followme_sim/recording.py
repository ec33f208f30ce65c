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

from followme_core.control import Setpoint, SetpointBatch
from followme_core.headings import compass_to_enu_yaw
from followme_msgs_py import qos, tf, topics
from followme_msgs_py.bag import BagWriter
from followme_msgs_py.bag.cdr import (
    encode_clock_batch,
    encode_navsatfix,
    encode_navsatfix_group,
    encode_setpoint,
    encode_setpoint_batch,
    encode_string,
    encode_uint8_multiarray,
    same_length_groups,
)
from followme_msgs_py.bag.qos_yaml import dump_qos, qos_dict_from_profile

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
class _SampleBlock:
    """Up to ``len(t)`` samples of n vehicles, filled in place."""

    t: NDArray[np.float64]
    pos: NDArray[np.float64]
    vel: NDArray[np.float64]
    head: NDArray[np.float64]
    rate: NDArray[np.float64]
    fix: NDArray[np.bool_]
    len: int = 0

    @classmethod
    def empty(cls, rows: int, n: int) -> _SampleBlock:
        return cls(np.empty(rows), np.empty((rows, n, 3)), np.empty((rows, n, 3)), np.empty((rows, n)),
                   np.empty((rows, n)), np.zeros(rows, bool))

    @property
    def room(self) -> int:
        return len(self.t) - self.len

    def put(self, t, pos, vel, heading, rate) -> None:
        a, b = self.len, self.len + len(t)
        self.t[a:b], self.pos[a:b], self.vel[a:b], self.rate[a:b] = t, pos, vel, rate
        np.mod(heading, 2 * np.pi, out=self.head[a:b])
        self.len = b


@dataclass
class FlightRecorder:
    """Writes one flight into a rosbag2-compatible mcap."""

    path: pathlib.Path
    n: int
    record_rate_hz: float = 10.0
    frame: object | None = None  # MissionFrame, for NavSatFix
    writer: BagWriter = field(init=False)
    # the block being filled (preallocated: fresh memory per call costs page faults), and the
    # tracks of the blocks already written (positions and headings only: σ/ε need no more)
    _blk: _SampleBlock | None = None
    _tracks: list = field(default_factory=list)
    _next_sample: float = 0.0
    _next_fix: float = 0.0

    def __post_init__(self) -> None:
        # big swarms get big chunks: every chunk holds a Message Index record per channel (six
        # per UAV), so fewer, larger chunks keep that work down; the writer still flushes any
        # chunk older than 1 s of wall time.  zstd's fast level -1: 30 % less compression time
        # than level 1 for a bag 1.5 % larger (a 1000-UAV flight: 0.9 s of 14 s)
        self.writer = BagWriter(str(self.path), chunk_size=max(768 * 1024, 32 * 1024 * self.n), zstd_level=-1)
        w = self.writer
        names = ("STATE_QOS", "ORIGIN_QOS", "FM_STATE_QOS", "PROTOCOL_QOS", "SETPOINT_QOS", "CLOCK_QOS", "TF_QOS",
                 "TF_STATIC_QOS")
        q = {name: dump_qos([qos_dict_from_profile(getattr(qos, name))]) for name in names}
        self._odom = [topics.uav_topic(i, topics.ODOM) for i in range(self.n)]
        self._fix_topics = [topics.uav_topic(i, topics.FIX) for i in range(self.n)]
        self._fix_frames = [f"uav{i}/gps" for i in range(self.n)]
        self._fix_groups = [np.array(g) for g in same_length_groups(self._fix_frames)]
        self._proto = {d: [topics.uav_topic(i, name) for i in range(self.n)]
                       for d, name in (("tx", topics.PROTOCOL_TX), ("rx", topics.PROTOCOL_RX))}
        self._sp_topics = [topics.uav_topic(i, topics.SETPOINT) for i in range(self.n)]
        for i in range(self.n):
            w.add_topic(self._odom[i], topics.TYPES[topics.ODOM], q["STATE_QOS"])
            w.add_topic(topics.uav_topic(i, topics.FIX), topics.TYPES[topics.FIX], q["STATE_QOS"])
            w.add_topic(topics.uav_topic(i, topics.FM_STATE), topics.TYPES[topics.FM_STATE], q["FM_STATE_QOS"])
            w.add_topic(topics.uav_topic(i, topics.PROTOCOL_TX), topics.TYPES[topics.PROTOCOL_TX], q["PROTOCOL_QOS"])
            w.add_topic(topics.uav_topic(i, topics.PROTOCOL_RX), topics.TYPES[topics.PROTOCOL_RX], q["PROTOCOL_QOS"])
            if i:
                w.add_topic(topics.uav_topic(i, topics.SETPOINT), topics.TYPES[topics.SETPOINT], q["SETPOINT_QOS"])
            else:
                w.add_topic(topics.uav_topic(0, topics.FORMATION), topics.TYPES[topics.FORMATION], q["FM_STATE_QOS"])
        w.add_topic(topics.CLOCK, topics.TYPES[topics.CLOCK], q["CLOCK_QOS"])
        w.add_topic(topics.ORIGIN, topics.TYPES[topics.ORIGIN], q["ORIGIN_QOS"])
        w.add_topic(topics.TF, topics.TYPES[topics.TF], q["TF_QOS"])
        w.add_topic(topics.TF_STATIC, topics.TYPES[topics.TF_STATIC], q["TF_STATIC_QOS"])
        w.write_raw(topics.TF_STATIC, 0, tf.static_tf(range(self.n)))
        # channel ids per UAV, so a fan-out to 999 receivers is one array index, not 999 lookups
        self._proto_cid = {d: np.array([w.channel_id(tp) for tp in names]) for d, names in self._proto.items()}
        self._sp_cid = np.array([w.channel_id(tp) if i else 0 for i, tp in enumerate(self._sp_topics)])

    # --- continuous state ------------------------------------------------------------------
    def next_sample_time(self) -> float:
        return self._next_sample

    @property
    def period_s(self) -> float:
        """Seconds between record samples."""
        return 1.0 / self.record_rate_hz

    def take(self, snaps: Snapshots, next_time: float) -> None:
        """Keep the record samples taken during a world advance (already on this recorder's
        schedule: :attr:`period_s` from :meth:`next_sample_time`); the next is due at ``next_time``."""
        if len(snaps):
            self._keep(snaps.t, snaps.pos, snaps.vel, snaps.yaw, snaps.yaw_rate)
        self._next_sample = next_time

    def _keep(self, t: NDArray, pos: NDArray, vel: NDArray, heading: NDArray, yaw_rate: NDArray) -> None:
        """Copy S samples in: ``t`` (S,), ``pos``/``vel`` (S, n, 3), ``heading``/``yaw_rate`` (S, n)."""
        done = 0
        while done < len(t):
            if self._blk is None:
                rows = int(np.ceil(BLOCK_S * self.record_rate_hz)) + 2
                self._blk = _SampleBlock.empty(rows, self.n)
            blk = self._blk
            k = min(len(t) - done, blk.room)
            blk.put(t[done:done + k], pos[done:done + k], vel[done:done + k], heading[done:done + k],
                    yaw_rate[done:done + k])
            if self.frame is not None:
                for s in range(blk.len - k, blk.len):
                    ts = float(blk.t[s])
                    if ts + 1e-9 >= self._next_fix:
                        self._next_fix = ts + 1.0 / FIX_RATE_HZ
                        blk.fix[s] = True
            done += k
            if blk.room == 0 or float(blk.t[blk.len - 1]) - float(blk.t[0]) >= BLOCK_S:
                self._flush_block()

    def _flush_block(self) -> None:
        """Write the block's samples: /clock, the 1 Hz NavSatFix, the Odometry and /tf (one
        message per sample with every vehicle), vectorised."""
        blk = self._blk
        if blk is None or blk.len == 0:
            return
        self._blk = None
        m = blk.len
        t_ns = (blk.t[:m] * 1e9).round().astype(np.int64)
        w = self.writer
        w.write_batch([topics.CLOCK], t_ns, [encode_clock_batch(t_ns)])
        pos = blk.pos[:m].swapaxes(0, 1)     # (n, T, 3)
        fix = np.flatnonzero(blk.fix[:m])
        if fix.size:
            lat, lon, alt = self.frame.enu_to_wgs84(pos[:, fix].reshape(-1, 3))
            shape = (self.n, fix.size)
            lat, lon, alt = lat.reshape(shape), lon.reshape(shape), alt.reshape(shape)
            for g in self._fix_groups:
                w.write_batch([self._fix_topics[i] for i in g], t_ns[fix],
                              encode_navsatfix_group(t_ns[fix], [self._fix_frames[i] for i in g], lat[g], lon[g],
                                                     alt[g]))
        ang = np.zeros((self.n, m, 3))
        ang[..., 2] = -blk.rate[:m].T  # compass rate (clockwise) → ENU yaw rate (counter-clockwise)
        w.write_odometry_batch(self._odom, t_ns, pos, heading=blk.head[:m].T, velocity=blk.vel[:m].swapaxes(0, 1),
                               angular_velocity=ang)
        w.write_batch([topics.TF], t_ns, [tf.vehicle_tf_batch(t_ns, range(self.n), blk.pos[:m], blk.head[:m])])
        self._tracks.append((blk.t[:m].copy(), blk.pos[:m].copy(), blk.head[:m].copy()))

    # --- events ----------------------------------------------------------------------------
    def fm_state(self, t: float, uav: int, state: str) -> None:
        self.writer.write_raw(topics.uav_topic(uav, topics.FM_STATE), _ns(t), encode_string(state))

    def formation(self, t: float, report: str) -> None:
        """The master's ``formation`` report (JSON text)."""
        self.writer.write_raw(topics.uav_topic(0, topics.FORMATION), _ns(t), encode_string(report))

    def protocol(self, t: float, uav: int, direction: str, cdr: bytes) -> None:
        """``direction`` is ``tx`` or ``rx``; ``cdr`` the carrier already CDR-encoded."""
        self.writer.write_raw(self._proto[direction][uav], _ns(t), cdr)

    def protocol_many(self, t: float, uavs: list[int], direction: str, cdr: bytes) -> None:
        """The same carrier ``cdr`` on each of ``uavs``' protocol topics (a broadcast received)."""
        names = self._proto[direction]
        if len(uavs) == 1:
            self.writer.write_raw(names[uavs[0]], _ns(t), cdr)
            return
        rows = np.broadcast_to(np.frombuffer(cdr, np.uint8), (len(uavs), len(cdr)))
        self.writer.write_fanout(self._proto_cid[direction][uavs], _ns(t), rows)

    def setpoints(self, t: float, uavs: list[int], batch: SetpointBatch) -> None:
        """The setpoints of ``uavs`` at ``t`` (one row of ``batch`` each), as :meth:`setpoint`."""
        yaw = np.zeros(len(uavs)) if batch.yaw is None else compass_to_enu_yaw(batch.yaw)
        q = np.zeros((len(uavs), 4))
        q[:, 2], q[:, 3] = np.sin(yaw / 2), np.cos(yaw / 2)
        rows = encode_setpoint_batch(_ns(t), "map", batch.position, q, batch.velocity)
        self.writer.write_fanout(self._sp_cid[uavs], _ns(t), rows)

    def setpoint(self, t: float, uav: int, sp: Setpoint) -> None:
        self.writer.write_raw(self._sp_topics[uav], _ns(t), setpoint_cdr(t, sp))

    def origin(self, lat: float, lon: float, alt: float) -> None:
        self.writer.write_raw(topics.ORIGIN, 0, encode_navsatfix(0, "map", lat, lon, alt))

    @staticmethod
    def carrier(frame: bytes) -> bytes:
        return encode_uint8_multiarray(frame)

    def tracks(self) -> TrackLog:
        """Every sample kept so far (the pending block is written first)."""
        self._flush_block()
        if not self._tracks:
            return TrackLog(np.zeros(0), np.zeros((0, self.n, 3)), np.zeros((0, self.n)))
        t, pos, head = zip(*self._tracks)
        return TrackLog(np.concatenate(t), np.concatenate(pos), np.concatenate(head))

    def mission(self, record: dict) -> None:
        """Write the mission record first, so even a killed run's bag says what it was."""
        self.writer.write_mission(record)

    def close(self, result: dict[str, str] | None = None) -> None:
        self._flush_block()
        if result:
            self.writer.write_metadata("followme_result", result)
        self.writer.close()
