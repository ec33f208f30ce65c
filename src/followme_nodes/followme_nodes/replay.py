"""Replay a bag onto the ROS graph: every recorded topic republished with its original timing.

Messages go out as the recorded CDR bytes (``Publisher.publish(bytes)`` publishes a serialized
message), on publishers of the recorded types, with the recorded offered QoS (reliability,
durability, history/depth; the first offered profile of each topic).  ``/clock``
(rosgraph_msgs/Clock) is published from the bag's log time every ``clock_period_s`` of bag
time (as ``ros2 bag play --clock``: a message never goes out before the clock tick at or before
its log time), so nodes with ``use_sim_time`` follow the replay; a recorded ``/clock`` topic is
then not republished.

Timing: message with log time t goes out at wall time ``w0 + (t - t_first) / rate``, where
``t_first`` is the replay's first instant (bag start + ``start_s``).  ``loop`` restarts from
there after the last message (or after ``duration_s``).
"""
from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import yaml
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from followme_msgs_py.bag import BagError, BagReader, get_message
from followme_msgs_py.bag.cdr import encode_clock


class ReplayError(ValueError):
    """Bad replay parameters or an unreadable bag (one line, for the CLI)."""


@dataclass
class ReplayOptions:
    """``topics``: names or regular expressions (full match) of the topics to replay; None = all.
    ``start_s``/``duration_s``: seconds from the bag's first message; ``rate``: replay speed factor
    (> 0); ``loop``: restart at the end; ``clock``: publish /clock; ``clock_period_s``: bag
    seconds between /clock messages; ``wait_for_subscribers_s``: before starting, wait up to this
    long until every publisher has a subscriber (for tests and scripted pipelines)."""

    topics: Sequence[str] | None = None
    start_s: float = 0.0
    duration_s: float | None = None
    rate: float = 1.0
    loop: bool = False
    clock: bool = True
    clock_period_s: float = 0.05
    wait_for_subscribers_s: float = 0.0
    max_loops: int | None = None  # for tests: stop after this many passes even with loop


@dataclass
class ReplayStats:
    messages: int = 0
    clock_messages: int = 0
    loops: int = 0
    per_topic: dict[str, int] = field(default_factory=dict)
    wall_s: float = 0.0
    skipped: dict[str, str] = field(default_factory=dict)  # topic -> why it was not replayed


def select_topics(available: Sequence[str], patterns: Sequence[str] | None) -> list[str]:
    """Topics of ``available`` matching any of ``patterns`` (exact names or full-match regexes)."""
    if not patterns:
        return sorted(available)
    out = set()
    for pat in patterns:
        if pat in available:
            out.add(pat)
            continue
        try:
            rx = re.compile(pat)
        except re.error as exc:
            raise ReplayError(f"--topics {pat!r} is neither a topic of the bag nor a valid regex: {exc}") from None
        hits = [t for t in available if rx.fullmatch(t)]
        if not hits:
            names = sorted(available)
            shown = ", ".join(names[:8]) + (f", ... ({len(names)} in all)" if len(names) > 8 else "")
            raise ReplayError(f"no topic of the bag matches {pat!r} (topics: {shown})")
        out.update(hits)
    return sorted(out)


def qos_of(offered_yaml: str):
    """An rclpy QoSProfile from a channel's ``offered_qos_profiles`` (first profile), else depth 10."""
    prof = QoSProfile(depth=10)
    try:
        data = yaml.safe_load(offered_yaml) if offered_yaml else None
    except yaml.YAMLError:
        data = None
    if isinstance(data, list) and data and isinstance(data[0], dict):
        p = data[0]
        if str(p.get("reliability")) == "best_effort":
            prof.reliability = ReliabilityPolicy.BEST_EFFORT
        if str(p.get("durability")) == "transient_local":
            prof.durability = DurabilityPolicy.TRANSIENT_LOCAL
        if str(p.get("history")) == "keep_all":
            prof.history = HistoryPolicy.KEEP_ALL
        elif isinstance(p.get("depth"), int) and p["depth"] > 0:
            prof.depth = int(p["depth"])
    return prof


def check_options(opt: ReplayOptions) -> None:
    if not (opt.rate > 0 and opt.rate < 1e6):
        raise ReplayError(f"--rate must be a positive factor, got {opt.rate}")
    if opt.start_s < 0:
        raise ReplayError(f"--start must be ≥ 0 s, got {opt.start_s}")
    if opt.duration_s is not None and not opt.duration_s > 0:
        raise ReplayError(f"--duration must be > 0 s, got {opt.duration_s}")
    if not opt.clock_period_s > 0:
        raise ReplayError(f"clock period must be > 0 s, got {opt.clock_period_s}")


def replay(path: str, node: Any, options: ReplayOptions | None = None, stop: threading.Event | None = None,
           on_progress: Callable[[float], None] | None = None) -> ReplayStats:
    """Replay ``path`` through publishers created on ``node`` (an rclpy Node); returns counts.

    Blocks until the end (or ``stop`` is set).  Raises ReplayError for bad input.
    """
    opt = options or ReplayOptions()
    check_options(opt)
    stop = stop or threading.Event()
    try:
        reader = BagReader(path)
    except BagError as exc:
        raise ReplayError(str(exc)) from None
    stats = ReplayStats()
    pubs: dict[str, Any] = {}
    clock_pub = None
    try:
        topics = select_topics(list(reader.topics), opt.topics)
        if opt.clock:
            topics = [t for t in topics if t != "/clock"]
        if not topics and not opt.clock:
            raise ReplayError(f"{path}: nothing to replay")
        for tp in topics:
            info = reader.topics[tp]
            try:
                cls = get_message(info.msgtype)
            except BagError as exc:
                if opt.topics:  # asked for by name: say why it cannot be
                    raise ReplayError(f"{path}: topic {tp}: {exc}") from None
                # e.g. /tf where tf2_msgs is not installed: the other topics still replay
                stats.skipped[tp] = f"{info.msgtype} is not installed"
                continue
            pubs[tp] = node.create_publisher(cls, tp, qos_of(info.offered_qos_profiles))
        topics = [t for t in topics if t in pubs]
        clock_pub = node.create_publisher(Clock, "/clock", 10) if opt.clock else None
        stats.per_topic = {tp: 0 for tp in topics}
        if opt.wait_for_subscribers_s > 0:
            deadline = time.monotonic() + opt.wait_for_subscribers_s
            targets = list(pubs.values()) + ([clock_pub] if clock_pub is not None else [])
            while time.monotonic() < deadline and not stop.is_set():
                if all(p.get_subscription_count() > 0 for p in targets):
                    break
                time.sleep(0.02)
        t_first = reader.start_ns + int(opt.start_s * 1e9)
        t_last = reader.end_ns if opt.duration_s is None else min(reader.end_ns, t_first + int(opt.duration_s * 1e9))
        if t_first > reader.end_ns:
            raise ReplayError(f"--start {opt.start_s} s is past the end of the bag ({reader.duration_s:.1f} s)")
        clock_step = int(opt.clock_period_s * 1e9)
        w_start = time.monotonic()
        while not stop.is_set():
            w0 = time.monotonic()
            next_clock = t_first

            def wait_until(t_ns: int, w0: float = w0) -> bool:
                """Sleep until bag time t_ns; publish /clock ticks on the way. False when stopped."""
                nonlocal next_clock
                while True:
                    if clock_pub is not None and next_clock <= t_ns:
                        target = next_clock
                    else:
                        target = t_ns
                    delay = w0 + (target - t_first) / 1e9 / opt.rate - time.monotonic()
                    if delay > 0 and stop.wait(delay):
                        return False
                    if stop.is_set():
                        return False
                    if clock_pub is not None and target == next_clock:
                        clock_pub.publish(encode_clock(target))
                        stats.clock_messages += 1
                        next_clock = target + clock_step
                        if target < t_ns:
                            continue
                    return True

            for tp, t_ns, data in reader.raw_messages(topics):
                if t_ns < t_first:
                    continue
                if t_ns > t_last:
                    break
                if not wait_until(t_ns):
                    break
                pubs[tp].publish(bytes(data))
                stats.messages += 1
                stats.per_topic[tp] += 1
                if on_progress is not None:
                    on_progress((t_ns - t_first) / 1e9)
            stats.loops += 1
            if not opt.loop or (opt.max_loops is not None and stats.loops >= opt.max_loops):
                break
        stats.wall_s = time.monotonic() - w_start
        return stats
    finally:
        for p in list(pubs.values()) + ([clock_pub] if clock_pub is not None else []):
            try:
                node.destroy_publisher(p)
            except Exception:
                pass
        reader.close()
