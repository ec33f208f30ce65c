"""``followme echo TOPIC``: print the FollowMe messages carried on a protocol topic, decoded, live.

TOPIC is a carrier topic (std_msgs/msg/UInt8MultiArray), e.g. ``/uav0/protocol_tx``,
``/uav3/protocol_rx``, ``/followme/downlink``.  One line per frame; undecodable frames are shown
with the decoder's reason, never fatal.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

from followme_msgs_py.codec import DecodeError, decode
from followme_msgs_py.env import ensure_localhost_discovery

from . import UserError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("echo", help="print decoded FollowMe protocol messages on a topic",
                       description="Subscribe to a protocol carrier topic and print each frame decoded.")
    p.add_argument("topic", help="carrier topic, e.g. /uav0/protocol_tx or /followme/downlink")
    p.add_argument("-n", "--count", type=int, default=0, help="exit after this many frames (0: run until Ctrl-C)")
    p.add_argument("--timeout", type=float, default=0.0, help="exit after this many seconds (0: never)")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument("--type", dest="types", action="append", default=[],
                   help="only these message types (Hello, TakeOff, Ready, Coordinates, Land, Status, Reform); "
                        "repeatable")


def format_frame(frame: bytes, as_json: bool = False) -> str:
    """One line describing a frame (decoded message or the decode error)."""
    try:
        msg = decode(frame)
    except DecodeError as exc:
        return json.dumps({"error": exc.reason, "bytes": len(frame)}) if as_json else \
            f"undecodable ({len(frame)} bytes): {exc.reason}"
    fields = dataclasses.asdict(msg)
    if as_json:
        return json.dumps({"type": type(msg).__name__, **fields})
    body = ", ".join(f"{k}={_fmt(v)}" for k, v in fields.items())
    return f"{type(msg).__name__}({body})"


def _type_name(frame: bytes) -> str:
    try:
        return type(decode(frame)).__name__
    except DecodeError:
        return "undecodable"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.3f}"
    if isinstance(v, (tuple, list)):
        return "(" + ", ".join(_fmt(x) for x in v) + ")"
    return str(v)


class _Waiting:
    """Says on stderr what echo is waiting for: the topic's publishers appearing, then frames."""

    NAG_AFTER_S = 5.0

    def __init__(self, node, topic: str) -> None:
        self.node, self.topic = node, topic
        self.publishers = 0
        self.nagged = False
        domain = os.environ.get("ROS_DOMAIN_ID", "0")
        self._say(f"listening on {topic} (ROS_DOMAIN_ID {domain}): waiting for a publisher... (Ctrl-C to stop)")

    def _say(self, text: str) -> None:
        print(f"followme echo: {text}", file=sys.stderr, flush=True)

    def update(self, elapsed_s: float, frames: int) -> None:
        n = self.node.count_publishers(self.topic)
        if n != self.publishers:
            if n and not frames:
                self._say(f"{n} publisher(s) on {self.topic}: waiting for frames")
            elif not n:
                self._say(f"no publisher on {self.topic} any more: waiting")
            self.publishers = n
        if not self.nagged and not n and elapsed_s >= self.NAG_AFTER_S:
            self.nagged = True
            self._say(f"still no publisher on {self.topic} after {self.NAG_AFTER_S:g} s: is a flight running "
                      "on this ROS_DOMAIN_ID? (`followme fly` in another terminal)")


def run(args: argparse.Namespace) -> int:
    if not args.topic.startswith("/"):
        raise UserError(f"topic must be absolute, got {args.topic!r}")

    ensure_localhost_discovery()
    # lazy: rclpy loads when this command runs, so followme and its other commands start without it
    import rclpy
    from std_msgs.msg import UInt8MultiArray

    from followme_msgs_py import qos
    from followme_msgs_py.carrier import carrier_payload
    from followme_msgs_py.ros_runtime import make_executor, tear_down

    wanted = {t.lower() for t in args.types}
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    seen = {"n": 0}
    node = ex = None
    try:
        node = rclpy.create_node("followme_echo", context=ctx, start_parameter_services=False)

        def on_frame(data: bytes) -> None:
            try:
                frame = carrier_payload(data)
            except Exception as exc:  # not a carrier at all
                print(f"not a UInt8MultiArray carrier: {exc}", flush=True)
                return
            if wanted and _type_name(frame).lower() not in wanted:
                return
            line = format_frame(frame, args.json)
            print(line, flush=True)
            seen["n"] += 1

        node.create_subscription(UInt8MultiArray, args.topic, on_frame, qos.PROTOCOL_QOS, raw=True)
        ex = make_executor(ctx)
        ex.add_node(node)
        t0 = time.monotonic()
        waiting = _Waiting(node, args.topic)
        while ctx.ok():
            ex.spin_once(timeout_sec=0.1)
            waiting.update(time.monotonic() - t0, seen["n"])
            if args.count and seen["n"] >= args.count:
                break
            if args.timeout and time.monotonic() - t0 >= args.timeout:
                break
    except KeyboardInterrupt:
        pass
    finally:
        tear_down(ex, [] if node is None else [node], [ctx])
    sys.stdout.flush()
    return 0
