"""One parameter path: a node's declared table → the core's config dataclass, and a Mission → the
same config whether the batch engine builds it or a node declares the launcher's parameters."""
from __future__ import annotations

import re

import pytest

from followme_msgs_py.ros_runtime import Param, overrides, table_defaults
from followme_nodes import master_node, recorder_node, slave_group, slave_node
from followme_nodes.launch import master_params, slave_params
from followme_nodes.mavlink import bridge_node
from followme_sim import sim_node
from followme_sim.mission import Mission

pytestmark = [pytest.mark.ros]

TABLES = {"master": master_node.PARAMETERS, "slave": (slave_node.UAV_ID, *slave_node.PARAMETERS),
          "slave_group": slave_group.GROUP_PARAMETERS, "recorder": recorder_node.PARAMETERS,
          "sim": sim_node.PARAMETERS, "bridge": bridge_node.PARAMETERS}
# float parameters without a unit: a factor, or an id
UNITLESS_FLOATS = {"rtf", "separation_fraction"}


def _custom_mission(tmp_path) -> Mission:
    f = tmp_path / "v.yaml"
    f.write_text("offsets:\n  - [-20, -10]\n  - [20, -10]\n  - [0, -30]\n")
    return Mission(formation="custom", custom_formation=str(f), uavs=4, controller="predictive", lead_time_s=0.5,
                   link_timeout_s=2.0, abort_timeout_s=9.0, abort_action="hold", discovery_timeout_s=30.0)


@pytest.mark.parametrize("name", sorted(TABLES))
def test_every_parameter_is_described_and_float_ones_carry_their_unit(name):
    table = TABLES[name]
    names = [p.name for p in table]
    assert len(names) == len(set(names))
    for p in table:
        assert isinstance(p, Param) and len(p.description) > 10, p
        if isinstance(p.default, float) and p.name not in UNITLESS_FLOATS:
            assert re.search(r"(_(s|m|hz|mps|mps2)$)|^rate_hz\.", p.name), f"{name}.{p.name} has no unit suffix"


@pytest.mark.parametrize("custom", [False, True])
def test_mission_gives_the_nodes_the_configs_the_batch_engine_uses(tmp_path, custom):
    m = _custom_mission(tmp_path) if custom else Mission(uavs=5, formation="circle", distance_m=40.0)
    values = {**table_defaults(master_node.PARAMETERS), **master_params(m)}
    assert master_node.master_config(values) == m.master_config()
    if custom:
        assert len(m.master_config().custom_offsets) == 3
    for uid in (1, m.uavs - 1):
        sv = {**table_defaults(slave_node.PARAMETERS), **slave_params(m, uid)}
        machine = slave_node.make_slave_machine(sv["uav_id"], sv)
        assert machine.config == m.slave_config(uid)
        assert machine.law == m.control_law()


def test_a_node_declares_its_table_and_builds_its_config(tmp_path):
    import rclpy

    m = _custom_mission(tmp_path)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        mp = {k: v for k, v in master_params(m).items() if k != "use_sim_time"} | {"insecure": True}
        master = master_node.MasterNode(context=ctx, parameter_overrides=overrides(mp))
        assert master.config == m.master_config()
        desc = master.describe_parameters([p.name for p in master_node.PARAMETERS])
        assert [d.description for d in desc] == [p.description for p in master_node.PARAMETERS]
        # a node started with nothing but its defaults waits for the operator (no auto setup, no count)
        bare = master_node.MasterNode(context=ctx, node_name="bare", parameter_overrides=overrides({"insecure": True}))
        assert not bare.config.auto_setup and bare.config.expected_slaves is None
        assert bare.config.discovery_timeout_s is None and bare.config.custom_offsets == ()
        sp = {k: v for k, v in slave_params(m, 2).items() if k != "use_sim_time"} | {"insecure": True}
        slave = slave_node.SlaveNode(context=ctx, parameter_overrides=overrides(sp))
        assert slave.config == m.slave_config(2) and slave.uav_id == 2
        for nd in (master, bare, slave):
            nd.destroy_node()
    finally:
        ctx.try_shutdown()


def test_impossible_node_parameters_raise_value_error():
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        with pytest.raises(ValueError):
            sim_node.SimNode(context=ctx, parameter_overrides=overrides({"clock_period_s": 0.0}))
        with pytest.raises(ValueError):
            bad = {"uav_id": 2, "abort_action": "dive", "insecure": True}
            slave_node.SlaveNode(context=ctx, parameter_overrides=overrides(bad))
        with pytest.raises(ValueError):
            slave_node.SlaveNode(context=ctx, node_name="noid", parameter_overrides=overrides({"insecure": True}))
    finally:
        ctx.try_shutdown()
