"""The tracks every export writes: a bag's vehicle odometry with WGS84 beside the local ENU.

Positions are the ``/uav{id}/odom`` poses (local ENU metres, frame ``map``), synchronised by
:func:`followme_nodes.analysis.loader.load_flight`; WGS84 comes from the mission origin through
:class:`followme_core.geodesy.MissionFrame`.  Headings are compass radians (0 = north, clockwise).
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from followme_core.geodesy import GeodesyError, MissionFrame


class ExportError(ValueError):
    """A bag or an option that cannot be exported: one line that names the file."""


@dataclass
class ExportTracks:
    """A flight's tracks.

    ``ids``: UAV ids (index 0 the master); ``t`` (T,) s since ``t0_ns``; ``enu`` (T, N, 3) ENU m in
    ``map``; ``heading`` (T, N) compass rad; ``lat``/``lon`` (T, N) deg and ``alt`` (T, N) m above
    the WGS84 ellipsoid; ``origin`` (lat deg, lon deg, alt m) of ``map``; ``t0_ns`` the time base of
    the first sample (header stamps: sim time for simulated flights).
    """

    path: str
    ids: list[int]
    t: np.ndarray
    enu: np.ndarray
    heading: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    origin: tuple[float, float, float]
    t0_ns: int

    @property
    def roles(self) -> list[str]:
        """``master`` for index 0, ``slave`` for the others."""
        return ["master"] + ["slave"] * (len(self.ids) - 1)

    def resampled(self, rate_hz: float | None) -> ExportTracks:
        """Every sample at most ``1/rate_hz`` s after the last one kept (None: all of them)."""
        if rate_hz is None or len(self.t) == 0:
            return self
        keep = [0]
        for k in range(1, len(self.t)):
            if self.t[k] - self.t[keep[-1]] >= 1.0 / rate_hz - 1e-9:
                keep.append(k)
        if keep[-1] != len(self.t) - 1:
            keep.append(len(self.t) - 1)  # the flight's last pose is kept
        k = np.asarray(keep)
        return ExportTracks(self.path, self.ids, self.t[k], self.enu[k], self.heading[k], self.lat[k], self.lon[k],
                            self.alt[k], self.origin, self.t0_ns)


def _origin(record: dict, path: str) -> tuple[float, float, float]:
    # a flight's record keeps the origin in its mission; older and synthetic records beside it
    origin = (record.get("mission") or {}).get("origin", record.get("origin"))
    try:
        lat, lon, alt = (float(v) for v in origin)
    except (TypeError, ValueError):
        raise ExportError(f"{path}: the mission record has no origin (lat, lon, alt)") from None
    return lat, lon, alt


def load_tracks(path: str | os.PathLike[str]) -> ExportTracks:
    """The tracks of the FollowMe bag at ``path``; ExportError or AnalysisError (one line) for bad input."""
    from ..analysis.loader import load_flight  # lazy: the bag reader loads only when a bag is exported

    flight = load_flight(path)
    origin = _origin(flight.record, str(path))
    try:
        frame = MissionFrame(*origin)
    except GeodesyError as exc:
        raise ExportError(f"{path}: mission origin {origin}: {exc}") from None
    lat, lon, alt = frame.enu_to_wgs84(flight.pos)
    return ExportTracks(str(path), list(flight.ids), flight.t, flight.pos, flight.heading, np.asarray(lat),
                        np.asarray(lon), np.asarray(alt), origin, int(flight.t0_ns))
