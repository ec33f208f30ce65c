"""The README's headline row (paper Table 1, matrix, 9 UAVs, 75 m, Coordinates every 1 s, the whole
real pilot trace) for both follower laws on both firmware profiles, pinned.

The batch engine is deterministic for a seed, so a change to the protocol, the control laws, the
vehicle model, the radio or the metrics that moves σ̄ or ε̄ by more than 1 mm fails here; if the
change is intended, the README, docs/paper-reproduction.md and this table move together.
Settings: those of sweeps/table1.yaml (telemetry 4 Hz, slaves' speed 10 m/s, dt 0.02 s, wifi_5ghz,
seed 1).
"""
import pytest

from followme_sim.batch import run_batch
from followme_sim.mission import Mission

# (controller, firmware): (σ̄ mean, ε̄ mean, ε̄ max) in metres, as in sweeps/paper/results.csv
HEADLINE = {
    ("paper", "arducopter-3.5"): (0.1965, 20.4266, 20.6534),
    ("paper", "arducopter-4.7"): (0.1273, 12.5420, 12.5774),
    ("predictive", "arducopter-3.5"): (0.0122, 0.4344, 0.4441),
    ("predictive", "arducopter-4.7"): (0.1061, 0.5907, 0.6343),
}
TOLERANCE_M = 0.001


@pytest.mark.slow
@pytest.mark.parametrize("controller,firmware", list(HEADLINE), ids=[f"{c}-{f}" for c, f in HEADLINE])
def test_table1_row_at_one_second(tmp_path, controller, firmware):
    m = Mission(formation="matrix", uavs=9, distance_m=75.0, period_s=1.0, controller=controller,
                loss="wifi_5ghz", firmware=firmware, seed=1, telemetry_hz=4.0, speed_mps=10.0, dt_s=0.02)
    r = run_batch(m, tmp_path / "t1.mcap")
    assert r.ok and not r.collisions
    sigma, eps, eps_max = HEADLINE[(controller, firmware)]
    assert r.errors.sigma_overall.mean == pytest.approx(sigma, abs=TOLERANCE_M)
    assert r.errors.epsilon_overall.mean == pytest.approx(eps, abs=TOLERANCE_M)
    assert r.errors.epsilon_overall.max == pytest.approx(eps_max, abs=TOLERANCE_M)
