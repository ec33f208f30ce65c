"""A FollowMe experiment, described once: what ``followme fly`` runs and what a bag records.

Every field is plain data (JSON-able), so a bag's mission record is enough to repeat the run.
Units: metres, seconds; the mission origin is WGS84 degrees / metres (ellipsoidal).
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from followme_core.channel import ChannelModel
from followme_core.control import CONTROL_LAWS, ControlLaw, make_control_law
from followme_core.formations import Formation, FormationKind, load_custom_offsets, make_formation
from followme_core.governor import GovernorConfig, SlaveLimits
from followme_core.protocol import MasterConfig, SlaveConfig

from . import __version__

FIRMWARES = ("arducopter-4.7", "arducopter-3.5")
PILOTS = ("sticks", "turns", "telemetry", "straight", "yaw_turns", "figure_eight", "sudden_stop")
# The real trace's first GPS fix (UTM 30N 694233.55 E, 4399724.48 N), near Valencia; WGS84 deg, m.
DEFAULT_ORIGIN = (39.725298, -0.733694, 393.62)


TRANSIENT_REPEAT_S = 0.25  # formation law: a Coordinates sent at a transient is repeated this much later
EARLY_UPDATE_M = 0.5  # formation law: the master updates early once its slaves' extrapolation is this far off
# the laws whose slaves take their places about the master's heading while it climbs (climb
# Coordinates); the paper law keeps the paper's first Coordinates at the follow altitude
CLIMB_COORDINATES_LAWS = ("formation", "predictive")
RECORD_RATE_HZ = 10.0            # vehicle states recorded per second, per UAV, up to ...
RECORD_BUDGET_MSGS_S = 1000.0    # ... this many Odometry messages a second for the whole swarm


def auto_record_rate(uavs: int) -> float:
    """The default record rate (Hz per UAV): 10 Hz up to 100 UAVs, then the rate that keeps the
    swarm at 1000 Odometry messages a second (1 Hz at 1000 UAVs), never below 1 Hz.  A 10 Hz
    bag of 1000 UAVs is 7 million messages and 550 MB for the 684 s trace; σ/ε are resampled
    on their own grid either way.  Ask for a rate explicitly to override it."""
    return max(1.0, min(RECORD_RATE_HZ, RECORD_BUDGET_MSGS_S / max(int(uavs), 1)))


def control_law(controller: str, lead_time_s: float) -> ControlLaw:
    """A follower control law by name; ``lead_time_s`` applies to every law but the paper's."""
    return make_control_law(controller, **({"lead_time_s": float(lead_time_s)} if controller != "paper" else {}))


class MissionError(ValueError):
    """Impossible or inconsistent mission parameters."""


@dataclass(frozen=True)
class Mission:
    """All parameters of one flight.

    ``uavs`` counts every UAV, master included (the paper's "9 UAVs" = master + 8 slaves).
    ``period_s`` is the Coordinates period.  ``controller`` is a followme_core control law;
    ``governor``: at setup the master bounds its pilot (LOITER speed, yaw rate, acceleration) to
    what the formation's outer slot can follow.
    ``lead_time_s`` is the predictive law's extra horizon (it helps firmware that only takes
    position targets, such as the 3.5 profile).
    ``loss`` is a followme_core channel model.  ``pilot`` chooses how the master is flown:
    ``sticks`` (replay the trace's RC into LOITER), ``turns`` (the trace's RC plus eleven 90° yaw
    turns at 5°/s, alternating, one a minute), ``telemetry`` (follow the recorded GPS track
    exactly) or a scripted pilot.  ``duration_s`` is the flight's length on the sim clock from the
    mission start (t = 0, every vehicle on the ground) to the pilot's landing command: the set-up
    (discovery, the slaves' take-off and move to their slots) and the master's take-off count in
    it; the landing that follows does not (None: the pilot flies the whole trace), see
    :meth:`pilot_end_s`.
    ``altitude_m`` is the slaves' take-off altitude; Follow me starts when the master climbs
    through ``follow_altitude_m``.  ``ground_spacing_m`` is the distance between vehicles on the
    ground at start.
    """

    formation: str = "matrix"
    uavs: int = 9
    distance_m: float = 75.0
    period_s: float = 1.0
    controller: str = "paper"
    governor: bool = False
    lead_time_s: float = 0.0
    loss: str = "wifi_5ghz"
    seed: int = 1
    duration_s: float | None = None
    trace: str | None = None
    pilot: str = "sticks"
    firmware: str = "arducopter-4.7"
    altitude_m: float = 20.0
    follow_altitude_m: float = 10.0
    extra_latency_s: float = 0.0
    radio_range_m: float = 800.0
    dt_s: float = 0.02  # the vehicle model's calibration step (50 Hz, as the SITL recordings); 0.05 drifts 4-20 %
    record_rate_hz: float | None = None  # None: auto_record_rate(uavs), resolved at construction
    telemetry_hz: float | None = None
    collision_horizontal_m: float = 10.0
    collision_vertical_m: float = 20.0
    stop_on_collision: bool = False
    gps_noise_m: float = 0.0
    wind_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    loit_speed_cms: float | None = 500.0
    speed_mps: float | None = None
    custom_formation: str | None = None
    origin: tuple[float, float, float] = DEFAULT_ORIGIN
    ground_spacing_m: float = 15.0
    start_layout: str = "formation"
    discovery_timeout_s: float = 60.0
    link_timeout_s: float = 3.0
    abort_timeout_s: float = 15.0
    abort_action: str = "land"
    # in-flight slave Status broadcast (s between two; None: the paper's silent slaves) and the
    # master's timeout on it (None: 4 periods, at least 2 s)
    status_period_s: float | None = None
    status_timeout_s: float | None = None
    # slaves keep this × d from every other slave they hear (needs status_period_s); None: off
    separation_fraction: float | None = None
    # slaves whose node starts late, (uav id, sim s), and join the flying formation
    late_slaves: tuple[tuple[int, float], ...] = ()
    # the operator's formation changes, (sim s, formation, distance m); applied in Follow me
    reforms: tuple[tuple[float, str, float], ...] = ()
    version: str = __version__
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        try:
            FormationKind.parse(self.formation)
        except ValueError as exc:
            raise MissionError(str(exc)) from None
        if FormationKind.parse(self.formation) is FormationKind.CUSTOM and not self.custom_formation:
            raise MissionError("--formation custom needs --custom-formation FILE (YAML or CSV offsets)")
        if int(self.uavs) != self.uavs or not 2 <= self.uavs <= 2001:
            raise MissionError(f"--uavs must be an integer from 2 to 2001 (master included), got {self.uavs}")
        if self.record_rate_hz is None:
            object.__setattr__(self, "record_rate_hz", auto_record_rate(int(self.uavs)))
        for name, lo in (("distance_m", 0.0), ("period_s", 0.0), ("dt_s", 0.0), ("record_rate_hz", 0.0),
                         ("altitude_m", 0.0), ("radio_range_m", 0.0), ("ground_spacing_m", 0.0)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > lo):
                raise MissionError(f"{name} must be a positive number, got {v}")
        if self.period_s < self.dt_s:
            raise MissionError(f"period {self.period_s} s is shorter than the simulation step {self.dt_s} s")
        if self.duration_s is not None and not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise MissionError(f"--duration must be a positive number of seconds, got {self.duration_s}")
        if self.controller not in CONTROL_LAWS:
            raise MissionError(f"unknown controller '{self.controller}' (choose {', '.join(CONTROL_LAWS)})")
        if self.loss not in ChannelModel.KINDS:
            raise MissionError(f"unknown loss model '{self.loss}' (choose {', '.join(ChannelModel.KINDS)})")
        if self.firmware not in FIRMWARES:
            raise MissionError(f"unknown firmware '{self.firmware}' (choose {', '.join(FIRMWARES)})")
        if self.pilot not in PILOTS:
            raise MissionError(f"unknown pilot '{self.pilot}' (choose {', '.join(PILOTS)})")
        if self.telemetry_hz is not None and not (math.isfinite(self.telemetry_hz) and self.telemetry_hz > 0):
            raise MissionError(f"telemetry rate must be a positive number of Hz, got {self.telemetry_hz}")
        if not (math.isfinite(self.lead_time_s) and 0.0 <= self.lead_time_s <= 10.0):
            raise MissionError(f"lead time must be between 0 and 10 s, got {self.lead_time_s}")
        if self.extra_latency_s < 0 or self.gps_noise_m < 0:
            raise MissionError("extra latency and GPS noise must be ≥ 0")
        if self.start_layout not in ("formation", "grid"):
            raise MissionError(f"start layout '{self.start_layout}' is not formation or grid")
        if self.abort_action not in ("land", "rtl", "hold"):
            raise MissionError(f"abort action '{self.abort_action}' is not land, rtl or hold")
        for name in ("status_period_s", "status_timeout_s"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise MissionError(f"{name} must be a positive number of seconds, got {v}")
        if self.separation_fraction is not None:
            if not 0 < self.separation_fraction <= 1:
                raise MissionError(f"separation fraction must be in (0, 1], got {self.separation_fraction}")
            if self.status_period_s is None:
                raise MissionError("the separation guard needs the slaves' Status broadcast (--status-period)")
        object.__setattr__(self, "late_slaves", tuple((int(i), float(t)) for i, t in self.late_slaves))
        for i, t in self.late_slaves:
            if not 1 <= i < self.uavs or not (math.isfinite(t) and t >= 0):
                raise MissionError(f"late slave {i} at {t} s: the id must be 1..{self.uavs - 1}, the time ≥ 0")
        object.__setattr__(self, "reforms", tuple((float(t), str(f), float(d)) for t, f, d in self.reforms))
        for t, f, d in self.reforms:
            try:
                FormationKind.parse(f)
            except ValueError as exc:
                raise MissionError(f"formation change at {t:g} s: {exc}") from None
            if not (math.isfinite(t) and t >= 0 and math.isfinite(d) and d > 0):
                raise MissionError(f"formation change at {t} s to {d} m: the time must be ≥ 0, the distance > 0")

    @property
    def n_slaves(self) -> int:
        return int(self.uavs) - 1

    # --- the protocol's configuration: built here once, for both engines ------------------------
    def custom_offsets(self) -> NDArray[np.float64] | None:
        """The custom formation's body-frame offsets (k, 2), m (x right, y forward), read from
        ``custom_formation``; None for the other formations.  The one place the file is read."""
        if FormationKind.parse(self.formation) is not FormationKind.CUSTOM:
            return None
        return load_custom_offsets(self.custom_formation)

    def formation_layout(self) -> Formation:
        """The formation the slaves fly (slot offsets around the master)."""
        return make_formation(self.formation, self.n_slaves, self.distance_m, custom_offsets=self.custom_offsets())

    def master_fields(self) -> dict[str, Any]:
        """The :class:`~followme_core.protocol.MasterConfig` fields this mission sets (the others keep
        their defaults, or what a params file gives the master node)."""
        offsets = self.custom_offsets()
        return {"uav_id": 0, "formation": self.formation, "distance_m": float(self.distance_m),
                "altitude_m": float(self.altitude_m), "follow_altitude_m": float(self.follow_altitude_m),
                "period_s": float(self.period_s), "expected_slaves": self.n_slaves - len(self.late_slaves),
                "auto_setup": True,
                "auto_start": True, "discovery_timeout_s": float(self.discovery_timeout_s),
                "origin": tuple(float(x) for x in self.origin),
                "custom_offsets": () if offsets is None else tuple((float(x), float(y)) for x, y in offsets),
                "send_motion": self.controller == "formation",
                "update_threshold_m": EARLY_UPDATE_M if self.controller == "formation" else None,
                "transient_repeat_s": TRANSIENT_REPEAT_S if self.controller == "formation" else None,
                "climb_coordinates": self.controller in CLIMB_COORDINATES_LAWS,
                "governor": self.governor_config() if self.governor else None,
                "status_timeout_s": self.master_status_timeout_s(), "accept_joins": bool(self.late_slaves)}

    def master_status_timeout_s(self) -> float | None:
        """How long the master waits for a slave's Status before it reports it lost (s)."""
        if self.status_period_s is None:
            return None
        return float(self.status_timeout_s or max(4.0 * self.status_period_s, 2.0))

    def master_config(self) -> MasterConfig:
        return MasterConfig(**self.master_fields())

    def governor_config(self) -> GovernorConfig:
        """The governor's inputs: the slaves' WPNAV_SPEED / WPNAV_ACCEL (firmware profile or
        ``speed_mps``) and the master's LOIT_SPEED."""
        from .vehicle import load_profile  # lazy: the vehicle package loads numba kernels: only when asked

        prof = load_profile(self.firmware)
        speed = self.speed_mps if self.speed_mps is not None else prof.p("WPNAV_SPEED") / 100.0
        loit = (self.loit_speed_cms if self.loit_speed_cms is not None else prof.p("LOIT_SPEED")) / 100.0
        return GovernorConfig(slave=SlaveLimits(speed, prof.p("WPNAV_ACCEL") / 100.0), max_speed_mps=loit)

    def slave_fields(self) -> dict[str, Any]:
        """The follower settings this mission sets: :class:`~followme_core.protocol.SlaveConfig`
        fields (but ``uav_id``) and the control law (``controller``, ``lead_time_s``)."""
        resend = getattr(self.control_law(), "resend_period_s", None)  # laws that want ticks between messages
        return {"link_timeout_s": float(self.link_timeout_s), "abort_timeout_s": float(self.abort_timeout_s),
                "abort_action": self.abort_action, "resend_period_s": resend, "controller": self.controller,
                "lead_time_s": float(self.lead_time_s), "status_period_s": self.status_period_s,
                "separation_fraction": self.separation_fraction,
                "follow_altitude_m": (float(self.follow_altitude_m) if self.controller in CLIMB_COORDINATES_LAWS
                                      else None)}

    def slave_config(self, uav_id: int) -> SlaveConfig:
        f = self.slave_fields()
        del f["controller"], f["lead_time_s"]
        return SlaveConfig(uav_id=int(uav_id), **f)

    def control_law(self) -> ControlLaw:
        """The followers' control law (``lead_time_s`` is the predictive law's horizon)."""
        return control_law(self.controller, self.lead_time_s)

    def channel(self) -> ChannelModel:
        return ChannelModel(self.loss, range_m=self.radio_range_m, extra_latency_s=self.extra_latency_s,
                            seed=self.seed)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["origin"] = list(self.origin)
        d["wind_mps"] = list(self.wind_mps)
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Mission:
        """Rebuild from a bag's mission record; unknown keys are kept in ``extra``."""
        names = {f.name for f in fields(cls)}
        known = {k: v for k, v in data.items() if k in names}
        extra = dict(known.pop("extra", {}) or {})
        extra.update({k: v for k, v in data.items() if k not in names})
        for key in ("origin", "wind_mps"):
            if key in known and known[key] is not None:
                known[key] = tuple(known[key])
        for key in ("late_slaves", "reforms"):
            if key in known and known[key] is not None:
                known[key] = tuple(tuple(x) for x in known[key])
        try:
            return cls(**known, extra=extra)
        except TypeError as exc:
            raise MissionError(f"malformed mission record: {exc}") from None

    def pilot_end_s(self, pilot_start_s: float, trace_length_s: float) -> float:
        """Sim time (s from the mission start) at which the pilot lands the master.

        ``pilot_start_s``: when the pilot took control (the master began its take-off);
        ``trace_length_s``: the pilot trace's length.  With ``duration_s`` the landing command comes
        at ``duration_s`` whatever the set-up took (at once if the set-up took longer); without it,
        when the trace ends.
        """
        if self.duration_s is None:
            return pilot_start_s + trace_length_s
        return max(float(self.duration_s), pilot_start_s)

    def with_(self, **changes: Any) -> Mission:
        """A copy with ``changes``.  A record rate that was the default for the old ``uavs``
        follows a new ``uavs`` (it is the default again), unless ``record_rate_hz`` is given."""
        if "uavs" in changes and "record_rate_hz" not in changes and \
                self.record_rate_hz == auto_record_rate(int(self.uavs)):
            changes["record_rate_hz"] = None
        return replace(self, **changes)
