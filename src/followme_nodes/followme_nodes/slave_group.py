"""One node hosting many followers: ``python -m followme_nodes.slave_group --ros-args -p uav_ids:=[1,2,3]``.

Each follower is a :class:`followme_nodes.slave_node.SlaveUnit` with exactly the endpoints and the
per-vehicle topics (``/uav{id}/odom``, ``/uav{id}/setpoint``, ``/uav{id}/fm_state`` …) a
:class:`~followme_nodes.slave_node.SlaveNode` of its own would have, so the rest of the graph cannot
tell the difference.  What is shared: the node (one set of parameters, one clock, no per-vehicle
node in the graph) and one Tick timer and one counters timer for every follower.  Large in-process
swarms use it (:func:`followme_nodes.launch.run_ros`): node bring-up and the executor's per-node
work then no longer grow with the swarm.

Parameters: :data:`GROUP_PARAMETERS` (``uav_ids``, the followers; ``counters_topic``,
``log_transitions``) and the follower parameters :data:`followme_nodes.slave_node.PARAMETERS` (the
same for every hosted follower).
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

from rclpy.node import Node

from followme_msgs_py.ros_runtime import Param, declare_parameters, node_main

from .slave_node import PARAMETERS, SlaveUnit, make_verifier

GROUP_PARAMETERS: tuple[Param, ...] = (
    Param("uav_ids", [], "the followers this node hosts (ids ≥ 1; one SlaveMachine each, topics /uav{id}/...)",
          array_of=int),
    Param("counters_topic", True, "publish /uav{id}/slave/counters for every follower (off: read in-process)"),
    Param("log_transitions", True, "log every follower's state change at info level"),
)


class SlaveGroupNode(Node):
    def __init__(self, *, uav_ids: Sequence[int] | None = None, node_name: str = "slaves",
                 tap: Callable[[str, bytes], None] | None = None, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        values = declare_parameters(self, GROUP_PARAMETERS + PARAMETERS,
                                    {"uav_ids": [int(i) for i in (uav_ids or [])]})
        ids = [int(i) for i in values["uav_ids"]]
        if not ids or min(ids) < 1 or len(set(ids)) != len(ids):
            raise ValueError("slave_group: parameter uav_ids must list distinct ids ≥ 1 (e.g. -p uav_ids:=[1,2,3])")
        counters_topic = bool(values["counters_topic"])
        log_transitions = bool(values["log_transitions"])
        verifier = make_verifier(values)  # a broadcast reaches every follower as the same bytes: opened once
        self.units = [SlaveUnit(self, i, values, ns=f"/uav{i}", counters_topic=counters_topic, tap=tap,
                                log_transitions=log_transitions, verifier=verifier) for i in ids]
        self.tick_period = float(values["tick_period_s"])
        self.counters_period = float(values["counters_period_s"])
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
