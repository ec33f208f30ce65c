"""Connection URLs: loopback unless the user says otherwise."""
import pytest

from followme_nodes.mavlink.connection import ConnectionError_, parse_url


@pytest.mark.parametrize("url, expect", [
    ("udpin:", "udpin:127.0.0.1:14550"),
    ("udp::14551", "udpin:127.0.0.1:14551"),
    ("udpin:14552", "udpin:127.0.0.1:14552"),
    ("udpout:", "udpout:127.0.0.1:14550"),
    ("tcp:", "tcp:127.0.0.1:5760"),
    ("tcp::5770", "tcp:127.0.0.1:5770"),
    ("tcpin:5800", "tcpin:127.0.0.1:5800"),
    ("udpin:0.0.0.0:14550", "udpin:0.0.0.0:14550"),
    ("tcp:192.168.1.5:5760", "tcp:192.168.1.5:5760"),
])
def test_network_urls(url, expect):
    spec = parse_url(url)
    assert spec.url == expect
    assert spec.is_loopback == expect.split(":")[1].startswith("127.")


@pytest.mark.parametrize("url, dev, baud", [
    ("/dev/ttyACM0", "/dev/ttyACM0", 57600),
    ("/dev/ttyUSB0:921600", "/dev/ttyUSB0", 921600),
    ("serial:/dev/serial0,115200", "/dev/serial0", 115200),
    ("COM3:57600", "COM3", 57600),
])
def test_serial_urls(url, dev, baud):
    spec = parse_url(url)
    assert (spec.kind, spec.device, spec.baud) == ("serial", dev, baud)


@pytest.mark.parametrize("url", ["", "http://x", "tcp:host:notaport", "udpin::70000", "ttyS0"])
def test_bad_urls(url):
    with pytest.raises(ConnectionError_):
        parse_url(url)


def test_tcp_link_whose_autopilot_died_never_blocks_and_reconnects(monkeypatch):
    """An autopilot gone (SITL killed) must not freeze the other bridges of the process: pymavlink's
    own reconnect sleeps between retries inside recv."""
    import socket
    import time

    from pymavlink import mavutil

    from followme_nodes.mavlink.connection import MavlinkLink

    slept, real_sleep = [], time.sleep   # pymavlink's retry sleeps (1 s) recorded, not slept
    monkeypatch.setattr(mavutil.time, "sleep", lambda s: slept.append(s) if s >= 0.5 else real_sleep(s))

    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]
    link = MavlinkLink(f"tcp:127.0.0.1:{port}")
    try:
        c, _ = srv.accept()
        c.close()
        srv.close()
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            assert link.poll() == []
            link.send(None)
            time.sleep(0.01)
        assert link._down() and slept == []   # pymavlink alone sleeps 1 s between its retries
        srv = socket.socket()
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        srv.bind(("127.0.0.1", port))
        srv.listen(1)
        end = time.monotonic() + 5.0
        while link._down() and time.monotonic() < end:
            link.poll()
            time.sleep(0.05)
        assert not link._down() and link.reconnects == 1
    finally:
        link.close()
        srv.close()
