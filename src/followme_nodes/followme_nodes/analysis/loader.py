"""Load a FollowMe bag into synchronised tracks.

* Odometry of ``/uav{id}/odom`` through ``BagReader.odometry_arrays`` (the vectorised path).
* Time base: each Odometry's header stamp when the stamps are usable (≥ 0, non-decreasing, not constant),
  else its log time.  Events that only have a log time (``fm_state`` changes, protocol carriers)
  are mapped onto the stamp time line through the master's (log time → stamp) pairs, so a
  recorder that logs in wall time while the simulation runs faster than real time still lines up.
* Times in seconds since the first Odometry sample of the bag (``t0_ns``).
* Synchronisation: when every track has the same sample times they are used as they are;
  otherwise every track is interpolated linearly (headings the short way) onto the master's
  sample times within the span all tracks cover (the paper's section 5.1).
"""
from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from followme_core.formations import FormationError, make_formation
from followme_core.metrics import resample
from followme_msgs_py.bag import BagError, BagReader
from followme_msgs_py.bag.cdr import decode_string
from followme_msgs_py.bag.rawscan import RawTopic, scan_topics


class AnalysisError(ValueError):
    """A bag that cannot be analysed: the message says why, on one line."""


_ODOM_RE = re.compile(r"^/uav(\d+)/odom$")
COORDINATES = 4  # followme_core.messages.MsgType.COORDINATES
_FRAME_AT = 16   # UInt8MultiArray CDR: encapsulation 4, dims count 4, data_offset 4, data length 4


@dataclass
class CoordinatesLog:
    """Coordinates frames from the master seen on one carrier topic: log times (s) and seqs."""

    t: np.ndarray
    seq: np.ndarray
    undecodable: int = 0


@dataclass
class FlightTracks:
    """A bag's flight, synchronised.

    ``ids``: UAV ids, index 0 the master, then the slaves in slot order; ``pos`` (T, N, 3) ENU m;
    ``heading`` (T, N) compass rad; ``t`` (T,) s since ``t0_ns``; ``offsets`` (N-1, 2) body frame
    (x right, y forward; m) in slot order.  ``window`` = (start, end) s of Follow me and
    ``window_source`` where it came from.
    """

    path: str
    record: dict[str, Any]
    ids: list[int]
    offsets: np.ndarray
    formation: str
    distance_m: float
    period_s: float | None
    engine: str | None
    t: np.ndarray
    pos: np.ndarray
    heading: np.ndarray
    t0_ns: int
    time_base: str
    window: tuple[float, float] | None
    window_source: str
    bag_duration_s: float
    states: dict[int, list[tuple[float, str]]] = field(default_factory=dict)
    coords_tx: CoordinatesLog | None = None
    coords_rx: dict[int, CoordinatesLog] = field(default_factory=dict)
    offsets_source: str = "record"

    @property
    def master_id(self) -> int:
        return self.ids[0]

    @property
    def slave_ids(self) -> list[int]:
        return self.ids[1:]


def _stamps_usable(o) -> bool:
    s = o.stamp_ns
    return len(s) > 1 and bool(np.all(s >= 0)) and bool(np.all(np.diff(s) >= 0)) and s[-1] > s[0]


def _dedupe(t: np.ndarray, *arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """Sort by time and keep the last sample of repeated times (np.interp needs increasing t)."""
    order = np.argsort(t, kind="stable")
    t = t[order]
    keep = np.ones(len(t), bool)
    keep[:-1] = t[1:] != t[:-1]
    return (t[keep],) + tuple(a[order][keep] for a in arrays)


def _coordinates(raw: RawTopic, sender: int, to_time) -> CoordinatesLog:
    """Coordinates from ``sender`` among a carrier topic's frames (envelope parsed vectorised)."""
    h = raw.head
    if len(raw) == 0:
        return CoordinatesLog(np.zeros(0), np.zeros(0, np.int64))
    ndims = h[:, 4:8].copy().view("<u4").reshape(-1)
    f = h[:, _FRAME_AT:]
    ok = (ndims == 0) & (f[:, 0] == ord("F")) & (f[:, 1] == ord("M")) & (f[:, 2] == 1) & (raw.size >= _FRAME_AT + 22)
    mtype = f[:, 3]
    snd = f[:, 6:8].copy().view("<u2").reshape(-1)
    seq = f[:, 8:12].copy().view("<u4").reshape(-1).astype(np.int64)
    sel = ok & (mtype == COORDINATES) & (snd == sender)
    return CoordinatesLog(to_time(raw.log_ns[sel]), seq[sel], int(np.count_nonzero(~ok)))


def _mission_fields(rec: dict[str, Any], path: str) -> tuple[dict, list[int], str, float, float | None]:
    mission = rec.get("mission")
    if not isinstance(mission, dict):
        raise AnalysisError(f"{path}: the followme_mission record has no 'mission' entry")
    slave_ids = rec.get("slave_ids")
    if not isinstance(slave_ids, list) or not all(isinstance(i, int) for i in slave_ids):
        raise AnalysisError(f"{path}: the followme_mission record has no ordered 'slave_ids' list")
    formation = str(mission.get("formation", "matrix"))
    try:
        distance = float(mission.get("distance_m", 0.0))
    except (TypeError, ValueError):
        raise AnalysisError(f"{path}: mission distance_m is not a number") from None
    period = mission.get("period_s")
    return mission, slave_ids, formation, distance, (float(period) if period is not None else None)


def load_flight(path: str | os.PathLike[str]) -> FlightTracks:
    """Read ``path`` and return synchronised tracks; AnalysisError (one line) for bad input."""
    p = str(path)
    if not os.path.exists(p):
        raise AnalysisError(f"{p}: no such file")
    if os.path.isdir(p):
        raise AnalysisError(f"{p} is a directory, not an mcap bag")
    try:
        reader = BagReader(p)
    except BagError as exc:
        msg = str(exc)
        if "truncated" in msg:
            msg = msg.split("; run ")[0] + f"; repair it with: followme bag recover {p} FIXED.mcap"
        raise AnalysisError(msg) from None
    try:
        return _load(reader, p)
    except BagError as exc:
        raise AnalysisError(str(exc)) from None
    finally:
        reader.close()


def _load(reader, p: str) -> FlightTracks:
    if not reader.has_mission:
        raise AnalysisError(f"{p} has no followme_mission record (not a bag of a FollowMe flight?)")
    rec = reader.mission
    mission, slave_ids, formation, distance, period = _mission_fields(rec, p)
    master_id = int(rec.get("master_id", 0))
    ids = [master_id] + [int(i) for i in slave_ids]
    odom_topics = {int(m.group(1)): t for t in reader.topics if (m := _ODOM_RE.match(t))
                   and reader.topics[t].msgtype == "nav_msgs/msg/Odometry"}
    if not odom_topics:
        raise AnalysisError(f"{p} has no /uav{{id}}/odom topics (topics: {', '.join(sorted(reader.topics)) or 'none'})")
    missing = [i for i in ids if i not in odom_topics]
    if missing:
        raise AnalysisError(f"{p}: no odometry for UAV(s) {missing} of the mission "
                            f"(has {sorted(odom_topics)})")
    # offsets
    if rec.get("offsets") is not None:
        offsets = np.asarray(rec["offsets"], float).reshape(-1, 2)
        src = "record"
    else:
        try:
            custom = rec.get("custom_offsets")
            offsets = np.asarray(make_formation(formation, len(slave_ids), distance,
                                                custom_offsets=None if custom is None else np.asarray(custom, float)
                                                ).offsets, float)
        except FormationError as exc:
            raise AnalysisError(f"{p}: cannot rebuild the formation offsets: {exc}") from None
        src = "make_formation"
    if len(offsets) != len(slave_ids):
        raise AnalysisError(f"{p}: {len(offsets)} offsets for {len(slave_ids)} slaves in the mission record")

    arrays = reader.odometry_arrays("|".join(re.escape(odom_topics[i]) for i in ids))
    tracks = [arrays[odom_topics[i]] for i in ids]
    empty = [ids[k] for k, o in enumerate(tracks) if len(o) < 2]
    if empty:
        raise AnalysisError(f"{p}: UAV(s) {empty} have fewer than 2 odometry messages")
    use_stamp = all(_stamps_usable(o) for o in tracks)
    time_base = "header_stamp" if use_stamp else "log_time"
    times_ns = [o.stamp_ns if use_stamp else o.t_ns for o in tracks]
    t0_ns = int(min(int(t[0]) for t in times_ns))
    m = tracks[0]
    if use_stamp:
        m_log, m_off = _dedupe(m.t_ns.astype(np.int64), (m.stamp_ns - m.t_ns).astype(np.int64))

        def to_time(log_ns: np.ndarray) -> np.ndarray:
            log_ns = np.asarray(log_ns, np.int64)
            off = np.interp(log_ns.astype(float), m_log.astype(float), m_off.astype(float))
            return ((log_ns - t0_ns) + off) / 1e9
    else:
        def to_time(log_ns: np.ndarray) -> np.ndarray:
            return (np.asarray(log_ns, np.int64) - t0_ns) / 1e9

    # synchronise
    per = []
    for o, tn in zip(tracks, times_ns):
        ts = (tn - t0_ns) / 1e9
        per.append(_dedupe(ts, np.stack([o.x, o.y, o.z], -1), o.heading))
    same = all(len(q[0]) == len(per[0][0]) and np.array_equal(q[0], per[0][0]) for q in per)
    if same:
        t = per[0][0]
        pos = np.stack([q[1] for q in per], axis=1)
        head = np.stack([q[2] for q in per], axis=1)
    else:
        lo = max(q[0][0] for q in per)
        hi = min(q[0][-1] for q in per)
        t = per[0][0][(per[0][0] >= lo) & (per[0][0] <= hi)]
        if len(t) < 2:
            raise AnalysisError(f"{p}: the UAVs' odometry tracks do not overlap in time")
        pos = np.stack([resample(t, q[0], q[1]) for q in per], axis=1)
        head = np.stack([resample(t, q[0], q[2], angular=True) for q in per], axis=1)

    # states, protocol
    st_topics = [f"/uav{i}/fm_state" for i in ids]
    tx_topic = f"/uav{master_id}/protocol_tx"
    rx_topics = [f"/uav{i}/protocol_rx" for i in slave_ids]
    raw = scan_topics(reader, [*st_topics, tx_topic, *rx_topics], width=_FRAME_AT + 12, full=set(st_topics))
    states: dict[int, list[tuple[float, str]]] = {}
    for uid, tp in zip(ids, st_topics):
        r = raw.get(tp)
        if r is None:
            continue
        tt = to_time(r.log_ns)
        states[uid] = [(float(a), s) for a, d in zip(tt, r.data or []) if (s := decode_string(d)) is not None]
    coords_tx = _coordinates(raw[tx_topic], master_id, to_time) if tx_topic in raw else None
    coords_rx = {uid: _coordinates(raw[tp], master_id, to_time) for uid, tp in zip(slave_ids, rx_topics) if tp in raw}

    window, wsrc = _window(states.get(master_id, []), coords_tx)
    change = _first_formation_change(reader, master_id, to_time)
    if window is not None and change is not None and window[0] < change < window[1]:
        # σ and ε are measured against the setup's formation: only up to the first change in flight
        window = (window[0], change)
        wsrc += f", cut at the formation change at {change:.1f} s"
    return FlightTracks(
        path=p, record=rec, ids=ids, offsets=offsets, formation=formation, distance_m=distance, period_s=period,
        engine=rec.get("engine"), t=t, pos=pos, heading=head, t0_ns=t0_ns, time_base=time_base, window=window,
        window_source=wsrc, bag_duration_s=float(reader.duration_s), states=states, coords_tx=coords_tx,
        coords_rx=coords_rx, offsets_source=src)


def _first_formation_change(reader, master_id: int, to_time) -> float | None:
    """When the master's ``formation`` topic first reports a change in flight (revision > 0), s.
    None when there was none, or the bag has no such topic (older bags, other recorders)."""
    topic = f"/uav{master_id}/formation"
    if topic not in reader.topics:
        return None
    for _tp, log_ns, data in reader.raw_messages([topic]):
        text = decode_string(data)
        try:
            revision = json.loads(text).get("revision", 0) if text else 0
        except (ValueError, AttributeError):
            continue
        if revision:
            return float(to_time(np.array([log_ns]))[0])
    return None


def _window(master_states: list[tuple[float, str]], coords: CoordinatesLog | None
            ) -> tuple[tuple[float, float] | None, str]:
    """Follow me = master's ``follow_me`` … ``landing``; else first … last Coordinates sent."""
    start = next((t for t, s in master_states if s == "follow_me"), None)
    if start is not None:
        end = next((t for t, s in master_states if s == "landing" and t > start), None)
        if end is None:
            end = next((t for t, s in master_states if t > start and s in ("finished",)), None)
        if end is not None:
            return (start, end), "fm_state"
        if coords is not None and len(coords.t) and coords.t[-1] > start:
            return (start, float(coords.t[-1])), "fm_state+coordinates"
        return (start, float("inf")), "fm_state (no landing: to the end of the bag)"
    if coords is not None and len(coords.t) >= 2:
        return (float(coords.t[0]), float(coords.t[-1])), "coordinates"
    return None, "none"
