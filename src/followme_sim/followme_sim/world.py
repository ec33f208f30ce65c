"""The simulated world of one mission: N vehicles, the master's pilot, the radio and collisions.

One object serves both the ROS sim node and the batch engine, so both fly the same physics,
the same pilot and the same random streams.  Vehicle 0 is the master; vehicle i is UAV id i.
Frames: ENU metres about the mission origin; headings compass radians.

Commands from the protocol (arm, take off, go to, hold, land, RTL) are buffered and applied in
one vectorised call per step, so 1000 followers cost one model call, not 1000.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from followme_core.control import Setpoint, SetpointBatch
from followme_core.firmware_params import floored
from followme_core.geodesy import MissionFrame
from followme_core.metrics import CollisionEvent

from .collisions import CollisionMonitor
from .mission import Mission
from .pilot import load_trace
from .pilot.remote import StickPilot, TelemetryPilot, TurningPilot, scripted_sticks
from .radio import RadioMedium
from .vehicle import Mode, SwarmModel, load_profile
from .vehicle.drive import COLLISION, RECORD, SnapshotClock, Snapshots, StickSchedule

COLLISION_CHECK_PERIOD_S = 0.1


class Sampler(Protocol):
    """Takes record-rate samples during :meth:`World.advance_to` (the flight recorder)."""

    period_s: float

    def next_sample_time(self) -> float: ...

    def take(self, snaps: Snapshots, next_time: float) -> None: ...


def ground_layout(n: int, spacing_m: float) -> NDArray[np.float64]:
    """Start positions (n, 3) ENU m: the master at the origin, the others on a square grid
    ``spacing_m`` apart south of it (behind the trace's north-west heading, clear of its path)."""
    side = max(1, math.ceil(math.sqrt(max(n - 1, 1))))
    k = np.arange(n - 1)
    x = (k % side - (side - 1) / 2.0) * spacing_m
    y = -(k // side + 1) * spacing_m - spacing_m
    return np.vstack([np.zeros((1, 3)), np.stack([x, y, np.zeros(n - 1)], axis=-1)])


def start_positions(mission: Mission, heading: float) -> NDArray[np.float64]:
    """Ground positions (n, 3) ENU m at start, per ``mission.start_layout``."""
    if mission.start_layout == "grid":
        return ground_layout(mission.uavs, mission.ground_spacing_m)
    slots = mission.formation_layout().slots(np.zeros(2), heading)
    return np.vstack([np.zeros((1, 3)), np.column_stack([slots, np.zeros(len(slots))])])


def make_pilot(mission: Mission, frame: MissionFrame, pilot_y_rate_dps: float = 202.5):
    """The master's pilot for a mission, from its trace or a script (``pilot_y_rate_dps``: the
    master's PILOT_Y_RATE, which a turning pilot's stick program follows)."""
    if mission.pilot in ("sticks", "turns", "telemetry"):
        trace = load_trace(mission.trace)
        if mission.pilot == "sticks":
            return StickPilot(trace.rc_t, trace.rc_pwm)
        if mission.pilot == "turns":
            return TurningPilot(trace.rc_t, trace.rc_pwm, pilot_y_rate_dps=pilot_y_rate_dps)
        enu = frame.wgs84_to_enu(trace.gps_lat, trace.gps_lon, trace.gps_alt_abs)
        enu[:, 2] = trace.gps_rel_alt
        return TelemetryPilot(trace.gps_t, enu, trace.gps_heading)
    t, pwm = scripted_sticks(mission.pilot, duration_s=mission.duration_s or 180.0)
    return StickPilot(t, pwm)


def initial_heading(mission: Mission) -> float:
    """The trace's first recorded heading (compass rad), so the master starts facing its way."""
    if mission.pilot in ("sticks", "turns", "telemetry"):
        h = load_trace(mission.trace).gps_heading
        if len(h):
            return float(h[0])
    return 0.0


@dataclass
class World:
    """Everything physical about one flight.  ``step()`` advances one ``mission.dt_s``."""

    mission: Mission
    model: SwarmModel = field(init=False)
    radio: RadioMedium = field(init=False)
    collisions: CollisionMonitor = field(init=False)
    frame: MissionFrame = field(init=False)
    pilot: StickPilot | TelemetryPilot = field(init=False)

    def __post_init__(self) -> None:
        m = self.mission
        n = m.uavs
        self.frame = MissionFrame(*m.origin)
        override: dict[str, float] = {}
        if m.speed_mps is not None:
            override["WPNAV_SPEED"] = 100.0 * m.speed_mps
        if m.loit_speed_cms is not None:
            override["LOIT_SPEED"] = float(m.loit_speed_cms)
        heading = initial_heading(m)
        self.model = SwarmModel(n, profile=load_profile(m.firmware), dt=m.dt_s, seed=m.seed,
                                initial_positions=start_positions(m, heading),
                                initial_yaw=np.full(n, heading), gps_noise_std_m=m.gps_noise_m,
                                wind_enu_mps=np.asarray(m.wind_mps, float) if any(m.wind_mps) else None,
                                params_override=override or None)
        self.radio = RadioMedium(m.channel(), n)
        self.collisions = CollisionMonitor(m.collision_horizontal_m, m.collision_vertical_m)
        self.pilot = make_pilot(m, self.frame, float(self.model.profile.p("PILOT_Y_RATE", 202.5)))
        self.model.warm_up()
        self._next_collision_check = 0.0
        self._positions_at = -1.0
        self._positions = np.zeros((n, 3))
        self._sticks: StickSchedule | None = None
        self._reset_pending()

    # --- time ------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.model.time)

    def _reset_pending(self) -> None:
        n = self.mission.uavs
        self._sp_mask = np.zeros(n, bool)
        self._sp_pos = np.zeros((n, 3))
        self._sp_vel = np.full((n, 3), np.nan)
        self._sp_yaw = np.full(n, np.nan)

    def _flush_setpoints(self) -> None:
        idx = np.flatnonzero(self._sp_mask)
        if idx.size == 0:
            return
        # a setpoint after a hold (BRAKE) resumes GUIDED, as a companion computer would
        resume = idx[(self.model.mode[idx] != Mode.GUIDED) & self.model.armed[idx]]
        if resume.size:
            self.model.set_mode(resume, Mode.GUIDED)
        vel = self._sp_vel[idx]
        yaw = self._sp_yaw[idx]
        has_v = ~np.isnan(vel[:, 0])
        has_y = ~np.isnan(yaw)
        # the model takes one kind per call: split by (velocity?, yaw?)
        for want_v in (False, True):
            for want_y in (False, True):
                sel = (has_v == want_v) & (has_y == want_y)
                if sel.any():
                    self.model.set_position_target(idx[sel], self._sp_pos[idx[sel]],
                                                   vel[sel] if want_v else None, yaw[sel] if want_y else None)
        self._sp_mask[:] = False
        self._sp_vel[idx] = np.nan
        self._sp_yaw[idx] = np.nan

    def step(self, k: int = 1) -> list[CollisionEvent]:
        """Advance ``k`` steps of ``dt`` with the commands as they are now (setpoints, sticks held);
        returns the collisions that started.  Collisions are checked at the end, and at most every
        ``COLLISION_CHECK_PERIOD_S``: at ≤ 15 m/s two UAVs close < 3 m between checks, against a
        10 m threshold."""
        self._flush_setpoints()
        if isinstance(self.pilot, StickPilot):
            self.pilot.apply(self.model, self.time)
        self.model.step(k)
        if isinstance(self.pilot, TelemetryPilot):
            self.pilot.apply(self.model, self.time)
        if self.time + 1e-9 < self._next_collision_check:
            return []
        self._next_collision_check = self.time + COLLISION_CHECK_PERIOD_S
        airborne = ~self.model.landed
        return self.collisions.check(self.time, self.model.pos, airborne)

    def advance_to(self, t_stop: float, sampler: Sampler | None = None) -> list[CollisionEvent]:
        """Step to the first step boundary at or after ``t_stop`` (at least one step), with the
        pilot's stick changes, the collision checks and ``sampler``'s record samples handled on
        the way, exactly when :meth:`step` called at each of those moments would.  Returns the
        collisions that started.  Protocol events (deliveries, deadlines) are the caller's."""
        k = max(1, int(np.ceil((t_stop - self.time) / self.mission.dt_s - 1e-6)))
        if isinstance(self.pilot, TelemetryPilot):
            return self._advance_by_steps(k, sampler)
        self._flush_setpoints()
        self.pilot.apply(self.model, self.time)
        clock = SnapshotClock()
        clock.next[COLLISION], clock.period[COLLISION] = self._next_collision_check, COLLISION_CHECK_PERIOD_S
        if sampler is not None:
            clock.next[RECORD], clock.period[RECORD] = sampler.next_sample_time(), sampler.period_s
        snaps = self.model.advance(k, self._stick_schedule(), clock)
        self._next_collision_check = float(clock.next[COLLISION])
        hits = snaps.of(COLLISION)
        events = self.collisions.check_many(hits.t, hits.pos, ~hits.landed) if len(hits) else []
        if sampler is not None:
            sampler.take(snaps.of(RECORD), float(clock.next[RECORD]))
        return events

    def _stick_schedule(self) -> StickSchedule | None:
        p = self.pilot
        if not isinstance(p, StickPilot) or p.start_time is None:
            return None
        if self._sticks is None or self._sticks.start != p.start_time:
            self._sticks = StickSchedule(p.index, p.rc_t, p.rc_pwm, start=p.start_time)
        return self._sticks

    def _advance_by_steps(self, k: int, sampler: Sampler | None) -> list[CollisionEvent]:
        """:meth:`advance_to` for pilots that act after each step: stop at every sample and check."""
        events: list[CollisionEvent] = []
        dt = self.mission.dt_s
        while k > 0:
            t_next = self._next_collision_check
            if sampler is not None:
                t_next = min(t_next, sampler.next_sample_time())
            kk = min(k, max(1, int(np.ceil((t_next - self.time) / dt - 1e-6))))
            events += self.step(kk)
            k -= kk
            if sampler is not None and self.time + 1e-9 >= sampler.next_sample_time():
                m = self.model
                row = Snapshots(np.array([self.time]), np.array([1 << RECORD]), m.pos[None].copy(),
                                m.vel[None].copy(), m.yaw[None].copy(), m.yaw_rate[None].copy(),
                                m.landed[None].copy())
                sampler.take(row, self.time + sampler.period_s)
        return events

    # --- vehicle commands (ids are vehicle indices) -----------------------------------------
    def start_pilot(self) -> None:
        self.pilot.start(self.model, self.time)

    def pilot_finished(self) -> bool:
        return self.pilot.finished(self.time)

    def arm(self, i: int) -> None:
        self.model.set_mode(i, Mode.GUIDED)
        self.model.arm(i)

    def takeoff(self, i: int, altitude_m: float) -> None:
        self.model.takeoff(i, altitude_m - float(self.model.pos[i, 2]) if self.model.landed[i] else altitude_m)

    def goto(self, i: int, sp: Setpoint) -> None:
        self._sp_mask[i] = True
        self._sp_pos[i] = sp.position
        if sp.velocity is not None:
            self._sp_vel[i] = sp.velocity
        if sp.yaw is not None:
            self._sp_yaw[i] = sp.yaw

    def goto_many(self, ids: NDArray[np.int64], batch: SetpointBatch) -> None:
        """:meth:`goto` for vehicles ``ids`` (k,), row j of ``batch`` for ``ids[j]``."""
        self._sp_mask[ids] = True
        self._sp_pos[ids] = batch.position
        if batch.velocity is not None:
            self._sp_vel[ids] = batch.velocity
        if batch.yaw is not None:
            self._sp_yaw[ids] = batch.yaw

    def limit_pilot(self, i: int, params: dict[str, float]) -> None:
        """The master's autopilot takes the governor's parameters (PILOT_Y_RATE, LOIT_SPEED, ...),
        as PARAM_SET on ArduCopter, each raised to the firmware's floor as a bridge raises it
        (:func:`followme_core.firmware_params.floored`); a turning pilot replans its sticks for
        the new yaw rate."""
        if i != getattr(self.pilot, "index", 0):
            raise ValueError(f"pilot limits apply to the master (vehicle {self.pilot.index}), not {i}")
        params, _ = floored(params, self.mission.firmware)
        self.model.set_params(params)
        if isinstance(self.pilot, TurningPilot) and "PILOT_Y_RATE" in params:
            self.pilot.set_pilot_y_rate(float(params["PILOT_Y_RATE"]))
            self._sticks = None

    def hold(self, i: int) -> None:
        self._sp_mask[i] = False
        self.model.hold(i)

    def land(self, i: int) -> None:
        self._sp_mask[i] = False
        self.model.land(i)

    def rtl(self, i: int) -> None:
        self._sp_mask[i] = False
        self.model.set_mode(i, Mode.RTL)

    # --- radio -----------------------------------------------------------------------------
    def transmit(self, sender: int, frame: bytes, receivers: NDArray[np.int64] | None = None,
                 now: float | None = None) -> int:
        """Put ``frame`` on the air from ``sender`` (to ``receivers``, default everyone else) at
        ``now`` (s, default the world's time: a radio between the world's steps passes its own);
        the channel sees the positions of the world's time.  Returns how many will receive it."""
        # every transmission of one instant sees the same positions: compute them once per instant
        if self._positions_at != self.time:
            self._positions, self._positions_at = self.model.measured_pos(), self.time
        return self.radio.send(sender, frame, self._positions, self.time if now is None else now, receivers)

    def deliveries(self, now: float | None = None) -> list[tuple[int, int, bytes]]:
        """(receiver, sender, frame) of every message due by ``now`` (s, default the world's time)."""
        return self.radio.deliver_due(self.time if now is None else now)

    def deliveries_grouped(self) -> list[tuple[NDArray[np.int64], int, bytes]]:
        """(receivers, sender, frame) of every transmission due now (see RadioMedium)."""
        return self.radio.deliver_due_grouped(self.time)

    # --- state -----------------------------------------------------------------------------
    def heading(self) -> NDArray[np.float64]:
        return np.mod(self.model.yaw, 2 * np.pi)
