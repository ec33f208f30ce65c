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
    STATUS = 6
    REFORM = 7


FREE_SLOT = 0xFFFF
"""The id that marks a free slot in a slave list (TakeOff, Reform): no UAV has it."""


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
    ``slave_ids[k]``; :data:`FREE_SLOT` for a slot nobody holds), and ``custom_offsets`` the
    body-frame offsets (x right, y forward; m) when ``formation`` is custom (empty otherwise).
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


@dataclass(frozen=True)
class Status(Message):
    """Slave → everyone, in flight (optional; the paper's slaves are silent once Ready): its ENU
    ``position`` (m) and ``velocity`` (m/s), its protocol ``state`` (the wire code of
    :class:`~followme_core.protocol.slave.SlaveState`, see ``STATUS_CODES`` there) and the
    ``master`` it follows.  The master learns from it that a slave is alive, and the other
    slaves where it is (the separation guard)."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    state: int = 0
    master: int = 0

    TYPE: ClassVar[MsgType] = MsgType.STATUS


@dataclass(frozen=True)
class Reform(Message):
    """Master → slaves, in Follow me: the formation from now on, and the transition to it.

    ``revision`` (uint16) grows with every change (repeats carry the same one); slot k belongs to
    ``slave_ids[k]`` (:data:`FREE_SLOT`: nobody); ``formation``, ``distance`` (m) and
    ``custom_offsets`` as in :class:`TakeOff`.  Every slave moves from its old slot to its new one
    on three legs that all slaves fly at once: ``climb_s`` to its crossing layer
    ``layers_m[k]`` (m above the flight altitude), ``cross_s`` across at that layer, ``climb_s``
    back down over the new slot.  The transition began ``elapsed_s`` before ``stamp``.
    """

    revision: int = 1
    formation: int = 1
    distance: float = 1.0
    slave_ids: tuple[int, ...] = ()
    layers_m: tuple[float, ...] = ()
    climb_s: float = 0.0
    cross_s: float = 0.0
    elapsed_s: float = 0.0
    custom_offsets: tuple[tuple[float, float], ...] = ()

    TYPE: ClassVar[MsgType] = MsgType.REFORM

    def slot_of(self, uav_id: int) -> int | None:
        """Index of ``uav_id`` in the slot list, or None if it has no slot."""
        try:
            return self.slave_ids.index(uav_id)
        except ValueError:
            return None


MESSAGE_CLASSES: dict[MsgType, type[Message]] = {
    MsgType.HELLO: Hello,
    MsgType.TAKEOFF: TakeOff,
    MsgType.READY: Ready,
    MsgType.COORDINATES: Coordinates,
    MsgType.LAND: Land,
    MsgType.STATUS: Status,
    MsgType.REFORM: Reform,
}
