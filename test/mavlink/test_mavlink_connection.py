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
