"""pymavlink connection URLs with loopback defaults, and a non-blocking MAVLink 2 link.

Accepted forms (a missing host is 127.0.0.1, never a wildcard; give ``0.0.0.0`` or another
address explicitly to leave loopback):

=================================  ==================================================
``udpin:[HOST]:PORT``              listen for the autopilot's UDP (SITL ``--out``)
``udpout:[HOST]:PORT``             send to an autopilot listening on UDP
``udp:…``                          same as ``udpin:``
``tcp:[HOST]:PORT``                connect to a TCP server (SITL serial0: 5760)
``tcpin:[HOST]:PORT``              accept one TCP connection
``/dev/ttyACM0[:BAUD]``            serial device (``serial:`` prefix optional),
``serial:/dev/ttyUSB0:921600``     baud default 57600, or ``,BAUD``
=================================  ==================================================
"""
from __future__ import annotations

import contextlib
import io
import os
import re
import sys
import time
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil

LOOPBACK = "127.0.0.1"
DEFAULT_PORTS = {"udpin": 14550, "udpout": 14550, "tcp": 5760, "tcpin": 5760}
DEFAULT_BAUD = 57600
COMPANION_COMPONENT = 191   # MAV_COMP_ID_ONBOARD_COMPUTER
RECONNECT_PERIOD_S = 2.0    # a TCP link that dropped is tried again this often (one quick attempt)


class ConnectionError_(ValueError):
    """A connection URL that cannot be understood."""


@dataclass(frozen=True)
class ConnectionSpec:
    """A parsed connection: ``kind`` is udpin, udpout, tcp, tcpin or serial."""

    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    @property
    def url(self) -> str:
        """The URL as pymavlink's ``mavlink_connection`` takes it."""
        if self.kind == "serial":
            return self.device
        return f"{self.kind}:{self.host}:{self.port}"

    @property
    def is_loopback(self) -> bool:
        return self.kind == "serial" or self.host in (LOOPBACK, "localhost") or self.host.startswith("127.")


def parse_url(url: str) -> ConnectionSpec:
    """Parse a connection URL (see the module doc), filling loopback defaults."""
    u = str(url).strip()
    if not u:
        raise ConnectionError_("empty MAVLink connection URL")
    m = re.fullmatch(r"(udpin|udpout|udp|tcp|tcpin)(?::(.*))?", u)
    if m:
        kind = "udpin" if m.group(1) == "udp" else m.group(1)
        rest = m.group(2) or ""
        host, _, port = rest.rpartition(":") if ":" in rest else ("", "", rest)
        host = host or LOOPBACK
        if port == "":
            p = DEFAULT_PORTS[kind]
        else:
            try:
                p = int(port)
            except ValueError:
                raise ConnectionError_(f"bad port in {url!r}") from None
        if not 0 < p < 65536:
            raise ConnectionError_(f"port out of range in {url!r}")
        return ConnectionSpec(kind, host=host, port=p)
    dev = u[len("serial:"):] if u.startswith("serial:") else u
    baud = DEFAULT_BAUD
    mb = re.fullmatch(r"(.+?)[:,@](\d+)", dev)
    if mb:
        dev, baud = mb.group(1), int(mb.group(2))
    if not (dev.startswith("/dev/") or re.fullmatch(r"COM\d+", dev)):
        raise ConnectionError_(f"not a MAVLink connection: {url!r} (udpin:, udpout:, tcp:, tcpin: or a "
                               "serial device such as /dev/ttyACM0:921600)")
    return ConnectionSpec("serial", device=dev, baud=baud)


class MavlinkLink:
    """A non-blocking MAVLink 2 connection (pymavlink ``mavfile``) for one autopilot.

    :meth:`poll` returns whatever decoded messages have arrived (BAD_DATA included: the bridge
    counts them); :meth:`send` packs and sends one message; errors are counted, never raised.
    """

    def __init__(self, url: str, source_system: int = 255, source_component: int = COMPANION_COMPONENT,
                 connect_retries: int = 3) -> None:
        os.environ["MAVLINK20"] = "1"   # the dialect module pymavlink loads: MAVLink 2

        self.spec = parse_url(url)
        kw: dict[str, Any] = dict(source_system=source_system, source_component=source_component,
                                  dialect="ardupilotmega", robust_parsing=True, autoreconnect=True)
        if self.spec.kind == "serial":
            kw["baud"] = self.spec.baud
        if self.spec.kind == "tcp":
            kw["retries"] = connect_retries
        try:  # pymavlink prints its TCP retries: to stderr, so that stdout stays the command's output
            with contextlib.redirect_stdout(sys.stderr):
                self.conn = mavutil.mavlink_connection(self.spec.url, **kw)
        except OSError as exc:
            raise OSError(f"cannot connect to {url}: {exc.strerror or exc}") from None
        if self.spec.kind == "serial":
            self.conn.port.timeout = 0
        if self.spec.kind == "tcp":
            # pymavlink reconnects inside recv and send, sleeping between its retries: that would
            # freeze every bridge of the process while one autopilot is gone.  One attempt only,
            # and at most every RECONNECT_PERIOD_S (see poll).
            self.conn.retries = 0
        self.errors = 0
        self.reconnects = 0
        self._retry_at = 0.0

    def _down(self) -> bool:
        """A TCP link whose peer went away (pymavlink dropped its socket)."""
        return self.spec.kind == "tcp" and getattr(self.conn, "port", True) is None

    def _reconnect(self) -> bool:
        now = time.monotonic()
        if now < self._retry_at:
            return False
        self._retry_at = now + RECONNECT_PERIOD_S
        try:
            with contextlib.redirect_stdout(io.StringIO()):   # pymavlink prints each attempt
                self.conn.do_connect()
        except OSError:
            self.conn.port = None
            return False
        self.reconnects += 1
        return True

    def poll(self, max_messages: int = 1000) -> list:
        if self._down() and not self._reconnect():
            return []
        out = []
        for _ in range(max_messages):
            try:
                with contextlib.redirect_stdout(io.StringIO()):   # pymavlink prints "EOF on TCP socket"
                    m = self.conn.recv_msg()
            except Exception:  # noqa: BLE001 - a broken frame or socket hiccup is counted, not fatal
                self.errors += 1
                break
            if m is None:
                break
            out.append(m)
        return out

    def send(self, msg: Any) -> bool:
        if self._down():
            self.errors += 1
            return False
        try:
            self.conn.mav.send(msg)
            return True
        except Exception:  # noqa: BLE001
            self.errors += 1
            return False

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:  # noqa: BLE001
            pass


def open_link(url: str, source_system: int = 255, **kw: Any) -> MavlinkLink:
    return MavlinkLink(url, source_system=source_system, **kw)


__all__ = ["ConnectionSpec", "MavlinkLink", "parse_url", "open_link", "LOOPBACK", "ConnectionError_"]
