"""The FollowMe protocol messages (paper section 4.3, Figure 4) as typed, immutable classes.

Every message carries the envelope fields ``sender`` (UAV id, 0..65535), ``seq`` (per-sender
sequence number, uint32, wraps) and ``stamp`` (seconds, the sender's clock when the content
was sampled).  Positions are local ENU metres in the mission frame ``map``; headings are
**compass** radians (0 = north, clockwise) in [0, 2π).
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import ClassVar


class MsgType(IntEnum):
    """Wire values of the message types."""

    HELLO = 1
    TAKEOFF = 2
    READY = 3
    COORDINATES = 4
    LAND = 5


@dataclass(frozen=True)
class Message:
    """Envelope fields common to every message."""

    sender: int
    seq: int
    stamp: float

    TYPE: ClassVar[MsgType]


@dataclass(frozen=True)
class Hello(Message):
    """The paper's *ID* message: a slave announces itself.  ``position`` is its ENU location (m)."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)

    TYPE: ClassVar[MsgType] = MsgType.HELLO


@dataclass(frozen=True)
class TakeOff(Message):
    """Master → slaves: where the formation is and who is in it.

    ``origin_lat_deg``/``origin_lon_deg``/``origin_alt_m`` define the mission frame the
    positions are in, so a slave adopts its master's frame.  ``position`` is the master's ENU
    position (m), ``heading`` its compass heading (rad), ``formation`` the wire value of
    :class:`followme_core.formations.FormationKind`, ``distance`` d (m), ``altitude`` the
    flight altitude above the origin (m), ``slave_ids`` the ordered slot list (slave k is
    ``slave_ids[k]``), and ``custom_offsets`` the body-frame offsets (x right, y forward; m)
    when ``formation`` is custom (empty otherwise).
    """

    origin_lat_deg: float = 0.0
    origin_lon_deg: float = 0.0
    origin_alt_m: float = 0.0
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    heading: float = 0.0
    formation: int = 1
    distance: float = 1.0
    altitude: float = 20.0
    slave_ids: tuple[int, ...] = ()
    custom_offsets: tuple[tuple[float, float], ...] = ()

    TYPE: ClassVar[MsgType] = MsgType.TAKEOFF

    def slot_of(self, uav_id: int) -> int | None:
        """Index of ``uav_id`` in the ordered slave list, or None if it is not in the swarm."""
        try:
            return self.slave_ids.index(uav_id)
        except ValueError:
            return None


@dataclass(frozen=True)
class Ready(Message):
    """Slave → master: in its slot and ready to follow ``master`` (the TakeOff sender)."""

    master: int = 0

    TYPE: ClassVar[MsgType] = MsgType.READY


@dataclass(frozen=True)
class Coordinates(Message):
    """Master → slaves: its state.  ``position`` ENU (m), ``heading`` compass rad, ``velocity``
    ENU (m/s), ``yaw_rate`` compass rad/s (positive clockwise, filtered by the master).
    ``acceleration``: the master's ENU acceleration (m/s²), sent only by masters that estimate
    it (None: not on the wire, the paper's message)."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    heading: float = 0.0
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rate: float = 0.0
    acceleration: tuple[float, float, float] | None = None

    TYPE: ClassVar[MsgType] = MsgType.COORDINATES


@dataclass(frozen=True)
class Land(Message):
    """Master → slaves: land now."""

    TYPE: ClassVar[MsgType] = MsgType.LAND


MESSAGE_CLASSES: dict[MsgType, type[Message]] = {
    MsgType.HELLO: Hello,
    MsgType.TAKEOFF: TakeOff,
    MsgType.READY: Ready,
    MsgType.COORDINATES: Coordinates,
    MsgType.LAND: Land,
}
