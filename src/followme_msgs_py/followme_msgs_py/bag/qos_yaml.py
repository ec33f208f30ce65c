"""The ``offered_qos_profiles`` YAML that rosbag2 (Jazzy, metadata version 9) stores per channel.

A YAML sequence with one mapping per offering publisher::

    - history: keep_last
      depth: 10
      reliability: reliable
      durability: volatile
      deadline: {sec: 9223372036, nsec: 854775807}
      ...

Durations unset on the publisher are stored as "infinite" (sec 9223372036, nsec 854775807), which is
what rosbag2 records from live endpoints.
"""
from __future__ import annotations

import copy
import functools
from typing import Any

import yaml

from .errors import BagError

# libyaml when present: the pure-Python emitter dominates writing a many-topic bag
SafeDumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
SafeLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

INFINITE = {"sec": 9223372036, "nsec": 854775807}
_KEYS = ("history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
         "liveliness_lease_duration", "avoid_ros_namespace_conventions")
_HISTORY = {"system_default", "keep_last", "keep_all", "unknown"}
_RELIABILITY = {"system_default", "reliable", "best_effort", "unknown", "best_available"}
_DURABILITY = {"system_default", "transient_local", "volatile", "unknown", "best_available"}
_LIVELINESS = {"system_default", "automatic", "manual_by_topic", "unknown", "best_available"}


def _duration(ns: int | None) -> dict[str, int]:
    if not ns:
        return dict(INFINITE)
    return {"sec": int(ns) // 1_000_000_000, "nsec": int(ns) % 1_000_000_000}


def qos_dict(history: str = "keep_last", depth: int = 10, reliability: str = "reliable",
             durability: str = "volatile", deadline_ns: int | None = None, lifespan_ns: int | None = None,
             liveliness: str = "automatic", liveliness_lease_ns: int | None = None,
             avoid_ros_namespace_conventions: bool = False) -> dict[str, Any]:
    """One offered QoS profile as rosbag2's v9 mapping (durations in ns; None/0 = infinite)."""
    return {
        "history": history, "depth": int(depth), "reliability": reliability, "durability": durability,
        "deadline": _duration(deadline_ns), "lifespan": _duration(lifespan_ns), "liveliness": liveliness,
        "liveliness_lease_duration": _duration(liveliness_lease_ns),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


def qos_dict_from_profile(profile: Any) -> dict[str, Any]:
    """Convert an ``rclpy.qos.QoSProfile`` to rosbag2's v9 mapping."""
    def name(policy: Any) -> str:
        return str(getattr(policy, "name", policy)).lower()
    return qos_dict(
        history=name(profile.history), depth=profile.depth, reliability=name(profile.reliability),
        durability=name(profile.durability), deadline_ns=profile.deadline.nanoseconds,
        lifespan_ns=profile.lifespan.nanoseconds, liveliness=name(profile.liveliness),
        liveliness_lease_ns=profile.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


def dump_qos(profiles: list[dict[str, Any]]) -> str:
    """YAML text of a list of profiles (the channel metadata value)."""
    return yaml.dump(profiles, Dumper=SafeDumper, default_flow_style=False, sort_keys=False)


def default_qos_yaml() -> str:
    """reliable, volatile, keep_last 10: rclpy's default publisher profile."""
    return dump_qos([qos_dict()])


def parse_qos_yaml(text: str) -> list[dict[str, Any]]:
    """Parse and validate an ``offered_qos_profiles`` string; raise BagError when malformed."""
    return copy.deepcopy(_parse_qos_cached(text))


def check_qos_yaml(text: str) -> None:
    """Raise BagError when ``text`` is not a valid ``offered_qos_profiles`` string (no copy made:
    a writer checks each of a big swarm's thousands of channels)."""
    _parse_qos_cached(text)


@functools.lru_cache(maxsize=256)
def _parse_qos_cached(text: str) -> list[dict[str, Any]]:
    # a 1000-UAV bag has 6000 channels but a handful of distinct QoS texts
    try:
        data = yaml.load(text, Loader=SafeLoader)
    except yaml.YAMLError as exc:
        raise BagError(f"offered_qos_profiles is not YAML: {exc}".replace("\n", " ")) from None
    if not isinstance(data, list):
        raise BagError(f"offered_qos_profiles must be a YAML list of profiles, got {type(data).__name__}")
    for i, p in enumerate(data):
        if not isinstance(p, dict):
            raise BagError(f"offered_qos_profiles[{i}] is not a mapping")
        missing = [k for k in _KEYS if k not in p]
        if missing:
            raise BagError(f"offered_qos_profiles[{i}] lacks {missing}")
        for key, allowed in (("history", _HISTORY), ("reliability", _RELIABILITY),
                             ("durability", _DURABILITY), ("liveliness", _LIVELINESS)):
            if str(p[key]) not in allowed and not isinstance(p[key], int):
                raise BagError(f"offered_qos_profiles[{i}].{key} = {p[key]!r} is not one of {sorted(allowed)}")
        for key in ("deadline", "lifespan", "liveliness_lease_duration"):
            if not (isinstance(p[key], dict) and "sec" in p[key] and "nsec" in p[key]):
                raise BagError(f"offered_qos_profiles[{i}].{key} must be {{sec, nsec}}")
    return data
