"""Follower control laws: from the latest leader state and a slave's formation offset to a setpoint.

A law is a pure function object.  Inputs are in the mission frame ``map`` (ENU metres, m/s),
headings in **compass** radians (0 = north, clockwise), times in seconds on the slave's clock.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from .headings import body_to_map, wrap_2pi


@dataclass(frozen=True)
class LeaderState:
    """What the slave knows of its master, from the last Coordinates.

    ``position`` ENU m (3,), ``heading`` compass rad, ``velocity`` ENU m/s (3,), ``yaw_rate``
    compass rad/s (clockwise positive), ``stamp`` s (when the master sampled it).
    """

    position: NDArray[np.float64]
    heading: float
    velocity: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    yaw_rate: float = 0.0
    stamp: float = 0.0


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


@runtime_checkable
class ControlLaw(Protocol):
    """Maps (leader state, body-frame offset (x right, y forward; m), now s) to a setpoint.
    ``setpoints`` does the same for offsets (k, 2) at once (a swarm hearing one broadcast)."""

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
        xy = np.asarray(leader.position[:2], float) + body_to_map(offset, leader.heading)
        z = max(leader.position[2] + self.altitude_offset_m, self.min_altitude_m)
        return Setpoint(position=np.array([xy[0], xy[1], z]))

    def setpoints(self, leader: LeaderState, offsets: NDArray[np.float64], now: float) -> SetpointBatch:
        off = np.asarray(offsets, float)[:, :2]
        out = np.empty((off.shape[0], 3))
        out[:, :2] = np.asarray(leader.position[:2], float) + body_to_map(off, leader.heading)
        out[:, 2] = max(leader.position[2] + self.altitude_offset_m, self.min_altitude_m)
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
        rel = body_to_map(offset, heading)
        # d/dt of body_to_map for clockwise-positive heading rate: (Δy, −Δx)·ω
        rel_rate = np.array([rel[1], -rel[0]]) * leader.yaw_rate
        z = pos[2] + self.altitude_offset_m
        vz = vel[2]
        if z < self.min_altitude_m:
            z, vz = self.min_altitude_m, 0.0
        target = np.array([pos[0] + rel[0], pos[1] + rel[1], z])
        ff = np.array([vel[0] + rel_rate[0], vel[1] + rel_rate[1], vz]) if self.feed_forward else None
        return Setpoint(position=target, yaw=float(wrap_2pi(heading)), velocity=ff)

    def setpoints(self, leader: LeaderState, offsets: NDArray[np.float64], now: float) -> SetpointBatch:
        off = np.asarray(offsets, float)[:, :2]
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
        target[:, 2] = z
        ff = None
        if self.feed_forward:
            ff = np.empty((k, 3))
            ff[:, 0] = vel[0] + rel[:, 1] * leader.yaw_rate
            ff[:, 1] = vel[1] - rel[:, 0] * leader.yaw_rate
            ff[:, 2] = vz
        return SetpointBatch(position=target, yaw=np.full(k, float(wrap_2pi(heading))), velocity=ff)


CONTROL_LAWS = {"paper": PaperLaw, "predictive": PredictiveLaw}


def make_control_law(name: str, **kwargs: float) -> ControlLaw:
    """Build a control law by name (``paper`` or ``predictive``)."""
    try:
        cls = CONTROL_LAWS[name]
    except KeyError:
        raise ValueError(f"unknown control law '{name}' (choose {', '.join(CONTROL_LAWS)})") from None
    return cls(**kwargs)

