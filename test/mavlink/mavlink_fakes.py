"""A fake autopilot link for the bridge state machines: messages go through real MAVLink 2 bytes."""
from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mav2

from followme_nodes.mavlink.autopilots import make_core
from followme_nodes.mavlink.common import BridgeConfig, Log, Send, Status

ORIGIN = (39.725298, -0.733694, 393.62)
GUIDED, LOITER, STABILIZE, LAND = 4, 5, 0, 9
ARMED = mav2.MAV_MODE_FLAG_SAFETY_ARMED | mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
DISARMED = mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


class FakeAutopilot:
    """Encodes messages as the autopilot (system ``sysid``) would and feeds them to a bridge core."""

    def __init__(self, autopilot: str = "ardupilot", sysid: int = 1, **cfg):
        self.core = make_core(BridgeConfig(autopilot=autopilot, target_system=sysid, origin=ORIGIN, **cfg))
        self.enc = mav2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.other = mav2.MAVLink(None, srcSystem=sysid + 50, srcComponent=1)
        self.parser = mav2.MAVLink(None, srcSystem=255, srcComponent=191)
        self.parser.robust_parsing = True
        self.bridge_enc = mav2.MAVLink(None, srcSystem=255, srcComponent=191)
        self.actions: list = []
        self.ap = mav2.MAV_AUTOPILOT_PX4 if autopilot == "px4" else mav2.MAV_AUTOPILOT_ARDUPILOTMEGA

    def bytes_in(self, data: bytes, now: float) -> list:
        out = []
        for m in self.parser.parse_buffer(data) or []:
            out += self.core.handle(m, now)
        return self._keep(out)

    def feed(self, msg, now: float, enc=None) -> list:
        data = msg.pack(enc or self.enc)
        (enc or self.enc).seq = ((enc or self.enc).seq + 1) % 256
        return self.bytes_in(data, now)

    def heartbeat(self, now: float, mode: int, armed: bool) -> list:
        return self.feed(mav2.MAVLink_heartbeat_message(mav2.MAV_TYPE_QUADROTOR, self.ap, ARMED if armed else DISARMED,
                                                        mode, 4 if armed else 3, 3), now)

    def ready(self, now: float, lat: float = ORIGIN[0], lon: float = ORIGIN[1], alt: float = ORIGIN[2]) -> list:
        """The autopilot knows where it is: a 3D fix, an EKF using it, and its home position."""
        acts = self.feed(mav2.MAVLink_gps_raw_int_message(int(now * 1e6), 3, int(lat * 1e7), int(lon * 1e7),
                                                          int(alt * 1000), 80, 120, 0, 65535, 10), now)
        acts += self.feed(mav2.MAVLink_ekf_status_report_message(0x3FF, 0.1, 0.1, 0.1, 0.1, 0.0), now)
        return acts + self.feed(mav2.MAVLink_home_position_message(
            int(lat * 1e7), int(lon * 1e7), int(alt * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0), now)

    def ack(self, now: float, cmd: int, result: int) -> list:
        return self.feed(mav2.MAVLink_command_ack_message(cmd, result), now)

    def tick(self, now: float) -> list:
        return self._keep(self.core.tick(now))

    def _keep(self, acts: list) -> list:
        for a in acts:
            if isinstance(a, Send):
                a.msg.pack(self.bridge_enc)   # everything the bridge sends must encode
        self.actions += acts
        return acts


def sent(actions: list, mtype: str | None = None) -> list:
    return [a.msg for a in actions if isinstance(a, Send) and (mtype is None or a.msg.get_type() == mtype)]


def commands(actions: list, cmd: int | None = None) -> list:
    return [m for m in sent(actions, "COMMAND_LONG") if cmd is None or m.command == cmd]


def logs(actions: list, level: str | None = None) -> list[str]:
    return [a.text for a in actions if isinstance(a, Log) and (level is None or a.level == level)]


def statuses(actions: list) -> list[dict]:
    return [a.fields for a in actions if isinstance(a, Status)]
