"""The master's bridge asks its autopilot for its state faster than the followers' do: that state
leaves in every Coordinates, and its age is part of what a follower acts on."""
from __future__ import annotations

from followme_nodes.launch_mavlink import BRIDGE_NODE, _bridge_values
from followme_nodes.mavlink.bridge_node import config_from_parameters
from followme_nodes.mavlink.common import DEFAULT_STREAMS, LEADER_STREAMS


def _rates(params: dict, k: int) -> dict[str, float]:
    vals = _bridge_values(params, k, f"tcp:127.0.0.1:{5760 + 10 * k}", None)
    return config_from_parameters(vals.__getitem__)[0].stream_rates_hz


def test_the_master_streams_its_state_faster_than_a_slave():
    master, slave = _rates({}, 0), _rates({}, 1)
    assert slave == DEFAULT_STREAMS
    for name, hz in LEADER_STREAMS.items():
        assert master[name] == hz > DEFAULT_STREAMS[name]
    assert {k: v for k, v in master.items() if k not in LEADER_STREAMS} == {
        k: v for k, v in DEFAULT_STREAMS.items() if k not in LEADER_STREAMS}


def test_a_params_file_still_sets_the_masters_rates():
    params = {f"/uav0/{BRIDGE_NODE}": {"rate_hz.global_position_int": 5.0}}
    assert _rates(params, 0)["GLOBAL_POSITION_INT"] == 5.0
    assert _rates(params, 1)["GLOBAL_POSITION_INT"] == DEFAULT_STREAMS["GLOBAL_POSITION_INT"]
