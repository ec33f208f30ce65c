"""Attacks during whole ROS flights: a rogue node on the swarm's domain forges, replays and floods.

Each attacked flight is compared with the same flight (same mission, seed and swarm key) without
the attacker: the swarm flies on, every slave lands, the drops are counted by reason (in the
result, in the bag and in ``followme analyze``), and σ̄/ε̄ stay within 10 % of the clean flight.
"""
from __future__ import annotations

import pathlib
import sys

import pytest

from followme_sim.mission import Mission

pytestmark = [pytest.mark.ros, pytest.mark.slow]
sys.path.insert(0, str(pathlib.Path(__file__).parent))

MISSION = Mission(uavs=5, formation="matrix", duration_s=60.0, loss="unrestricted", seed=11)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    from followme_msgs_py.auth import write_key
    from followme_nodes.launch import run_ros

    d = tmp_path_factory.mktemp("attacks")
    write_key(d / "swarm.key")
    r = run_ros(MISSION, d / "clean.mcap", progress=False, wall_timeout_s=150, key_file=d / "swarm.key")
    assert r.ok, (r.final_states, r.notes)
    return d, r


def _attacked(clean, mode, **kw):
    from rogue import make_rogue

    from followme_nodes.launch import run_ros

    d, _ = clean
    stats: dict = {}
    r = run_ros(MISSION, d / f"{mode}.mcap", progress=False, wall_timeout_s=200, key_file=d / "swarm.key",
                probe=lambda ctx: make_rogue(ctx, MISSION.uavs, mode, stats=stats, **kw))
    return r, stats


def _assert_flies_on(r, clean_result):
    assert r.ok, (r.final_states, r.notes)
    assert not r.collisions
    for name in ("sigma_overall", "epsilon_overall"):
        a, b = getattr(r.errors, name).mean, getattr(clean_result.errors, name).mean
        # 10 % of the clean flight's error, and 0.05 m for a σ̄ that is itself near 0
        assert abs(a - b) <= 0.10 * b + 0.05, (name, a, b)


def _slave_drops(r):
    return {uid: {k: c.get(k, 0) for k in ("malformed", "unsigned", "bad_tag", "stale", "replayed", "old_epoch")}
            for uid, c in r.counters.items() if uid}


def _analysed_drops(bag):
    from followme_nodes.analysis import analyze_bag

    return analyze_bag(str(bag)).summary["drops"]


def test_forged_commands_without_and_with_a_wrong_key_are_dropped(clean):
    r, stats = _attacked(clean, "forge")
    _assert_flies_on(r, clean[1])
    drops = _slave_drops(r)
    for uid, d in drops.items():
        assert d["unsigned"] > 50 and d["bad_tag"] > 50, (uid, d)
    from followme_msgs_py.drops import read_counters

    master = read_counters(str(clean[0] / "forge.mcap"))[0]
    assert master["unsigned"] > 50 and master["bad_tag"] > 50, master
    # every forged frame a node received was refused: none reached a state machine
    total = sum(d["unsigned"] + d["bad_tag"] for d in drops.values()) + master["unsigned"] + master["bad_tag"]
    assert 0.9 * stats["sent"] <= total <= stats["sent"], (total, stats)
    doc = _analysed_drops(clean[0] / "forge.mcap")
    assert doc["recorded"] and doc["by_reason"]["unsigned"] + doc["by_reason"]["bad_tag"] == total


def test_genuine_frames_replayed_live_and_from_a_bag_are_dropped(clean):
    d, _ = clean
    r, stats = _attacked(clean, "replay", bag=d / "clean.mcap")
    _assert_flies_on(r, clean[1])
    drops = _slave_drops(r)
    for uid, c in drops.items():
        assert c["replayed"] > 20, (uid, c)     # sniffed and sent again 0.3 s later: same boot, seen
        assert c["stale"] > 20, (uid, c)        # sent again 3 s later: stamp too old
        assert c["old_epoch"] > 20, (uid, c)    # the earlier flight's frames, 1.5 s late: an older boot
    doc = _analysed_drops(d / "replay.mcap")
    assert doc["by_reason"]["replayed"] == sum(c["replayed"] for c in drops.values())


def test_a_flood_of_ten_thousand_frames_a_second_is_survived_and_counted(clean):
    r, stats = _attacked(clean, "flood", rate_hz=1.0e4)
    _assert_flies_on(r, clean[1])
    drops = _slave_drops(r)
    counted = sum(sum(c.values()) for c in drops.values())
    # (the rogue aims at 10⁴ frames/s of wall time; a loaded machine gives it less, and a longer flight)
    assert stats["sent"] > 10_000, stats
    # every frame is refused and counted (but those still queued when the flight ends)
    assert 0.8 * stats["sent"] <= counted <= stats["sent"], (counted, stats)
    assert all(c.get("coordinates_missed", 0) == 0 for c in r.counters.values()), r.counters
    for uid, c in drops.items():
        assert c["malformed"] > 0 and c["bad_tag"] > 0 and c["unsigned"] > 0, (uid, c)
