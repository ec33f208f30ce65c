"""Follower control laws: from the latest leader state and a slave's formation offset to a setpoint.

A law is a pure function object.  Inputs are in the mission frame ``map`` (ENU metres, m/s),
headings in **compass** radians (0 = north, clockwise), times in seconds on the slave's clock.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from .headings import body_to_map, wrap_2pi
from .messages import Coordinates


@dataclass(frozen=True)
class LeaderState:
    """What the slave knows of its master, from the last Coordinates.

    ``position`` ENU m (3,), ``heading`` compass rad, ``velocity`` ENU m/s (3,), ``yaw_rate``
    compass rad/s (clockwise positive), ``stamp`` s (when the master sampled it),
    ``acceleration`` ENU m/s² (3,) (zero when the master does not send it).
    """

    position: NDArray[np.float64]
    heading: float
    velocity: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    yaw_rate: float = 0.0
    stamp: float = 0.0
    acceleration: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class Setpoint:
    """A vehicle target: ENU position (m), optional compass yaw (rad), optional ENU velocity
    feed-forward (m/s).  ``velocity is None`` means position only (MAVLink type_mask 3576)."""

    position: NDArray[np.float64]
    yaw: float | None = None
    velocity: NDArray[np.float64] | None = None


@dataclass(frozen=True)
class SetpointBatch:
    """Setpoints of k followers from one leader state: ``position`` (k, 3) ENU m, ``yaw`` (k,)
    compass rad or None, ``velocity`` (k, 3) ENU m/s or None (position only)."""

    position: NDArray[np.float64]
    yaw: NDArray[np.float64] | None = None
    velocity: NDArray[np.float64] | None = None

    def __len__(self) -> int:
        return int(self.position.shape[0])

    def row(self, i: int) -> Setpoint:
        """Follower ``i``'s setpoint, as :meth:`ControlLaw.setpoint` returns it."""
        return Setpoint(position=self.position[i].copy(), yaw=None if self.yaw is None else float(self.yaw[i]),
                        velocity=None if self.velocity is None else self.velocity[i].copy())


def _dz(offsets: NDArray[np.float64]) -> NDArray[np.float64] | float:
    """The altitude part of offsets (k, 2 or 3): column 2 (m above the flight altitude), else 0."""
    return offsets[:, 2] if offsets.shape[1] > 2 else 0.0


@runtime_checkable
class ControlLaw(Protocol):
    """Maps (leader state, body-frame offset (x right, y forward[, up]; m), now s) to a setpoint.
    ``setpoints`` does the same for offsets (k, 2 or 3) at once (a swarm hearing one broadcast).
    The optional third component lifts the target that far above the flight altitude (a slave
    crossing the formation on its own layer during a formation change)."""

    name: str

    def setpoint(self, leader: LeaderState, offset: NDArray[np.float64], now: float) -> Setpoint: ...

    def setpoints(self, leader: LeaderState, offsets: NDArray[np.float64], now: float) -> SetpointBatch: ...


@dataclass(frozen=True)
class PaperLaw:
    """The paper's equation 1, exactly: target = master position + offset rotated by the
    master's heading; altitude = the master's (plus ``altitude_offset_m``, never below
    ``min_altitude_m``, so followers do not chase a landing master into the ground); position only."""

    altitude_offset_m: float = 0.0
    min_altitude_m: float = 5.0
    name: str = "paper"

    def setpoint(self, leader: LeaderState, offset: NDArray[np.float64], now: float) -> Setpoint:
        xy = np.asarray(leader.position[:2], float) + body_to_map(offset[:2], leader.heading)
        z = max(leader.position[2] + self.altitude_offset_m, self.min_altitude_m)
        if len(offset) > 2:
            z += float(offset[2])
        return Setpoint(position=np.array([xy[0], xy[1], z]))

    def setpoints(self, leader: LeaderState, offsets: NDArray[np.float64], now: float) -> SetpointBatch:
        full = np.asarray(offsets, float)
        off = full[:, :2]
        out = np.empty((off.shape[0], 3))
        out[:, :2] = np.asarray(leader.position[:2], float) + body_to_map(off, leader.heading)
        out[:, 2] = max(leader.position[2] + self.altitude_offset_m, self.min_altitude_m) + _dz(full)
        return SetpointBatch(position=out)


@dataclass(frozen=True)
class PredictiveLaw:
    """Predicts where the slot will be and sends position + velocity feed-forward.

    The leader state is extrapolated from its stamp to ``now + lead_time_s`` (constant velocity
    and constant turn rate, so the formation rotates as the master turns), capped at
    ``max_extrapolation_s`` so a stale message cannot fling the slave away.  The slot velocity
    is the leader's velocity plus the rotation of the offset (ω × r), which lets a modern
    position controller track without the position-only lag.
    """

    lead_time_s: float = 0.0
    max_extrapolation_s: float = 3.0
    altitude_offset_m: float = 0.0
    min_altitude_m: float = 5.0
    feed_forward: bool = True
    name: str = "predictive"

    def setpoint(self, leader: LeaderState, offset: NDArray[np.float64], now: float) -> Setpoint:
        dt = min(max(now - leader.stamp, 0.0) + self.lead_time_s, self.max_extrapolation_s)
        vel = np.asarray(leader.velocity, float)
        heading = leader.heading + leader.yaw_rate * dt
        pos = np.asarray(leader.position, float) + vel * dt
        rel = body_to_map(offset[:2], heading)
        # d/dt of body_to_map for clockwise-positive heading rate: (Δy, −Δx)·ω
        rel_rate = np.array([rel[1], -rel[0]]) * leader.yaw_rate
        z = pos[2] + self.altitude_offset_m
        vz = vel[2]
        if z < self.min_altitude_m:
            z, vz = self.min_altitude_m, 0.0
        if len(offset) > 2:
            z += float(offset[2])
        target = np.array([pos[0] + rel[0], pos[1] + rel[1], z])
        ff = np.array([vel[0] + rel_rate[0], vel[1] + rel_rate[1], vz]) if self.feed_forward else None
        return Setpoint(position=target, yaw=float(wrap_2pi(heading)), velocity=ff)

    def setpoints(self, leader: LeaderState, offsets: NDArray[np.float64], now: float) -> SetpointBatch:
        full = np.asarray(offsets, float)
        off = full[:, :2]
        k = off.shape[0]
        dt = min(max(now - leader.stamp, 0.0) + self.lead_time_s, self.max_extrapolation_s)
        vel = np.asarray(leader.velocity, float)
        heading = leader.heading + leader.yaw_rate * dt
        pos = np.asarray(leader.position, float) + vel * dt
        rel = body_to_map(off, heading)
        z = pos[2] + self.altitude_offset_m
        vz = vel[2]
        if z < self.min_altitude_m:
            z, vz = self.min_altitude_m, 0.0
        target = np.empty((k, 3))
        target[:, :2] = pos[:2] + rel
        target[:, 2] = z + _dz(full)
        ff = None
        if self.feed_forward:
            ff = np.empty((k, 3))
            ff[:, 0] = vel[0] + rel[:, 1] * leader.yaw_rate
            ff[:, 1] = vel[1] - rel[:, 0] * leader.yaw_rate
            ff[:, 2] = vz
        return SetpointBatch(position=target, yaw=np.full(k, float(wrap_2pi(heading))), velocity=ff)


def leader_of(msg: Coordinates) -> LeaderState:
    """The leader state a Coordinates message carries (ENU m, m/s; compass rad, rad/s)."""
    return LeaderState(position=np.asarray(msg.position, float), heading=float(msg.heading),
                       velocity=np.asarray(msg.velocity, float), yaw_rate=float(msg.yaw_rate), stamp=float(msg.stamp),
                       acceleration=np.zeros(3) if msg.acceleration is None else np.asarray(msg.acceleration, float))


def extrapolate_leader(leader: LeaderState, t: float, accel_horizon_s: float = 1.0,
                       max_extrapolation_s: float = 3.0) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Where the leader is at time ``t`` (s) from its state at ``leader.stamp``: ENU position (3,)
    m, ENU velocity (3,) m/s, compass heading rad (unwrapped).  Constant acceleration for at most
    ``accel_horizon_s``, then constant velocity; constant turn rate; at most
    ``max_extrapolation_s`` ahead.  The master uses it to know what its slaves predict."""
    dt = min(max(t - leader.stamp, 0.0), max_extrapolation_s)
    da = min(dt, accel_horizon_s)
    acc = np.asarray(leader.acceleration, float)
    v0 = np.asarray(leader.velocity, float)
    pos = np.asarray(leader.position, float) + v0 * dt + acc * (da * dt - 0.5 * da * da)
    return pos, v0 + acc * da, leader.heading + leader.yaw_rate * dt


@dataclass
class FormationLaw:
    """The recommended follower: holds the slot through turns, starts and stops, and never flies
    a slot's path that the vehicle cannot fly.

    * **Leader motion**: the leader is extrapolated from its stamp with its acceleration (for at
      most ``accel_horizon_s``; LOITER does not accelerate for ever) and its turn rate, so the
      slot leads the master's starts and stops instead of lagging them.
    * **Feasible slot paths**: the velocity feed-forward never asks more than
      ``speed_limit_mps``.  A slot whose bearing about the master jumps by more than
      ``free_bearing_rad`` in one evaluation (a heading step) is approached along the circle of
      its radius, as fast as the vehicle can fly round the master given the master's velocity,
      never across the formation.
    * **Separation guard**: the target keeps ``guard_fraction`` × the slot's radius from the
      master over the next ``guard_horizon_s``, both extrapolated at their velocities.
    * **Lost news coasts**: past ``coast_after_periods`` × the master's period (at least
      ``coast_after_min_s``) without a new Coordinates, the extrapolated velocity decays
      (``coast_tau_s``), so a slave whose link is down while the pilot stops does not fly on
      at the last velocity it heard.
    * ``resend_period_s``: how often the slave should re-evaluate the law between Coordinates
      (the setpoint then moves on smoothly, as the leader's extrapolation does).

    The law remembers, per slot (keyed by the offset), the bearing it last commanded; one law
    object may serve many slaves.  Inputs and outputs as :class:`PredictiveLaw`.
    """

    speed_limit_mps: float = 9.5
    accel_horizon_s: float = 1.0
    max_extrapolation_s: float = 3.0
    lead_time_s: float = 0.0
    free_bearing_rad: float = 0.3
    coast_after_periods: float | None = 1.5
    coast_after_min_s: float = 2.0
    coast_tau_s: float = 4.0
    guard_fraction: float = 0.5
    guard_horizon_s: float = 5.0
    resend_period_s: float = 0.1
    altitude_offset_m: float = 0.0
    min_altitude_m: float = 5.0
    name: str = "formation"
    _memory: dict = field(default_factory=dict, repr=False)
    _stamps: list = field(default_factory=list, repr=False)

    def setpoint(self, leader: LeaderState, offset: NDArray[np.float64], now: float) -> Setpoint:
        return self.setpoints(leader, np.asarray(offset, float).reshape(1, -1), now).row(0)

    def _predict(self, leader: LeaderState, now: float) -> tuple[NDArray, NDArray, float]:
        """Leader position (3,), velocity (3,) and compass heading at ``now`` (+ lead time).
        News older than ``coast_after_periods`` × the master's period (its successors were lost)
        coasts: the velocity decays with ``coast_tau_s``, between the master flying on and the
        master stopping, since either may have happened.  The period is the median interval
        between the last Coordinates stamps heard (a slave is not told its master's period)."""
        t = now + self.lead_time_s
        pos, vel, heading = extrapolate_leader(leader, t, self.accel_horizon_s, self.max_extrapolation_s)
        if self.coast_after_periods is None:
            return pos, vel, heading
        # (at short periods a one-second loss burst is no reason to doubt the master's course)
        coast_after = max(self.coast_after_periods * self._period(leader.stamp), self.coast_after_min_s)
        age = min(t - leader.stamp, self.max_extrapolation_s)
        if age > coast_after:
            p_c, v_c, _h = extrapolate_leader(leader, leader.stamp + coast_after, self.accel_horizon_s,
                                              self.max_extrapolation_s)
            decay = math.exp(-(age - coast_after) / self.coast_tau_s)
            pos = p_c + v_c * self.coast_tau_s * (1.0 - decay)
            vel = v_c * decay
        return pos, vel, heading

    def _period(self, stamp: float) -> float:
        """The master's Coordinates period (s): the median of the last intervals between stamps."""
        st = self._stamps
        if not st or stamp > st[-1]:
            st.append(stamp)
            del st[:-10]
        gaps = np.diff(st)
        return float(np.median(gaps)) if len(gaps) >= 3 else 1.0

    def _bearings(self, keys: list[bytes], ideal: NDArray, radius: NDArray, vel_xy: NDArray, now: float
                  ) -> tuple[NDArray, NDArray, NDArray]:
        """Commanded bearings (math angle about the master, rad), whether each was rate-limited,
        and the tangential speed each may fly (m/s)."""
        k = len(keys)
        prev = np.full(k, np.nan)
        since = np.zeros(k)
        for j, key in enumerate(keys):
            m = self._memory.get(key)
            if m is not None and 0.0 <= now - m[1] <= 2.0:
                prev[j], since[j] = m
        since = now - since
        d = np.mod(ideal - prev + np.pi, 2 * np.pi) - np.pi
        sign = np.where(d >= 0.0, 1.0, -1.0)
        ref = np.where(np.isnan(prev), ideal, prev)
        # unit tangent in the direction the slot must turn, at the current bearing
        u = np.stack([-np.sin(ref), np.cos(ref)], axis=1) * sign[:, None]
        along = u @ vel_xy
        vmax = self.speed_limit_mps
        budget = -along + np.sqrt(np.maximum(along * along - vel_xy @ vel_xy + vmax * vmax, 0.0))
        budget = np.maximum(budget, 0.2 * vmax)
        step = budget / np.maximum(radius, 1e-6) * since + self.free_bearing_rad
        limited = ~np.isnan(prev) & (np.abs(d) > step)
        out = np.where(limited, prev + sign * step, ideal)
        for j, key in enumerate(keys):
            self._memory[key] = (float(out[j]), now)
        if len(self._memory) > 4 * k + 256:  # slots that moved on (a formation change) are forgotten
            self._memory = {key: m for key, m in self._memory.items() if now - m[1] <= 2.0}
        return out, limited, budget * sign

    def setpoints(self, leader: LeaderState, offsets: NDArray[np.float64], now: float) -> SetpointBatch:
        full = np.asarray(offsets, float)
        off = full[:, :2]
        k = off.shape[0]
        pos, vel, heading = self._predict(leader, now)
        rel = body_to_map(off, heading)
        radius = np.hypot(rel[:, 0], rel[:, 1])
        ideal = np.arctan2(rel[:, 1], rel[:, 0])
        keys = [row.tobytes() for row in off]
        bearing, limited, tangential = self._bearings(keys, ideal, radius, vel[:2], now)
        cb, sb = np.cos(bearing), np.sin(bearing)
        target = np.empty((k, 3))
        target[:, 0] = pos[0] + radius * cb
        target[:, 1] = pos[1] + radius * sb
        # slot velocity: the master's plus the rotation (ω × r; clockwise compass rate) where the
        # bearing tracks, the full tangential budget where it is catching up
        ff = np.empty((k, 3))
        w = leader.yaw_rate
        ff[:, 0] = vel[0] + np.where(limited, -sb * tangential, radius * sb * w)
        ff[:, 1] = vel[1] + np.where(limited, cb * tangential, -radius * cb * w)
        speed = np.hypot(ff[:, 0], ff[:, 1])
        scale = np.minimum(1.0, self.speed_limit_mps / np.maximum(speed, 1e-9))
        ff[:, :2] *= scale[:, None]
        self._guard(target, ff, pos, vel, radius)
        z = pos[2] + self.altitude_offset_m
        vz = vel[2]
        if z < self.min_altitude_m:
            z, vz = self.min_altitude_m, 0.0
        target[:, 2] = z + _dz(full)
        ff[:, 2] = vz
        return SetpointBatch(position=target, yaw=np.full(k, float(wrap_2pi(heading))), velocity=ff)

    def _guard(self, target: NDArray, ff: NDArray, pos: NDArray, vel: NDArray, radius: NDArray) -> None:
        """Push targets out to ``guard_fraction`` × radius from the master over the next
        ``guard_horizon_s``, both moving on at their velocities (the target at its feed-forward):
        a slot that keeps its place round the master is never pushed, one the master is closing
        on is moved aside in time.  In place."""
        rel = target[:, :2] - pos[:2]
        dv = ff[:, :2] - vel[:2]
        dv2 = np.einsum("ij,ij->i", dv, dv)
        s = np.clip(-np.einsum("ij,ij->i", rel, dv) / np.maximum(dv2, 1e-12), 0.0, self.guard_horizon_s)
        closest = rel + dv * s[:, None]
        dist = np.hypot(closest[:, 0], closest[:, 1])
        need = self.guard_fraction * radius
        push = dist < need
        if push.any():
            # out along the closest approach; one straight at the master goes to the right of its travel
            speed = float(np.hypot(vel[0], vel[1]))
            right = np.array([vel[1], -vel[0]]) / speed if speed > 1e-9 else np.array([1.0, 0.0])
            on_path = dist[push] < 1e-6
            unit = np.where(on_path[:, None], right, closest[push] / np.maximum(dist[push], 1e-9)[:, None])
            target[push, :2] += unit * (need[push] - dist[push])[:, None]


CONTROL_LAWS = {"paper": PaperLaw, "predictive": PredictiveLaw, "formation": FormationLaw}


def make_control_law(name: str, **kwargs: float) -> ControlLaw:
    """Build a control law by name (``paper``, ``predictive`` or ``formation``)."""
    try:
        cls = CONTROL_LAWS[name]
    except KeyError:
        raise ValueError(f"unknown control law '{name}' (choose {', '.join(CONTROL_LAWS)})") from None
    return cls(**kwargs)

