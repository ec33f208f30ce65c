"""Vectorised kinematic helpers (ArduPilot-style square-root controller, norm limits).

All functions work on numpy arrays over vehicles; 2-D vectors are ``(k, 2)``.
"""
from __future__ import annotations

import numpy as np


def sqrt_controller(err: np.ndarray, p: float, a_max: float, dt: float) -> np.ndarray:
    """Square-root controller on a non-negative error magnitude.

    Linear (``p*err``) for ``err <= a_max/p**2``, otherwise
    ``sqrt(2*a_max*(err - a_max/(2*p**2)))``: the speed from which a constant
    deceleration ``a_max`` stops exactly at the target.  Output is limited to
    ``err/dt`` so one step never overshoots.  Units: err [m] -> [m/s] (or
    [m/s] -> [m/s^2] when used on a velocity error).
    """
    lin = a_max / (p * p)
    out = np.where(err > lin, np.sqrt(2.0 * a_max * np.maximum(err - 0.5 * lin, 0.0)), err * p)
    return np.minimum(out, err / dt)


def inv_sqrt_controller(output: float, p: float, d_max: float) -> float:
    """Inverse of :func:`sqrt_controller` (AP_Math ``inv_sqrt_controller``): the error whose
    output is ``output``.  Applied to a position controller's speed and acceleration limits
    (m/s, m/s^2) it is the largest position error (m) that AC_P_2D keeps (its leash)."""
    if output <= d_max / p:
        return output / p
    return d_max / (2.0 * p * p) + output * output / (2.0 * d_max)


def norm2(v: np.ndarray) -> np.ndarray:
    """Euclidean norm of the rows of a ``(k, 2)`` array."""
    return np.hypot(v[:, 0], v[:, 1])


def limit_norm(v: np.ndarray, lim) -> np.ndarray:
    """Scale rows of ``(k, 2)`` ``v`` down so that ``|v| <= lim`` (scalar or ``(k,)``)."""
    n = norm2(v)
    s = np.minimum(1.0, lim / np.maximum(n, 1e-12))
    return v * s[:, None]


def wrap_pi(a: np.ndarray) -> np.ndarray:
    """Wrap angles [rad] to (-pi, pi]."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def tilt_heading_change(th0: np.ndarray, ph0: np.ndarray, th1: np.ndarray, ph1: np.ndarray) -> np.ndarray:
    """Heading change (rad, compass: clockwise positive) of an airframe re-tilted from NED Euler
    pitch ``th0``/roll ``ph0`` to ``th1``/``ph1`` (rad) with no body yaw rate: dψ = dθ·tanφ/cosθ
    (the Euler kinematics at r = 0), on the step's mid angles."""
    return (th1 - th0) * np.tan(0.5 * (ph0 + ph1)) / np.cos(0.5 * (th0 + th1))
