"""The slave's protocol state machine (paper Figure 3, lower line), with lost-link handling.

Start → Hello [Hello repeated] → (TakeOff naming this UAV) → Taking off → Moving to slot →
Wait master [Ready repeated] → (Coordinates) → Following → (Land) → Landing → Landed.

Lost link: in Following, no Coordinates for ``link_timeout_s`` → Link lost (hold: brake, keep
altitude); Coordinates back before ``abort_timeout_s`` → Following again; otherwise the abort
action runs: ``land`` in place (default), ``rtl`` or ``hold`` (keep holding, still resumable).
In Wait master, nothing from the master for ``wait_master_timeout_s`` (it landed, its Land was
lost, or it died before Follow me) runs the abort action too.
A slave follows only the master whose TakeOff named it.

Authenticated links (a :class:`Received` with an ``epoch``): a message is also refused unless
its stamp is fresh, its sequence number inside the sender's anti-replay window and its epoch the
current or a newer boot of the sender (:class:`~followme_core.protocol.admission.Admission`); a
restart of the master (new epoch) is followed without a lock-out.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from ..control import ControlLaw, LeaderState, PaperLaw, Setpoint, SetpointBatch, leader_of
from ..formations import FormationKind, make_formation
from ..messages import Coordinates, Hello, Land, Message, Ready, TakeOff
from .admission import DEFAULT_MAX_AGE_S, DEFAULT_WINDOW, Admission
from .events import (
    Action,
    Arm,
    Event,
    GoTo,
    Hold,
    LandNow,
    Log,
    MachineBase,
    Received,
    ReturnToLaunch,
    Send,
    TakeOffTo,
    Tick,
    VehicleFault,
    VehicleReady,
    VehicleState,
    seq_newer,
)

ABORT_ACTIONS = ("land", "rtl", "hold")


class SlaveState(str, Enum):
    START = "start"
    HELLO = "hello"
    TAKING_OFF = "taking_off"
    MOVING_TO_SLOT = "moving_to_slot"
    WAIT_MASTER = "wait_master"
    FOLLOWING = "following"
    LINK_LOST = "link_lost"
    RETURNING = "returning"
    LANDING = "landing"
    LANDED = "landed"
    FAULT = "fault"


@dataclass(frozen=True)
class SlaveConfig:
    """Slave parameters (times s, distances m).  ``resend_period_s``: if set, the control law is
    re-evaluated on ticks this often between Coordinates (useful for predictive laws); None
    reacts only to messages, as the paper's SlaveListener does."""

    uav_id: int
    hello_period_s: float = 0.5
    ready_period_s: float = 0.5
    link_timeout_s: float = 3.0
    abort_timeout_s: float = 15.0
    abort_action: str = "land"
    slot_tolerance_m: float = 3.0
    altitude_tolerance_m: float = 1.5
    resend_period_s: float | None = None
    max_age_s: float = DEFAULT_MAX_AGE_S
    replay_window: int = DEFAULT_WINDOW
    wait_master_timeout_s: float = 120.0  # in Wait master, nothing from the master this long → abort action

    def __post_init__(self) -> None:
        if self.abort_action not in ABORT_ACTIONS:
            raise ValueError(f"abort action '{self.abort_action}' is not one of {ABORT_ACTIONS}")
        if not 0 < self.link_timeout_s < self.abort_timeout_s:
            raise ValueError("need 0 < link_timeout_s < abort_timeout_s")
        for name in ("hello_period_s", "ready_period_s", "slot_tolerance_m", "altitude_tolerance_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"slave parameter {name} must be > 0")


@dataclass
class SlaveMachine(MachineBase):
    """Event in, actions out.  ``counters`` counts drops and missed Coordinates."""

    config: SlaveConfig
    law: ControlLaw = field(default_factory=PaperLaw)
    state: SlaveState = SlaveState.START
    master_id: int | None = None
    slot: int | None = None
    offset: np.ndarray | None = None
    takeoff: TakeOff | None = None
    leader: LeaderState | None = None
    counters: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        ("received", "unknown_sender", "not_in_swarm", "duplicate", "foreign_master", "coordinates_received",
         "coordinates_missed", "unexpected", "stale", "replayed", "old_epoch", "restarts"), 0))
    _seq: int = 0
    _last_coord_seq: int | None = None
    _last_rx_seq: dict[int, int] = field(default_factory=dict)
    _last_coord_rx: float = -np.inf
    _last_master_rx: float = -np.inf
    _next_hello: float = 0.0
    _next_ready: float = 0.0
    _next_resend: float = np.inf
    _vehicle: VehicleState | None = None
    _aborted: bool = False
    _admission: Admission | None = None

    def __post_init__(self) -> None:
        self._admission = Admission(self.config.max_age_s, self.config.replay_window, counters=self.counters)

    def _admit(self, msg: Message, epoch: int, now: float) -> bool:
        """Freshness of an authenticated message (counted by reason when refused); a new epoch of
        the sender resets the per-sender ordering, so a restarted master's seq 1 is not a duplicate."""
        adm = self._admission
        restart = adm.is_new_epoch(msg.sender, epoch)
        if adm.check(msg.sender, msg.seq, msg.stamp, epoch, now) is not None:
            return False
        if restart:
            self._last_rx_seq.pop(msg.sender, None)
            if msg.sender == self.master_id:
                self._last_coord_seq = None
        return True

    def _position(self) -> tuple[float, float, float]:
        v = self._vehicle
        return (0.0, 0.0, 0.0) if v is None else tuple(float(x) for x in v.position)

    def slot_setpoint(self) -> Setpoint:
        """The slot implied by the TakeOff message (master position and heading then), at flight altitude."""
        t = self.takeoff
        assert t is not None and self.offset is not None
        leader = LeaderState(position=np.array([t.position[0], t.position[1], t.altitude]), heading=t.heading,
                             stamp=t.stamp)
        sp = PaperLaw().setpoint(leader, self.offset, t.stamp)
        return Setpoint(position=sp.position, yaw=t.heading)

    # --- scheduling hints (let a driver skip idle machines) ---------------------------------
    _WATCHING = frozenset({"hello", "taking_off", "moving_to_slot", "landing", "returning"})

    @property
    def needs_vehicle_state(self) -> bool:
        """Whether :class:`VehicleState` events change anything in the current state."""
        return self.state.value in self._WATCHING

    def next_deadline(self) -> float:
        """Earliest time (s) at which a :class:`Tick` can produce an action; inf if none."""
        c, st = self.config, self.state
        if st is SlaveState.HELLO:
            return self._next_hello
        if st is SlaveState.WAIT_MASTER:
            if self._aborted:
                return self._next_ready
            return min(self._next_ready, self._last_master_rx + c.wait_master_timeout_s + 1e-6)
        if st is SlaveState.FOLLOWING:
            return min(self._last_coord_rx + c.link_timeout_s + 1e-6, self._next_resend)
        if st is SlaveState.LINK_LOST and not self._aborted:
            return self._last_coord_rx + c.abort_timeout_s + 1e-6
        return np.inf

    # --- entry point -----------------------------------------------------------------------
    def handle(self, event: Event) -> list[Action]:
        """Process one event; return the actions to carry out, in order."""
        out: list[Action] = []
        now = event.now
        if self.state is SlaveState.LANDED:
            return out
        if isinstance(event, VehicleReady):
            if self.state is SlaveState.START:
                self._goto(SlaveState.HELLO, now, out)
                self._next_hello = now
                self._tick(now, out)
        elif isinstance(event, VehicleState):
            self._vehicle = event
            self._on_vehicle(event, out)
        elif isinstance(event, Received):
            self._receive(event.msg, now, out, event.epoch)
        elif isinstance(event, VehicleFault):
            if self.state not in (SlaveState.FAULT,):
                out.append(Log(f"vehicle fault: {event.reason}; no further commands", "error"))
                self._goto(SlaveState.FAULT, now, out)
        elif isinstance(event, Tick):
            self._tick(now, out)
        return out

    def _on_vehicle(self, v: VehicleState, out: list[Action]) -> None:
        now, c = v.now, self.config
        if self.state is SlaveState.TAKING_OFF and self.takeoff is not None:
            if v.position[2] >= self.takeoff.altitude - c.altitude_tolerance_m:
                self._goto(SlaveState.MOVING_TO_SLOT, now, out)
                out.append(GoTo(self.slot_setpoint()))
        elif self.state is SlaveState.MOVING_TO_SLOT:
            target = self.slot_setpoint().position
            if (np.hypot(*(np.asarray(v.position[:2]) - target[:2])) <= c.slot_tolerance_m
                    and abs(v.position[2] - target[2]) <= c.altitude_tolerance_m):
                self._goto(SlaveState.WAIT_MASTER, now, out)
                self._next_ready = now
                self._tick(now, out)
        elif self.state in (SlaveState.LANDING, SlaveState.RETURNING) and v.landed and not v.armed:
            self._goto(SlaveState.LANDED, now, out)

    def _receive(self, msg: Message, now: float, out: list[Action], epoch: int | None = None) -> None:
        self.counters["received"] += 1
        if msg.sender == self.config.uav_id:
            return
        if self.state in (SlaveState.START, SlaveState.FAULT):
            return
        if isinstance(msg, (Hello, Ready)):
            return  # other slaves' uplink, heard on a shared medium
        if self.master_id is not None and msg.sender != self.master_id:
            self.counters["foreign_master"] += 1
            return
        if epoch is not None and not self._admit(msg, epoch, now):
            return
        if not self._fresh(msg):
            return
        self._last_master_rx = now
        if isinstance(msg, TakeOff):
            self._on_takeoff(msg, now, out)
        elif isinstance(msg, Coordinates):
            self._on_coordinates(msg, now, out)
        elif isinstance(msg, Land):
            if self.master_id is None:
                self.counters["unknown_sender"] += 1
            elif self.state not in (SlaveState.LANDING, SlaveState.LANDED):
                self._goto(SlaveState.LANDING, now, out)
                out.append(LandNow())
        else:
            self.counters["unexpected"] += 1

    def _on_takeoff(self, msg: TakeOff, now: float, out: list[Action]) -> None:
        if self.state is not SlaveState.HELLO:
            return  # repeats of the TakeOff we acted on
        k = msg.slot_of(self.config.uav_id)
        if k is None:
            self.counters["not_in_swarm"] += 1
            return
        try:
            formation = make_formation(FormationKind.parse(msg.formation), len(msg.slave_ids), msg.distance,
                                       custom_offsets=np.asarray(msg.custom_offsets) if msg.custom_offsets else None)
        except ValueError as exc:
            out.append(Log(f"ignoring TakeOff from {msg.sender}: {exc}", "error"))
            return
        self.master_id, self.slot, self.takeoff = msg.sender, k, msg
        self.offset = formation.offset(k)
        out.append(Log(f"slot {k} of {len(msg.slave_ids)} behind master {msg.sender}, offset {self.offset.tolist()} m"))
        self._goto(SlaveState.TAKING_OFF, now, out)
        out.append(Arm())
        out.append(TakeOffTo(float(msg.altitude)))

    def _on_coordinates(self, msg: Coordinates, now: float, out: list[Action]) -> None:
        if self.master_id is None or self.offset is None:
            self.counters["unknown_sender"] += 1
            return
        if self.state not in (SlaveState.WAIT_MASTER, SlaveState.FOLLOWING, SlaveState.LINK_LOST):
            self.counters["unexpected"] += 1
            return
        self._accept_coordinates(msg, leader_of(msg), now)
        if self.state is not SlaveState.FOLLOWING:
            if self.state is SlaveState.LINK_LOST:
                out.append(Log("Coordinates are back: following again"))
            self._goto(SlaveState.FOLLOWING, now, out)
        out.append(GoTo(self.law.setpoint(self.leader, self.offset, now)))

    def _accept_coordinates(self, msg: Coordinates, leader: LeaderState, now: float) -> None:
        """The bookkeeping of an accepted Coordinates (both the one-by-one and the batched path)."""
        if self._last_coord_seq is not None:
            self.counters["coordinates_missed"] += max(0, ((msg.seq - self._last_coord_seq) & 0xFFFFFFFF) - 1)
        self._last_coord_seq = msg.seq
        self.counters["coordinates_received"] += 1
        self._last_coord_rx = now
        self.leader = leader
        if self.config.resend_period_s:
            self._next_resend = now + self.config.resend_period_s

    def _plain_follow(self, msg: Coordinates, epoch: int | None = None) -> bool:
        """Whether ``msg`` only moves this slave's slot on: following its master, newer than the
        last message from it, and (authenticated) in its current epoch.  Exactly the case
        :func:`receive_coordinates` batches."""
        if self.state is not SlaveState.FOLLOWING or self.offset is None or msg.sender != self.master_id:
            return False
        if msg.sender == self.config.uav_id:
            return False
        if epoch is not None and self._admission.is_new_epoch(msg.sender, epoch):
            return False
        last = self._last_rx_seq.get(msg.sender)
        return last is None or seq_newer(msg.seq, last)

    def _tick(self, now: float, out: list[Action]) -> None:
        c = self.config
        st = self.state
        if st is SlaveState.HELLO and now >= self._next_hello - 1e-9:
            out.append(Send(Hello(sender=c.uav_id, seq=self._next_seq(), stamp=max(now, 0.0),
                                  position=self._position())))
            self._next_hello = now + c.hello_period_s
        elif (st is SlaveState.WAIT_MASTER and not self._aborted
              and now - self._last_master_rx > c.wait_master_timeout_s):
            # the master went silent before Follow me (it landed, died, or its Land was lost)
            self._abort(now, out, f"nothing from master {self.master_id} for {now - self._last_master_rx:.0f} s")
        elif st is SlaveState.WAIT_MASTER and now >= self._next_ready - 1e-9:
            out.append(Send(Ready(sender=c.uav_id, seq=self._next_seq(), stamp=max(now, 0.0),
                                  master=int(self.master_id or 0))))
            self._next_ready = now + c.ready_period_s
        elif st is SlaveState.FOLLOWING:
            if now - self._last_coord_rx > c.link_timeout_s:
                out.append(Log(f"no Coordinates for {now - self._last_coord_rx:.1f} s: holding", "warn"))
                self._goto(SlaveState.LINK_LOST, now, out)
                out.append(Hold())
            elif now >= self._next_resend and self.leader is not None and self.offset is not None:
                out.append(GoTo(self.law.setpoint(self.leader, self.offset, now)))
                self._next_resend = now + (c.resend_period_s or np.inf)
        elif st is SlaveState.LINK_LOST and not self._aborted and now - self._last_coord_rx > c.abort_timeout_s:
            self._abort(now, out, "link lost too long")

    def _abort(self, now: float, out: list[Action], why: str) -> None:
        """The abort action: land in place, return to launch, or hold (still resumable)."""
        c = self.config
        self._aborted = True
        if c.abort_action == "land":
            out.append(Log(f"{why}: landing in place", "error"))
            self._goto(SlaveState.LANDING, now, out)
            out.append(LandNow())
        elif c.abort_action == "rtl":
            out.append(Log(f"{why}: returning to launch", "error"))
            self._goto(SlaveState.RETURNING, now, out)
            out.append(ReturnToLaunch())
        else:
            out.append(Log(f"{why}: holding until Coordinates return", "error"))


@dataclass
class FollowBatch:
    """The outcome of one Coordinates broadcast for many slaves (see :func:`receive_coordinates`).

    ``following``: indices (into the slaves given) whose only action is ``GoTo(setpoints.row(j))``
    for the j-th of them; ``setpoints``: their setpoints; ``others``: index → the actions of the
    slaves handled one by one (every other state, duplicates, foreign masters...)."""

    following: list[int]
    setpoints: SetpointBatch | None
    others: dict[int, list[Action]]


def receive_coordinates(slaves: list[SlaveMachine], msg: Coordinates, now: float,
                        epoch: int | None = None) -> FollowBatch:
    """Each slave's ``handle(Received(now, msg, epoch))``, for one broadcast heard by many slaves.

    The common case (following its master, in order) is booked slave by slave and its setpoints
    come from one vectorised control-law call; every other slave takes the ordinary
    :meth:`SlaveMachine.handle`.  The state of every machine afterwards, its counters and its
    actions are those of the one-by-one calls."""
    following: list[int] = []
    others: dict[int, list[Action]] = {}
    law = None
    leader = None
    for k, s in enumerate(slaves):
        if s._plain_follow(msg, epoch) and (law is None or s.law is law):
            s.counters["received"] += 1
            if epoch is not None and not s._admit(msg, epoch, now):
                others[k] = []
                continue
            law = s.law
            if leader is None:
                leader = leader_of(msg)
            s._fresh(msg)
            s._accept_coordinates(msg, leader, now)
            following.append(k)
        else:
            others[k] = s.handle(Received(now, msg, epoch))
    batch = None
    if following:
        offsets = np.stack([slaves[k].offset for k in following])
        batch = law.setpoints(leader, offsets, now)
    return FollowBatch(following, batch, others)



def resend_setpoints(slaves: list[SlaveMachine], now: float) -> tuple[list[tuple[list[int], SetpointBatch]], list[int]]:
    """Each slave's ``handle(Tick(now))`` where that Tick only re-evaluates the control law
    (following, link alive, re-evaluation due), for many slaves at once.

    Returns the groups (indices into ``slaves`` that share one leader state and one law, and
    their setpoints from one vectorised call: the j-th slave's action is ``GoTo(batch.row(j))``)
    and the indices left for the ordinary :meth:`SlaveMachine.handle`.  Machines end in the
    state the one-by-one Ticks leave them in."""
    groups: dict[tuple[int, int], list[int]] = {}
    rest: list[int] = []
    for k, s in enumerate(slaves):
        c = s.config
        if (s.state is SlaveState.FOLLOWING and s.leader is not None and s.offset is not None
                and not now - s._last_coord_rx > c.link_timeout_s and now >= s._next_resend):
            groups.setdefault((id(s.leader), id(s.law)), []).append(k)
            s._next_resend = now + (c.resend_period_s or np.inf)
        else:
            rest.append(k)
    out = []
    for ks in groups.values():
        first = slaves[ks[0]]
        offsets = np.stack([slaves[k].offset for k in ks])
        out.append((ks, first.law.setpoints(first.leader, offsets, now)))
    return out, rest
