"""The master's protocol state machine (paper Figure 3, upper line).

Start → Wait slaves → (setup) → Wait takeoff [TakeOff repeated, Ready collected] → Ready →
(start) → Taking off [pilot climbs] → Follow me [Coordinates every ``period``] → Landing
[Land repeated] → Finished.

The master never flies its vehicle (the pilot does); it only reads its state.

In Follow me, beyond the paper: an operator's :class:`OperatorReform` moves the swarm to a new
formation (a :class:`Reform`: slots reassigned for the least travel, crossing layers that keep
every pair apart; :mod:`followme_core.reassign`); with ``status_timeout_s``, slaves that broadcast
:class:`Status` are watched, and one that goes silent or reports that it is landing is reported
(:class:`SlaveLost`) and its slot freed; with ``accept_joins``, a slave that says Hello late is
given a free slot (or a new one), a TakeOff of its own and a Reform that brings it in.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np

from ..control import extrapolate_leader, leader_of
from ..formations import FormationKind, make_formation
from ..governor import GovernorConfig, pilot_limits
from ..headings import map_to_body, wrap_2pi, wrap_pi
from ..leader import LeaderFilter
from ..messages import FREE_SLOT, Coordinates, Hello, Land, Message, Ready, Reform, Status, TakeOff
from ..reassign import FormationChange, plan_change, plan_join
from ..transition import leg_durations
from .events import (
    Action,
    Event,
    FormationChanged,
    LimitPilot,
    Log,
    MachineBase,
    MissingSlaves,
    OperatorLand,
    OperatorProceed,
    OperatorReform,
    OperatorSetup,
    OperatorStart,
    Received,
    Send,
    SlaveLost,
    Tick,
    VehicleFault,
    VehicleLanded,
    VehicleReady,
    VehicleState,
)
from .slave import LEAVING_CODES, STATE_OF_CODE

JOIN_CLEARANCE = 2.0
"""A late slave joins only once no slot (nor the master) is within this × the separation of where
it stands: it climbs through the formation's altitude there (the slaves lag their slots)."""


class MasterState(str, Enum):
    START = "start"
    WAIT_SLAVES = "wait_slaves"
    WAIT_TAKEOFF = "wait_takeoff"
    READY = "ready"
    TAKING_OFF = "taking_off"
    FOLLOW_ME = "follow_me"
    LANDING = "landing"
    FINISHED = "finished"


@dataclass(frozen=True)
class MasterConfig:
    """Master parameters.  Times in s, distances and altitudes in m (ENU z above the origin).

    ``expected_slaves``: with ``auto_setup`` the setup starts once this many slaves said Hello
    (None: only on :class:`OperatorSetup`).  ``follow_altitude_m``: the master's altitude at which
    Follow me starts (default 90% of ``altitude_m``, the slaves' flight altitude).
    ``discovery_timeout_s``: with ``auto_setup``, start the setup with the slaves heard so far
    once this long has passed in Wait slaves (slaves out of radio range never answer); None waits
    for ``expected_slaves`` or the operator.
    """

    uav_id: int = 0
    formation: str = "matrix"
    distance_m: float = 50.0
    altitude_m: float = 20.0
    period_s: float = 1.0
    setup_period_s: float = 0.5
    land_period_s: float = 0.5
    land_repeats: int = 6
    slave_timeout_s: float = 60.0  # slaves are silent while they take off and fly to their slots
    expected_slaves: int | None = None
    discovery_timeout_s: float | None = None
    auto_setup: bool = True
    auto_start: bool = True
    follow_altitude_m: float | None = None
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    custom_offsets: tuple[tuple[float, float], ...] = ()
    send_motion: bool = False  # Coordinates carry filtered acceleration and yaw rate (LeaderFilter)
    governor: GovernorConfig | None = None  # at setup, bound the pilot to what the formation can follow
    # send Coordinates at once (at most every min_update_gap_s) when the slaves' extrapolation of the
    # last one is this far off at the outer slot (m); None: only every period_s (the paper)
    update_threshold_m: float | None = None
    min_update_gap_s: float = 0.2
    # a Coordinates sent early, or while the master accelerates by ≥ transient_accel_mps2 (m/s²,
    # horizontal, from its motion filter), is followed by a fresh one transient_repeat_s later:
    # one loss at a start, stop or turn then blinds the slaves for that long, not two periods.
    # None: never (the paper)
    transient_repeat_s: float | None = None
    transient_accel_mps2: float = 0.3
    # in Taking off, send Coordinates every period_s from the moment the master's vehicle leaves the
    # ground: the waiting slaves take their places about its heading while it climbs (a real EKF
    # resets its yaw once airborne), so the formation is whole when Follow me starts.  False: the
    # paper (the first Coordinates at the follow altitude)
    climb_coordinates: bool = False
    # in Follow me, a slave with no Status for this long is reported lost and its slot freed;
    # None: the paper (the master hears nothing from its slaves once Follow me starts)
    status_timeout_s: float | None = None
    accept_joins: bool = False  # a slave that says Hello in Follow me gets a slot
    reform_speed_mps: float = 3.0  # peak horizontal speed of a slot transition, m/s
    reform_climb_mps: float = 1.5  # peak vertical speed to and from a crossing layer, m/s
    reform_separation_fraction: float = 0.5  # a transition keeps pairs this × the smaller distance apart
    reform_repeats: int = 5  # each Reform (and a joiner's TakeOff) is sent this often, setup_period_s apart
    # the master's own vehicle touching down or disarming once it has taken off means the pilot
    # ended the flight: the swarm lands at once (as on a VehicleLanded event)
    land_on_vehicle_land: bool = True

    def __post_init__(self) -> None:
        FormationKind.parse(self.formation)
        for name in ("distance_m", "period_s", "setup_period_s", "land_period_s", "slave_timeout_s",
                     "reform_speed_mps", "reform_climb_mps", "reform_separation_fraction"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"master parameter {name} must be > 0, got {v}")
        if self.expected_slaves is not None and self.expected_slaves < 0:
            raise ValueError("expected_slaves must be ≥ 0")
        if self.discovery_timeout_s is not None and not self.discovery_timeout_s > 0:
            raise ValueError("discovery_timeout_s must be > 0")
        if self.status_timeout_s is not None and not self.status_timeout_s > 0:
            raise ValueError("status_timeout_s must be > 0")
        if self.reform_repeats < 1:
            raise ValueError("reform_repeats must be ≥ 1")


@dataclass
class MasterMachine(MachineBase):
    """Event in, actions out.  ``counters`` counts what was dropped and why."""

    config: MasterConfig
    state: MasterState = MasterState.START
    discovered: dict[int, float] = field(default_factory=dict)   # id -> last heard (s)
    slave_ids: tuple[int, ...] = ()
    ready: set[int] = field(default_factory=set)
    dropped: set[int] = field(default_factory=set)
    counters: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        ("received", "unknown_sender", "duplicate", "foreign_master", "unexpected", "coordinates_sent",
         "coordinates_early", "coordinates_repeated", "status_received", "slaves_lost", "joins", "joins_deferred",
         "reforms"), 0))
    _seq: int = 0
    _last_rx_seq: dict[int, int] = field(default_factory=dict)
    _vehicle: VehicleState | None = None
    _next_takeoff: float = 0.0
    _next_coords: float = 0.0
    _lands_sent: int = 0
    _next_land: float = 0.0
    _reported_missing: tuple[int, ...] = ()
    _takeoff_msg: TakeOff | None = None
    _waiting_since: float = 0.0
    motion: LeaderFilter = field(default_factory=LeaderFilter)
    _last_sent: Coordinates | None = None
    _outer_radius_m: float = 0.0
    lost: set[int] = field(default_factory=set)   # slaves reported lost in Follow me
    revision: int = 0                              # of the formation flown (0: the TakeOff's)
    _kind: FormationKind = FormationKind.MATRIX
    _distance_m: float = 0.0
    _custom: tuple[tuple[float, float], ...] = ()
    _offsets: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # per slot, body frame m
    _status_rx: dict[int, float] = field(default_factory=dict)   # id -> last Status (s)
    _follow_since: float = 0.0
    _next_status_check: float = np.inf
    _next_repeat: float = np.inf
    _reform_msg: Reform | None = None
    _reform_start: float = 0.0
    _reform_left: int = 0
    _next_reform: float = np.inf
    _join_takeoff: TakeOff | None = None
    _deferred: set[int] = field(default_factory=set)  # joiners told to wait (logged once each)

    # --- helpers ---------------------------------------------------------------------------
    @property
    def follow_altitude(self) -> float:
        c = self.config
        return 0.9 * c.altitude_m if c.follow_altitude_m is None else c.follow_altitude_m

    @property
    def active_slaves(self) -> tuple[int, ...]:
        """The slaves in the formation now, in slot order (not dropped, lost or free slots)."""
        return tuple(i for i in self.slave_ids if i != FREE_SLOT and i not in self.dropped)

    @property
    def current_formation(self) -> tuple[str, float]:
        """The formation flown (the configured one before setup): its name and distance d (m)."""
        if self._distance_m:
            return self._kind.name.lower(), self._distance_m
        return FormationKind.parse(self.config.formation).name.lower(), float(self.config.distance_m)

    @property
    def slot_holders(self) -> tuple[int | None, ...]:
        """The slave flying each slot, None for a free one (never filled, dropped or lost)."""
        return tuple(None if i == FREE_SLOT or i in self.dropped else i for i in self.slave_ids)

    def formation_report(self) -> dict:
        """What the master's ``formation`` topic says (JSON-ready): ``revision``, ``formation``,
        ``distance_m`` (m), ``slots`` (the slave id of each slot, None for a free one), ``lost``, and
        ``transition_s``: the planned length of the last change (s; 0 before any)."""
        kind, distance = self.current_formation
        r = self._reform_msg
        return {"revision": self.revision, "formation": kind, "distance_m": distance,
                "slots": list(self.slot_holders), "lost": sorted(self.lost),
                "transition_s": 0.0 if r is None else round(2.0 * r.climb_s + r.cross_s, 3)}

    def _send_coordinates(self, now: float, out: list[Action], transient: bool = False, repeat: bool = False) -> None:
        """Send the master's state now; a transient one (early, or while accelerating) is repeated
        ``transient_repeat_s`` later, once (a repeat is never repeated itself)."""
        c = self.config
        self._last_sent = msg = self._coordinates(now)
        out.append(Send(msg))
        self.counters["coordinates_sent"] += 1
        if c.transient_repeat_s is None or repeat:
            return
        accel = msg.acceleration
        if transient or (accel is not None and math.hypot(accel[0], accel[1]) >= c.transient_accel_mps2):
            self._next_repeat = now + c.transient_repeat_s
        else:
            self._next_repeat = np.inf

    def _coordinates(self, now: float) -> Coordinates:
        v = self._vehicle
        assert v is not None
        if self.config.send_motion:
            f = self.motion
            return Coordinates(sender=self.config.uav_id, seq=self._next_seq(), stamp=max(v.now, 0.0),
                               position=tuple(float(x) for x in v.position), heading=float(wrap_2pi(v.heading)),
                               velocity=tuple(float(x) for x in v.velocity), yaw_rate=float(f.yaw_rate),
                               acceleration=tuple(float(x) for x in f.acceleration))
        return Coordinates(sender=self.config.uav_id, seq=self._next_seq(), stamp=max(v.now, 0.0),
                           position=tuple(float(x) for x in v.position), heading=float(wrap_2pi(v.heading)),
                           velocity=tuple(float(x) for x in v.velocity),
                           yaw_rate=self.motion.unbiased(v.yaw_rate))

    def _build_takeoff(self, now: float) -> TakeOff:
        c, v = self.config, self._vehicle
        assert v is not None
        return TakeOff(sender=c.uav_id, seq=0, stamp=max(now, 0.0), origin_lat_deg=c.origin[0],
                       origin_lon_deg=c.origin[1], origin_alt_m=c.origin[2],
                       position=tuple(float(x) for x in v.position), heading=float(wrap_2pi(v.heading)),
                       formation=int(self._kind), distance=self._distance_m, altitude=c.altitude_m,
                       slave_ids=self.slave_ids, custom_offsets=self._custom_for(self._kind, len(self.slave_ids)))

    def _custom_for(self, kind: FormationKind, n: int) -> tuple[tuple[float, float], ...]:
        """The custom offsets the wire carries for ``n`` slots (empty unless custom)."""
        if kind is not FormationKind.CUSTOM:
            return ()
        return tuple(tuple(map(float, o)) for o in self._custom[:n])

    def _layout(self, kind: FormationKind, n: int, distance_m: float,
                custom: tuple[tuple[float, float], ...]) -> np.ndarray:
        """Body-frame offsets (n, 2) m of ``n`` slots (raises ValueError if impossible)."""
        arr = np.asarray(custom) if kind is FormationKind.CUSTOM else None
        return make_formation(kind, max(n, 1), distance_m, custom_offsets=arr).offsets[:n]

    def _update_early(self, now: float, out: list[Action]) -> None:
        """Dead reckoning: the slaves extrapolate the last Coordinates; once that is
        ``update_threshold_m`` off at the outer slot (position, heading × radius, and the
        velocity error over half a second), send the next one now and restart the period."""
        c, last, v = self.config, self._last_sent, self._vehicle
        if last is None or v is None or now - last.stamp < c.min_update_gap_s:
            return
        pos, vel, heading = extrapolate_leader(leader_of(last), now)
        off = (float(np.hypot(*(np.asarray(v.position[:2]) - pos[:2])))
               + self._outer_radius_m * abs(float(wrap_pi(float(v.heading) - heading)))
               + 0.5 * float(np.hypot(*(np.asarray(v.velocity[:2]) - vel[:2]))))
        if off > c.update_threshold_m:
            self._send_coordinates(now, out, transient=True)
            self.counters["coordinates_early"] += 1
            self._next_coords = now + c.period_s

    def _govern(self, offsets: np.ndarray, out: list[Action]) -> None:
        """The turn and speed governor: the pilot limits for this formation of these slaves."""
        c = self.config
        limits = pilot_limits(offsets, c.governor)
        out.append(LimitPilot(limits, limits.ardupilot_params()))
        out.append(Log(f"governor: pilot limited to {limits.speed_mps:.2f} m/s, "
                       f"{np.degrees(limits.yaw_rate):.2f} deg/s, {limits.accel_mps2:.2f} m/s²"))

    def _start_setup(self, now: float, out: list[Action]) -> None:
        c = self.config
        if self._vehicle is None:
            out.append(Log("setup needs the master's position: no vehicle state yet", "warn"))
            return
        self.slave_ids = tuple(sorted(self.discovered))
        self._kind, self._distance_m = FormationKind.parse(c.formation), float(c.distance_m)
        self._custom = tuple(tuple(map(float, o)) for o in c.custom_offsets)
        self._offsets = self._layout(self._kind, len(self.slave_ids), self._distance_m, self._custom)
        self._takeoff_msg = self._build_takeoff(now)
        self._next_takeoff = now
        offsets = self._offsets if len(self._offsets) else np.zeros((1, 2))
        self._outer_radius_m = float(np.hypot(offsets[:, 0], offsets[:, 1]).max())
        if c.governor is not None:
            self._govern(offsets, out)
        out.append(Log(f"setup: {len(self.slave_ids)} slaves {list(self.slave_ids)}"))
        out.append(FormationChanged(0, self._kind.name.lower(), self._distance_m, self.slave_ids))
        self._goto(MasterState.WAIT_TAKEOFF, now, out)
        self._tick(now, out)

    # --- formation changes in flight ---------------------------------------------------------
    def _slot_index(self) -> dict[int, int]:
        return {i: k for k, i in enumerate(self.slave_ids) if i != FREE_SLOT}

    def _reform(self, now: float, out: list[Action], kind: FormationKind, distance_m: float,
                custom: tuple[tuple[float, float], ...]) -> None:
        """The operator's formation change: the slaves now flying move to ``kind`` at ``distance_m``."""
        ids = self.active_slaves
        where = self._slot_index()
        old = self._offsets[[where[i] for i in ids]] if ids else np.zeros((0, 2))
        try:
            new = self._layout(kind, len(ids), distance_m, custom)
            plan = plan_change(old, new, self.config.reform_separation_fraction * min(self._distance_m, distance_m))
        except ValueError as exc:
            out.append(Log(f"formation change to {kind.name.lower()} {distance_m:g} m refused: {exc}", "error"))
            return
        self._apply(now, out, kind, distance_m, custom, new, ids, old, plan, moving=len(ids))
        self._send_reform(now, out)

    def _join(self, msg: Hello, now: float, out: list[Action]) -> None:
        """A slave said Hello in Follow me: a free slot (or a new one) for it, nearest where it is."""
        v = self._vehicle
        if v is None:
            return
        joiner = msg.sender
        ids = self.active_slaves
        where = self._slot_index()
        old = self._offsets[[where[i] for i in ids]] if ids else np.zeros((0, 2))
        rel = map_to_body(np.asarray(msg.position[:2], float) - np.asarray(v.position[:2], float), float(v.heading))
        sep = self.config.reform_separation_fraction * self._distance_m
        # it climbs where it stands: not while the formation (or the master) flies over it
        over = np.vstack([np.zeros((1, 2)), old]) - rel
        if float(np.hypot(over[:, 0], over[:, 1]).min()) < JOIN_CLEARANCE * sep:
            self.counters["joins_deferred"] += 1
            if joiner not in self._deferred:
                self._deferred.add(joiner)
                out.append(Log(f"slave {joiner} waits to join: the formation is over it"))
            return
        self._deferred.discard(joiner)
        n_slots = len(self.slave_ids) if len(ids) < len(self.slave_ids) else len(self.slave_ids) + 1
        try:
            new = self._layout(self._kind, n_slots, self._distance_m, self._custom)
            plan = plan_join(old, rel, new, self.config.reform_separation_fraction * self._distance_m)
        except ValueError as exc:
            self.counters["unknown_sender"] += 1
            out.append(Log(f"slave {joiner} cannot join: {exc}", "error"))
            return
        self.lost.discard(joiner)
        self.dropped.discard(joiner)
        self.discovered[joiner] = now
        self._status_rx[joiner] = now  # its Status watch starts now
        self.counters["joins"] += 1
        out.append(Log(f"slave {joiner} joins at slot {int(plan.assignment[-1])}"))
        self._apply(now, out, self._kind, self._distance_m, self._custom, new, (*ids, joiner),
                    np.vstack([old, rel]), plan, moving=len(ids))
        self._join_takeoff = self._build_takeoff(now)
        self._send_reform(now, out)

    def _apply(self, now: float, out: list[Action], kind: FormationKind, distance_m: float,
               custom: tuple[tuple[float, float], ...], new: np.ndarray, ids: tuple[int, ...], old: np.ndarray,
               plan: FormationChange, moving: int) -> None:
        """Fly the planned change: the new slot list, and a Reform repeated ``reform_repeats`` times.
        The legs are timed on the first ``moving`` slaves (a joiner times its own)."""
        c = self.config
        slots = [FREE_SLOT] * len(new)
        layers = [0.0] * len(new)
        for j, i in enumerate(ids):
            slots[int(plan.assignment[j])] = i
            layers[int(plan.assignment[j])] = float(plan.layers_m[j])
        travel = np.linalg.norm(new[plan.assignment[:moving]] - old[:moving], axis=1)
        climb_s, cross_s = leg_durations(travel, plan.layers_m[:moving], c.reform_speed_mps, c.reform_climb_mps)
        if not travel.size or float(travel.max()) < 1e-6:
            climb_s = cross_s = 0.0  # nobody moves
        self.revision = (self.revision + 1) & 0xFFFF
        self.slave_ids = tuple(slots)
        self._kind, self._distance_m, self._custom = kind, float(distance_m), custom
        if c.governor is not None:  # the pilot's limits hold for the old and the new slots alike
            self._govern(np.vstack([self._offsets, new]) if len(self._offsets) else new, out)
        self._offsets = new
        reach = new if len(new) else np.zeros((1, 2))
        self._outer_radius_m = float(np.hypot(reach[:, 0], reach[:, 1]).max())
        self._reform_msg = Reform(sender=c.uav_id, seq=0, stamp=max(now, 0.0), revision=self.revision,
                                  formation=int(kind), distance=float(distance_m), slave_ids=self.slave_ids,
                                  layers_m=tuple(layers), climb_s=float(climb_s), cross_s=float(cross_s),
                                  custom_offsets=self._custom_for(kind, len(new)))
        self._reform_start, self._reform_left, self._next_reform = now, c.reform_repeats, now
        self._join_takeoff = None
        self.counters["reforms"] += 1
        out.append(FormationChanged(self.revision, kind.name.lower(), float(distance_m), self.slave_ids))
        out.append(Log(f"formation {self.revision}: {kind.name.lower()} {distance_m:g} m, {len(ids)} slaves, "
                       f"travel {float(travel.sum()):.0f} m, "
                       f"{int(np.count_nonzero(plan.layers_m))} on crossing layers, "
                       f"{2 * climb_s + cross_s:.1f} s"))

    def _send_reform(self, now: float, out: list[Action]) -> None:
        c = self.config
        if self._join_takeoff is not None and self._vehicle is not None:
            fresh = self._build_takeoff(now)  # where the master is now, for the joiner's first slot
            out.append(Send(replace(fresh, seq=self._next_seq())))  # first: the joiner learns its master
        if self._reform_msg is not None:
            out.append(Send(replace(self._reform_msg, seq=self._next_seq(), stamp=max(now, 0.0),
                                    elapsed_s=max(now - self._reform_start, 0.0))))
        self._reform_left -= 1
        self._next_reform = now + c.setup_period_s if self._reform_left > 0 else np.inf

    def _lose(self, uav: int, why: str, now: float, out: list[Action]) -> None:
        self.lost.add(uav)
        self.dropped.add(uav)
        self.counters["slaves_lost"] += 1
        out.append(SlaveLost(uav, why))
        out.append(Log(f"slave {uav} lost ({why}): its slot is free", "warn"))

    def _check_status(self, now: float, out: list[Action]) -> None:
        """Every active slave must have sent a Status within ``status_timeout_s`` (from Follow me on)."""
        timeout = self.config.status_timeout_s
        assert timeout is not None
        for i in self.active_slaves:
            last = max(self._status_rx.get(i, -np.inf), self._follow_since)
            if now - last > timeout:
                self._lose(i, f"no Status for {now - last:.1f} s", now, out)
        self._next_status_check = now + min(0.25 * timeout, 0.5)

    @property
    def needs_vehicle_state(self) -> bool:
        """Whether a :class:`VehicleState` can change the state now (the climb to follow
        altitude); otherwise the vehicle's state only matters when Coordinates are sent."""
        return self.state is MasterState.TAKING_OFF

    @property
    def _climbing(self) -> bool:
        """Taking off with ``climb_coordinates``, its vehicle off the ground: Coordinates are due."""
        v = self._vehicle
        return (self.config.climb_coordinates and self.state is MasterState.TAKING_OFF
                and v is not None and not v.landed)

    def next_deadline(self) -> float:
        """Earliest time (s) at which a :class:`Tick` can produce an action; inf if none."""
        st = self.state
        if st is MasterState.WAIT_SLAVES and self.config.auto_setup and self.config.discovery_timeout_s:
            return self._waiting_since + self.config.discovery_timeout_s
        if st is MasterState.WAIT_TAKEOFF:
            return self._next_takeoff
        if st is MasterState.FOLLOW_ME:
            return min(self._next_coords, self._next_repeat, self._next_reform, self._next_status_check)
        if st is MasterState.TAKING_OFF and self._climbing:
            return self._next_coords
        if st is MasterState.LANDING:
            return self._next_land
        return np.inf

    # --- entry point -----------------------------------------------------------------------
    def handle(self, event: Event) -> list[Action]:
        """Process one event; return the actions to carry out, in order."""
        out: list[Action] = []
        now = event.now
        if isinstance(event, VehicleReady):
            if self.state is MasterState.START:
                self._goto(MasterState.WAIT_SLAVES, now, out)
                self._waiting_since = now
        elif isinstance(event, VehicleState):
            prev, self._vehicle = self._vehicle, event
            reason = vehicle_came_down(prev, event) if self.config.land_on_vehicle_land else ""
            if reason and self.state in (MasterState.TAKING_OFF, MasterState.FOLLOW_ME):
                self._land_swarm(now, reason, out)
                return out
            # (always: the reported yaw rate's bias against the heading is learnt here for every law)
            self.motion.update(event.now, event.velocity, float(event.heading), float(event.yaw_rate))
            if self.state is MasterState.FOLLOW_ME and self.config.update_threshold_m is not None:
                self._update_early(now, out)
            if self._climbing and now >= self._next_coords - 1e-9 and event.position[2] < self.follow_altitude:
                self._tick(now, out)  # lift-off: the first Coordinates of the climb at once
            if self.state is MasterState.TAKING_OFF and event.position[2] >= self.follow_altitude:
                self._goto(MasterState.FOLLOW_ME, now, out)
                self._next_coords = now
                self._follow_since = now
                if self.config.status_timeout_s is not None:
                    self._next_status_check = now + self.config.status_timeout_s
                self._tick(now, out)
        elif isinstance(event, Received):
            self._receive(event.msg, now, out)
        elif isinstance(event, OperatorSetup):
            if self.state is MasterState.WAIT_SLAVES:
                self._start_setup(now, out)
        elif isinstance(event, OperatorProceed):
            if self.state is MasterState.WAIT_TAKEOFF:
                missing = [i for i in self.slave_ids if i not in self.ready]
                self.dropped.update(missing)
                out.append(Log(f"going on without slaves {missing}", "warn"))
                self._tick(now, out)
        elif isinstance(event, OperatorReform):
            self._operator_reform(event, out)
        elif isinstance(event, OperatorStart):
            if self.state is MasterState.READY:
                self._goto(MasterState.TAKING_OFF, now, out)
        elif isinstance(event, OperatorLand):
            if self.state not in (MasterState.START, MasterState.LANDING, MasterState.FINISHED):
                self._goto(MasterState.LANDING, now, out)
                self._next_land = now
                self._tick(now, out)
        elif isinstance(event, VehicleLanded):
            if self.state in (MasterState.TAKING_OFF, MasterState.FOLLOW_ME):
                self._land_swarm(now, event.reason, out)
        elif isinstance(event, VehicleFault):
            out.append(Log(f"master vehicle fault: {event.reason}", "error"))
            # its last state goes stale: no Coordinates until the vehicle reports again, so the
            # slaves hold and, past their abort timeout, land (never follow a stale position)
            self._vehicle = None
        elif isinstance(event, Tick):
            self._tick(now, out)
        return out

    def _land_swarm(self, now: float, reason: str, out: list[Action]) -> None:
        """The pilot brought the master down once it had started flying: the swarm lands too."""
        out.append(Log(f"master vehicle down ({reason}): landing the swarm", "warn"))
        self._goto(MasterState.LANDING, now, out)
        self._next_land = now
        self._tick(now, out)

    def _operator_reform(self, ev: OperatorReform, out: list[Action]) -> None:
        try:
            kind = FormationKind.parse(ev.formation)
            if not (np.isfinite(ev.distance_m) and ev.distance_m > 0):
                raise ValueError(f"distance {ev.distance_m} m must be > 0")
        except ValueError as exc:
            out.append(Log(f"formation change refused: {exc}", "error"))
            return
        custom = tuple(tuple(map(float, o)) for o in ev.custom_offsets)
        if self.state in (MasterState.START, MasterState.WAIT_SLAVES):
            self.config = replace(self.config, formation=kind.name.lower(), distance_m=float(ev.distance_m),
                                  custom_offsets=custom or self.config.custom_offsets)
            out.append(Log(f"formation set to {kind.name.lower()} {ev.distance_m:g} m for the setup"))
        elif self.state is MasterState.FOLLOW_ME:
            self._reform(ev.now, out, kind, float(ev.distance_m), custom or self._custom)
        else:
            out.append(Log(f"formation change refused in {self.state.value}: only before setup or in Follow me",
                           "warn"))

    def _receive(self, msg: Message, now: float, out: list[Action]) -> None:
        self.counters["received"] += 1
        if msg.sender == self.config.uav_id:
            return  # own broadcast echoed back by the medium
        if isinstance(msg, (TakeOff, Coordinates, Land, Reform)):
            self.counters["foreign_master"] += 1
            return
        if not self._fresh(msg):
            return
        if isinstance(msg, Status):
            self._on_status(msg, now, out)
        elif isinstance(msg, Hello):
            if self.state is MasterState.WAIT_SLAVES:
                self.discovered[msg.sender] = now
                self._tick(now, out)
            elif (self.state is MasterState.FOLLOW_ME and self.config.accept_joins
                  and msg.sender not in self.active_slaves):
                self._join(msg, now, out)
            elif msg.sender in self.active_slaves:
                self.discovered[msg.sender] = now
                if self._join_takeoff is None and self.state is MasterState.FOLLOW_ME and self.config.accept_joins:
                    # a joiner that missed every TakeOff of its join says Hello again: repeat them
                    self._join_takeoff = self._build_takeoff(now)
                    self._reform_left, self._next_reform = self.config.reform_repeats, now
                    self._tick(now, out)
            else:
                self.counters["unknown_sender"] += 1
        elif isinstance(msg, Ready):
            if msg.master != self.config.uav_id:
                self.counters["foreign_master"] += 1
            elif msg.sender not in self.slave_ids:
                self.counters["unknown_sender"] += 1
            else:
                self.discovered[msg.sender] = now
                if self.state is MasterState.WAIT_TAKEOFF:
                    self.ready.add(msg.sender)
                    # O(1) per Ready: the full check runs only once everyone may be in
                    if len(self.ready) + len(self.dropped - self.ready) >= len(self.slave_ids):
                        self._tick(now, out)
        else:
            self.counters["unexpected"] += 1

    def _on_status(self, msg: Status, now: float, out: list[Action]) -> None:
        self.counters["status_received"] += 1
        if msg.master != self.config.uav_id:
            self.counters["foreign_master"] += 1
            return
        if msg.sender not in self.active_slaves:
            self.counters["unknown_sender"] += 1
            return
        self._status_rx[msg.sender] = now
        self.discovered[msg.sender] = now
        if self.state is MasterState.FOLLOW_ME and msg.state in LEAVING_CODES:
            self._lose(msg.sender, f"it reports {STATE_OF_CODE[msg.state]}", now, out)

    def _send_periodic(self, now: float, out: list[Action]) -> None:
        """The period's Coordinates; the next one period on, keeping the cadence without drift but
        never bursting to catch up."""
        self._send_coordinates(now, out)
        self._next_coords = max(self._next_coords + self.config.period_s, now + 0.5 * self.config.period_s)

    def _tick(self, now: float, out: list[Action]) -> None:
        c = self.config
        st = self.state
        if st is MasterState.WAIT_SLAVES and c.auto_setup:
            if c.expected_slaves is not None and len(self.discovered) >= c.expected_slaves:
                self._start_setup(now, out)
            elif (c.discovery_timeout_s and self.discovered
                  and now - self._waiting_since >= c.discovery_timeout_s - 1e-9):
                missing = "" if c.expected_slaves is None else f" of {c.expected_slaves} expected"
                out.append(Log(f"discovery timed out: going on with {len(self.discovered)} slaves{missing}", "warn"))
                self._start_setup(now, out)
        elif st is MasterState.WAIT_TAKEOFF:
            active = self.active_slaves
            if all(i in self.ready for i in active):
                self._goto(MasterState.READY, now, out)
                if c.auto_start:
                    self._goto(MasterState.TAKING_OFF, now, out)
                return
            if now >= self._next_takeoff and self._takeoff_msg is not None:
                msg = replace(self._takeoff_msg, seq=self._next_seq(), stamp=max(now, 0.0))
                out.append(Send(msg))
                self._next_takeoff = now + c.setup_period_s
            missing = tuple(i for i in active if i not in self.ready
                            and now - self.discovered.get(i, -np.inf) > c.slave_timeout_s)
            if missing != self._reported_missing:
                self._reported_missing = missing
                if missing:
                    out.append(MissingSlaves(missing))
        elif st is MasterState.TAKING_OFF:
            if self._climbing and now >= self._next_coords - 1e-9:
                self._send_periodic(now, out)
        elif st is MasterState.FOLLOW_ME:
            if now >= self._next_coords - 1e-9 and self._vehicle is not None:
                self._send_periodic(now, out)
            elif now >= self._next_repeat - 1e-9 and self._vehicle is not None:
                self._next_repeat = np.inf
                self._send_coordinates(now, out, repeat=True)
                self.counters["coordinates_repeated"] += 1
            if now >= self._next_reform - 1e-9:
                self._send_reform(now, out)
            if c.status_timeout_s is not None and now >= self._next_status_check - 1e-9:
                self._check_status(now, out)
        elif st is MasterState.LANDING:
            if now >= self._next_land - 1e-9:
                out.append(Send(Land(sender=c.uav_id, seq=self._next_seq(), stamp=max(now, 0.0))))
                self._lands_sent += 1
                self._next_land = now + c.land_period_s
                if self._lands_sent >= c.land_repeats:
                    self._goto(MasterState.FINISHED, now, out)


def vehicle_came_down(prev: VehicleState | None, state: VehicleState) -> str:
    """Why two successive states of the master's own vehicle mean that it came down: ``'disarmed'``
    or ``'touched down'`` ('' if they do not, or with no earlier state)."""
    if prev is None:
        return ""
    if prev.armed and not state.armed:
        return "disarmed"
    if not prev.landed and state.landed:
        return "touched down"
    return ""
