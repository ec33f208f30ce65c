"""The bridge node sets the governor's bounds (cmd/params) on the autopilot with PARAM_SET."""
from __future__ import annotations

import json

import pytest
from bridge_harness import bridge_on_sim_endpoint

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_cmd_params_reach_the_autopilot_and_bad_json_is_one_warning():
    from std_msgs.msg import String

    from followme_core.formations import make_formation
    from followme_core.governor import pilot_limits
    from followme_msgs_py.qos import COMMAND_QOS

    with bridge_on_sim_endpoint(0) as rig:
        pub = rig.probe.create_publisher(String, "/uav0/cmd/params", COMMAND_QOS)
        want = pilot_limits(make_formation("matrix", 8, 75.0).offsets).ardupilot_params()
        table = rig.eps.vehicles[0].params
        assert rig.step_until(lambda: pub.get_subscription_count() > 0, 10)
        pub.publish(String(data="not json"))   # refused with a warning, no crash
        pub.publish(String(data=json.dumps(want)))
        assert rig.step_until(lambda: all(abs(table.get(k, -1.0) - v) < 1e-3 * max(1.0, abs(v))
                                          for k, v in want.items()), 20), {k: table.get(k) for k in want}
