"""``followme trace import SRC [DST]``: convert a pilot trace (.txt, .tlog, .bin) to an mcap bag."""
from __future__ import annotations

import argparse
import os

from . import UserError

DEFAULT_DST = os.path.join("bags", "pilot_trace.mcap")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("trace", help="pilot traces: import to mcap",
                       description="Pilot traces (RC sticks and GPS of a hand-flown master).")
    s = p.add_subparsers(dest="trace_command", metavar="ACTION")
    s.required = True
    i = s.add_parser("import", help="convert ArduSim FollowMeRealFlight.txt, a .tlog or a dataflash .bin to mcap")
    i.add_argument("src", metavar="SRC", help="the trace (.txt, .tlog, .bin, .log)")
    i.add_argument("dst", metavar="DST", nargs="?", default=DEFAULT_DST,
                   help="output bag (default %(default)s, the one `followme fly` uses)")


def run(args: argparse.Namespace) -> int:
    from followme_sim.pilot import import_trace

    if not os.path.isfile(args.src):
        raise UserError(f"{args.src}: no such file")
    parent = os.path.dirname(os.path.abspath(args.dst))
    if not os.path.isdir(parent):
        raise UserError(f"the folder of {args.dst} does not exist")
    if os.path.abspath(args.src) == os.path.abspath(args.dst):
        raise UserError("SRC and DST are the same file")
    m = import_trace(args.src, args.dst)  # TraceError is a ValueError: one line, exit 2
    print(f"wrote {args.dst}: {m.get('rc_count', 0)} RC samples, {m.get('gps_count', 0)} GPS fixes")
    return 0
