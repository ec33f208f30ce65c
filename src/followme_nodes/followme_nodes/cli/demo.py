"""``followme demo``: the main job — the real pilot trace, 684 s, 9 UAVs in a 75 m matrix.

Flies it through the ROS graph (``--engine batch`` for the in-process engine), writes the bag to
``OUT/demo.mcap``, the figures to ``OUT/plots/`` and the nodes' log lines to ``OUT/logs/`` (the
console keeps the progress bar and the result: σ/ε once, the bag, the plots, the time taken).
"""
from __future__ import annotations

import argparse
import importlib.util
import pathlib
import time

from . import UserError

DEMO_FLAGS = ["--formation", "matrix", "--uavs", "9", "--distance", "75", "--period", "1.0", "--loss", "wifi_5ghz",
              "--seed", "1"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="fly the real trace with 9 UAVs in a matrix and analyse it",
                       description="Fly the real pilot trace (684 s) with 9 UAVs in a 75 m matrix over a "
                                   "wifi_5ghz radio, record OUT/demo.mcap, plot it into OUT/plots/.")
    p.add_argument("--engine", choices=("ros", "batch"), default="ros")
    p.add_argument("--out", default="out", help="output folder (default %(default)s)")
    p.add_argument("--controller", default="paper", help="paper or predictive (default %(default)s)")
    p.add_argument("--duration", type=float, default=None,
                   help="flight length, s, up to the landing command (default: the whole trace)")
    p.add_argument("--no-progress", action="store_true")


def _fly(args: argparse.Namespace, bag: pathlib.Path, logs: pathlib.Path, engine: str):
    # lazy: the package imports this module: at the top these imports would be circular
    from . import build_parser
    from . import fly as fly_cli

    parser, _ = build_parser()
    argv = ["fly", *DEMO_FLAGS, "--controller", args.controller, "--engine", engine, "--bag", str(bag)]
    if args.duration is not None:
        argv += ["--duration", str(args.duration)]
    mission = fly_cli.mission_from_args(parser.parse_args(argv))
    if engine == "batch":
        # lazy: the batch engine loads numba kernels: only for the batch engine
        from followme_sim.batch import run_batch

        return run_batch(mission, bag, progress=not args.no_progress)
    # lazy: the ROS engine loads rclpy: only for the ROS engine
    from ..launch import run_ros
    from .node_logs import to_files

    with to_files(logs):
        return run_ros(mission, bag, progress=not args.no_progress)


def run(args: argparse.Namespace) -> int:
    t0 = time.monotonic()
    out = pathlib.Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create the output folder {out}: {exc.strerror or exc}") from None
    bag, plots, logs = out / "demo.mcap", out / "plots", out / "logs"
    engine = args.engine
    if engine == "ros" and importlib.util.find_spec("followme_nodes.launch") is None:
        print("the ROS engine is not available in this build: flying with the batch engine")
        engine = "batch"
    span = f"{args.duration:g} s of" if args.duration else "the whole (684 s)"
    print(f"followme demo: {span} real pilot trace, 9 UAVs in a 75 m matrix, {engine} engine, "
          f"{args.controller} controller", flush=True)
    result = _fly(args, bag, logs, engine)
    print(result.table(), flush=True)
    print(f"bag:   {bag} (`followme analyze` on it gives the full report)")
    if bag.exists():
        # lazy: loaded when this command runs, so followme and its other commands start without it
        from ..analysis import AnalysisError, analyze_bag
        from ..analysis.plots import write_plots

        try:
            written = write_plots(analyze_bag(str(bag)), plots)
            print(f"plots: {plots}/ ({', '.join(p.name for p in written)})")
        except (AnalysisError, OSError) as exc:
            print(f"plots: none ({exc})")
    if engine != "batch":
        # lazy: loaded when this command runs, so followme and its other commands start without it
        from .node_logs import problems, this_process_log

        log = this_process_log(logs)
        if log is not None:
            bad = problems(log)
            print(f"node logs: {log}" + (f" ({bad} warnings or errors)" if bad else ""))
    print(f"took {time.monotonic() - t0:.0f} s (flight {result.wall_time_s:.0f} s for {result.sim_time_s:.0f} s "
          "of sim time)")
    return 0 if result.ok else 1
