"""``followme sweep``: a grid of flights, run in parallel as independent ``followme fly`` commands."""
from __future__ import annotations

import argparse
import os
import pathlib
import sys

import yaml

from . import UserError, fly

AXIS_FLAGS = (("formation", "linear,matrix,circle"), ("uavs", "3,5,9"), ("distance", "50,75"),
              ("period", "0.25,1"), ("controller", "paper,predictive"), ("loss", "wifi_5ghz"),
              ("firmware", "arducopter-3.5,arducopter-4.7"), ("seed", "1,2,3"))
FIXED_FLAGS = (("duration", float, "flight duration, s (default: the whole trace)"),
               ("telemetry-hz", float, "vehicle state rate read by the protocol, Hz"),
               ("speed", float, "slaves' WPNAV_SPEED, m/s"),
               ("dt", float, "simulation step, s"),
               ("pilot", str, "how the master is flown"),
               ("trace", str, "pilot trace file"),
               ("record-rate", float, "vehicle states recorded per UAV, Hz (default: 10, less above 100 UAVs)"))


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep", help="run a grid of flights in parallel into a results table (resumable)",
        description="Fly every combination of formation x uavs x distance x period x controller x loss x "
                    "firmware x seed, each as its own `followme fly ... --bag OUT/runs/<id>.mcap --json` "
                    "subprocess, --jobs at a time.  Each finished run appends a row to OUT/results.csv "
                    "(flushed per row) and refreshes OUT/results.md.  Re-running resumes: runs whose bag and "
                    "row exist are skipped.  Ctrl-C stops cleanly; finished runs are kept.")
    p.add_argument("grid", nargs="?", help="YAML grid: {name, grid: {axis: [values]}, fixed: {fly-option: "
                                           "value}, engine, out}; flags below override its axes")
    g = p.add_argument_group("axes (comma lists; override the YAML)")
    for name, example in AXIS_FLAGS:
        g.add_argument(f"--{name}", metavar="LIST", help=f"e.g. {example}")
    f = p.add_argument_group("fixed options (passed to every `followme fly`)")
    for name, typ, text in FIXED_FLAGS:
        f.add_argument(f"--{name}", type=typ, default=None, help=text)
    f.add_argument("--set", action="append", default=[], metavar="OPTION=VALUE",
                   help="any other `followme fly` option for every run, e.g. --set altitude=30 (repeatable)")
    r = p.add_argument_group("run")
    r.add_argument("--out", help="output folder (default: the YAML's 'out', else sweeps/<grid name>)")
    r.add_argument("--jobs", "-j", type=int, default=None,
                   help="parallel runs (default: the number of cores); with --executor dask and no --scheduler, "
                        "the local cluster's workers")
    r.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="local: subprocesses of this host; dask: tasks on a Dask distributed cluster "
                        "(docs/cluster.md)")
    r.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="--executor dask: the scheduler, e.g. tcp://10.0.0.5:8786 (default: $DASK_SCHEDULER_ADDRESS, "
                        "else a local cluster of --jobs workers on 127.0.0.1); OUT must be shared with the workers")
    r.add_argument("--engine", choices=("batch", "ros"), default=None, help="engine of every run (default batch)")
    r.add_argument("--print-commands", action="store_true",
                   help="print one `followme fly` command per pending run (for a cluster scheduler) and exit")
    r.add_argument("--all", action="store_true", help="with --print-commands: also the runs already finished")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")


class _RaisingParser(argparse.ArgumentParser):
    def error(self, message: str):  # type: ignore[override]
        raise UserError(message)


def _fly_validator():
    """Checks a run's ``followme fly`` arguments exactly as fly would parse them."""
    top = _RaisingParser(prog="followme", add_help=False)
    sub = top.add_subparsers(dest="command", parser_class=_RaisingParser)
    fly.add_parser(sub)

    def check(argv: list[str]) -> None:
        try:
            fly.mission_from_args(top.parse_args(argv))
        except UserError as exc:
            raise UserError(f"bad grid: {exc}") from None

    return check


def _parse_set(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip().lstrip("-")
        if not sep or not key:
            raise UserError(f"--set expects OPTION=VALUE, got '{item}'")
        out[key] = True if value.lower() == "true" else False if value.lower() == "false" else value
    return out


def build(args: argparse.Namespace):
    # lazy: loaded when this command runs, so followme and its other commands start without it
    from followme_sim.sweep import Grid, SweepError, expand

    try:
        if args.grid:
            path = pathlib.Path(args.grid)
            grid = Grid.load(path)

            data = yaml.safe_load(path.read_text()) or {}
            out_default = data.get("out") if isinstance(data, dict) else None
            if out_default:
                out_default = str((path.parent / out_default) if not os.path.isabs(out_default) else out_default)
        else:
            grid, out_default = Grid(axes={}), None
        grid = grid.with_axes(**{name: getattr(args, name) for name, _ in AXIS_FLAGS})
        for name, _typ, _text in FIXED_FLAGS:
            value = getattr(args, name.replace("-", "_"))
            if value is not None:
                grid.fixed[name] = value
        grid.fixed.update(_parse_set(args.set))
        if args.engine:
            grid.engine = args.engine
        if not grid.axes and not args.grid:
            raise UserError("give a YAML grid or at least one axis, e.g. followme sweep --uavs 3,5 --period 0.5,1")
        runs = expand(grid)
    except SweepError as exc:
        raise UserError(f"bad grid: {exc}") from None
    check = _fly_validator()
    for run in runs:
        check(run.fly_args("x.mcap"))
    out = pathlib.Path(args.out or out_default or pathlib.Path("sweeps") / grid.name)
    return grid, runs, out


def run(args: argparse.Namespace) -> int:
    # lazy: loaded when this command runs, so followme and its other commands start without it
    from ..sweep_runner import Campaign, command_line

    if args.jobs is not None and args.jobs < 1:
        raise UserError(f"--jobs must be at least 1, got {args.jobs}")
    grid, runs, out = build(args)
    if args.scheduler and args.executor != "dask":
        raise UserError("--scheduler goes with --executor dask")
    if args.executor == "dask":
        from ..sweep_dask import DaskCampaign

        scheduler = args.scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
        campaign = DaskCampaign(runs, out, jobs=args.jobs, scheduler=scheduler, title=f"{grid.name}",
                                progress=not args.no_progress)
    else:
        campaign = Campaign(runs, out, jobs=args.jobs, title=f"{grid.name}", progress=not args.no_progress)
    if args.print_commands:
        todo = runs if args.all else campaign.pending()[0]
        (out / "runs").mkdir(parents=True, exist_ok=True)  # fly wants the bag's folder to exist
        for r in todo:
            print(command_line(r, out))
        return 0
    report = campaign.run()
    print(f"sweep {grid.name}: {report.done} run, {report.skipped} already done, {report.failed} failed, "
          f"of {report.total}; results: {out / 'results.csv'} and {out / 'results.md'}", file=sys.stderr)
    for f in report.failures:
        print(f"  failed: {f}", file=sys.stderr)
    if report.interrupted:
        print("interrupted: finished runs are kept; run the same command again to resume", file=sys.stderr)
        return 130
    return 1 if report.failed else 0
