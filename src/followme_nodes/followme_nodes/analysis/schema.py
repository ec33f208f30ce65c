"""The ``followme analyze --json`` document: version and the typed keys every version keeps.

Documented in docs/analysis.md.  Additive changes (new keys) keep ``SCHEMA_VERSION``; renaming,
removing or re-typing a key bumps it.  ``None`` (JSON null) means "not available" (for example
no protocol topics in the bag, or σ of the master).
"""
from __future__ import annotations

from typing import Any

SCHEMA_VERSION = 1

NUM = (int, float)
STATS = {"mean": NUM, "max": NUM, "std": NUM}

# top-level key -> type (or a dict of sub-keys -> type); "?" suffix in OPTIONAL = may be null
TOP: dict[str, Any] = {
    "schema_version": int, "bag": str, "engine": (str, type(None)), "uavs": int, "master_id": int,
    "slave_ids": list, "formation": str, "distance_m": NUM, "period_s": (*NUM, type(None)),
    "duration_s": NUM, "bag_duration_s": NUM,
    "window": {"start_s": NUM, "end_s": NUM, "source": str},
    "time_base": str, "dt_s": NUM, "samples": int, "offsets_source": str,
    "sigma": STATS, "epsilon": STATS, "sigma_samples": STATS, "epsilon_samples": STATS,
    "nearest_neighbour_m": {"min": (*NUM, type(None)), "mean": (*NUM, type(None)),
                            "t_min_s": (*NUM, type(None)), "uav_at_min": (int, type(None))},
    "collisions": {"count": int, "horizontal_m": NUM, "vertical_m": NUM, "events": list},
    "message_loss": {"coordinates_sent": (int, type(None)), "mean_loss_ratio": (*NUM, type(None)),
                     "max_loss_ratio": (*NUM, type(None))},
    "lag_s": {"mean": (*NUM, type(None)), "max": (*NUM, type(None)), "min": (*NUM, type(None))},
    "flight_time_s": {"master": NUM, "max": NUM, "mean": NUM},
    "distance_flown_m": {"master": NUM, "total": NUM, "mean": NUM},
    "per_uav": list, "analysis_time_s": NUM,
}
PER_UAV: dict[str, Any] = {
    "id": int, "role": str, "slot": (int, type(None)), "offset_m": (list, type(None)),
    "sigma": (dict, type(None)), "epsilon": (dict, type(None)), "lag_s": (*NUM, type(None)),
    "lag_error_m": (*NUM, type(None)), "error_at_zero_lag_m": (*NUM, type(None)),
    "message_loss": (dict, type(None)), "nearest_neighbour_m": dict, "flight_time_s": NUM,
    "distance_flown_m": NUM, "distance_flown_airborne_m": NUM, "final_state": (str, type(None)),
}
MESSAGE_LOSS = {"sent": int, "received": int, "lost": int, "loss_ratio": NUM, "duplicates": int}
EVENT = {"t_s": NUM, "a": int, "b": int, "horizontal_m": NUM, "vertical_m": NUM}


def _check(obj: Any, spec: dict[str, Any], where: str, problems: list[str]) -> None:
    if not isinstance(obj, dict):
        problems.append(f"{where} is {type(obj).__name__}, not an object")
        return
    for key, typ in spec.items():
        if key not in obj:
            problems.append(f"{where}.{key} is missing")
            continue
        v = obj[key]
        if isinstance(typ, dict):
            _check(v, typ, f"{where}.{key}", problems)
        elif isinstance(v, bool) or not isinstance(v, typ):
            problems.append(f"{where}.{key} has type {type(v).__name__}")


def validate(doc: dict[str, Any]) -> list[str]:
    """Problems of an analysis document against schema version 1; empty = valid."""
    problems: list[str] = []
    _check(doc, TOP, "$", problems)
    if problems:
        return problems
    if doc["schema_version"] != SCHEMA_VERSION:
        problems.append(f"$.schema_version is {doc['schema_version']}, expected {SCHEMA_VERSION}")
    for i, u in enumerate(doc["per_uav"]):
        _check(u, PER_UAV, f"$.per_uav[{i}]", problems)
        if isinstance(u, dict) and u.get("role") == "slave":
            for key in ("sigma", "epsilon"):
                _check(u.get(key), STATS, f"$.per_uav[{i}].{key}", problems)
            if u.get("message_loss") is not None:
                _check(u["message_loss"], MESSAGE_LOSS, f"$.per_uav[{i}].message_loss", problems)
    for i, e in enumerate(doc["collisions"]["events"]):
        _check(e, EVENT, f"$.collisions.events[{i}]", problems)
    return problems
