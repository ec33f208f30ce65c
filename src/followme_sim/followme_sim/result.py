"""The outcome of one flight, whichever engine flew it: summary JSON and the σ/ε table."""
from __future__ import annotations

import pathlib
from dataclasses import dataclass, field
from typing import Any

from followme_core.metrics import CollisionEvent, FormationErrors

from .mission import Mission


@dataclass
class FlightResult:
    """``final_states`` maps UAV id → protocol state name at the end; ``counters`` maps slave id →
    its state machine's counters (drops, missed Coordinates); times in seconds."""

    mission: Mission
    bag: pathlib.Path | None
    engine: str
    sim_time_s: float
    wall_time_s: float
    final_states: dict[int, str] = field(default_factory=dict)
    counters: dict[int, dict[str, int]] = field(default_factory=dict)
    collisions: list[CollisionEvent] = field(default_factory=list)
    errors: FormationErrors | None = None
    follow_window_s: tuple[float, float] | None = None
    notes: list[str] = field(default_factory=list)
    land_command_s: float | None = None  # sim time the pilot landed the master (Mission.pilot_end_s)

    @property
    def ok(self) -> bool:
        """Every slave landed and the master (UAV 0) finished."""
        slaves = [s for uid, s in self.final_states.items() if uid != 0]
        return self.final_states.get(0) == "finished" and bool(slaves) and all(s == "landed" for s in slaves)

    @property
    def rtf(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float("inf")

    def summary(self) -> dict[str, Any]:
        e = self.errors
        out: dict[str, Any] = {
            "engine": self.engine, "ok": self.ok, "bag": str(self.bag) if self.bag else None,
            "uavs": self.mission.uavs, "formation": self.mission.formation, "distance_m": self.mission.distance_m,
            "period_s": self.mission.period_s, "controller": self.mission.controller,
            "firmware": self.mission.firmware, "loss": self.mission.loss, "seed": self.mission.seed,
            "sim_time_s": round(self.sim_time_s, 3), "wall_time_s": round(self.wall_time_s, 3),
            "real_time_factor": round(self.rtf, 1),
            "land_command_s": None if self.land_command_s is None else round(self.land_command_s, 3),
            "final_states": {str(k): v for k, v in self.final_states.items()},
            "collisions": len(self.collisions), "follow_window_s": self.follow_window_s,
            "coordinates_missed": {str(k): c.get("coordinates_missed", 0) for k, c in self.counters.items()},
            "notes": self.notes,
        }
        if e is not None:
            out["sigma"] = e.sigma_overall.as_dict()
            out["epsilon"] = e.epsilon_overall.as_dict()
        return out

    def _timeline(self) -> str:
        """Sim time split at the landing command: what ``--duration`` counts, then the landing."""
        t = self.land_command_s
        if t is None:
            return f"sim {self.sim_time_s:.1f} s"
        what = "--duration" if self.mission.duration_s is not None else "the whole trace"
        return (f"flight {t:.1f} s to the landing command ({what}), then landing {self.sim_time_s - t:.1f} s: "
                f"sim {self.sim_time_s:.1f} s")

    def table(self) -> str:
        """The paper's Table 1 layout for this run, plus the run's health."""
        lines = [f"{self.engine} engine: {self.mission.uavs} UAVs, {self.mission.formation}, "
                 f"d={self.mission.distance_m:g} m, period={self.mission.period_s:g} s, "
                 f"controller={self.mission.controller}, firmware={self.mission.firmware}, loss={self.mission.loss}",
                 f"{self._timeline()} in {self.wall_time_s:.1f} s wall ({self.rtf:.0f}x real time); "
                 f"collisions: {len(self.collisions)}; all slaves landed: {'yes' if self.ok else 'NO'}"]
        if self.errors is not None:
            s, e = self.errors.sigma_overall, self.errors.epsilon_overall
            lines += ["", f"{'':10}{'σ formation error (m)':>27}   {'ε global error (m)':>27}",
                      f"{'':10}{'mean':>9}{'max':>9}{'std':>9}   {'mean':>9}{'max':>9}{'std':>9}",
                      f"{'overall':10}{s.mean:9.2f}{s.max:9.2f}{s.std:9.2f}   {e.mean:9.2f}{e.max:9.2f}{e.std:9.2f}",
                      "  σ: a slave's distance from its slot in the formation centred on the slaves; ε: from its "
                      "slot around the master",
                      "  (mean / max / std across the slaves of each slave's time-mean error, as the paper's Table 1)"]
        for note in self.notes:
            lines.append(f"note: {note}")
        return "\n".join(lines)
