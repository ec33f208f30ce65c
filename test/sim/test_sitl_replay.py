"""bench.sitl_replay drives the vehicle model with a flight bag's own setpoints.  On a batch
engine's bag, whose slaves are that same model, it must give back their paths: what it then
reports for a SITL bag is the follower model against the real firmware, and nothing else."""
from __future__ import annotations

import pytest

from bench.real_firmware import the_mission
from bench.sitl_replay import replay_slaves
from followme_sim.batch import run_batch


@pytest.mark.parametrize("pilot", ["sticks", "turns"])
def test_replaying_a_batch_flight_gives_its_slaves_back(tmp_path, pilot):
    # the turning pilot has the slaves fly across their axes (they hold the master's heading):
    # a replay that dropped the setpoints' heading would face its slaves along their course
    bag = tmp_path / "flight.mcap"
    run_batch(the_mission("4.7", "formation", 1.0, 4, 120.0, False, pilot), bag, progress=False)
    rows = replay_slaves(str(bag))
    assert len(rows) == 3
    for r in rows:
        assert r["path_max_m"] < 0.05, r
        assert r["eps_model_m"] == pytest.approx(r["eps_sitl_m"], abs=0.01)
