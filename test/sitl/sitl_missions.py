"""Real-SITL missions shared by the SITL tests and the SITL benchmark: where the vehicles stand,
which firmware, and the spec :mod:`netns_flight` runs."""
from __future__ import annotations

import os
import pathlib
from typing import Any

TEST_SITE = (-35.363261, 149.165230, 584.0)   # ArduPilot's own SITL test site
FAR_AWAY = (64.128, -21.817, 30.0)            # Reykjavik: another hemisphere, another side of the date line
SPACING_M = 15.0                              # vehicles on the ground, west to east


def firmware(version: str = "4.7") -> tuple[str, str] | None:
    """(binary, parameter file) from FOLLOWME_SITL[_35] / FOLLOWME_SITL[_35]_PARM, or None."""
    key = "FOLLOWME_SITL" if version == "4.7" else "FOLLOWME_SITL_35"
    b, p = os.environ.get(key), os.environ.get(key + "_PARM")
    if not b or not p or not pathlib.Path(b).is_file() or not pathlib.Path(p).is_file():
        return None
    return b, p


def homes(n: int, site: tuple[float, float, float], heading_deg: float = 0.0) -> list[list[float]]:
    """n homes ``SPACING_M`` apart on a west-east line through ``site`` (master first, in the middle)."""
    from followme_core.geodesy import MissionFrame

    f = MissionFrame(*site)
    out = []
    for k in range(n):
        east = SPACING_M * ((k + 1) // 2) * (1 if k % 2 else -1)
        lat, lon, alt = f.enu_to_wgs84([east, 0.0, 0.0])
        out.append([float(lat), float(lon), float(site[2]), float(heading_deg)])
    return out


def spec(tmp: pathlib.Path, mission: Any, site: tuple[float, float, float], version: str = "4.7",
         speedup: float = 1.0, wall_timeout_s: float = 900.0, **extra: Any) -> dict:
    from followme_sim.world import initial_heading

    fw = firmware(version)
    assert fw is not None
    heading = float(initial_heading(mission)) * 180.0 / 3.141592653589793
    return {"binary": fw[0], "parm": fw[1], "homes": homes(mission.uavs, site, heading), "speedup": speedup,
            "workdir": str(tmp / "sitl"), "mission": mission.to_dict(), "bag": str(tmp / "flight.mcap"),
            "wall_timeout_s": wall_timeout_s, "sysid_param": "MAV_SYSID" if version == "4.7" else "SYSID_THISMAV",
            **extra}
