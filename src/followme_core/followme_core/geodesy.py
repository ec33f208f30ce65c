"""Geodesy for a mission: WGS84 ↔ UTM (zone fixed per mission) and WGS84 ↔ local ENU.

The local frame ``map`` is East-North-Up metres on the tangent plane at the mission origin
(REP-103).  UTM is offered because the paper's messages carry UTM; the zone is chosen once,
from the origin (or given), so a swarm that crosses a zone edge stays in one grid.
All transforms go through pyproj.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pyproj import Transformer


class GeodesyError(ValueError):
    """Raised for impossible coordinates or zones."""


def utm_zone_for(lat_deg: float, lon_deg: float) -> tuple[int, bool]:
    """Standard UTM zone (1..60) and hemisphere (True = north) for a WGS84 point, with the
    Norway and Svalbard exceptions."""
    if not (-80.0 <= lat_deg <= 84.0):
        raise GeodesyError(f"latitude {lat_deg} is outside UTM's range [-80, 84]")
    if not (-180.0 <= lon_deg <= 180.0):
        raise GeodesyError(f"longitude {lon_deg} is outside [-180, 180]")
    zone = int((lon_deg + 180.0) // 6.0) % 60 + 1
    if 56.0 <= lat_deg < 64.0 and 3.0 <= lon_deg < 12.0:
        zone = 32
    if 72.0 <= lat_deg <= 84.0 and lon_deg >= 0.0:
        for lo, hi, z in ((0, 9, 31), (9, 21, 33), (21, 33, 35), (33, 42, 37)):
            if lo <= lon_deg < hi:
                zone = z
    return zone, lat_deg >= 0.0


def utm_epsg(zone: int, north: bool) -> int:
    """EPSG code of a WGS84 UTM zone."""
    if not 1 <= zone <= 60:
        raise GeodesyError(f"UTM zone {zone} is not in 1..60")
    return (32600 if north else 32700) + zone


@dataclass(frozen=True)
class MissionFrame:
    """The mission's reference: WGS84 origin (degrees, metres ellipsoidal) and a fixed UTM zone.

    ``utm_zone``/``utm_north`` default to the origin's zone.
    """

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0
    utm_zone: int | None = None
    utm_north: bool | None = None
    _zone: tuple[int, bool] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("lat_deg", "lon_deg", "alt_m"):
            if not np.isfinite(getattr(self, name)):
                raise GeodesyError(f"mission origin {name} is not finite")
        auto_zone, auto_north = utm_zone_for(self.lat_deg, self.lon_deg)
        zone = auto_zone if self.utm_zone is None else int(self.utm_zone)
        north = auto_north if self.utm_north is None else bool(self.utm_north)
        utm_epsg(zone, north)
        object.__setattr__(self, "_zone", (zone, north))

    @property
    def zone(self) -> tuple[int, bool]:
        """(zone number, is_north) in force for this mission."""
        return self._zone

    @cached_property
    def _to_utm(self) -> Transformer:
        return Transformer.from_crs(4326, utm_epsg(*self._zone), always_xy=True)

    @cached_property
    def _from_utm(self) -> Transformer:
        return Transformer.from_crs(utm_epsg(*self._zone), 4326, always_xy=True)

    @cached_property
    def _to_enu(self) -> Transformer:
        pipeline = (
            "+proj=pipeline +step +proj=axisswap +order=2,1 +step +proj=unitconvert +xy_in=deg +xy_out=rad "
            "+step +proj=cart +ellps=WGS84 "
            f"+step +proj=topocentric +ellps=WGS84 +lat_0={self.lat_deg!r} +lon_0={self.lon_deg!r} +h_0={self.alt_m!r}"
        )
        return Transformer.from_pipeline(pipeline)

    # --- UTM --------------------------------------------------------------------------------
    def wgs84_to_utm(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> tuple[NDArray, NDArray]:
        """WGS84 degrees to (easting, northing) metres in the mission's fixed zone."""
        e, n = self._to_utm.transform(np.asarray(lon_deg, float), np.asarray(lat_deg, float))
        return np.asarray(e), np.asarray(n)

    def utm_to_wgs84(self, easting: ArrayLike, northing: ArrayLike) -> tuple[NDArray, NDArray]:
        """(easting, northing) metres in the mission's zone to WGS84 (lat, lon) degrees."""
        lon, lat = self._from_utm.transform(np.asarray(easting, float), np.asarray(northing, float))
        return np.asarray(lat), np.asarray(lon)

    # --- local ENU --------------------------------------------------------------------------
    def wgs84_to_enu(self, lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike = 0.0) -> NDArray[np.float64]:
        """WGS84 (deg, deg, m ellipsoidal) to local ENU metres about the origin; shape (..., 3)."""
        lat, lon, alt = np.broadcast_arrays(np.asarray(lat_deg, float), np.asarray(lon_deg, float),
                                            np.asarray(alt_m, float))
        x, y, z = self._to_enu.transform(lat, lon, alt)
        return np.stack([np.asarray(x), np.asarray(y), np.asarray(z)], axis=-1)

    def enu_to_wgs84(self, enu: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        """Local ENU metres (..., 3) to WGS84 (lat deg, lon deg, alt m ellipsoidal)."""
        p = np.asarray(enu, dtype=float)
        lat, lon, alt = self._to_enu.transform(p[..., 0], p[..., 1], p[..., 2], direction="INVERSE")
        return np.asarray(lat), np.asarray(lon), np.asarray(alt)

    def utm_to_enu(self, easting: ArrayLike, northing: ArrayLike, alt_m: ArrayLike = 0.0) -> NDArray[np.float64]:
        """UTM (mission zone) plus ellipsoidal altitude to local ENU metres."""
        lat, lon = self.utm_to_wgs84(easting, northing)
        return self.wgs84_to_enu(lat, lon, alt_m)
