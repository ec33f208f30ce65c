"""Frame and heading conventions, in one place: every conversion between them is here.

Two heading conventions meet in the project:

* **compass** radians: 0 = north, increasing clockwise (the paper, the core, MAVLink yaw);
* **ENU yaw** radians: 0 = east, increasing counter-clockwise (REP-103, ROS quaternions and
  ``twist.angular.z``).

``enu_yaw = pi/2 - compass`` in both directions; yaw rates change sign.  Two vector frames:
local **ENU** (x east, y north, z up: ROS ``map``) and **NED** (x north, y east, z down: MAVLink
``LOCAL_POSITION_NED``, ``SET_POSITION_TARGET_*``); body attitudes are FLU on the ROS side and FRD
on the MAVLink side.  Body-frame formation offsets are (x right, y forward), rotated into the map
by the paper's equation 1 (:func:`body_to_map`).

Every function takes scalars or numpy arrays (broadcasting); quaternions are (x, y, z, w), the
ROS order.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

TWO_PI = 2.0 * math.pi


def wrap_2pi(angle: ArrayLike) -> NDArray[np.float64] | float:
    """Wrap radians into [0, 2π)."""
    out = np.mod(angle, TWO_PI)
    return float(out) if np.ndim(out) == 0 else out


def wrap_pi(angle: ArrayLike) -> NDArray[np.float64] | float:
    """Wrap radians into [-π, π)."""
    out = np.mod(np.asarray(angle, dtype=float) + math.pi, TWO_PI) - math.pi
    return float(out) if np.ndim(out) == 0 else out


def compass_to_enu_yaw(compass: ArrayLike) -> NDArray[np.float64] | float:
    """Compass heading (0 = north, clockwise) to ENU yaw (0 = east, counter-clockwise), radians."""
    return wrap_pi(math.pi / 2.0 - np.asarray(compass, dtype=float))


def enu_yaw_to_compass(yaw: ArrayLike) -> NDArray[np.float64] | float:
    """ENU yaw (0 = east, counter-clockwise) to compass heading in [0, 2π), radians."""
    return wrap_2pi(math.pi / 2.0 - np.asarray(yaw, dtype=float))


def compass_rate_to_enu(rate: ArrayLike) -> NDArray[np.float64] | float:
    """Compass yaw rate (clockwise +) to ENU yaw rate (counter-clockwise +), rad/s."""
    out = -np.asarray(rate, dtype=float)
    return float(out) if np.ndim(out) == 0 else out


def enu_rate_to_compass(rate: ArrayLike) -> NDArray[np.float64] | float:
    """ENU yaw rate (counter-clockwise +) to compass yaw rate (clockwise +), rad/s."""
    out = -np.asarray(rate, dtype=float)
    return float(out) if np.ndim(out) == 0 else out


def yaw_quaternion(enu_yaw: ArrayLike) -> NDArray[np.float64]:
    """Pure-yaw quaternion (..., 4) = (x, y, z, w) of an ENU yaw (rad)."""
    half = 0.5 * np.asarray(enu_yaw, dtype=float)
    q = np.zeros(half.shape + (4,))
    q[..., 2] = np.sin(half)
    q[..., 3] = np.cos(half)
    return q


def compass_to_quaternion(compass: ArrayLike) -> NDArray[np.float64]:
    """Compass heading (rad) to the ENU pure-yaw quaternion (..., 4) = (x, y, z, w)."""
    return yaw_quaternion(math.pi / 2.0 - np.asarray(compass, dtype=float))


def quaternion_to_enu_yaw(x: ArrayLike, y: ArrayLike, z: ArrayLike, w: ArrayLike) -> NDArray[np.float64] | float:
    """ENU yaw (rad, (-π, π]) of a quaternion (x, y, z, w): the z-axis rotation of its ZYX Euler angles."""
    x, y, z, w = (np.asarray(a, dtype=float) for a in (x, y, z, w))
    out = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return float(out) if np.ndim(out) == 0 else out


def quaternion_to_compass(x: ArrayLike, y: ArrayLike, z: ArrayLike, w: ArrayLike) -> NDArray[np.float64] | float:
    """Compass heading (rad, [0, 2π)) of an ENU quaternion (x, y, z, w)."""
    return enu_yaw_to_compass(quaternion_to_enu_yaw(x, y, z, w))


def ned_to_enu(v: ArrayLike) -> NDArray[np.float64]:
    """A NED vector (..., 3) (north, east, down) as ENU (east, north, up); positions and velocities."""
    a = np.asarray(v, dtype=float)
    return np.stack((a[..., 1], a[..., 0], -a[..., 2]), axis=-1)


def enu_to_ned(v: ArrayLike) -> NDArray[np.float64]:
    """An ENU vector (..., 3) (east, north, up) as NED (north, east, down)."""
    a = np.asarray(v, dtype=float)
    return np.stack((a[..., 1], a[..., 0], -a[..., 2]), axis=-1)


def ned_euler_to_enu_quaternion(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> NDArray[np.float64]:
    """The ENU/FLU attitude quaternion (..., 4) = (x, y, z, w) of NED/FRD Euler angles (rad; MAVLink
    ATTITUDE: roll right-wing-down, pitch nose-up, yaw compass).  FLU roll = roll, FLU pitch =
    −pitch, ENU yaw = π/2 − yaw."""
    r = 0.5 * np.asarray(roll, dtype=float)
    p = -0.5 * np.asarray(pitch, dtype=float)
    y = 0.5 * (math.pi / 2.0 - np.asarray(yaw, dtype=float))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.stack((sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy), axis=-1)


def body_to_map(offsets: ArrayLike, compass_heading: ArrayLike) -> NDArray[np.float64]:
    """Rotate body-frame offsets (x right, y forward; metres) into ENU (east, north) by a compass heading.

    This is the paper's equation 1::

        Δx = offset_x·cos(h) + offset_y·sin(h)
        Δy = offset_y·cos(h) − offset_x·sin(h)

    ``offsets`` is (..., 2); ``compass_heading`` broadcasts against its leading axes.
    At h = 0 (facing north) "right" is east; at h = π/2 (facing east) "right" is south.
    """
    off = np.asarray(offsets, dtype=float)
    h = np.asarray(compass_heading, dtype=float)[..., None]
    c, s = np.cos(h), np.sin(h)
    ox, oy = off[..., 0:1], off[..., 1:2]
    return np.concatenate((ox * c + oy * s, oy * c - ox * s), axis=-1)


def map_to_body(delta_en: ArrayLike, compass_heading: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`body_to_map`: ENU (east, north) displacement to body (right, forward)."""
    d = np.asarray(delta_en, dtype=float)
    h = np.asarray(compass_heading, dtype=float)[..., None]
    c, s = np.cos(h), np.sin(h)
    dx, dy = d[..., 0:1], d[..., 1:2]
    return np.concatenate((dx * c - dy * s, dx * s + dy * c), axis=-1)
