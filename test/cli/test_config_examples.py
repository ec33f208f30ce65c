"""Every config/*.yaml example loads with --params-file into its node's declared parameters."""
from __future__ import annotations

from pathlib import Path

import pytest

from followme_msgs_py.ros_runtime import load_params_file, overrides, params_for

CONFIG = Path(__file__).resolve().parents[2] / "config"
# example file -> (node name, namespace the example is for)
EXAMPLES = {"master.yaml": ("master", "/uav0"), "slave.yaml": ("slave", "/uav3"),
            "slave_group.yaml": ("slaves", "/"), "recorder.yaml": ("recorder", "/"), "sim.yaml": ("sim", "/")}


def _table(example: str) -> set[str]:
    """The names of the node's declared parameter table."""
    from followme_nodes import master_node, recorder_node, slave_group, slave_node
    from followme_sim import sim_node

    tables = {"master.yaml": master_node.PARAMETERS, "slave.yaml": (slave_node.UAV_ID, *slave_node.PARAMETERS),
              "slave_group.yaml": slave_group.GROUP_PARAMETERS + slave_node.PARAMETERS,
              "recorder.yaml": recorder_node.PARAMETERS, "sim.yaml": sim_node.PARAMETERS}
    return {p.name for p in tables[example]}


@pytest.mark.parametrize("example", sorted(EXAMPLES))
def test_example_names_only_parameters_of_the_declared_table(example):
    node_name, namespace = EXAMPLES[example]
    values = params_for(load_params_file(CONFIG / example), node_name, namespace)
    assert values and set(values) <= _table(example), sorted(set(values) - _table(example))


def test_one_example_per_node():
    assert {p.name for p in CONFIG.glob("*.yaml")} == set(EXAMPLES) | {"bridge.yaml"}


def _make(name: str, ctx, values: dict, tmp_path: Path):
    from followme_msgs_py.auth import write_key

    if values.get("key_file"):  # the example's key file, made here
        key = tmp_path / "swarm.key"
        if not key.exists():
            write_key(key)
        values = {**values, "key_file": str(key)}
    if name == "master":
        from followme_nodes.master_node import MasterNode

        return MasterNode(context=ctx, namespace="/uav0", parameter_overrides=overrides(values))
    if name == "slave":
        from followme_nodes.slave_node import SlaveNode

        return SlaveNode(uav_id=3, context=ctx, namespace="/uav3", parameter_overrides=overrides(values))
    if name == "slave_group":
        from followme_nodes.slave_group import SlaveGroupNode

        return SlaveGroupNode(context=ctx, parameter_overrides=overrides(values))
    if name == "recorder":
        from followme_nodes.recorder_node import RecorderNode

        return RecorderNode(context=ctx, parameter_overrides=overrides({**values, "bag": str(tmp_path / "r.mcap")}))
    from followme_sim.sim_node import SimNode

    return SimNode(context=ctx, parameter_overrides=overrides(values))


@pytest.mark.ros
@pytest.mark.parametrize("example", sorted(EXAMPLES))
def test_example_loads_into_the_declared_parameters(example, tmp_path):
    import rclpy

    node_name, namespace = EXAMPLES[example]
    values = params_for(load_params_file(CONFIG / example), node_name, namespace)
    assert values, f"{example} sets nothing for {namespace}/{node_name}"
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = _make(example.removesuffix(".yaml"), ctx, values, tmp_path)
        try:
            undeclared = sorted(k for k in values if not node.has_parameter(k))
            assert not undeclared, f"{example}: not parameters of the node: {undeclared}"
            for k, v in values.items():
                if k not in ("key_file", "bag"):
                    assert node.get_parameter(k).value == v, k
        finally:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
    finally:
        ctx.try_shutdown()


def test_bridge_example_matches_the_bridge_parameters():
    from followme_nodes.mavlink.bridge_node import PARAMETERS

    values = params_for(load_params_file(CONFIG / "bridge.yaml"), "bridge1", "/")
    declared = {p.name: p.default for p in PARAMETERS}
    assert values and set(values) <= set(declared), sorted(set(values) - set(declared))
    for k, v in values.items():  # the type each parameter was declared with
        assert type(v) is type(declared[k]) or (isinstance(declared[k], float) and isinstance(v, int)), k
