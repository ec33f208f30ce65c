"""Geographic exports of a flight: KML (through fastkml) and GeoJSON (through geojson).

Coordinates are WGS84 degrees from the mission origin (:mod:`followme_core.geodesy`).  GeoJSON
(RFC 7946) takes the altitude as metres above the WGS84 ellipsoid, which is what the tracks hold.
KML's ``absolute`` altitude is above mean sea level, which the bag does not know, so KML tracks
use ``relativeToGround`` with the height above the mission origin (ENU up, m).  Times are the
bag's time base: header stamps, which are seconds since 1970 for real flights and sim time
(from 1970-01-01T00:00:00Z) for simulated ones.
"""
from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np

from .tracks import ExportTracks

COORD_DIGITS = 8  # 1e-8 deg is about 1 mm


def sample_times(tracks: ExportTracks) -> list[dt.datetime]:
    """UTC datetimes of the samples."""
    t0 = dt.datetime.fromtimestamp(0, dt.UTC) + dt.timedelta(microseconds=tracks.t0_ns // 1000)
    return [t0 + dt.timedelta(seconds=float(s)) for s in tracks.t]


def write_kml(tracks: ExportTracks, path: Path) -> None:
    """One Folder per UAV, each with a timed ``gx:Track`` (Google Earth's time slider) and a
    ``LineString`` of the whole path (for readers without the gx extension)."""
    # lazy: fastkml (lxml, dateutil) loads only when a KML file is written; every followme command imports this package
    from fastkml import KML, Document, Folder, Placemark
    from fastkml.enums import AltitudeMode
    from fastkml.geometry import LineString
    from fastkml.gx import Track, TrackItem
    from fastkml.times import KmlDateTime
    from pygeoif.geometry import LineString as GeoLineString
    from pygeoif.geometry import Point

    whens = [KmlDateTime(w) for w in sample_times(tracks)]
    folders = []
    for k, (uid, role) in enumerate(zip(tracks.ids, tracks.roles)):
        coords = list(zip(tracks.lon[:, k].tolist(), tracks.lat[:, k].tolist(), tracks.enu[:, k, 2].tolist()))
        track = Track(altitude_mode=AltitudeMode.relative_to_ground,
                      track_items=[TrackItem(when=w, coord=Point(*c)) for w, c in zip(whens, coords)])
        line = LineString(altitude_mode=AltitudeMode.relative_to_ground, geometry=GeoLineString(coords))
        folders.append(Folder(name=f"uav{uid}", description=f"{role}, UAV id {uid}", features=[
            Placemark(name=f"uav{uid} track", kml_geometry=track),
            Placemark(name=f"uav{uid} path", kml_geometry=line)]))
    lat, lon, alt = tracks.origin
    doc = Document(name=Path(tracks.path).name, features=folders,
                   description=f"FollowMe flight; map origin lat {lat} deg, lon {lon} deg, alt {alt} m "
                               "(WGS84 ellipsoid); altitudes are heights above that origin")
    KML(features=[doc]).write(path, prettyprint=True, precision=COORD_DIGITS)


def geojson_collection(tracks: ExportTracks):
    """A FeatureCollection: one LineString Feature per UAV (``[lon, lat, alt]``) with properties
    ``uav``, ``role``, ``t_s`` (seconds since ``start``, one per vertex), ``start`` (ISO 8601 UTC)
    and ``heading_rad`` (compass, 0 = north, clockwise, one per vertex); plus the origin as a Point."""
    # lazy: geojson only when a GeoJSON file is written
    import geojson

    start = sample_times(tracks)[0].isoformat() if len(tracks.t) else None
    feats = []
    for k, (uid, role) in enumerate(zip(tracks.ids, tracks.roles)):
        coords = np.stack([tracks.lon[:, k], tracks.lat[:, k], tracks.alt[:, k]], axis=-1).tolist()
        feats.append(geojson.Feature(
            id=f"uav{uid}", geometry=geojson.LineString(coords, precision=COORD_DIGITS),
            properties={"uav": uid, "role": role, "start": start, "t_s": np.round(tracks.t, 3).tolist(),
                        "heading_rad": np.round(tracks.heading[:, k], 5).tolist()}))
    lat, lon, alt = tracks.origin
    feats.append(geojson.Feature(id="origin", geometry=geojson.Point((lon, lat, alt), precision=COORD_DIGITS),
                                 properties={"role": "origin", "frame": "map"}))
    return geojson.FeatureCollection(feats)


def write_geojson(tracks: ExportTracks, path: Path) -> None:
    """:func:`geojson_collection` written to ``path``."""
    # lazy: geojson only when a GeoJSON file is written
    import geojson

    with open(path, "w") as f:
        geojson.dump(geojson_collection(tracks), f)
        f.write("\n")
