"""The slave's protocol state machine (paper Figure 3, lower line), with lost-link handling.

Start → Hello [Hello repeated] → (TakeOff naming this UAV) → Taking off → Moving to slot →
Wait master [Ready repeated] → (Coordinates) → Following → (Land) → Landing → Landed.

Lost link: in Following, no Coordinates for ``link_timeout_s`` → Link lost (hold: brake, keep
altitude); Coordinates back before ``abort_timeout_s`` → Following again; otherwise the abort
action runs: ``land`` in place (default), ``rtl`` or ``hold`` (keep holding, still resumable).
In Wait master, nothing from the master for ``wait_master_timeout_s`` (it landed, its Land was
lost, or it died before Follow me) runs the abort action too.
A slave follows only the master whose TakeOff named it.

Beyond the paper, all optional: with ``status_period_s`` the slave broadcasts a :class:`Status`
(position, velocity, state) in flight, so the master can tell that it is alive and the other
slaves where it is; a :class:`Reform` from its master moves it to its new slot on the planned
legs (:class:`~followme_core.transition.SlotTransition`), or lands it if it has no slot any more;
and a slave whose TakeOff came while its master was already in Follow me (it joined late) goes
from its take-off straight into Following, climbing to its crossing layer, across, and down
into its slot.

Authenticated links (a :class:`Received` with an ``epoch``): a message is also refused unless
its stamp is fresh, its sequence number inside the sender's anti-replay window and its epoch the
current or a newer boot of the sender (:class:`~followme_core.protocol.admission.Admission`); a
restart of the master (new epoch) is followed without a lock-out.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from ..control import ControlLaw, LeaderState, PaperLaw, Setpoint, SetpointBatch, extrapolate_leader, leader_of
from ..formations import FormationKind, make_formation
from ..headings import map_to_body
from ..messages import Coordinates, Hello, Land, Message, Ready, Reform, Status, TakeOff
from ..separation import keep_clear, predicted_neighbours
from ..transition import SMOOTHSTEP_PEAK, SlotTransition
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


STATUS_CODES: dict[SlaveState, int] = {state: code for code, state in enumerate(SlaveState)}
"""The wire code of each state in a :class:`Status` message."""
STATE_OF_CODE: dict[int, str] = {code: state.value for state, code in STATUS_CODES.items()}
LEAVING_CODES = frozenset(STATUS_CODES[s] for s in (SlaveState.LANDING, SlaveState.LANDED, SlaveState.RETURNING,
                                                      SlaveState.FAULT))
"""Status codes of a slave that has left its formation."""
_STATUS_STATES = frozenset({SlaveState.TAKING_OFF, SlaveState.MOVING_TO_SLOT, SlaveState.WAIT_MASTER,
                            SlaveState.FOLLOWING, SlaveState.LINK_LOST, SlaveState.LANDING, SlaveState.RETURNING})
_REFORM_STATES = frozenset({SlaveState.MOVING_TO_SLOT, SlaveState.WAIT_MASTER, SlaveState.FOLLOWING,
                            SlaveState.LINK_LOST})
TRANSITION_RESEND_S = 0.2
"""How often a slave re-evaluates its law while it moves between slots, when its law asks for no
re-evaluation of its own (the paper's): the slot must move on between Coordinates."""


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
    status_period_s: float | None = None  # broadcast a Status this often in flight; None: the paper's silence
    transit_speed_mps: float = 3.0  # a late joiner's peak horizontal speed into its slot, m/s
    transit_climb_mps: float = 1.5  # its peak vertical speed to and from its crossing layer, m/s
    # keep the target this × the formation distance from every other slave heard (their Status);
    # None: no slave-to-slave guard
    separation_fraction: float | None = None
    # the master's follow altitude (m, ENU z), when it sends Coordinates while it climbs
    # (MasterConfig.climb_coordinates): one from below this, less altitude_tolerance_m, places the
    # waiting slave about the master horizontally, at its flight altitude, and it waits on.
    # None: every Coordinates starts Following (the paper)
    follow_altitude_m: float | None = None

    def __post_init__(self) -> None:
        if self.abort_action not in ABORT_ACTIONS:
            raise ValueError(f"abort action '{self.abort_action}' is not one of {ABORT_ACTIONS}")
        if not 0 < self.link_timeout_s < self.abort_timeout_s:
            raise ValueError("need 0 < link_timeout_s < abort_timeout_s")
        for name in ("hello_period_s", "ready_period_s", "slot_tolerance_m", "altitude_tolerance_m",
                     "transit_speed_mps", "transit_climb_mps"):
            if not getattr(self, name) > 0:
                raise ValueError(f"slave parameter {name} must be > 0")
        if self.status_period_s is not None and not self.status_period_s > 0:
            raise ValueError("slave parameter status_period_s must be > 0")
        if self.separation_fraction is not None and not 0 < self.separation_fraction <= 1:
            raise ValueError("slave parameter separation_fraction must be in (0, 1]")
        if not 0 <= self.uav_id < 0xFFFF:
            raise ValueError(f"slave id {self.uav_id} must be in 0..65534")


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
         "coordinates_missed", "unexpected", "stale", "replayed", "old_epoch", "restarts", "status_heard",
         "reforms", "released", "separation_pushes"), 0))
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
    revision: int = 0                          # of the formation this slave flies (0: its TakeOff's)
    transition: SlotTransition | None = None   # the move to the current slot, while it lasts
    neighbours: dict[int, tuple[np.ndarray, np.ndarray, float]] = field(default_factory=dict)
    _offset3: np.ndarray | None = None         # the slot offset (x, y, 0) once there
    _join_layer_m: float | None = None         # a late joiner's crossing layer, from its Reform
    _reform_distance_m: float | None = None    # the formation distance of the last Reform (m)
    _next_status: float = np.inf
    _other_rx: int = 0  # master frames other than Coordinates since the last Coordinates (their seqs are no gap)

    def __post_init__(self) -> None:
        self._admission = Admission(self.config.max_age_s, self.config.replay_window, counters=self.counters)

    def offset_at(self, now: float) -> np.ndarray:
        """The offset to fly at ``now``: (x right, y forward, dz up; m in the master's body frame
        and above the flight altitude), on the transition's legs while one lasts."""
        tr = self.transition
        if tr is not None:
            if not tr.done(now):
                return tr.offset_at(now)
            self.transition = None
        if self._offset3 is None or self._offset3[0] != self.offset[0] or self._offset3[1] != self.offset[1]:
            self._offset3 = np.array([self.offset[0], self.offset[1], 0.0])
        return self._offset3

    def _law_setpoint(self, now: float) -> Setpoint:
        return self.guarded(self.law.setpoint(self.leader, self.offset_at(now), now), now)

    @property
    def guards(self) -> bool:
        """Whether this slave keeps its targets clear of the other slaves it hears."""
        return self.config.separation_fraction is not None and bool(self.neighbours)

    def guarded(self, sp: Setpoint, now: float) -> Setpoint:
        """``sp`` kept the separation from the other slaves (:mod:`followme_core.separation`)."""
        if not self.guards:
            return sp
        distance = self.takeoff.distance if self.takeoff is not None else 0.0
        if self._reform_distance_m is not None:
            distance = self._reform_distance_m
        own = None if self._vehicle is None else np.asarray(self._vehicle.position, float)
        target, vel, pushed = keep_clear(sp.position, sp.velocity, predicted_neighbours(self.neighbours, now),
                                         float(self.config.separation_fraction) * distance, own=own)
        if not pushed:
            return sp
        self.counters["separation_pushes"] += 1
        return Setpoint(position=target, yaw=sp.yaw, velocity=vel)

    def _schedule_resend(self, now: float) -> None:
        period = self.config.resend_period_s
        if self.transition is not None and not period:
            period = TRANSITION_RESEND_S
        self._next_resend = now + period if period else np.inf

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
        """Whether :class:`VehicleState` events change anything in the current state (a slave
        that broadcasts its Status needs its position in every state it sends one)."""
        return self.state.value in self._WATCHING or (self.config.status_period_s is not None
                                                      and self.state in _STATUS_STATES)

    def next_deadline(self) -> float:
        """Earliest time (s) at which a :class:`Tick` can produce an action; inf if none."""
        if self.config.status_period_s is not None and self.state in _STATUS_STATES:
            return min(self._next_status, self._deadline())
        return self._deadline()

    def _deadline(self) -> float:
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
                if self.leader is not None:  # its master is already in Follow me: it joined late
                    self._join_formation(v, now, out)
                    return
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

    def _join_formation(self, v: VehicleState, now: float, out: list[Action]) -> None:
        """A late joiner at altitude: from where it is (relative to the master now), up to its
        crossing layer, across and down into its slot, following from the start."""
        c = self.config
        pos, _vel, heading = extrapolate_leader(self.leader, now)
        rel = map_to_body(np.asarray(v.position[:2], float) - pos[:2], heading)
        layer = self._join_layer_m if self._join_layer_m is not None else float(self.takeoff.distance)
        travel = float(np.hypot(*(self.offset - rel)))
        self.transition = SlotTransition(now, (float(rel[0]), float(rel[1]), 0.0), (float(self.offset[0]),
                                         float(self.offset[1])), layer,
                                         abs(layer) * SMOOTHSTEP_PEAK / c.transit_climb_mps,
                                         travel * SMOOTHSTEP_PEAK / c.transit_speed_mps)
        out.append(Log(f"joining slot {self.slot} from {rel.round(1).tolist()} m via a layer {layer:g} m up, "
                       f"{self.transition.end_s - now:.0f} s"))
        self._goto(SlaveState.FOLLOWING, now, out)
        out.append(GoTo(self._law_setpoint(now)))
        self._schedule_resend(now)

    def _on_status(self, msg: Status, now: float) -> None:
        """Another slave's Status: where it is (for the separation guard), if fresh."""
        if abs(now - msg.stamp) > self.config.max_age_s:
            self.counters["stale"] += 1
            return
        last = self.neighbours.get(msg.sender)
        if last is not None and msg.stamp <= last[2]:
            self.counters["duplicate"] += 1
            return
        self.counters["status_heard"] += 1
        self.neighbours[msg.sender] = (np.asarray(msg.position, float), np.asarray(msg.velocity, float), msg.stamp)

    def _receive(self, msg: Message, now: float, out: list[Action], epoch: int | None = None) -> None:
        self.counters["received"] += 1
        if msg.sender == self.config.uav_id:
            return
        if self.state in (SlaveState.START, SlaveState.FAULT):
            return
        if isinstance(msg, Status):
            self._on_status(msg, now)
            return
        if isinstance(msg, (Hello, Ready)):
            return  # other slaves' uplink, heard on a shared medium
        if self.master_id is not None and msg.sender != self.master_id:
            self.counters["foreign_master"] += 1
            return
        if self.master_id is None and not isinstance(msg, TakeOff):
            # nothing but a TakeOff naming it means anything before it has a master (and its
            # sequence number must not make a TakeOff that the radio delivered later look old)
            self.counters["unknown_sender"] += 1
            return
        if epoch is not None and not self._admit(msg, epoch, now):
            return
        if not isinstance(msg, Coordinates):
            # its sequence number is no Coordinates missed, even when the radio reorders it
            self._other_rx += 1
        if not self._fresh(msg):
            return
        self._last_master_rx = now
        if isinstance(msg, TakeOff):
            self._on_takeoff(msg, now, out)
        elif isinstance(msg, Coordinates):
            self._on_coordinates(msg, now, out)
        elif isinstance(msg, Reform):
            self._on_reform(msg, now, out)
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
            offset = _slot_offset(msg, k)
        except ValueError as exc:
            out.append(Log(f"ignoring TakeOff from {msg.sender}: {exc}", "error"))
            return
        self.master_id, self.slot, self.takeoff = msg.sender, k, msg
        self.offset = offset
        out.append(Log(f"slot {k} of {len(msg.slave_ids)} behind master {msg.sender}, offset {self.offset.tolist()} m"))
        self._goto(SlaveState.TAKING_OFF, now, out)
        out.append(Arm())
        out.append(TakeOffTo(float(msg.altitude)))

    def _on_reform(self, msg: Reform, now: float, out: list[Action]) -> None:
        """A new formation from the master: move to the new slot on the planned legs, or land
        when this slave has no slot in it.  Repeats (same revision) change nothing."""
        if self.master_id is None or self.offset is None:
            self.counters["unknown_sender"] += 1
            return
        if not 0 < ((msg.revision - self.revision) & 0xFFFF) < 0x8000:
            return
        self.revision = msg.revision
        self.counters["reforms"] += 1
        k = msg.slot_of(self.config.uav_id)
        if k is None:
            if self.state in _REFORM_STATES or self.state is SlaveState.TAKING_OFF:
                self.counters["released"] += 1
                out.append(Log(f"formation {msg.revision} has no slot for this UAV: landing", "warn"))
                self._goto(SlaveState.LANDING, now, out)
                out.append(LandNow())
            return
        try:
            new = _slot_offset(msg, k)
        except ValueError as exc:
            out.append(Log(f"ignoring Reform {msg.revision} from {msg.sender}: {exc}", "error"))
            return
        self._reform_distance_m = float(msg.distance)
        if self.state is SlaveState.TAKING_OFF:  # a late joiner: it times its own way in
            self.slot, self.offset, self._join_layer_m = k, new, float(msg.layers_m[k])
            return
        if self.state not in _REFORM_STATES:
            return
        old = self.offset_at(now)
        start = min(now, msg.stamp - msg.elapsed_s)
        self.transition = SlotTransition(start, (float(old[0]), float(old[1]), float(old[2])),
                                         (float(new[0]), float(new[1])), float(msg.layers_m[k]), msg.climb_s,
                                         msg.cross_s)
        self.slot, self.offset = k, new
        out.append(Log(f"formation {msg.revision}: slot {k}, offset {new.tolist()} m, layer {msg.layers_m[k]:g} m"))
        if self.state is SlaveState.FOLLOWING and self.leader is not None:
            out.append(GoTo(self._law_setpoint(now)))
            self._schedule_resend(now)

    def _on_coordinates(self, msg: Coordinates, now: float, out: list[Action]) -> None:
        if self.master_id is None or self.offset is None:
            self.counters["unknown_sender"] += 1
            return
        if self.state is SlaveState.TAKING_OFF:
            self._accept_coordinates(msg, leader_of(msg), now)  # a late joiner learns where its master is
            return
        if self.state not in (SlaveState.WAIT_MASTER, SlaveState.FOLLOWING, SlaveState.LINK_LOST):
            self.counters["unexpected"] += 1
            return
        self._accept_coordinates(msg, leader_of(msg), now)
        if self.state is SlaveState.WAIT_MASTER and self._master_climbing(msg):
            out.append(GoTo(self._waiting_setpoint(now)))
            return
        if self.state is not SlaveState.FOLLOWING:
            if self.state is SlaveState.LINK_LOST:
                out.append(Log("Coordinates are back: following again"))
            self._goto(SlaveState.FOLLOWING, now, out)
        out.append(GoTo(self._law_setpoint(now)))

    def _master_climbing(self, msg: Coordinates) -> bool:
        """A Coordinates from a master still climbing to its follow altitude (less the altitude
        tolerance), with ``follow_altitude_m`` configured."""
        c = self.config
        return (c.follow_altitude_m is not None and self.takeoff is not None
                and msg.position[2] < c.follow_altitude_m - c.altitude_tolerance_m)

    def _waiting_setpoint(self, now: float) -> Setpoint:
        """While the master climbs: the law's slot about its heading, horizontally, at the flight
        altitude (never down towards the climbing master)."""
        sp = self._law_setpoint(now)
        pos = np.array(sp.position, float)
        pos[2] = max(pos[2], float(self.takeoff.altitude))
        vel = None if sp.velocity is None else np.array([sp.velocity[0], sp.velocity[1], 0.0])
        return Setpoint(position=pos, yaw=sp.yaw, velocity=vel)

    def _accept_coordinates(self, msg: Coordinates, leader: LeaderState, now: float) -> None:
        """The bookkeeping of an accepted Coordinates (both the one-by-one and the batched path)."""
        if self._last_coord_seq is not None:
            gap = ((msg.seq - self._last_coord_seq) & 0xFFFFFFFF) - 1 - self._other_rx
            self.counters["coordinates_missed"] += max(0, gap)
        self._last_coord_seq = msg.seq
        self._other_rx = 0
        self.counters["coordinates_received"] += 1
        self._last_coord_rx = now
        self.leader = leader
        if self.config.resend_period_s or self.transition is not None:
            self._schedule_resend(now)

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

    def _send_status(self, now: float, out: list[Action]) -> None:
        v = self._vehicle
        vel = (0.0, 0.0, 0.0) if v is None else tuple(float(x) for x in v.velocity)
        out.append(Send(Status(sender=self.config.uav_id, seq=self._next_seq(), stamp=max(now, 0.0),
                               position=self._position(), velocity=vel, state=STATUS_CODES[self.state],
                               master=int(self.master_id or 0))))
        self._next_status = now + float(self.config.status_period_s)

    def _goto(self, new, now: float, out: list[Action]) -> None:
        old = self.state
        super()._goto(new, now, out)
        if (self.config.status_period_s is not None and new is not old and new in _STATUS_STATES
                and (old not in _STATUS_STATES or new in (SlaveState.LANDING, SlaveState.RETURNING))):
            self._send_status(now, out)  # the first of a flight, and a landing one at once (the master frees the slot)

    def _tick(self, now: float, out: list[Action]) -> None:
        c = self.config
        st = self.state
        if c.status_period_s is not None and st in _STATUS_STATES and now >= self._next_status - 1e-9:
            self._send_status(now, out)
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
                out.append(GoTo(self._law_setpoint(now)))
                self._schedule_resend(now)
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


def _slot_offset(msg: TakeOff | Reform, k: int) -> np.ndarray:
    """Body-frame offset (x right, y forward; m) of slot ``k`` of the formation a TakeOff or Reform
    describes; ValueError if that formation cannot be built."""
    custom = np.asarray(msg.custom_offsets) if msg.custom_offsets else None
    formation = make_formation(FormationKind.parse(msg.formation), len(msg.slave_ids), msg.distance,
                               custom_offsets=custom)
    return formation.offset(k)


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
        offsets = np.stack([slaves[k].offset_at(now) for k in following])
        batch = _guard_rows([slaves[k] for k in following], law.setpoints(leader, offsets, now), now)
    return FollowBatch(following, batch, others)


def _guard_rows(slaves: list[SlaveMachine], batch: SetpointBatch, now: float) -> SetpointBatch:
    """Each row of ``batch`` (slave j's setpoint) through that slave's separation guard."""
    for j, s in enumerate(slaves):
        if s.guards:
            sp = s.guarded(batch.row(j), now)
            batch.position[j] = sp.position
            if batch.velocity is not None and sp.velocity is not None:
                batch.velocity[j] = sp.velocity
    return batch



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
                and not now - s._last_coord_rx > c.link_timeout_s and now >= s._next_resend
                and not (c.status_period_s is not None and now >= s._next_status - 1e-9)):
            groups.setdefault((id(s.leader), id(s.law)), []).append(k)
            s._schedule_resend(now)
        else:
            rest.append(k)
    out = []
    for ks in groups.values():
        first = slaves[ks[0]]
        offsets = np.stack([slaves[k].offset_at(now) for k in ks])
        out.append((ks, _guard_rows([slaves[k] for k in ks], first.law.setpoints(first.leader, offsets, now), now)))
    return out, rest
