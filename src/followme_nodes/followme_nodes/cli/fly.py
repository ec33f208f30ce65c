"""``followme fly``: one whole FollowMe flight, simulated through the ROS graph or the batch engine."""
from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import sys

from followme_sim.mission import FIRMWARES, PILOTS, Mission, MissionError

from . import UserError
from .mission_config import dump, load
from .view import add_live_arguments, check_live, live_flight


def add_mission_arguments(p: argparse.ArgumentParser) -> None:
    """The experiment's parameters (shared by fly, demo and sweep)."""
    d = Mission()
    g = p.add_argument_group("mission")
    g.add_argument("--formation", default=d.formation, help="linear, matrix, circle or custom (default %(default)s)")
    g.add_argument("--custom-formation", help="YAML or CSV file of body-frame offsets (x right, y forward; m)")
    g.add_argument("--uavs", type=int, default=d.uavs, help="UAVs including the master (default %(default)s)")
    g.add_argument("--distance", type=float, default=d.distance_m, help="formation distance d, m (default %(default)s)")
    g.add_argument("--period", type=float, default=d.period_s, help="Coordinates period, s (default %(default)s)")
    g.add_argument("--controller", default=d.controller,
                   help="follower control law: paper, predictive or formation (recommended)")
    g.add_argument("--governor", action="store_true",
                   help="bound the master's pilot (speed, yaw rate, acceleration) to what the formation can follow")
    g.add_argument("--lead-time", type=float, default=d.lead_time_s,
                   help="predictive controller: extra prediction horizon, s (default %(default)s)")
    g.add_argument("--loss", default=d.loss, help="radio model: unrestricted, fixed_range or wifi_5ghz")
    g.add_argument("--extra-latency", type=float, default=d.extra_latency_s, help="extra radio latency, s")
    g.add_argument("--seed", type=int, default=d.seed, help="random seed (default %(default)s)")
    g.add_argument("--duration", type=float, default=None,
                   help="flight length, s of sim time from the start on the ground to the pilot's landing command "
                        "(set-up and take-off included; the landing comes after; default: the whole trace)")
    g.add_argument("--trace", default=None, help="pilot trace: FollowMeRealFlight.txt, .mcap, .tlog or .bin "
                                                 "(default: the shipped bags/pilot_trace.mcap)")
    g.add_argument("--pilot", default=d.pilot, choices=PILOTS, help="how the master is flown (default %(default)s)")
    g.add_argument("--firmware", default=d.firmware, choices=FIRMWARES, help="vehicle model profile")
    g.add_argument("--altitude", type=float, default=d.altitude_m, help="slaves' take-off altitude, m")
    g.add_argument("--speed", type=float, default=None, help="slaves' WPNAV_SPEED, m/s (default: firmware's)")
    g.add_argument("--dt", type=float, default=d.dt_s, help="simulation step, s (default %(default)s)")
    g.add_argument("--telemetry-hz", type=float, default=None,
                   help="rate at which the protocol reads vehicle state (ArduSim: 4 Hz; default every step)")
    g.add_argument("--record-rate", type=float, default=None,
                   help="vehicle states recorded per UAV, Hz (default: 10 Hz up to 100 UAVs, then 1000 "
                        "Odometry messages a second for the swarm, at least 1 Hz)")
    g.add_argument("--start-layout", choices=("formation", "grid"), default="formation",
                   help="slaves start under their slots, or on a grid behind the master")
    g.add_argument("--gps-noise", type=float, default=d.gps_noise_m, help="GPS noise std, m")
    g.add_argument("--stop-on-collision", action="store_true", help="end the flight at the first collision")
    g.add_argument("--status-period", type=float, default=None, metavar="S",
                   help="slaves broadcast a Status (position, velocity, state) every S s in flight, and the master "
                        "reports a slave it stops hearing (default: never, the paper's silent slaves)")
    g.add_argument("--separation-guard", type=float, default=None, metavar="FRACTION",
                   help="slaves keep FRACTION × d from every other slave they hear (needs --status-period; "
                        "e.g. 0.5)")
    g.add_argument("--reform", action="append", default=[], metavar="T:KIND:D",
                   help="at sim time T s the operator changes the formation to KIND at distance D m (repeatable; "
                        "on a running swarm: followme formation set)")
    g.add_argument("--late-slave", action="append", default=[], metavar="ID@T",
                   help="slave ID's node starts at sim time T s and joins the flying swarm at a free slot "
                        "(batch engine; repeatable)")


def _reforms(texts: list[str]) -> tuple[tuple[float, str, float], ...]:
    out = []
    for text in texts:
        parts = str(text).split(":")
        try:
            t, kind, d = float(parts[0]), parts[1], float(parts[2])
            if len(parts) != 3:
                raise ValueError
        except (ValueError, IndexError):
            raise UserError(f"--reform {text!r}: expected T:KIND:D, e.g. 120:matrix:50") from None
        out.append((t, kind, d))
    return tuple(out)


def _late_slaves(texts: list[str]) -> tuple[tuple[int, float], ...]:
    out = []
    for text in texts:
        try:
            uav, t = str(text).split("@")
            out.append((int(uav), float(t)))
        except ValueError:
            raise UserError(f"--late-slave {text!r}: expected ID@T, e.g. 4@60") from None
    return tuple(out)


def mission_from_args(args: argparse.Namespace) -> Mission:
    try:
        return Mission(formation=args.formation, custom_formation=args.custom_formation, uavs=args.uavs,
                       distance_m=args.distance, period_s=args.period, controller=args.controller,
                       governor=bool(getattr(args, "governor", False)),
                       lead_time_s=args.lead_time, loss=args.loss,
                       extra_latency_s=args.extra_latency, seed=args.seed, duration_s=args.duration,
                       trace=str(pathlib.Path(args.trace).resolve()) if args.trace else None, pilot=args.pilot,
                       firmware=args.firmware, altitude_m=args.altitude, speed_mps=args.speed, dt_s=args.dt,
                       gps_noise_m=args.gps_noise, stop_on_collision=args.stop_on_collision,
                       telemetry_hz=args.telemetry_hz, start_layout=args.start_layout,
                       record_rate_hz=getattr(args, "record_rate", None),
                       status_period_s=getattr(args, "status_period", None),
                       separation_fraction=getattr(args, "separation_guard", None),
                       reforms=_reforms(getattr(args, "reform", [])),
                       late_slaves=_late_slaves(getattr(args, "late_slave", [])))
    except MissionError as exc:
        raise UserError(str(exc)) from None


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fly", help="fly a whole FollowMe mission and record it",
                       description="Fly a FollowMe mission (sim, master, N-1 slaves, recorder) and exit 0 when "
                                   "every slave has landed and the master has finished (1 otherwise).")
    add_mission_arguments(p)
    g = p.add_argument_group("run")
    g.add_argument("--engine", choices=("ros", "batch"), default="ros", help="ROS graph or in-process batch engine")
    g.add_argument("--processes", action="store_true", help="one OS process per drone (ROS engine)")
    g.add_argument("--rtf", type=float, default=0.0, help="real-time factor of /clock; 0 = as fast as possible")
    g.add_argument("--bag", default="out.mcap", help="output bag (default %(default)s)")
    g.add_argument("--from-bag", help="repeat the experiment recorded in this bag")
    g.add_argument("--params-file", help="ros2 param YAML applied to the nodes")
    g.add_argument("--vehicles", choices=("sim", "mavlink"), default="sim", help="simulated or MAVLink vehicles")
    g.add_argument("--connect", action="append", default=[], help="MAVLink URL per vehicle (first = master)")
    g.add_argument("--origin", type=parse_origin, default=None, metavar="LAT,LON,ALT",
                   help="mission origin, WGS84 deg, deg, m (default: MAVLink vehicles: the master's home; "
                        "simulated vehicles: the trace's first fix)")
    g.add_argument("--vehicle-blocks", type=int, default=None, metavar="K",
                   help="ROS engine, in-process: put each K followers (their vehicle interfaces and one "
                        "slave_group node) in their own Context on DDS domain ROS_DOMAIN_ID+1+block; "
                        "0 = everything on one domain (default: 50 above 200 UAVs, else 0)")
    g.add_argument("--key", metavar="FILE", help="swarm key file (followme keys new FILE; default: an ephemeral "
                                                 "key of this flight)")
    g.add_argument("--insecure", action="store_true",
                   help="no authentication: frames neither signed nor verified (the paper's protocol)")
    g.add_argument("--config", metavar="MISSION.yaml",
                   help="the whole mission (formation, UAVs, law, radio, pilot, vehicles) from one YAML file; "
                        "flags given here win (format: followme fly --print-config)")
    g.add_argument("--print-config", action="store_true",
                   help="print the mission file of the current flags (and --config) and exit without flying")
    g.add_argument("--json", action="store_true", help="print the summary as JSON")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g.add_argument("--live", nargs="?", type=int, const=8765, default=None, metavar="PORT",
                   help="serve the flight live to Foxglove on ws://127.0.0.1:PORT (default 8765; ROS engine; "
                        "real time unless --rtf)")
    add_live_arguments(g)


def parse_origin(text: str) -> tuple[float, float, float]:
    """``LAT,LON,ALT`` (deg, deg, m) for --origin."""
    try:
        lat, lon, alt = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT in degrees, degrees, metres, got {text!r}") from None
    if not (all(map(math.isfinite, (lat, lon, alt))) and abs(lat) <= 90 and abs(lon) <= 180):
        raise argparse.ArgumentTypeError(f"origin {text!r} is not a place on Earth")
    return lat, lon, alt


def load_mission_from_bag(path: str) -> Mission:
    # lazy: loaded when this command runs, so followme and its other commands start without it
    from followme_msgs_py.bag import BagReader

    with BagReader(path) as reader:
        data = reader.mission
    return Mission.from_dict(data.get("mission", data))


# Run flags the batch engine has no use for (it flies the simulator in this process, with no DDS):
# (flag, attribute, value when not given).
BATCH_IGNORES = (("--vehicles mavlink", "vehicles", "sim"), ("--connect", "connect", []),
                 ("--processes", "processes", False), ("--rtf", "rtf", 0.0), ("--params-file", "params_file", None),
                 ("--vehicle-blocks", "vehicle_blocks", None))


def given_mission_flags(args: argparse.Namespace) -> list[str]:
    """The mission flags whose value differs from their default (``--from-bag`` cannot use them)."""
    probe = argparse.ArgumentParser(add_help=False)
    add_mission_arguments(probe)
    return ["--" + a.dest.replace("_", "-") for a in probe._actions
            if hasattr(args, a.dest) and getattr(args, a.dest) != a.default]


def refuse_flags_that_would_do_nothing(args: argparse.Namespace, mission: Mission) -> None:
    """Every flag given is honoured by the chosen engine, or the run is refused (UserError: one line, exit 2)."""
    if args.from_bag:
        given = given_mission_flags(args)
        if given:
            raise UserError(f"--from-bag repeats the recorded mission: {', '.join(given)} would be ignored")
    if getattr(args, "live", None) is None and getattr(args, "live_host", "127.0.0.1") != "127.0.0.1":
        raise UserError("--live-host needs --live")
    if args.engine == "batch":
        given = [flag for flag, attr, unset in BATCH_IGNORES if getattr(args, attr) != unset]
        if given:
            raise UserError(f"the batch engine flies the simulator in one process: {', '.join(given)} "
                            "needs --engine ros")
        return
    if mission.telemetry_hz is not None:
        raise UserError("the ROS engine reads vehicle state at every odometry message: --telemetry-hz "
                        "needs --engine batch")
    if args.connect and args.vehicles != "mavlink":
        raise UserError("--connect needs --vehicles mavlink")
    if args.vehicle_blocks is not None and (args.processes or args.vehicles == "mavlink"):
        raise UserError("--vehicle-blocks needs simulated vehicles in one process (no --processes, "
                        "no --vehicles mavlink)")


def config_defaults(path: str, parser: argparse.ArgumentParser) -> dict:
    """--config: the mission file's values, as defaults of this parser's flags."""
    return load(path, parser)


def run(args: argparse.Namespace) -> int:
    if args.print_config:
        mission_from_args(args)  # an impossible mission is refused here too
        print(dump(args), end="")
        return 0
    mission = load_mission_from_bag(args.from_bag) if args.from_bag else mission_from_args(args)
    bag = pathlib.Path(args.bag)
    if bag.parent and not bag.parent.exists():
        raise UserError(f"the bag's folder {bag.parent} does not exist")
    if args.vehicle_blocks is not None and args.vehicle_blocks < 0:
        raise UserError(f"--vehicle-blocks must be 0 or more followers, got {args.vehicle_blocks}")
    refuse_flags_that_would_do_nothing(args, mission)
    if args.insecure and args.key:
        raise UserError("--insecure and --key exclude each other")
    if args.insecure:
        print("followme fly: INSECURE: protocol frames are neither signed nor verified", file=sys.stderr)
    key = None
    if args.key:
        # lazy: loaded when this command runs, so followme and its other commands start without it
        from followme_msgs_py.auth import load_key

        key = load_key(args.key)  # KeyFileError: one line, exit 2
    check_live(args)
    if args.engine == "batch":
        # lazy: the batch engine loads numba kernels: only for the batch engine
        from followme_sim.batch import run_batch

        if args.origin is not None:
            mission = mission.with_(origin=args.origin)
        result = run_batch(mission, bag, progress=not args.no_progress, key=key, insecure=args.insecure)
    else:
        # lazy: the ROS engine loads rclpy: only for the ROS engine
        from ..launch import run_ros
        from .node_logs import problems, this_process_log, to_files

        logs = pathlib.Path(os.environ.get("ROS_LOG_DIR") or pathlib.Path.home() / ".ros" / "log")
        with to_files(logs), live_flight(args, mission.uavs) as (probe, rtf):
            # node log lines go to a file: the console keeps the progress bar and the result
            result = run_ros(mission, bag, processes=args.processes, rtf=rtf, progress=not args.no_progress,
                             params_file=args.params_file, vehicles=args.vehicles, connect=args.connect,
                             block_size=args.vehicle_blocks, probe=probe, key_file=args.key,
                             insecure=args.insecure, origin=args.origin)
        log = this_process_log(logs)
        if log is not None:
            bad = problems(log)
            print(f"node logs: {log}" + (f" ({bad} warnings or errors)" if bad else ""), file=sys.stderr)
    if args.json:  # stdout holds the JSON document only
        print(json.dumps(result.summary(), indent=2))
    else:
        print(result.table())
        print(f"bag: {bag.resolve()}")
    return 0 if result.ok else 1
