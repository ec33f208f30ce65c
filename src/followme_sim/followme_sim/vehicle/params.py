"""ArduCopter parameter sets and firmware profiles for the swarm model.

Parameters keep their ArduCopter names and firmware units (cm, cm/s, cm/s^2,
centidegrees); :class:`FirmwareProfile` exposes SI accessors.  Profiles live in
``followme_sim/data/vehicle_profiles.json``.
"""
from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, replace
from importlib import resources
from typing import Any

DEFAULT_PROFILE = "arducopter-4.7"
PLANNERS = ("pva47", "wpnav35")


@dataclass(frozen=True)
class FirmwareProfile:
    """One firmware's parameters plus the airframe constants fitted to its SITL.

    Attributes:
        name: profile name, e.g. ``"arducopter-4.7"``.
        planner: GUIDED position planner: ``"pva47"`` (4.x jerk-limited
            position/velocity/acceleration shaping, target propagated by its
            velocity) or ``"wpnav35"`` (3.5 AC_WPNav: every target restarts a
            straight leg from the current position target).
        params: ArduCopter parameters, firmware units.
        airframe: ``drag_lin_per_s`` and ``drag_quad_per_m`` (horizontal drag
            deceleration a = c1*v + c2*v*|v|, m/s^2), ``att_tau_s`` (lean/thrust
            response time constant, s), ``vel_z_tau_s`` (vertical response, s),
            ``setpoint_latency_s`` (a GUIDED target's time from the flight computer to
            the autopilot's controller, s; 0 if absent).
    """

    name: str
    planner: str
    params: Mapping[str, float]
    airframe: Mapping[str, float]
    firmware: str = ""

    def p(self, key: str, default: float | None = None) -> float:
        """Raw parameter value in firmware units (KeyError if absent and no default)."""
        if key in self.params:
            return float(self.params[key])
        if default is None:
            raise KeyError(key)
        return float(default)

    def with_params(self, override: Mapping[str, float] | None) -> FirmwareProfile:
        """Copy of this profile with some ArduCopter parameters replaced."""
        if not override:
            return self
        merged: dict[str, float] = dict(self.params)
        merged.update({k: float(v) for k, v in override.items()})
        return replace(self, params=merged)


def _raw_profiles() -> dict[str, Any]:
    text = resources.files("followme_sim").joinpath("data/vehicle_profiles.json").read_text()
    return json.loads(text)


def available_profiles() -> list[str]:
    """Names accepted by :func:`load_profile`."""
    return sorted(k for k in _raw_profiles() if not k.startswith("_"))


def load_profile(name: str = DEFAULT_PROFILE,
                 params_override: Mapping[str, float] | None = None) -> FirmwareProfile:
    """Load a firmware profile by name (``"arducopter-4.7"`` default, ``"arducopter-3.5"``).

    A profile with ``"base"`` inherits the base's parameters and airframe, then
    applies its own.  ``params_override`` replaces ArduCopter parameters
    (firmware units) on top.
    """
    raw = _raw_profiles()
    if name not in raw or name.startswith("_"):
        raise KeyError(f"unknown vehicle profile {name!r}; have {available_profiles()}")
    entry = raw[name]
    params: dict[str, float] = {}
    airframe: dict[str, float] = {}
    if "base" in entry:
        base = load_profile(entry["base"])
        params.update(base.params)
        airframe.update(base.airframe)
    params.update({k: float(v) for k, v in entry.get("params", {}).items()})
    airframe.update({k: float(v) for k, v in entry.get("airframe", {}).items()})
    planner = entry.get("planner", "pva47")
    if planner not in PLANNERS:
        raise ValueError(f"profile {name}: unknown planner {planner!r}")
    prof = FirmwareProfile(name=name, planner=planner, params=params, airframe=airframe,
                           firmware=entry.get("firmware", ""))
    return prof.with_params(params_override)


__all__ = ["FirmwareProfile", "load_profile", "available_profiles", "DEFAULT_PROFILE"]
