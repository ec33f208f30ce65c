"""``followme analyze BAG``: the paper's σ/ε tables and more, from a recorded flight."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import UserError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "analyze", help="σ/ε (paper Table 1), collisions, loss, lag of a recorded flight",
        description="Analyse a FollowMe bag: formation error σ and global error ε (paper eqs. 2-4) per UAV and "
                    "overall (mean/max/std across slaves of each slave's time mean, as the paper's tables), "
                    "nearest-neighbour distance, collisions, Coordinates loss, follower lag, flight time and "
                    "distance.  With several bags (or --compare) prints one row per run.")
    p.add_argument("bags", nargs="*", metavar="BAG", help="bag(s) of FollowMe flights (.mcap)")
    p.add_argument("--compare", nargs="+", metavar="BAG", default=[],
                   help="compare runs: one table row per bag (the positional BAGs are included)")
    p.add_argument("--json", action="store_true",
                   help="print the analysis as JSON (schema in docs/analysis.md; a list with --compare)")
    p.add_argument("--plots", metavar="DIR", help="write PNG figures into DIR (one sub-folder per bag when comparing)")
    p.add_argument("--dt", type=float, default=0.1, help="σ/ε resampling step, s (default %(default)s)")
    p.add_argument("--max-lag", type=float, default=15.0, help="longest follower lag searched, s (default %(default)s)")
    p.add_argument("--brief", action="store_true", help="no per-UAV rows in the text report")


def _refuse_pilot_trace(bag: str) -> None:
    """A pilot trace (the master's sticks and GPS) holds no swarm to analyse: say what to do with it."""
    # lazy: loaded when this command runs, so followme and its other commands start without it
    from followme_msgs_py.bag import BagError, BagReader

    try:
        with BagReader(bag) as r:
            kind = r.mission.get("kind") if r.has_mission else None
    except (BagError, OSError):
        return  # analyze_bag reports an unreadable bag itself
    if kind == "pilot_trace":
        raise UserError(f"{bag} is a pilot trace (the master's RC sticks and GPS), not a recorded swarm flight: "
                        f"fly it with `followme fly --trace {bag} --bag flight.mcap`, then analyse flight.mcap")


def run(args: argparse.Namespace) -> int:
    # lazy: loaded when this command runs, so followme and its other commands start without it
    from ..analysis import AnalysisError, analyze_bag
    from ..analysis.report import compare_table, table

    bags = list(args.bags) + list(args.compare)
    if not bags:
        raise UserError("give a bag to analyse (followme analyze BAG [--json] [--plots DIR] [--compare A B ...])")
    if not args.dt > 0:
        raise UserError(f"--dt must be positive, got {args.dt}")
    if not 0 <= args.max_lag <= 120:
        raise UserError(f"--max-lag must be between 0 and 120 s, got {args.max_lag}")
    results = []
    for bag in bags:
        _refuse_pilot_trace(bag)
        try:
            results.append(analyze_bag(bag, dt=args.dt, max_lag_s=args.max_lag))
        except AnalysisError as exc:
            raise UserError(str(exc)) from None
    if args.plots:
        # lazy: matplotlib only when plots are asked for
        from ..analysis.plots import write_plots

        for i, a in enumerate(results):
            out = Path(args.plots) if len(results) == 1 else Path(args.plots) / f"{i:02d}_{Path(a.tracks.path).stem}"
            try:
                write_plots(a, out)
            except OSError as exc:
                raise UserError(f"cannot write plots into {out}: {exc.strerror or exc}") from None
    docs = [a.summary for a in results]
    compare = len(docs) > 1 or bool(args.compare)
    if args.json:
        print(json.dumps(docs if compare else docs[0], indent=1, allow_nan=False))
    elif compare:
        print(compare_table(docs))
    else:
        print(table(docs[0], per_uav=not args.brief))
    if args.plots and not args.json:
        print(f"plots: {args.plots}", file=sys.stderr)
    return 0
