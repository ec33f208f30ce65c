"""One node hosting many followers: ``python -m followme_nodes.slave_group --ros-args -p uav_ids:=[1,2,3]``.

Each follower is a :class:`followme_nodes.slave_node.SlaveUnit` with exactly the endpoints and the
per-vehicle topics (``/uav{id}/odom``, ``/uav{id}/setpoint``, ``/uav{id}/fm_state`` …) a
:class:`~followme_nodes.slave_node.SlaveNode` of its own would have, so the rest of the graph cannot
tell the difference.  What is shared: the node (one set of parameters, one clock, no per-vehicle
node in the graph) and one Tick timer and one counters timer for every follower.  Large in-process
swarms use it (:func:`followme_nodes.launch.run_ros`): node bring-up and the executor's per-node
work then no longer grow with the swarm.

Parameters: ``uav_ids`` (the followers), the follower parameters of :class:`SlaveNode` (the same
for every hosted follower), ``counters_topic`` and ``log_transitions``.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

from rclpy.node import Node

from followme_msgs_py.ros_runtime import declare, node_main

from .slave_node import SlaveUnit, declare_slave_parameters, make_verifier


class SlaveGroupNode(Node):
    def __init__(self, *, uav_ids: Sequence[int] | None = None, node_name: str = "slaves",
                 tap: Callable[[str, bytes], None] | None = None, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        ids = declare(self, "uav_ids", [int(i) for i in (uav_ids or [])] or [0],
                      "the followers this node hosts (ids ≥ 1; one SlaveMachine each, topics /uav{id}/...)")
        ids = [int(i) for i in ids]
        if not ids or min(ids) < 1 or len(set(ids)) != len(ids):
            raise ValueError("slave_group: parameter uav_ids must list distinct ids ≥ 1 (e.g. -p uav_ids:=[1,2,3])")
        values = declare_slave_parameters(self)
        counters_topic = declare(self, "counters_topic", True,
                                 "publish /uav{id}/slave/counters for every follower (off: read in-process)")
        log_transitions = declare(self, "log_transitions", True, "log every follower's state change at info level")
        verifier = make_verifier(values)  # a broadcast reaches every follower as the same bytes: opened once
        self.units = [SlaveUnit(self, i, values, ns=f"/uav{i}", counters_topic=bool(counters_topic), tap=tap,
                                log_transitions=bool(log_transitions), verifier=verifier) for i in ids]
        self.tick_period = float(values["tick_period"])
        self.counters_period = float(values["counters_period"])
        clock = self.get_clock()
        units = self.units

        def tick() -> None:
            now = clock.now().nanoseconds * 1e-9  # read once for every follower
            for u in units:
                u.tick(now)

        self.create_timer(self.tick_period, tick)
        if counters_topic:
            self.create_timer(self.counters_period, lambda: [u.publish_counters() for u in units])


def main(argv=None) -> int:
    return node_main(lambda **kw: SlaveGroupNode(**kw), argv)


if __name__ == "__main__":
    raise SystemExit(main())
