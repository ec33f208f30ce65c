"""``followme replay BAG``: republish a recorded flight with its original timing, and /clock."""
from __future__ import annotations

import argparse
import sys

from followme_msgs_py.env import ensure_localhost_discovery

from . import UserError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="republish a bag's topics with their original timing (and /clock)",
                       description="Replay a bag onto the ROS graph: the recorded CDR of every selected topic, "
                                   "on publishers of the recorded types and QoS, at the recorded times "
                                   "(scaled by --rate), plus /clock from the bag's log time.")
    p.add_argument("bag", metavar="BAG", help="the bag (.mcap)")
    p.add_argument("--rate", type=float, default=1.0, help="speed factor (default %(default)s)")
    p.add_argument("--loop", action="store_true", help="start again at the end")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="topic names or regexes (full match); default all")
    p.add_argument("--start", type=float, default=0.0, help="start this many seconds into the bag")
    p.add_argument("--duration", type=float, default=None, help="replay only this many seconds")
    p.add_argument("--no-clock", action="store_true", help="do not publish /clock (republish a recorded one)")
    p.add_argument("--clock-hz", type=float, default=20.0, help="/clock rate in bag time (default %(default)s)")
    p.add_argument("--wait-subscribers", type=float, default=0.0, metavar="S",
                   help="wait up to S seconds for a subscriber on every topic before starting")
    p.add_argument("--quiet", action="store_true", help="no summary line")


def run(args: argparse.Namespace) -> int:
    # lazy: rclpy loads when this command runs, so followme and its other commands start without it
    from ..replay import ReplayError, ReplayOptions, check_options, replay

    if not args.clock_hz > 0:
        raise UserError(f"--clock-hz must be positive, got {args.clock_hz}")
    opt = ReplayOptions(topics=args.topics, start_s=args.start, duration_s=args.duration, rate=args.rate,
                        loop=args.loop, clock=not args.no_clock, clock_period_s=1.0 / args.clock_hz,
                        wait_for_subscribers_s=args.wait_subscribers)
    try:
        check_options(opt)
    except ReplayError as exc:
        raise UserError(str(exc)) from None
    ensure_localhost_discovery()
    # lazy: rclpy loads when this command runs, so followme and its other commands start without it
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, args=[])
    node = None
    try:
        node = rclpy.create_node("followme_replay", context=ctx)
        try:
            stats = replay(args.bag, node, opt)
        except ReplayError as exc:
            raise UserError(str(exc)) from None
    finally:
        if node is not None:
            node.destroy_node()
        if ctx.ok():
            rclpy.shutdown(context=ctx)
    if not args.quiet:
        print(f"replayed {stats.messages} messages on {len(stats.per_topic)} topics "
              f"({stats.clock_messages} /clock) in {stats.wall_s:.1f} s", file=sys.stderr)
    if stats.skipped:
        print("not replayed: " + "; ".join(f"{t} ({why})" for t, why in stats.skipped.items()), file=sys.stderr)
    return 0
