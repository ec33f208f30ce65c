"""``followme bag info|check|recover``: look into, validate and repair bags."""
from __future__ import annotations

import argparse
import datetime
import json
import os

from . import UserError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bag", help="bag tools: info, check, recover",
                       description="Inspect (info), validate against rosbag2/Foxglove expectations (check) or "
                                   "rebuild a killed recorder's file (recover).")
    s = p.add_subparsers(dest="bag_command", metavar="ACTION")
    s.required = True
    i = s.add_parser("info", help="topics, counts, rates, duration and the mission record")
    i.add_argument("bag", metavar="BAG")
    i.add_argument("--json", action="store_true", help="print as JSON")
    c = s.add_parser("check", help="problems that would stop rosbag2, Foxglove or rosbags reading the bag "
                                   "(exit 1 if any)")
    c.add_argument("bag", metavar="BAG")
    r = s.add_parser("recover", help="copy every complete chunk of a truncated bag into a finished one")
    r.add_argument("src", metavar="SRC")
    r.add_argument("dst", metavar="DST")
    r.add_argument("--force", action="store_true", help="overwrite DST if it exists")


def _exists(path: str) -> None:
    if not os.path.exists(path):
        raise UserError(f"{path}: no such file")
    if os.path.isdir(path):
        raise UserError(f"{path} is a directory, not an mcap bag")


def _info(path: str, as_json: bool) -> int:
    # lazy: loaded when this command runs, so followme and its other commands start without it
    from followme_msgs_py.bag import BagError, BagReader

    _exists(path)
    try:
        with BagReader(path) as r:
            dur = r.duration_s
            topics = [{"topic": t.topic, "type": t.msgtype, "count": t.count,
                       "rate_hz": round(t.count / dur, 3) if dur > 0 and t.count > 1 else None}
                      for t in sorted(r.topics.values(), key=lambda x: x.topic)]
            mission = r.mission if r.has_mission else None
            names = sorted(r.metadata_records())
            doc = {"bag": path, "size_bytes": os.path.getsize(path), "profile": r.profile,
                   "messages": r.message_count, "start_ns": r.start_ns, "end_ns": r.end_ns, "duration_s": dur,
                   "topics": topics, "metadata_records": names, "mission": mission}
    except BagError as exc:
        raise UserError(str(exc)) from None
    if as_json:
        print(json.dumps(doc, indent=1))
        return 0
    start = datetime.datetime.fromtimestamp(doc["start_ns"] / 1e9, datetime.UTC)
    print(f"bag:       {path} ({doc['size_bytes'] / 1e6:.1f} MB, profile {doc['profile'] or '-'})")
    print(f"messages:  {doc['messages']} on {len(topics)} topics")
    print(f"duration:  {dur:.3f} s from {start.isoformat()} ({doc['start_ns']} ns)")
    print(f"metadata:  {', '.join(names) or '-'}")
    if mission is not None and mission.get("kind") == "pilot_trace":
        print(f"mission:   none: a pilot trace from {mission.get('input_file', '?')} ({mission.get('source', '?')}), "
              f"input of `followme fly --trace {path}`")
    elif mission is not None:
        m = mission.get("mission", {}) if isinstance(mission.get("mission"), dict) else {}
        keys = ("uavs", "formation", "distance_m", "period_s", "controller", "loss", "seed")
        desc = ", ".join(f"{k}={m[k]}" for k in keys if k in m)
        print(f"mission:   engine={mission.get('engine', '-')}" + (f", {desc}" if desc else ""))
    width = max([len(t["topic"]) for t in topics] + [5])
    twidth = max([len(t["type"]) for t in topics] + [4])
    print(f"{'topic':<{width}}  {'type':<{twidth}}  {'count':>8}  {'Hz':>8}")
    for t in topics:
        hz = "-" if t["rate_hz"] is None else f"{t['rate_hz']:.2f}"
        print(f"{t['topic']:<{width}}  {t['type']:<{twidth}}  {t['count']:>8}  {hz:>8}")
    return 0


def _check(path: str) -> int:
    # lazy: loaded when this command runs, so followme and its other commands start without it
    from followme_msgs_py.bag import check_rosbag2_compat

    _exists(path)
    problems = check_rosbag2_compat(path)
    if not problems:
        print(f"{path}: OK (rosbag2 / Foxglove / rosbags compatible)")
        return 0
    print(f"{path}: {len(problems)} problem(s)")
    for p in problems:
        print(f"  - {p}")
    return 1


def _recover(src: str, dst: str, force: bool) -> int:
    # lazy: loaded when this command runs, so followme and its other commands start without it
    from followme_msgs_py.bag import BagError, recover

    _exists(src)
    if os.path.exists(dst) and not force:
        raise UserError(f"{dst} exists (use --force to overwrite)")
    parent = os.path.dirname(os.path.abspath(dst))
    if not os.path.isdir(parent):
        raise UserError(f"the folder of {dst} does not exist")
    try:
        res = recover(src, dst)
    except BagError as exc:
        raise UserError(str(exc)) from None
    state = "truncated source" if res.get("truncated") else "source was complete"
    print(f"recovered {res.get('messages', 0)} messages in {res.get('chunks', 0)} chunks into {dst} "
          f"({state}; {res.get('dropped_bytes', 0)} bytes dropped)")
    return 0


def run(args: argparse.Namespace) -> int:
    if args.bag_command == "info":
        return _info(args.bag, args.json)
    if args.bag_command == "check":
        return _check(args.bag)
    return _recover(args.src, args.dst, args.force)
