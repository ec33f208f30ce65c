"""Mobility traces for network simulators: ns-2 movement files and BonnMotion ``.movements``.

Both formats want non-negative planar coordinates (ns-2's topography and BonnMotion's simulation
area start at 0), so the local ENU ``map`` positions (m) are shifted by the smallest east and
north of the flight; the shift is written beside the trace.  Times are seconds since the first
sample.  Node ``k`` of the trace is the k-th UAV of :attr:`ExportTracks.ids` (0 = the master).
"""
from __future__ import annotations

import math
from typing import TextIO

import numpy as np

from .tracks import ExportTracks


def planar_shift(tracks: ExportTracks) -> np.ndarray:
    """(east, north) m subtracted from ``map`` so that every position is ≥ 0."""
    if tracks.enu.size == 0:
        return np.zeros(2)
    return tracks.enu[..., :2].reshape(-1, 2).min(axis=0)


def _node_comments(tracks: ExportTracks, shift: np.ndarray) -> list[str]:
    return [f"FollowMe flight {tracks.path}: node k = UAV ids {tracks.ids} (node 0 is the master)",
            f"x = ENU east {-shift[0]:+.3f} m, y = ENU north {-shift[1]:+.3f} m; ENU origin (map) at "
            f"lat {tracks.origin[0]:.7f} deg, lon {tracks.origin[1]:.7f} deg, alt {tracks.origin[2]:.2f} m"]


def write_ns2(tracks: ExportTracks, out: TextIO) -> None:
    """An ns-2 node-movement file, as ns-2's ``setdest`` writes them.

    Each node starts with ``$node_(k) set X_/Y_/Z_``; each later sample becomes
    ``$ns_ at T "$node_(k) setdest X Y SPEED"``: from T the node moves in a straight line at SPEED
    (m/s) towards (X, Y), which it reaches at the next sample's time.  Samples where a node does
    not move are left out (it stays where it is).  ns-2 moves nodes in the plane: Z_ is the first
    altitude above the origin (m), for the record.
    """
    shift = planar_shift(tracks)
    xy = tracks.enu[..., :2] - shift
    for line in _node_comments(tracks, shift):
        out.write(f"# {line}\n")
    for k in range(len(tracks.ids)):
        x0, y0 = xy[0, k]
        out.write(f"$node_({k}) set X_ {x0:.3f}\n$node_({k}) set Y_ {y0:.3f}\n"
                  f"$node_({k}) set Z_ {max(0.0, float(tracks.enu[0, k, 2])):.3f}\n")
    t = tracks.t
    for s in range(len(t) - 1):
        dt = t[s + 1] - t[s]
        step = xy[s + 1] - xy[s]
        dist = np.hypot(step[:, 0], step[:, 1])
        for k in np.flatnonzero(dist > 1e-3):
            x, y = xy[s + 1, k]
            out.write(f'$ns_ at {t[s]:.3f} "$node_({k}) setdest {x:.3f} {y:.3f} {dist[k] / dt:.3f}"\n')


def write_bonnmotion(tracks: ExportTracks, out: TextIO, three_d: bool = False) -> None:
    """A BonnMotion ``.movements`` file: one line per node, the waypoints ``t x y`` (``t x y z``
    with ``three_d``, z = ENU up m) one after another, separated by spaces.  OMNeT++'s
    BonnMotionMobility reads it (``is3D`` to match)."""
    shift = planar_shift(tracks)
    xy = tracks.enu[..., :2] - shift
    for k in range(len(tracks.ids)):
        cols = [tracks.t, xy[:, k, 0], xy[:, k, 1]] + ([tracks.enu[:, k, 2]] if three_d else [])
        pts = np.stack(cols, axis=-1)
        out.write(" ".join(" ".join(f"{v:.3f}" for v in p) for p in pts) + "\n")


def bonnmotion_params(tracks: ExportTracks, three_d: bool = False) -> str:
    """The ``.params`` file BonnMotion keeps beside a ``.movements`` file (area in m, duration s)."""
    shift = planar_shift(tracks)
    xy = tracks.enu[..., :2] - shift
    extent = xy.reshape(-1, 2).max(axis=0) if xy.size else np.zeros(2)
    lines = ["model=FollowMe", "ignore=0.0",
             f"x={math.ceil(float(extent[0])) + 1:.1f}", f"y={math.ceil(float(extent[1])) + 1:.1f}"]
    if three_d:
        lines.append(f"z={math.ceil(float(tracks.enu[..., 2].max(initial=0.0))) + 1:.1f}")
    duration = float(tracks.t[-1]) if len(tracks.t) else 0.0
    lines += [f"duration={duration:.3f}", f"nn={len(tracks.ids)}", "circular=false"]
    # what the trace is, as keys (BonnMotion reads key=value lines)
    lines += [f"followme_uav_ids={' '.join(str(i) for i in tracks.ids)}",
              f"followme_shift_east_north_m={shift[0]:.3f} {shift[1]:.3f}",
              "followme_origin_lat_lon_alt={} {} {}".format(*tracks.origin)]
    return "\n".join(lines) + "\n"
