"""Heading conventions and the paper's body-to-map rotation (equation 1).

Two heading conventions meet here:

* **compass** radians: 0 = north, increasing clockwise (the paper, MAVLink, NavSatFix users);
* **ENU yaw** radians: 0 = east, increasing counter-clockwise (REP-103, ROS quaternions).

``enu_yaw = pi/2 - compass`` in both directions.  Body-frame offsets are (x right, y forward).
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
