"""Convert a pilot trace (ArduSim FollowMeRealFlight.txt, ArduPilot .tlog or dataflash .bin) to mcap.

Bag layout (all log times = ns since the first sample of the source):

* ``/pilot/rc`` sensor_msgs/msg/Joy: ``axes`` = the 4 sticks normalised ``(pwm - 1500) / 500``
  clipped to [-1, 1] in RCMAP order roll, pitch, throttle, yaw (so throttle 1000 us = -1);
  ``buttons`` = the raw PWM values (us, int32) of the same four channels, so nothing is lost.
* ``/pilot/fix`` sensor_msgs/msg/NavSatFix: WGS84 lat/lon (deg), altitude = alt_abs (m).
  From the .txt, UTM zone 30 north (EPSG:32630) easting/northing are converted with pyproj.
* ``/pilot/heading`` std_msgs/msg/Float64: heading, compass rad (0 = north, clockwise).
* ``/pilot/rel_alt`` std_msgs/msg/Float64: altitude above the take-off point (m).
* ``/pilot/speed`` std_msgs/msg/Float64: ground speed (m/s).
* Metadata ``followme_mission``: provenance (source, licence, path), UTM zone, conventions.
"""
from __future__ import annotations

import math
import os
import struct
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


class TraceError(ValueError):
    """A pilot trace could not be read or converted (the message says why and where)."""


ARDUSIM_SOURCE = {
    "source": "ArduSim",
    "license": "Apache-2.0",
    "repository": "GRCDEV/ArduSim",
    "source_path": "src/main/resources/protocols/followMe/FollowMeRealFlight.txt",
    "reference": "Fabra et al. 2019, FollowMe swarm protocol; real hexacopter flight near Valencia",
}
UTM_EPSG = 32630  # WGS84 / UTM zone 30N
RC_ORDER = ["roll", "pitch", "throttle", "yaw"]


@dataclass
class RawTrace:
    """Parsed trace, times in ns since the first sample (of either kind)."""

    rc_t_ns: np.ndarray        # (k,) int64
    rc_pwm: np.ndarray         # (k,4) int, us
    gps_t_ns: np.ndarray       # (m,) int64
    lat: np.ndarray            # deg
    lon: np.ndarray            # deg
    alt_abs: np.ndarray        # m
    rel_alt: np.ndarray        # m
    speed: np.ndarray          # m/s
    heading: np.ndarray        # compass rad
    origin_ns: int             # source clock value of the first sample
    info: dict[str, Any]


def utm30n_to_wgs84(easting: np.ndarray, northing: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """UTM zone 30N (m) -> (lat, lon) degrees WGS84."""
    from pyproj import Transformer

    tr = Transformer.from_crs(f"EPSG:{UTM_EPSG}", "EPSG:4326", always_xy=True)
    lon, lat = tr.transform(np.asarray(easting, float), np.asarray(northing, float))
    return np.asarray(lat), np.asarray(lon)


def parse_ardusim_txt(path: str | os.PathLike[str]) -> RawTrace:
    """Parse ArduSim's CSV (no header): ``0,t_ns,E,N,alt_abs,alt_rel,speed,heading`` / ``1,t_ns,ch1..ch4``."""
    rc, gps = [], []
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise TraceError(f"cannot read trace {path}: {exc}") from None
    for no, line in enumerate(lines, 1):
        line = line.strip()
        if not line:
            continue
        f = line.split(",")
        try:
            if f[0] == "0" and len(f) == 8:
                gps.append([int(f[1])] + [float(x) for x in f[2:]])
            elif f[0] == "1" and len(f) == 6:
                rc.append([int(x) for x in f[1:]])
            else:
                raise ValueError(f"unexpected row kind/field count {len(f)}")
        except ValueError as exc:
            raise TraceError(f"{path}:{no}: bad row {line[:60]!r}: {exc}") from None
    if not rc and not gps:
        raise TraceError(f"{path}: no telemetry (0,...) or RC (1,...) rows")
    rca = np.array(rc, dtype=np.int64).reshape(-1, 5)
    ga = np.array(gps, dtype=np.float64).reshape(-1, 7)
    g_t = np.array([r[0] for r in gps], dtype=np.int64)
    origin = int(min(rca[:, 0].min() if len(rca) else 2**62, g_t.min() if len(g_t) else 2**62))
    lat, lon = utm30n_to_wgs84(ga[:, 1], ga[:, 2]) if len(ga) else (np.zeros(0), np.zeros(0))
    return RawTrace(rca[:, 0] - origin, rca[:, 1:5], g_t - origin, lat, lon, ga[:, 3], ga[:, 4], ga[:, 5],
                    np.mod(ga[:, 6], 2 * math.pi), origin,
                    dict(ARDUSIM_SOURCE, input_format="ardusim_txt", utm_zone="30N", utm_epsg=UTM_EPSG))


def parse_mavlink_log(path: str | os.PathLike[str]) -> RawTrace:
    """Parse an ArduPilot .tlog (RC_CHANNELS/RC_CHANNELS_RAW + GLOBAL_POSITION_INT) or dataflash
    .bin/.log (RCIN + GPS) with pymavlink."""
    from pymavlink import mavutil

    if not os.path.isfile(path):
        raise TraceError(f"cannot read trace {path}: no such file")
    try:
        conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    except Exception as exc:
        raise TraceError(f"{path}: pymavlink cannot open it: {exc}") from None
    rc: list[tuple[float, int, int, int, int]] = []
    gps: list[tuple[float, float, float, float, float, float, float]] = []
    types = ["RC_CHANNELS", "RC_CHANNELS_RAW", "GLOBAL_POSITION_INT", "RCIN", "GPS"]
    use_raw_rc = None
    while True:
        try:
            m = conn.recv_match(type=types, blocking=False)
        except Exception as exc:
            raise TraceError(f"{path}: corrupt log: {exc}") from None
        if m is None:
            break
        t = float(getattr(m, "_timestamp", 0.0))
        typ = m.get_type()
        if typ in ("RC_CHANNELS", "RC_CHANNELS_RAW"):
            if use_raw_rc is None:
                use_raw_rc = typ
            if typ == use_raw_rc:
                rc.append((t, m.chan1_raw, m.chan2_raw, m.chan3_raw, m.chan4_raw))
        elif typ == "RCIN":
            rc.append((t, m.C1, m.C2, m.C3, m.C4))
        elif typ == "GLOBAL_POSITION_INT":
            hdg = math.radians(m.hdg / 100.0) if m.hdg != 65535 else math.atan2(m.vy, m.vx)
            gps.append((t, m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0, m.relative_alt / 1000.0,
                        math.hypot(m.vx, m.vy) / 100.0, hdg % (2 * math.pi)))
        elif typ == "GPS":
            if getattr(m, "Status", 3) < 3:
                continue
            gps.append((t, m.Lat, m.Lng, m.Alt, float("nan"), m.Spd, math.radians(m.GCrs) % (2 * math.pi)))
    if not rc and not gps:
        raise TraceError(f"{path}: no RC_CHANNELS/RCIN or GLOBAL_POSITION_INT/GPS messages")
    ra = np.array(rc, dtype=np.float64).reshape(-1, 5)
    ga = np.array(gps, dtype=np.float64).reshape(-1, 7)
    t0 = min(ra[:, 0].min() if len(ra) else np.inf, ga[:, 0].min() if len(ga) else np.inf)
    rel = ga[:, 4]
    if len(ga) and np.isnan(rel).all():
        rel = ga[:, 3] - ga[0, 3]  # dataflash GPS has no relative altitude: relative to the first fix
    return RawTrace(np.round((ra[:, 0] - t0) * 1e9).astype(np.int64), ra[:, 1:5].astype(np.int64),
                    np.round((ga[:, 0] - t0) * 1e9).astype(np.int64), ga[:, 1], ga[:, 2], ga[:, 3], rel,
                    ga[:, 5], ga[:, 6], int(round(t0 * 1e9)),
                    {"source": os.path.basename(str(path)), "input_format": Path(path).suffix.lstrip(".")})


def parse_any(path: str | os.PathLike[str]) -> RawTrace:
    """Dispatch on the file extension: .txt/.csv ArduSim, .tlog/.bin/.log pymavlink."""
    ext = Path(path).suffix.lower()
    if ext in (".txt", ".csv"):
        return parse_ardusim_txt(path)
    if ext in (".tlog", ".bin", ".log"):
        return parse_mavlink_log(path)
    raise TraceError(f"{path}: unknown trace format {ext!r} (want .txt, .tlog, .bin)")


def _joy_cdr(stamp_ns: int, pwm: np.ndarray) -> bytes:
    from followme_msgs_py.bag.cdr import ENCAPSULATION

    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    fid = b"rc\x00"
    axes = np.clip((pwm.astype(np.float64) - 1500.0) / 500.0, -1.0, 1.0).astype("<f4")
    body = bytearray(struct.pack("<iII", sec, nsec, len(fid)) + fid)
    body += b"\x00" * (-len(body) % 4)
    body += struct.pack("<I", len(axes)) + axes.tobytes()
    body += struct.pack("<I", len(pwm)) + pwm.astype("<i4").tobytes()
    return ENCAPSULATION + bytes(body)


def import_trace(src_path: str | os.PathLike[str], dst_path: str | os.PathLike[str]) -> dict[str, Any]:
    """Convert a pilot trace to a rosbag2-compatible mcap at ``dst_path``; return the mission dict.

    Topics: /pilot/rc (Joy), /pilot/fix (NavSatFix), /pilot/heading (compass rad), /pilot/rel_alt (m),
    /pilot/speed (m/s). Raises TraceError on unreadable input.
    """
    from followme_msgs_py.bag import BagError, BagWriter
    from followme_msgs_py.bag.cdr import encode_float64, encode_navsatfix

    raw = parse_any(src_path)
    mission = dict(raw.info)
    mission.update({
        "kind": "pilot_trace", "input_file": os.path.basename(str(src_path)),
        "time_origin_source_ns": raw.origin_ns, "rc_channels": RC_ORDER,
        "joy_axes": "(pwm_us - 1500) / 500 clipped to [-1, 1]; buttons = raw PWM us",
        "heading_convention": "compass rad, 0 = north, clockwise",
        "altitude": "NavSatFix.altitude = alt_abs (m); /pilot/rel_alt = above take-off (m)",
        "rc_count": int(len(raw.rc_t_ns)), "gps_count": int(len(raw.gps_t_ns)),
    })
    try:
        with BagWriter(dst_path, mission=mission) as w:
            w.add_topic("/pilot/rc", "sensor_msgs/msg/Joy")
            w.add_topic("/pilot/fix", "sensor_msgs/msg/NavSatFix")
            for tp in ("/pilot/heading", "/pilot/rel_alt", "/pilot/speed"):
                w.add_topic(tp, "std_msgs/msg/Float64")
            events = [(int(t), 0, i) for i, t in enumerate(raw.rc_t_ns)] + \
                     [(int(t), 1, i) for i, t in enumerate(raw.gps_t_ns)]
            for t, kind, i in sorted(events):
                if kind == 0:
                    w.write_raw("/pilot/rc", t, _joy_cdr(t, raw.rc_pwm[i]))
                else:
                    w.write_raw("/pilot/fix", t, encode_navsatfix(
                        t, "gps", float(raw.lat[i]), float(raw.lon[i]), float(raw.alt_abs[i])))
                    w.write_raw("/pilot/heading", t, encode_float64(float(raw.heading[i])))
                    w.write_raw("/pilot/rel_alt", t, encode_float64(float(raw.rel_alt[i])))
                    w.write_raw("/pilot/speed", t, encode_float64(float(raw.speed[i])))
    except BagError as exc:
        raise TraceError(f"cannot write {dst_path}: {exc}") from None
    return mission


def main(argv: list[str] | None = None) -> int:
    """CLI: ``python -m followme_sim.pilot.trace_import SRC DST.mcap``; exit 2 on bad input."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m followme_sim.pilot.trace_import SRC(.txt|.tlog|.bin) DST.mcap", file=sys.stderr)
        return 2
    try:
        m = import_trace(args[0], args[1])
    except TraceError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args[1]}: {m['rc_count']} RC samples, {m['gps_count']} fixes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
