"""Synthetic FollowMe bags with known answers, for tests and benchmarks.

The master flies an analytic curvy path (compass heading h(t), speed v(t)); each slave k sits at
its formation slot ``slot_k(t - lag_k) + shift_k`` (ENU metres), so the expected σ, ε and lag are
known in closed form:

* a rigid map-frame shift s (same for every slave) gives ε = |s| and σ = 0;
* a pure lag τ_k gives a follower lag of τ_k (the analysis' min-error search recovers it).

The bag has the layout both flight engines write: ``/uav{id}/odom`` (write_odometry_batch),
``/uav{id}/fm_state``, Coordinates on ``/uav0/protocol_tx`` and on each ``/uav{k}/protocol_rx``
(optionally with losses), ``/clock`` and the ``followme_mission`` record.
"""
from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from followme_core.formations import make_formation
from followme_core.headings import body_to_map
from followme_core.messages import Coordinates, Hello
from followme_msgs_py.bag import BagWriter
from followme_msgs_py.bag.cdr import encode_clock, encode_string, encode_uint8_multiarray
from followme_msgs_py.codec import encode

T0_NS = 1_700_000_000_000_000_000  # an epoch-like bag start, so nothing relies on t = 0


@dataclass
class SyntheticFlight:
    """Parameters of a synthetic flight.  Times in seconds from the first sample."""

    uavs: int = 9
    formation: str = "matrix"
    distance_m: float = 25.0
    duration_s: float = 120.0
    rate_hz: float = 10.0
    period_s: float = 1.0
    follow_start_s: float = 15.0
    follow_end_s: float | None = None  # default duration - 15
    altitude_m: float = 20.0
    speed_mps: float = 8.0
    lag_s: float | Sequence[float] = 0.0
    shift_m: Sequence[float] = (0.0, 0.0)  # ENU map-frame shift of every slave
    noise_m: float = 0.0
    drop: dict[int, Sequence[int]] = field(default_factory=dict)  # slave id -> Coordinates indices lost
    rx_latency_s: float = 0.01
    seed: int = 0
    protocol: bool = True
    engine: str = "batch"
    write_offsets: bool = True

    @property
    def follow_end(self) -> float:
        return self.duration_s - 15.0 if self.follow_end_s is None else self.follow_end_s


def master_path(t: np.ndarray, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """ENU xy (T, 2) and compass heading (T,) of the master at times ``t`` (s): straight, then
    gentle S-turns, integrated on a fine grid."""
    fine = np.arange(-30.0, float(np.max(t)) + 30.0, 0.01)
    h = 0.6 + 0.9 * np.sin(2 * math.pi * np.clip(fine, 0, None) / 90.0)
    v = speed * np.clip(fine / 10.0, 0.0, 1.0)
    dx, dy = v * np.sin(h) * 0.01, v * np.cos(h) * 0.01
    x, y = np.cumsum(dx), np.cumsum(dy)
    xy = np.stack([np.interp(t, fine, x), np.interp(t, fine, y)], axis=-1)
    return xy, np.mod(np.interp(t, fine, h), 2 * math.pi)


def _altitude(t: np.ndarray, alt: float, up: float, down: float) -> np.ndarray:
    return alt * np.clip((t - up) / 5.0, 0.0, 1.0) * np.clip((down + 5.0 - t) / 5.0, 0.0, 1.0)


def write_synthetic_bag(path: str | os.PathLike[str], spec: SyntheticFlight | None = None) -> dict:
    """Write a bag for ``spec``; return the ground truth: ``offsets``, ``slave_ids``, ``lag_s``,
    ``t_start``/``t_end`` (s since the first sample) and ``coordinates_sent``."""
    s = spec or SyntheticFlight()
    n_sl = s.uavs - 1
    form = make_formation(s.formation, n_sl, s.distance_m)
    offsets = np.asarray(form.offsets, float)
    slave_ids = list(range(1, s.uavs))
    lags = np.broadcast_to(np.asarray(s.lag_s, float), (n_sl,)).copy()
    rng = np.random.default_rng(s.seed)
    n = int(round(s.duration_s * s.rate_hz)) + 1
    t = np.arange(n) / s.rate_hz
    t_ns = T0_NS + np.round(t * 1e9).astype(np.int64)
    up, down = 3.0, s.follow_end
    mxy, mh = master_path(t, s.speed_mps)
    pos = np.zeros((s.uavs, n, 3))
    head = np.zeros((s.uavs, n))
    pos[0, :, :2] = mxy
    pos[0, :, 2] = _altitude(t, s.altitude_m, up, down)
    head[0] = mh
    for k in range(n_sl):
        tl = t - lags[k]
        lxy, lh = master_path(tl, s.speed_mps)
        slot = lxy + body_to_map(offsets[k][None, :], lh)
        pos[k + 1, :, :2] = slot + np.asarray(s.shift_m, float)[None, :2]
        pos[k + 1, :, 2] = _altitude(t, s.altitude_m, up, down)
        head[k + 1] = lh
    if s.noise_m > 0:
        pos += rng.normal(0.0, s.noise_m, pos.shape)
    mission = {
        "mission": {"formation": s.formation, "uavs": s.uavs, "distance_m": s.distance_m, "period_s": s.period_s,
                    "record_rate_hz": s.rate_hz, "seed": s.seed},
        "slave_ids": slave_ids, "origin": [39.725298, -0.733694, 393.62], "engine": s.engine,
        "version": "synthetic", "parameters": {"synthetic": True},
    }
    if s.write_offsets:
        mission["offsets"] = offsets.tolist()
    sent = 0
    with BagWriter(path, mission=mission, autoflush=False) as w:
        topics = [f"/uav{i}/odom" for i in range(s.uavs)]
        events: list[tuple[int, str, bytes]] = []

        def state(uid: int, ts: float, name: str) -> None:
            events.append((T0_NS + int(round(ts * 1e9)), f"/uav{uid}/fm_state", encode_string(name)))

        for ts, name in ((0.0, "start"), (0.5, "wait_slaves"), (1.0, "wait_takeoff"), (1.5, "ready"),
                         (2.0, "taking_off"), (s.follow_start_s, "follow_me"), (s.follow_end, "landing"),
                         (s.duration_s - 0.5, "finished")):
            state(0, ts, name)
        for uid in slave_ids:
            for ts, name in ((0.0, "start"), (0.5, "hello"), (2.0, "taking_off"), (8.0, "moving_to_slot"),
                             (12.0, "wait_master"), (s.follow_start_s, "following"), (s.follow_end + 0.2, "landing"),
                             (s.duration_s - 1.0, "landed")):
                state(uid, ts, name)
        if s.protocol:
            for uid in slave_ids:  # something that is not Coordinates, on the slaves' tx
                frame = encode(Hello(sender=uid, seq=0, stamp=0.5, position=(0.0, 0.0, 0.0)))
                events.append((T0_NS + 500_000_000, f"/uav{uid}/protocol_tx", encode_uint8_multiarray(frame)))
            seq = 10  # the master's earlier frames used seqs below this
            tc = s.follow_start_s
            idx = 0
            drops = {uid: set(int(i) for i in v) for uid, v in s.drop.items()}
            while tc <= s.follow_end + 1e-9:
                i = min(n - 1, int(round(tc * s.rate_hz)))
                frame = encode(Coordinates(sender=0, seq=seq, stamp=tc, position=tuple(float(v) for v in pos[0, i]),
                                           heading=float(head[0, i]) % (2 * math.pi)))
                cdr = encode_uint8_multiarray(frame)
                tn = T0_NS + int(round(tc * 1e9))
                events.append((tn, "/uav0/protocol_tx", cdr))
                for uid in slave_ids:
                    if idx not in drops.get(uid, ()):
                        events.append((tn + int(s.rx_latency_s * 1e9), f"/uav{uid}/protocol_rx", cdr))
                sent += 1
                idx += 1
                seq += 1
                tc = s.follow_start_s + idx * s.period_s
        for tc in np.arange(0.0, s.duration_s, 1.0):
            tn = T0_NS + int(round(tc * 1e9))
            events.append((tn, "/clock", encode_clock(tn)))
        for tp in sorted({e[1] for e in events}):
            kind = ("std_msgs/msg/String" if tp.endswith("fm_state") else "rosgraph_msgs/msg/Clock"
                    if tp == "/clock" else "std_msgs/msg/UInt8MultiArray")
            w.add_topic(tp, kind)
        events.sort(key=lambda e: e[0])
        # interleave in 1 s blocks, as a recorder would (chunks mix odometry and protocol)
        block = max(1, int(round(s.rate_hz)))
        j = 0
        for b0 in range(0, n, block):
            b1 = min(n, b0 + block)
            w.write_odometry_batch(topics, t_ns[b0:b1], pos[:, b0:b1], heading=head[:, b0:b1])
            limit = t_ns[b1] if b1 < n else np.iinfo(np.int64).max
            while j < len(events) and events[j][0] < limit:
                w.write_raw(events[j][1], events[j][0], events[j][2])
                j += 1
    return {"offsets": offsets, "slave_ids": slave_ids, "lag_s": lags, "t_start": s.follow_start_s,
            "t_end": s.follow_end, "coordinates_sent": sent, "t": t, "positions": pos, "headings": head}
