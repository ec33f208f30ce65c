"""``followme formation set KIND --distance D``: change a running swarm's formation; ``followme
formation show``: print the formation its master flies.

``set`` sets the master node's ``formation`` and ``distance_m`` parameters together, through its
``set_parameters_atomically`` service (what ``ros2 param set`` does one parameter at a time).  In
Follow me the master reassigns the slots for the least total travel and moves the slaves on
crossing layers that keep every pair at least half the smaller distance apart; before setup the
new formation replaces the configured one.  The master's answer is printed; a refusal (wrong state,
impossible formation) is one line and exit 2.  ``show`` prints the master's latched ``formation``
topic (JSON: revision, formation, distance_m, slots, lost).
"""
from __future__ import annotations

import argparse
import json

from followme_core.formations import FormationKind

from . import UserError

MASTER_NODE = "/uav0/master"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("formation", help="change or show a running swarm's formation",
                       description="Change the formation of a running swarm (through the master's parameters), "
                                   "or show the formation it flies.")
    actions = p.add_subparsers(dest="formation_command", metavar="ACTION", required=True)
    s = actions.add_parser("set", help="move the swarm to a new formation")
    s.add_argument("kind", help="linear, matrix or circle (custom: give --offsets)")
    s.add_argument("--distance", type=float, required=True, help="distance d between neighbours, m")
    s.add_argument("--offsets", type=float, nargs="+", default=None, metavar="M",
                   help="custom formation: x0 y0 x1 y1 ... body-frame offsets (x right, y forward), m")
    s.add_argument("--master", default=MASTER_NODE, help=f"the master node (default {MASTER_NODE})")
    s.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the master (default 10)")
    w = actions.add_parser("show", help="print the formation the master flies")
    w.add_argument("--master", default=MASTER_NODE, help=f"the master node (default {MASTER_NODE})")
    w.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the master (default 10)")


def _check(args: argparse.Namespace) -> None:
    try:
        kind = FormationKind.parse(args.kind)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if not args.distance > 0:
        raise UserError(f"--distance must be > 0 m, got {args.distance:g}")
    if kind is FormationKind.CUSTOM and (not args.offsets or len(args.offsets) % 2):
        raise UserError("a custom formation needs --offsets x0 y0 x1 y1 ... (pairs, m)")
    if args.timeout <= 0:
        raise UserError(f"--timeout must be > 0 s, got {args.timeout:g}")


def run(args: argparse.Namespace) -> int:
    if args.formation_command == "set":
        _check(args)
    import rclpy  # lazy: `followme --help` and the argument checks need no ROS
    from rclpy.parameter import Parameter

    rclpy.init()
    node = rclpy.create_node("followme_formation")
    try:
        if args.formation_command == "show":
            print(json.dumps(_show(node, args.master, args.timeout)))
            return 0
        params = [Parameter("formation", value=FormationKind.parse(args.kind).name.lower()),
                  Parameter("distance_m", value=float(args.distance))]
        if args.offsets:
            params.append(Parameter("custom_offsets_m", value=[float(x) for x in args.offsets]))
        result = _set_atomically(node, args.master, params, args.timeout)
        if not result.successful:
            raise UserError(f"{args.master} refused the formation: {result.reason}")
        print(f"{args.master}: formation {params[0].value} {args.distance:g} m accepted")
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _set_atomically(node, master: str, params: list, timeout_s: float):
    import rclpy  # lazy, as in run(): ROS only once the arguments are good
    from rcl_interfaces.srv import SetParametersAtomically

    client = node.create_client(SetParametersAtomically, f"{master}/set_parameters_atomically")
    if not client.wait_for_service(timeout_sec=timeout_s):
        raise UserError(f"no master at {master} (its set_parameters_atomically service did not answer in "
                        f"{timeout_s:g} s; is the swarm running, on this ROS_DOMAIN_ID?)")
    future = client.call_async(SetParametersAtomically.Request(parameters=[p.to_parameter_msg() for p in params]))
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
    if not future.done() or future.result() is None:
        raise UserError(f"{master} did not answer within {timeout_s:g} s")
    return future.result().result


def _show(node, master: str, timeout_s: float) -> dict:
    import rclpy  # lazy, as in run(): ROS only once the arguments are good
    from std_msgs.msg import String

    from followme_msgs_py import qos, topics

    topic = f"{master.rsplit('/', 1)[0]}/{topics.FORMATION}"
    got: list[str] = []
    node.create_subscription(String, topic, lambda m: got.append(m.data), qos.FM_STATE_QOS)
    deadline = node.get_clock().now().nanoseconds * 1e-9 + timeout_s
    while not got and node.get_clock().now().nanoseconds * 1e-9 < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    if not got:
        raise UserError(f"nothing on {topic} within {timeout_s:g} s (is the swarm running?)")
    for _ in range(5):  # the rest of the latched history comes in the same burst: the last one holds
        rclpy.spin_once(node, timeout_sec=0.1)
    return json.loads(got[-1])
