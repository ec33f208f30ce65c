"""The turn and speed governor: the largest yaw rate, speed and acceleration of the master that
every slot of the formation can follow.

A slot at body offset r from the master moves at v + ω × r when the master flies at v and yaws at
ω, so the outermost slot (radius R) needs |v| + |ω|·R of the slaves' speed; its acceleration is
the master's plus ω × (ω × r) and the yaw acceleration times R.  The governor gives each of those
at most ``margin`` of the slaves' limits, and expresses the result as the ArduCopter parameters
that bound what the pilot can ask of the master in LOITER (set over MAVLink on real firmware,
on the simulated master in the sim).

Units: m, m/s, m/s², rad/s; ArduCopter parameters in their firmware units.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

GRAVITY = 9.80665


@dataclass(frozen=True)
class SlaveLimits:
    """What a slave can fly: horizontal speed (m/s, ArduCopter WPNAV_SPEED) and acceleration
    (m/s², WPNAV_ACCEL)."""

    speed_mps: float = 10.0
    accel_mps2: float = 2.5


@dataclass(frozen=True)
class PilotLimits:
    """Bounds on the master's pilot: speed m/s, yaw rate rad/s, acceleration m/s², yaw
    acceleration rad/s²."""

    speed_mps: float
    yaw_rate: float
    accel_mps2: float
    yaw_accel: float

    def ardupilot_params(self, brake_share: float = 0.4) -> dict[str, float]:
        """The ArduCopter parameters that impose these limits in LOITER: LOIT_SPEED (cm/s),
        PILOT_Y_RATE (deg/s), LOIT_ACC_MAX (cm/s²) and LOIT_ANG_MAX (degrees: the lean that
        sets LOITER's acceleration and, at full speed, as much drag deceleration), LOIT_BRK_ACCEL
        (cm/s²: the brake that adds to the drag once the sticks are centred), ATC_ACCEL_Y_MAX
        (centidegrees/s²: how fast the yaw rate the pilot asks for is reached).  The drag takes
        ``1 - brake_share`` of the acceleration and the brake the rest, so that a stop from full
        speed decelerates at most at ``accel_mps2``."""
        drag = (1.0 - brake_share) * self.accel_mps2
        return {"LOIT_SPEED": round(100.0 * self.speed_mps, 1),
                "PILOT_Y_RATE": round(math.degrees(self.yaw_rate), 3),
                "LOIT_ACC_MAX": round(100.0 * drag, 1),
                "LOIT_BRK_ACCEL": round(100.0 * brake_share * self.accel_mps2, 1),
                "LOIT_ANG_MAX": round(math.degrees(math.atan(drag / GRAVITY)), 3),
                "ATC_ACCEL_Y_MAX": round(100.0 * math.degrees(self.yaw_accel), 1)}


@dataclass(frozen=True)
class GovernorConfig:
    """``margin``: the share of the slaves' limits the formation may use (the rest closes
    errors); ``speed_share``: the share of the speed budget left to the master's own speed (the
    rest is for turning); ``max_speed_mps``: the master's own speed limit (its LOIT_SPEED);
    ``yaw_accel_share``: the share of the acceleration budget the outer slot may spend on the
    onset and end of a turn (yaw acceleration × radius)."""

    slave: SlaveLimits = SlaveLimits()
    margin: float = 0.8
    speed_share: float = 0.5
    max_speed_mps: float = 5.0
    yaw_accel_share: float = 0.5

    def __post_init__(self) -> None:
        if not (0.0 < self.margin <= 1.0 and 0.0 < self.speed_share < 1.0):
            raise ValueError("governor margin must be in (0, 1] and speed share in (0, 1)")
        if not (self.slave.speed_mps > 0 and self.slave.accel_mps2 > 0 and self.max_speed_mps > 0):
            raise ValueError("governor speeds and accelerations must be > 0")


def pilot_limits(offsets: ArrayLike, config: GovernorConfig = GovernorConfig()) -> PilotLimits:
    """The limits for a formation of body-frame ``offsets`` (n, 2) m (x right, y forward)."""
    off = np.asarray(offsets, float).reshape(-1, 2)
    radius = float(np.hypot(off[:, 0], off[:, 1]).max()) if len(off) else 0.0
    v_budget = config.margin * config.slave.speed_mps
    a_budget = config.margin * config.slave.accel_mps2
    speed = min(config.max_speed_mps, config.speed_share * v_budget)
    if radius <= 0.0:
        return PilotLimits(speed_mps=speed, yaw_rate=math.radians(202.5), accel_mps2=a_budget,
                           yaw_accel=math.radians(270.0))
    yaw_rate = (v_budget - speed) / radius
    # centripetal acceleration of the outer slot in a steady turn: ω·(|v| + ω R)
    if yaw_rate * (speed + yaw_rate * radius) > a_budget:
        yaw_rate = (-speed + math.sqrt(speed * speed + 4.0 * radius * a_budget)) / (2.0 * radius)
    return PilotLimits(speed_mps=speed, yaw_rate=yaw_rate, accel_mps2=a_budget,
                       yaw_accel=config.yaw_accel_share * a_budget / radius)
