"""``followme demo``: the main job — the real pilot trace, 684 s, 9 UAVs in a 75 m matrix.

Flies it through the ROS graph (``--engine batch`` for the in-process engine), writes the bag to
``out/demo.mcap`` and, when the analysis is available, its figures to ``out/plots/``.
"""
from __future__ import annotations

import argparse
import importlib.util
import pathlib

from . import UserError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="fly the real trace with 9 UAVs in a matrix and analyse it")
    p.add_argument("--engine", choices=("ros", "batch"), default="ros")
    p.add_argument("--out", default="out", help="output folder (default %(default)s)")
    p.add_argument("--controller", default="paper", help="paper or predictive (default %(default)s)")
    p.add_argument("--duration", type=float, default=None,
                   help="pilot seconds to fly (default: the whole 684 s trace)")
    p.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from . import fly as fly_cli

    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bag = out / "demo.mcap"
    engine = args.engine
    if engine == "ros" and importlib.util.find_spec("followme_nodes.launch") is None:
        print("the ROS engine is not available in this build: flying with the batch engine")
        engine = "batch"
    fly_args = ["fly", "--formation", "matrix", "--uavs", "9", "--distance", "75", "--period", "1.0",
                "--loss", "wifi_5ghz", "--seed", "1", "--controller", args.controller, "--engine", engine,
                "--bag", str(bag)] + (["--no-progress"] if args.no_progress else [])
    fly_args += ["--duration", str(args.duration)] if args.duration is not None else []
    from . import build_parser

    parser, _ = build_parser()
    rc = fly_cli.run(parser.parse_args(fly_args))
    analyze = importlib.util.find_spec("followme_nodes.cli.analyze")
    if analyze is not None and bag.exists():
        from . import analyze as analyze_cli

        plots = out / "plots"
        try:
            analyze_cli.run(parser.parse_args(["analyze", str(bag), "--plots", str(plots)]))
        except UserError as exc:
            print(f"analysis failed: {exc}")
    return rc
