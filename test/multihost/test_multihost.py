"""A swarm across hosts: one network namespace per drone on a bridge, DDS over UDP with unicast
discovery from the project's own Fast DDS profile (no shared memory, no multicast).

Skipped, with the reason, only where this machine cannot make network namespaces."""
from __future__ import annotations

import json
import os
import pathlib
import sys

import pytest

HERE = pathlib.Path(__file__).parent
sys.path.insert(0, str(HERE))
from netns import capability, run_isolated  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
REASON = capability()
if REASON:
    print(f"multi-host tests skipped: {REASON}", file=sys.stderr)
needs_netns = pytest.mark.skipif(REASON is not None, reason=f"network namespaces: {REASON}")


def _result(r) -> dict:
    line = next((ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")), None)
    assert line is not None, (r.returncode, r.stdout[-2000:], r.stderr[-3000:])
    return json.loads(line[len("RESULT "):])


def test_profile_lists_peers_and_names_one_interface():
    from followme_msgs_py.dds_profile import discovery_port, main, unicast_profile

    xml = unicast_profile("10.1.2.3", ["10.1.2.3", "10.1.2.4"], domain_id=7)
    port = discovery_port(7)
    assert f"<address>10.1.2.4</address><port>{port}</port>" in xml      # the peer
    assert xml.count("<address>10.1.2.3</address>") == 3                 # whitelist, discovery, data: own only
    assert "<useBuiltinTransports>false</useBuiltinTransports>" in xml   # no shared memory
    assert "multicast" not in xml.lower().replace("no multicast", "")
    import xml.etree.ElementTree as ET

    ET.fromstring(xml.split("?>", 1)[1])
    assert main(["--address", "not-an-ip"]) == 2
    with pytest.raises(ValueError):
        discovery_port(300)


@needs_netns
def test_dds_between_namespaces_reaches_the_peers_and_no_one_else():
    r = run_isolated(str(HERE / "dds_check.py"), "3", timeout=180)
    d = _result(r)
    assert len(d["b"]["rtt_s"]) > 50 and d["b"]["discovery_s"] < 15.0   # the peers talk
    assert d["c"] == 0                                                    # the outsider hears nothing


@needs_netns
def test_swarm_across_hosts_flies_as_on_one_host(tmp_path):
    env = dict(os.environ)
    single = _result(run_isolated(str(HERE / "flight_runner.py"), "single", str(tmp_path / "one.mcap"), env=env))
    hosts = _result(run_isolated(str(HERE / "flight_runner.py"), "hosts", str(tmp_path / "hosts.mcap"), env=env))
    assert single["ok"] and hosts["ok"], (single["final_states"], hosts["final_states"], hosts["notes"])
    # the same flight within noise: node processes on a loaded machine get the CPU late, which moves
    # ε̄ run to run (the ROS graph against the batch engine is held to the same 1.5 m + 15 %)
    assert abs(hosts["epsilon"] - single["epsilon"]) <= 0.15 * single["epsilon"] + 1.5, (hosts, single)
    assert abs(hosts["sigma"] - single["sigma"]) <= 1.0, (hosts["sigma"], single["sigma"])
    for c in hosts["counters"].values():
        assert c["coordinates_received"] > 10 and c["bad_tag"] == 0 and c["unsigned"] == 0
