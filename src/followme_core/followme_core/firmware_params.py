"""ArduCopter parameters under the names, units and safe values of the firmware that flies them.

The vehicle model, the mission and the governor speak ArduCopter 4.x parameters (the model's
3.5 profile too: it runs 4.x's AC_Loiter with values that make it fly as 3.5's loiter does,
docs/vehicle-model.md).  A real 3.5.x autopilot has other names for some of them, none for
others, and one that it cannot take as low as 4.x can; this is the one place that says which.
The simulator applies the floors too (:func:`floored`), so a simulated autopilot gets the
values a real one would.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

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

# 4.x name -> the lowest value (4.x units) the firmware is given, and why
_FLOORS: dict[str, dict[str, tuple[float, str]]] = {
    "arducopter-3.5": {
        # 3.5 shapes its Euler-angle attitude targets with per-axis acceleration limits, and the
        # pitch axis's is min(ATC_ACCEL_P_MAX / |cos roll|, ATC_ACCEL_Y_MAX / |sin roll|), |sin|
        # held >= 0.1: a yaw-acceleration limit of the governor's size (tens of cdeg/s²) leaves
        # the pitch a few deg/s² and LOITER oscillates until it falls.  4.x LOITER shapes the
        # thrust vector instead.  Floor: 3.5's default (27000 cdeg/s²).
        "ATC_ACCEL_Y_MAX": (27000.0, "couples it into the pitch axis"),
    },
}


class FirmwareParams(NamedTuple):
    """Parameters as a firmware takes them: ``values`` (its names and units), the 4.x names it
    has no equivalent for (``dropped``), and the ones raised to its floor (``raised``: 4.x name
    -> (asked, set))."""

    values: dict[str, float]
    dropped: list[str]
    raised: dict[str, tuple[float, float]]

    def notes(self, firmware: str) -> list[str]:
        """One log line per parameter dropped or raised, empty when nothing was."""
        out = [f"{firmware} has no {', '.join(self.dropped)}: not set"] if self.dropped else []
        for name, (asked, got) in self.raised.items():
            out.append(f"{firmware} {_FLOORS[firmware][name][1]}: {name} {asked:g} raised to {got:g}")
        return out


def floored(values: Mapping[str, float], firmware: str) -> tuple[dict[str, float], dict[str, tuple[float, float]]]:
    """``values`` (4.x names and units) with each raised to ``firmware``'s floor, and the ones
    raised (name -> (asked, set)).  Names stay 4.x."""
    floors = _FLOORS.get(firmware, {})
    out: dict[str, float] = {}
    raised: dict[str, tuple[float, float]] = {}
    for name, value in values.items():
        v = float(value)
        if name in floors and v < floors[name][0]:
            raised[name] = (v, floors[name][0])
            v = floors[name][0]
        out[name] = v
    return out, raised


def firmware_params(values: Mapping[str, float], firmware: str) -> FirmwareParams:
    """``values`` (4.x names and units) as ``firmware`` takes them: raised to its floors, then
    under its names.  An unknown or 4.x ``firmware`` keeps every name and value."""
    safe, raised = floored(values, firmware)
    renamed = _RENAMED.get(firmware, {})
    out: dict[str, float] = {}
    dropped: list[str] = []
    for name, value in safe.items():
        if name not in renamed:
            out[name] = value
        elif renamed[name] is None:
            dropped.append(name)
        else:
            fw_name, factor = renamed[name]
            out[fw_name] = value * factor
    return FirmwareParams(out, dropped, raised)
