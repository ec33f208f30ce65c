"""Pilot trace import (ArduSim .txt and a generated .tlog) and load_trace on every format."""
from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest

from followme_msgs_py.bag import BagReader, check_rosbag2_compat
from followme_sim.pilot import PilotTrace, TraceError, default_trace_path, import_trace, load_trace
from followme_sim.pilot.trace_import import main as import_main

DATA = Path(__file__).resolve().parents[1] / "data" / "FollowMeRealFlight.txt"


@pytest.fixture(scope="module")
def real_bag(tmp_path_factory):
    dst = tmp_path_factory.mktemp("pilot") / "pilot.mcap"
    import_trace(DATA, dst)
    return dst


def test_real_trace_bag_layout(real_bag):
    assert check_rosbag2_compat(real_bag) == []
    assert real_bag.stat().st_size < 1_000_000
    with BagReader(real_bag) as r:
        assert {t: (i.msgtype, i.count) for t, i in r.topics.items()} == {
            "/pilot/rc": ("sensor_msgs/msg/Joy", 3330), "/pilot/fix": ("sensor_msgs/msg/NavSatFix", 1335),
            "/pilot/heading": ("std_msgs/msg/Float64", 1335), "/pilot/rel_alt": ("std_msgs/msg/Float64", 1335),
            "/pilot/speed": ("std_msgs/msg/Float64", 1335)}
        m = r.mission
        assert m["source"] == "ArduSim" and m["license"] == "Apache-2.0" and m["utm_zone"] == "30N"
        assert m["source_path"] == "src/main/resources/protocols/followMe/FollowMeRealFlight.txt"
        assert r.start_ns == 0
        (_, t, joy), = [x for _, x in zip(range(1), r.messages("/pilot/rc"))]
        assert list(joy.buttons) == [994, 2006, 982, 2006]
        np.testing.assert_allclose(joy.axes, [-1.0, 1.0, -1.0, 1.0], atol=0.02)
        (_, t, fix), = [x for _, x in zip(range(1), r.messages("/pilot/fix"))]
    assert 39.0 < fix.latitude < 40.5 and -1.5 < fix.longitude < 0.0  # near Valencia
    assert fix.altitude == pytest.approx(393.62)


def test_load_trace_mcap_equals_txt(real_bag):
    a, b = load_trace(real_bag), load_trace(DATA)
    for k in ("rc_t", "rc_pwm", "gps_t", "gps_lat", "gps_lon", "gps_alt_abs", "gps_rel_alt", "gps_speed",
              "gps_heading"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert a.rc_pwm.shape == (3330, 4) and a.gps_t.shape == (1335,)
    assert a.duration == pytest.approx(684.4, abs=0.5)
    assert 6.0 < a.takeoff_time < 8.0 and 665 < a.landing_time < 672
    assert a.gps_rel_alt.max() == pytest.approx(41.9)
    deg = np.degrees(a.gps_heading[a.gps_speed > 2])
    assert deg.min() > 279 and deg.max() < 307  # compass heading, as documented for this flight


def test_utm_conversion_roundtrip():
    from pyproj import Transformer

    from followme_sim.pilot.trace_import import utm30n_to_wgs84

    lat, lon = utm30n_to_wgs84(np.array([694233.55]), np.array([4399724.48]))
    e, n = Transformer.from_crs("EPSG:4326", "EPSG:32630", always_xy=True).transform(lon, lat)
    assert e[0] == pytest.approx(694233.55, abs=1e-3) and n[0] == pytest.approx(4399724.48, abs=1e-3)


def test_default_trace_path_is_packaged():
    p = default_trace_path()
    assert p.name == "pilot_trace.mcap" and p.parent.name == "data"
    tr = load_trace()
    assert isinstance(tr, PilotTrace) and len(tr.rc_t) == 3330


def _write_tlog(path: Path) -> None:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    class Sink:
        def write(self, b):  # MAVLink objects want a file; tlog needs a timestamp before each packet
            pass

    mav = mavlink.MAVLink(Sink(), srcSystem=1, srcComponent=1)
    out = bytearray()
    t0 = 1_700_000_000.0
    for i in range(20):
        t = t0 + 0.2 * i
        pwm = [1500 + 10 * i, 1400, 1000 + 40 * i, 1500]
        msg = mav.rc_channels_encode(int(200 * i), 8, *pwm, *([0] * 14), 255)
        out += struct.pack(">Q", int(t * 1e6)) + msg.pack(mav)
        if i % 2 == 0:
            gp = mav.global_position_int_encode(int(200 * i), int(39.5e7), int(-0.5e7 + 100 * i), 400_000 + 500 * i,
                                                500 * i, 300, 400, 0, 9000)
            out += struct.pack(">Q", int((t + 0.05) * 1e6)) + gp.pack(mav)
    path.write_bytes(bytes(out))


def test_tlog_import_and_load(tmp_path):
    tlog = tmp_path / "flight.tlog"
    _write_tlog(tlog)
    tr = load_trace(tlog)
    assert tr.rc_pwm.shape == (20, 4)
    assert list(tr.rc_pwm[3]) == [1530, 1400, 1120, 1500]
    np.testing.assert_allclose(np.diff(tr.rc_t), 0.2, atol=1e-5)
    assert tr.rc_t[0] == 0.0 and len(tr.gps_t) == 10
    np.testing.assert_allclose(tr.gps_lat, 39.5)
    assert tr.gps_alt_abs[2] == pytest.approx(402.0) and tr.gps_rel_alt[2] == pytest.approx(2.0)
    np.testing.assert_allclose(tr.gps_speed, 5.0)  # hypot(3, 4) m/s
    np.testing.assert_allclose(tr.gps_heading, math.pi / 2)  # hdg 90.00 deg = east
    dst = tmp_path / "flight.mcap"
    import_trace(tlog, dst)
    assert check_rosbag2_compat(dst) == []
    back = load_trace(dst)
    np.testing.assert_array_equal(back.rc_pwm, tr.rc_pwm)
    np.testing.assert_allclose(back.gps_t, tr.gps_t, atol=1e-9)
    np.testing.assert_allclose(back.gps_heading, tr.gps_heading)


def test_bad_inputs(tmp_path, capsys):
    bad = tmp_path / "bad.txt"
    bad.write_text("0,1,2\n")
    with pytest.raises(TraceError, match=r"bad.txt:1: bad row"):
        load_trace(bad)
    with pytest.raises(TraceError, match="unknown trace format"):
        import_trace(tmp_path / "x.gpx", tmp_path / "o.mcap")
    with pytest.raises(TraceError, match="no such file"):
        load_trace(tmp_path / "missing.mcap")
    assert import_main([str(bad), str(tmp_path / "o.mcap")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "Traceback" not in err
