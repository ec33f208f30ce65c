"""Events into and actions out of the protocol state machines.

The machines read no clock and start no thread: every event carries ``now`` (seconds, the
caller's clock, sim or wall), and every effect is an action the caller carries out.
Positions are ENU metres in the mission frame ``map``; headings compass radians.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..control import Setpoint
from ..messages import Message


# --- events ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Event:
    now: float


@dataclass(frozen=True)
class VehicleReady(Event):
    """The flight controller accepts commands (the paper's *UAVs ready*)."""


@dataclass(frozen=True)
class Received(Event):
    """A protocol message arrived (already decoded).  ``epoch``: the sender's boot id from a
    verified tag (:mod:`followme_msgs_py.auth`); None when the link is not authenticated."""

    msg: Message
    epoch: int | None = None


@dataclass(frozen=True)
class VehicleState(Event):
    """The own vehicle's state: ENU position (m), ENU velocity (m/s), compass heading (rad),
    compass yaw rate (rad/s), and whether it is on the ground / armed."""

    position: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    velocity: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    heading: float = 0.0
    yaw_rate: float = 0.0
    landed: bool = True
    armed: bool = False


@dataclass(frozen=True)
class Tick(Event):
    """Time passes; periodic sends and timeouts are evaluated."""


@dataclass(frozen=True)
class OperatorSetup(Event):
    """The operator presses *setup* (master)."""


@dataclass(frozen=True)
class OperatorStart(Event):
    """The operator presses *start* (master)."""


@dataclass(frozen=True)
class OperatorLand(Event):
    """End of flight: the operator or pilot lands (master), e.g. LAND mode or trace end."""


@dataclass(frozen=True)
class OperatorProceed(Event):
    """Go on without the slaves reported missing during setup (master)."""


@dataclass(frozen=True)
class OperatorReform(Event):
    """Change the formation (master): ``formation`` (a :class:`~followme_core.formations.FormationKind`
    name), ``distance_m`` d (m), ``custom_offsets`` (body frame x right, y forward; m) for a custom
    one.  Before setup it replaces the configured formation; in Follow me the swarm moves to it."""

    formation: str = "matrix"
    distance_m: float = 50.0
    custom_offsets: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class VehicleLanded(Event):
    """The master's own vehicle came down or is coming down (it touched down, disarmed, or
    entered LAND/RTL): the pilot has ended the flight.  ``reason`` says which."""

    reason: str = ""


@dataclass(frozen=True)
class VehicleFault(Event):
    """The vehicle link or autopilot failed (e.g. heartbeat lost); ``reason`` says what."""

    reason: str = ""


# --- actions -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Action:
    pass


@dataclass(frozen=True)
class Send(Action):
    """Transmit a protocol message (broadcast from the master, uplink from a slave)."""

    msg: Message


@dataclass(frozen=True)
class StateChanged(Action):
    old: str
    new: str
    now: float


@dataclass(frozen=True)
class Arm(Action):
    """Arm the vehicle (GUIDED)."""


@dataclass(frozen=True)
class TakeOffTo(Action):
    """Take off to ``altitude_m`` (ENU z in the mission frame, m)."""

    altitude_m: float


@dataclass(frozen=True)
class GoTo(Action):
    """Fly to a setpoint (GUIDED)."""

    setpoint: Setpoint


@dataclass(frozen=True)
class Hold(Action):
    """Brake and hold position and altitude."""


@dataclass(frozen=True)
class LandNow(Action):
    """Land in place."""


@dataclass(frozen=True)
class ReturnToLaunch(Action):
    """Return to launch and land."""


@dataclass(frozen=True)
class LimitPilot(Action):
    """Bound what the pilot can ask of the master's vehicle (master): ``params`` are the
    ArduCopter parameters (firmware units) that impose ``limits`` (a
    :class:`~followme_core.governor.PilotLimits`)."""

    limits: Any
    params: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class MissingSlaves(Action):
    """Slaves in the TakeOff list that stopped answering during setup (master)."""

    ids: tuple[int, ...]


@dataclass(frozen=True)
class SlaveLost(Action):
    """A slave of the formation stopped flying in it (master, in Follow me): it went silent
    (no Status for the status timeout), or its Status says it is landing or failed.  ``reason``
    says which.  Its slot is free from now on."""

    uav_id: int
    reason: str = ""


@dataclass(frozen=True)
class FormationChanged(Action):
    """The formation the master flies from now on (master, after a Reform): ``revision``,
    ``formation`` name, ``distance_m`` (m), ``slave_ids`` (slot order; FREE_SLOT for a free slot)."""

    revision: int
    formation: str
    distance_m: float
    slave_ids: tuple[int, ...]


@dataclass(frozen=True)
class Log(Action):
    text: str
    level: str = "info"


class MachineBase:
    """What both protocol machines do alike: number their messages and announce state changes.
    Subclasses have ``state`` (a str Enum), ``_seq`` (the last sequence number sent),
    ``_last_rx_seq`` (last sequence heard per sender) and ``counters``."""

    state: Any
    _seq: int
    _last_rx_seq: dict[int, int]
    counters: dict[str, int]

    def _fresh(self, msg: Message) -> bool:
        """True for a message newer than the last one from its sender (RFC 1982 on the uint32
        sequence); duplicates and out-of-order copies are counted and refused."""
        last = self._last_rx_seq.get(msg.sender)
        if last is not None and not seq_newer(msg.seq, last):
            self.counters["duplicate"] += 1
            return False
        self._last_rx_seq[msg.sender] = msg.seq
        return True

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFFFFFFFF
        return self._seq

    def _goto(self, new: Any, now: float, out: list[Action]) -> None:
        if new != self.state:
            out.append(StateChanged(self.state.value, new.value, now))
            self.state = new


def seq_newer(a: int, b: int) -> bool:
    """RFC 1982 serial-number comparison on uint32: is ``a`` newer than ``b``?"""
    diff = (a - b) & 0xFFFFFFFF
    return 0 < diff < 0x80000000
