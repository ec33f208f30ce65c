"""CSV export: one row per UAV and sample."""
from __future__ import annotations

import csv
from typing import TextIO

from .tracks import ExportTracks

COLUMNS = ("t_s", "uav", "role", "x_m", "y_m", "z_m", "heading_rad", "lat_deg", "lon_deg", "alt_m")


def write_csv(tracks: ExportTracks, out: TextIO) -> None:
    """Columns :data:`COLUMNS`: time s since the first sample; x/y/z ENU m in ``map``; compass
    heading rad (0 = north, clockwise); WGS84 lat/lon deg and altitude m above the ellipsoid."""
    w = csv.writer(out, lineterminator="\n")
    w.writerow(COLUMNS)
    roles = tracks.roles
    for s, t in enumerate(tracks.t.tolist()):
        for k, uid in enumerate(tracks.ids):
            x, y, z = tracks.enu[s, k].tolist()
            w.writerow((f"{t:.3f}", uid, roles[k], f"{x:.3f}", f"{y:.3f}", f"{z:.3f}",
                        f"{tracks.heading[s, k]:.5f}", f"{tracks.lat[s, k]:.8f}", f"{tracks.lon[s, k]:.8f}",
                        f"{tracks.alt[s, k]:.3f}"))
