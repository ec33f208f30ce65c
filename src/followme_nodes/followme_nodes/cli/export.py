"""``followme export BAG --format FMT``: a recorded flight as KML, GeoJSON, ns-2, BonnMotion or CSV."""
from __future__ import annotations

import argparse

from ..exports import FORMATS, SUFFIXES


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export", help="export a flight's tracks (KML, GeoJSON, ns-2, BonnMotion, CSV)",
        description="Write the vehicles' tracks of a FollowMe bag (their odometry, local ENU 'map' frame, and "
                    "WGS84 from the mission origin) for other tools: kml (Google Earth), geojson (GIS), "
                    "ns2 (ns-2 node movement file, setdest lines), bonnmotion (.movements + .params, read by "
                    "BonnMotion and OMNeT++'s BonnMotionMobility), csv.")
    p.add_argument("bag", metavar="BAG", help="bag of a FollowMe flight (.mcap)")
    p.add_argument("--format", "-f", required=True, choices=FORMATS, help="output format")
    p.add_argument("--output", "-o", metavar="FILE",
                   help="output file (default: BAG with the format's suffix: "
                        + ", ".join(f"{k} {v}" for k, v in SUFFIXES.items()) + ")")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="at most this many samples a second per UAV (default: every recorded sample)")
    p.add_argument("--3d", dest="three_d", action="store_true",
                   help="bonnmotion: waypoints 't x y z' (set is3D in OMNeT++) instead of 't x y'")


def run(args: argparse.Namespace) -> int:
    # lazy: loaded when this command runs, so followme and its other commands start without it
    from ..exports import export_bag

    for path in export_bag(args.bag, args.format, args.output, rate_hz=args.rate, three_d=args.three_d):
        print(path)
    return 0
