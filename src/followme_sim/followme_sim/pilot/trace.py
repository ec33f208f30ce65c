"""load_trace: a pilot trace (mcap from trace_import, ArduSim .txt, .tlog, .bin) as numpy arrays."""
from __future__ import annotations

import functools
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .trace_import import TraceError, parse_any


@dataclass
class PilotTrace:
    """Pilot sticks and telemetry; times in s from the first sample of the trace.

    rc_t (k,) s; rc_pwm (k,4) int PWM us in roll, pitch, throttle, yaw order; gps_t (m,) s;
    gps_lat/gps_lon deg WGS84; gps_alt_abs m; gps_rel_alt m above take-off; gps_speed m/s;
    gps_heading compass rad (0 = north, clockwise); takeoff_time/landing_time s (first/last fix
    with rel_alt > 1 m, NaN if never airborne); info: provenance metadata.
    """

    rc_t: np.ndarray
    rc_pwm: np.ndarray
    gps_t: np.ndarray
    gps_lat: np.ndarray
    gps_lon: np.ndarray
    gps_alt_abs: np.ndarray
    gps_rel_alt: np.ndarray
    gps_speed: np.ndarray
    gps_heading: np.ndarray
    takeoff_time: float = float("nan")
    landing_time: float = float("nan")
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample."""
        ends = [a[-1] for a in (self.rc_t, self.gps_t) if len(a)]
        return float(max(ends)) if ends else 0.0


AIRBORNE_REL_ALT_M = 1.0


def _airborne(t: np.ndarray, rel: np.ndarray) -> tuple[float, float]:
    up = np.flatnonzero(rel > AIRBORNE_REL_ALT_M)
    if up.size == 0:
        return float("nan"), float("nan")
    return float(t[up[0]]), float(t[up[-1]])


def shipped_trace_paths() -> tuple[Path, Path]:
    """Where the project ships its pilot trace: the package data, then the repository's ``bags/``."""
    here = Path(__file__).resolve()
    return here.parent.parent / "data" / "pilot_trace.mcap", here.parents[4] / "bags" / "pilot_trace.mcap"


def default_trace_path() -> Path:
    """The packaged pilot trace: followme_sim/data/pilot_trace.mcap, else <repo>/bags/pilot_trace.mcap."""
    pkg, repo = shipped_trace_paths()
    if pkg.is_file():
        return pkg
    if repo.is_file():
        return repo
    raise TraceError(f"no packaged pilot trace at {pkg} or {repo}")


def _header_len(data: bytes) -> int:
    """Bytes of CDR body used by a std_msgs/Header (stamp + frame_id string)."""
    return 12 + struct.unpack_from("<I", data, 8)[0]


def _load_mcap(path: Path) -> PilotTrace:
    from followme_msgs_py.bag import BagError, BagReader

    try:
        with BagReader(path) as r:
            info = r.mission if r.has_mission else {}
            need = ["/pilot/rc", "/pilot/fix", "/pilot/heading", "/pilot/rel_alt", "/pilot/speed"]
            missing = [t for t in need if t not in r.topics]
            if missing:
                raise TraceError(f"{path} is not a pilot trace bag: no {missing}")
            rc_t, rc_pwm, fix, scal = [], [], [], {t: ([], []) for t in need[2:]}
            for topic, t, data in r.raw_messages(need, ordered=False):  # sorted per topic below
                body = data[4:]
                if topic == "/pilot/rc":
                    p = _header_len(body)
                    p += -p % 4
                    na = struct.unpack_from("<I", body, p)[0]
                    p += 4 + 4 * na
                    nb = struct.unpack_from("<I", body, p)[0]
                    rc_t.append(t)
                    rc_pwm.append(struct.unpack_from(f"<{nb}i", body, p + 4)[:4])
                elif topic == "/pilot/fix":
                    p = _header_len(body) + 1
                    p += -p % 2
                    p += 2
                    p += -p % 8
                    fix.append((t,) + struct.unpack_from("<3d", body, p))
                else:
                    scal[topic][0].append(t)
                    scal[topic][1].append(struct.unpack_from("<d", body, 0)[0])
    except BagError as exc:
        raise TraceError(str(exc)) from None
    except struct.error as exc:
        raise TraceError(f"{path}: malformed pilot message: {exc}") from None
    fix.sort(key=lambda f: f[0])
    fa = np.array(fix, dtype=np.float64).reshape(-1, 4)
    gps_t_ns = np.array([f[0] for f in fix], dtype=np.int64)
    rc_order = np.argsort(np.array(rc_t, dtype=np.int64), kind="stable")
    rc_t = [rc_t[i] for i in rc_order]
    rc_pwm = [rc_pwm[i] for i in rc_order]

    def aligned(topic: str) -> np.ndarray:
        ts, vs = np.array(scal[topic][0], dtype=np.int64), np.array(scal[topic][1])
        order = np.argsort(ts, kind="stable")
        ts, vs = ts[order], vs[order]
        if not np.array_equal(ts, gps_t_ns):
            raise TraceError(f"{path}: {topic} samples do not line up with /pilot/fix")
        return vs

    tr = PilotTrace(np.array(rc_t, dtype=np.int64) / 1e9, np.array(rc_pwm, dtype=np.int64).reshape(-1, 4),
                    gps_t_ns / 1e9, fa[:, 1], fa[:, 2], fa[:, 3], aligned("/pilot/rel_alt"),
                    aligned("/pilot/speed"), aligned("/pilot/heading"), info=info)
    tr.takeoff_time, tr.landing_time = _airborne(tr.gps_t, tr.gps_rel_alt)
    return tr


def load_trace(path: str | os.PathLike[str] | None = None) -> PilotTrace:
    """Load a pilot trace from .mcap (trace_import output), .txt (ArduSim), .tlog or .bin.

    ``path=None`` loads ``default_trace_path()``. Raises TraceError on bad input.
    """
    p = default_trace_path() if path is None else Path(path)
    if not p.is_file():
        raise TraceError(f"cannot read trace {p}: no such file")
    st = p.stat()
    return _load_cached(str(p.resolve()), st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=4)
def _load_cached(path: str, _mtime_ns: int, _size: int) -> PilotTrace:
    # a flight reads its trace twice (pilot, first heading) and a sweep worker once per run;
    # the key holds mtime and size, so an edited file is read again
    p = Path(path)
    if p.suffix.lower() == ".mcap":
        return _load_mcap(p)
    raw = parse_any(p)
    tr = PilotTrace(raw.rc_t_ns / 1e9, raw.rc_pwm.astype(np.int64), raw.gps_t_ns / 1e9, raw.lat, raw.lon,
                    raw.alt_abs, raw.rel_alt, raw.speed, raw.heading, info=dict(raw.info))
    tr.takeoff_time, tr.landing_time = _airborne(tr.gps_t, tr.gps_rel_alt)
    return tr
