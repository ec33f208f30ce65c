"""``followme view BAG``: a recorded flight in Foxglove, served over its WebSocket protocol."""
from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Iterator

from . import UserError


def add_live_arguments(p: argparse.ArgumentParser) -> None:
    """Where the live view listens (shared by ``view`` and ``fly --live``)."""
    p.add_argument("--live-host", default="127.0.0.1",
                   help="address the Foxglove WebSocket binds to (default %(default)s: this machine only)")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("view", help="show a recorded flight live in Foxglove (WebSocket server)",
                       description="Serve a FollowMe bag as a live Foxglove WebSocket source: vehicles with ids "
                                   "and protocol states, the slots of the master's last Coordinates, each slave's "
                                   "error vector, the radio links with their loss, and sigma/epsilon as time "
                                   "series. Open Foxglove, connect to ws://127.0.0.1:PORT and import "
                                   "config/foxglove/followme-layout.json.")
    p.add_argument("bag", metavar="BAG", help="bag of a FollowMe flight (.mcap)")
    p.add_argument("--port", type=int, default=8765, help="WebSocket port (default %(default)s; 0: a free one)")
    add_live_arguments(p)
    p.add_argument("--rate", type=float, default=1.0, help="playback speed, x real time (default %(default)s)")
    p.add_argument("--loop", action="store_true", help="start again at the end")
    p.add_argument("--no-wait", action="store_true", help="start at once (default: when a client subscribes)")


def check_port(port: int) -> None:
    if not 0 <= port <= 65535:
        raise UserError(f"port must be 0..65535, got {port}")


def run(args: argparse.Namespace) -> int:
    # lazy: loaded when this command runs, so followme and its other commands start without it
    from followme_msgs_py.bag import BagReader

    from ..live.bag_view import view_bag
    from ..live.server import LiveServer

    check_port(args.port)
    if not args.rate > 0:
        raise UserError(f"--rate must be a positive factor, got {args.rate}")
    BagReader(args.bag).close()  # a bad bag: one line before the server starts
    with LiveServer(args.port, host=args.live_host) as server:
        print(f"Foxglove WebSocket: {server.url}", file=sys.stderr, flush=True)
        if not args.no_wait:
            print("waiting for a client to subscribe ...", file=sys.stderr, flush=True)
            server.subscribed.wait()
        frames = view_bag(args.bag, server, rate=args.rate, loop=args.loop)
    print(f"sent {frames} frames of {args.bag}", file=sys.stderr)
    return 0


def check_live(args: argparse.Namespace) -> None:
    """``fly --live``: a port, and the ROS engine."""
    if getattr(args, "live", None) is None:
        return
    check_port(args.live)
    if args.engine != "ros":
        raise UserError("--live needs the ROS engine (the batch engine does not run in real time); "
                        "fly with --engine batch, then: followme view BAG")


@contextlib.contextmanager
def live_flight(args: argparse.Namespace, uavs: int) -> Iterator[tuple[Callable | None, float]]:
    """``fly --live [PORT]``: (probe for ``run_ros``, real-time factor) while the server runs;
    (None, ``--rtf``) without ``--live``.  A live flight runs at real time unless ``--rtf`` says
    otherwise."""
    port = getattr(args, "live", None)
    if port is None:
        yield None, args.rtf
        return
    check_live(args)
    # lazy: loaded when this command runs, so followme and its other commands start without it
    from ..live.ros_view import LiveNode
    from ..live.server import LiveServer

    with LiveServer(port, host=args.live_host) as server:
        print(f"Foxglove WebSocket: {server.url}", file=sys.stderr, flush=True)
        yield (lambda context: LiveNode(uavs, server, context=context)), (args.rtf or 1.0)
