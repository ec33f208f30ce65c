"""Geodesy: UTM with a fixed mission zone, and local ENU about the origin."""
import numpy as np
import pytest

from followme_core.geodesy import GeodesyError, MissionFrame, utm_zone_for


def test_zone_from_origin_and_exceptions():
    assert utm_zone_for(39.48, -0.34) == (30, True)   # Valencia, the paper's flight
    assert utm_zone_for(-35.36, 149.17) == (55, False)  # ArduPilot SITL default home
    assert utm_zone_for(60.0, 5.0) == (32, True)       # Norway exception
    with pytest.raises(GeodesyError):
        utm_zone_for(89.0, 0.0)


def test_utm_round_trip_and_known_point():
    f = MissionFrame(39.4817, -0.3400)
    e, n = f.wgs84_to_utm(39.4817, -0.3400)
    assert 700_000 < float(e) < 730_000 and 4_370_000 < float(n) < 4_380_000
    lat, lon = f.utm_to_wgs84(e, n)
    assert float(lat) == pytest.approx(39.4817, abs=1e-9) and float(lon) == pytest.approx(-0.34, abs=1e-9)


def test_zone_stays_fixed_across_a_zone_edge():
    # origin just west of the 0° meridian (zone 30); a point 2 km east lies in zone 31
    f = MissionFrame(39.5, -0.01)
    assert f.zone == (30, True)
    e0, _ = f.wgs84_to_utm(39.5, -0.01)
    e1, _ = f.wgs84_to_utm(39.5, 0.013)
    assert 1800 < float(e1 - e0) < 2200  # continuous in one grid, no jump of ~600 km
    forced = MissionFrame(39.5, -0.01, utm_zone=31)
    assert forced.zone == (31, True)


def test_enu_axes_and_round_trip():
    f = MissionFrame(39.48, -0.34, 10.0)
    p = f.wgs84_to_enu(39.48 + 0.001, -0.34, 10.0)
    assert p[0] == pytest.approx(0.0, abs=1e-6) and p[1] == pytest.approx(111.0, abs=0.5)
    q = f.wgs84_to_enu(39.48, -0.34 + 0.001, 15.0)
    assert q[0] == pytest.approx(85.8, abs=0.5) and q[2] == pytest.approx(5.0, abs=1e-3)
    enu = np.array([[120.0, -40.0, 30.0], [-500.0, 800.0, 2.0]])
    lat, lon, alt = f.enu_to_wgs84(enu)
    assert np.allclose(f.wgs84_to_enu(lat, lon, alt), enu, atol=1e-6)


def test_utm_and_enu_agree_locally():
    f = MissionFrame(39.48, -0.34, 0.0)
    e0, n0 = f.wgs84_to_utm(39.48, -0.34)
    lat, lon, _ = f.enu_to_wgs84([300.0, 200.0, 0.0])
    e, n = f.wgs84_to_utm(lat, lon)
    de, dn = float(e - e0), float(n - n0)
    # same length up to the UTM scale factor (0.9996..1.001 in a zone)
    assert np.hypot(de, dn) / np.hypot(300.0, 200.0) == pytest.approx(1.0, abs=1e-3)
    # rotated by the grid convergence γ = atan(tan(λ − λ0)·sin φ), λ0 = −3° for zone 30
    gamma = np.degrees(np.arctan(np.tan(np.radians(-0.34 + 3.0)) * np.sin(np.radians(39.48))))
    turn = np.degrees(np.arctan2(200.0, 300.0) - np.arctan2(dn, de))
    assert turn == pytest.approx(-gamma, abs=0.02)


def test_bad_origin():
    with pytest.raises(GeodesyError):
        MissionFrame(float("nan"), 0.0)
    with pytest.raises(GeodesyError):
        MissionFrame(10.0, 0.0, utm_zone=61)
