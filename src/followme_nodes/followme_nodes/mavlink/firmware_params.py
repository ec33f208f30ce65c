"""ArduCopter parameters under the names and units of the firmware a bridge flies.

The vehicle model, the mission and the governor speak ArduCopter 4.x parameters (the model's
3.5 profile too: it runs 4.x's AC_Loiter with values that make it fly as 3.5's loiter does,
docs/vehicle-model.md).  A real 3.5.x autopilot has other names for some of them, and none for
others; this is the one place that says which.
"""
from __future__ import annotations

from collections.abc import Mapping

# 4.x name -> (firmware name, factor on the value), or None where the firmware has no equivalent
_RENAMED: dict[str, dict[str, tuple[str, float] | None]] = {
    "arducopter-3.5": {
        "LOIT_SPEED": ("WPNAV_LOIT_SPEED", 1.0),      # cm/s
        "LOIT_ACC_MAX": ("WPNAV_LOIT_MAXA", 1.0),     # cm/s²: 3.5's stick acceleration, and its drag
        "LOIT_BRK_ACCEL": ("WPNAV_LOIT_MINA", 1.0),   # cm/s²: the deceleration with the sticks centred
        "LOIT_BRK_JERK": ("WPNAV_LOIT_JERK", 1.0),    # cm/s³
        # full-stick yaw rate, deg/s: 3.5 takes the stick (±45° in centidegrees) times ACRO_YAW_P
        "PILOT_Y_RATE": ("ACRO_YAW_P", 1.0 / 45.0),
        # 3.5's loiter drag is WPNAV_LOIT_MAXA · v / WPNAV_LOIT_SPEED: no lean angle of its own
        "LOIT_ANG_MAX": None,
        "LOIT_BRK_DELAY": None,
    },
}


def firmware_params(values: Mapping[str, float], firmware: str) -> tuple[dict[str, float], list[str]]:
    """``values`` (4.x names and units) as ``firmware`` names them, and the names it has no
    equivalent for (left out).  An unknown or 4.x ``firmware`` keeps every name."""
    renamed = _RENAMED.get(firmware, {})
    out: dict[str, float] = {}
    dropped: list[str] = []
    for name, value in values.items():
        if name not in renamed:
            out[name] = float(value)
        elif renamed[name] is None:
            dropped.append(name)
        else:
            fw_name, factor = renamed[name]
            out[fw_name] = float(value) * factor
    return out, dropped
