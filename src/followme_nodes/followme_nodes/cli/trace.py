"""``followme trace import SRC [DST]``: convert a pilot trace (.txt, .tlog, .bin) to an mcap bag.

The shipped trace (``bags/pilot_trace.mcap`` and its package-data copy) is never overwritten; any
other existing DST only with ``--force``.
"""
from __future__ import annotations

import argparse
import os
import pathlib

from . import UserError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("trace", help="pilot traces: import to mcap",
                       description="Pilot traces (RC sticks and GPS of a hand-flown master).")
    s = p.add_subparsers(dest="trace_command", metavar="ACTION")
    s.required = True
    i = s.add_parser("import", help="convert ArduSim FollowMeRealFlight.txt, a .tlog or a dataflash .bin to mcap",
                     description="Convert a pilot trace to an mcap bag that `followme fly --trace DST` flies.")
    i.add_argument("src", metavar="SRC", help="the trace (.txt, .tlog, .bin, .log)")
    i.add_argument("dst", metavar="DST", nargs="?", default=None,
                   help="output bag (default: SRC's name with .mcap, in the current folder)")
    i.add_argument("--force", action="store_true", help="overwrite DST if it exists (never the shipped trace)")


def _same_file(a: pathlib.Path, b: pathlib.Path) -> bool:
    return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))


def check_destination(src: pathlib.Path, dst: pathlib.Path, force: bool) -> None:
    """Refuse the shipped trace, SRC itself, a missing folder, and an existing file without ``force``."""
    # lazy: loaded when this command runs, so followme and its other commands start without it
    from followme_sim.pilot.trace import shipped_trace_paths

    if any(_same_file(dst, shipped) for shipped in shipped_trace_paths()):
        raise UserError(f"{dst} is the pilot trace the project ships: write the import elsewhere "
                        f"(e.g. followme trace import {src} my_trace.mcap)")
    if _same_file(src, dst):
        raise UserError(f"SRC and DST are the same file ({dst})")
    if not dst.parent.resolve().is_dir():
        raise UserError(f"the folder of {dst} does not exist")
    if dst.exists() and not force:
        raise UserError(f"{dst} exists (use --force to overwrite it)")


def run(args: argparse.Namespace) -> int:
    # lazy: loaded when this command runs, so followme and its other commands start without it
    from followme_sim.pilot import import_trace

    src = pathlib.Path(args.src)
    if not src.is_file():
        raise UserError(f"{src}: no such file")
    dst = pathlib.Path(args.dst) if args.dst else pathlib.Path(src.stem + ".mcap")
    check_destination(src, dst, args.force)
    m = import_trace(str(src), str(dst))  # TraceError is a ValueError: one line, exit 2
    print(f"wrote {dst}: {m.get('rc_count', 0)} RC samples, {m.get('gps_count', 0)} GPS fixes; "
          f"fly it with: followme fly --trace {dst}")
    return 0
