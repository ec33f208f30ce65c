"""RC stick (PWM) to pilot-demand mapping, as ArduCopter's RC_Channel does it.

Channel order is ArduPilot's default RCMAP: roll, pitch, throttle, yaw.
"""
from __future__ import annotations

import numpy as np

from .params import FirmwareProfile


def stick_norm_dz(pwm: np.ndarray, lo: float, trim: float, hi: float, dz: float) -> np.ndarray:
    """Centred stick in [-1, 1] with a dead zone of ``dz`` µs about ``trim`` (RCn_DZ)."""
    up = (pwm - (trim + dz)) / max(hi - (trim + dz), 1.0)
    dn = (pwm - (trim - dz)) / max((trim - dz) - lo, 1.0)
    out = np.where(pwm > trim + dz, up, np.where(pwm < trim - dz, dn, 0.0))
    return np.clip(out, -1.0, 1.0)


def sticks(pwm: np.ndarray, prof: FirmwareProfile) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Map ``(k, 4)`` PWM µs to normalised demands.

    Returns ``(roll, pitch, thr, yaw)``: roll/pitch/yaw in [-1, 1] after the
    RC1/RC2/RC4 dead zones (roll +1 = right, pitch +1 = stick high = nose up =
    backwards, yaw +1 = clockwise); throttle in [0, 1] (RC3 range, RC3_DZ at
    the bottom as the firmware applies it to a range channel).
    """
    p = prof.p
    r = stick_norm_dz(pwm[:, 0], p("RC1_MIN"), p("RC1_TRIM"), p("RC1_MAX"), p("RC1_DZ"))
    pi = stick_norm_dz(pwm[:, 1], p("RC2_MIN"), p("RC2_TRIM"), p("RC2_MAX"), p("RC2_DZ"))
    y = stick_norm_dz(pwm[:, 3], p("RC4_MIN"), p("RC4_TRIM"), p("RC4_MAX"), p("RC4_DZ"))
    lo, hi, dz3 = p("RC3_MIN"), p("RC3_MAX"), p("RC3_DZ")
    thr = np.clip((pwm[:, 2] - (lo + dz3)) / max(hi - (lo + dz3), 1.0), 0.0, 1.0)
    return r, pi, thr, y


def climb_rate_demand(thr: np.ndarray, prof: FirmwareProfile) -> np.ndarray:
    """Pilot climb rate [m/s, up +] from throttle in [0, 1], mid-stick deadband THR_DZ.

    Above the band climbs up to PILOT_SPEED_UP, below descends up to
    PILOT_SPEED_DN (0 means PILOT_SPEED_UP, as in the firmware).
    """
    up = prof.p("PILOT_SPEED_UP") / 100.0
    dn = prof.p("PILOT_SPEED_DN") / 100.0 or up
    dz = prof.p("THR_DZ") / 1000.0
    mid = 0.5
    hi = (thr - (mid + dz)) / (1.0 - (mid + dz)) * up
    lo = (thr - (mid - dz)) / (mid - dz) * dn
    return np.where(thr > mid + dz, hi, np.where(thr < mid - dz, lo, 0.0))
