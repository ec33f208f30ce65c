"""Refused protocol frames, counted by reason: the names, the counters topics and their bag records.

Every node publishes its counters as JSON on ``/uav{id}/master/counters`` or
``/uav{id}/slave/counters`` (std_msgs/String, latched); a flight's bag keeps the last value of
each, so ``followme analyze`` can report what was dropped and why.
"""
from __future__ import annotations

import json
import re
from collections.abc import Mapping
from typing import Any

from .bag import BagReader
from .bag.cdr import decode_string, encode_string
from .bag.qos_yaml import dump_qos, qos_dict_from_profile

# why a frame was refused, in the order a receiver checks
DROP_REASONS = (
    "malformed",       # not a valid frame (or not even a carrier)
    "unsigned",        # no tag on an authenticated link
    "bad_tag",         # the tag does not verify with the swarm key
    "stale",           # stamp further than max_age from the receiver's clock
    "old_epoch",       # from an older boot of its sender
    "replayed",        # sequence number already seen, or older than the anti-replay window
    "foreign_master",  # authentic, but not from the master this slave joined
    "duplicate",       # not newer than the last message of its sender (protocol ordering)
)
STRING_TYPE = "std_msgs/msg/String"


def counters_topic(uav_id: int) -> str:
    """The counters topic of UAV ``uav_id`` (0 is the master)."""
    return f"/uav{int(uav_id)}/{'master' if int(uav_id) == 0 else 'slave'}/counters"


def drops_of(counters: Mapping[str, Any]) -> dict[str, int]:
    """The drop counts (every reason, 0 when absent) in one node's counters."""
    return {r: int(counters.get(r, 0) or 0) for r in DROP_REASONS}


def write_counters(writer, t_ns: int, counters: Mapping[int, Mapping[str, Any]]) -> None:
    """Record each UAV's counters (JSON String) at ``t_ns`` in an open BagWriter."""
    from . import qos  # lazy: qos loads rclpy; reading counters back (analysis) does without it

    q = dump_qos([qos_dict_from_profile(qos.ORIGIN_QOS)])
    for uid, c in sorted(counters.items()):
        topic = counters_topic(uid)
        writer.add_topic(topic, STRING_TYPE, q)
        writer.write_raw(topic, int(t_ns), encode_string(json.dumps(dict(c), sort_keys=True)))


def read_counters(path: str) -> dict[int, dict[str, Any]]:
    """The last counters recorded for each UAV in a bag ({} when it has none)."""
    rx = re.compile(r"/uav([0-9]+)/(?:master|slave)/counters")
    out: dict[int, dict[str, Any]] = {}
    with BagReader(path) as reader:
        names = [t for t in reader.topics if rx.fullmatch(t)]
        for topic, _t, data in reader.raw_messages(names) if names else ():
            try:
                value = json.loads(decode_string(data, errors="strict") or "")
            except (UnicodeDecodeError, ValueError):
                continue
            if isinstance(value, dict):
                out[int(rx.fullmatch(topic).group(1))] = value
    return out


def drop_summary(counters: Mapping[int, Mapping[str, Any]]) -> dict[str, Any]:
    """What ``followme analyze`` reports: drops by reason over the swarm, and per UAV."""
    per = {str(uid): drops_of(c) for uid, c in sorted(counters.items())}
    by_reason = {r: sum(d[r] for d in per.values()) for r in DROP_REASONS}
    return {"recorded": bool(counters), "total": sum(by_reason.values()), "by_reason": by_reason, "per_uav": per}
