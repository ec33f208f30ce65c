"""Record a flight, analyse its bag, and get the σ and ε computed from the simulator's true states."""
import pytest

from followme_nodes.analysis.compute import analyze_bag
from followme_sim.batch import run_batch
from followme_sim.mission import Mission


@pytest.mark.parametrize("kw", [dict(formation="matrix", uavs=5),
                                dict(formation="linear", uavs=4, controller="predictive")])
def test_bag_analysis_matches_true_state_errors(tmp_path, kw):
    bag = tmp_path / "rt.mcap"
    result = run_batch(Mission(duration_s=60.0, **kw), bag)
    a = analyze_bag(str(bag))
    s = a.summary
    truth_s, truth_e = result.errors.sigma_overall, result.errors.epsilon_overall
    assert s["sigma"]["mean"] == pytest.approx(truth_s.mean, rel=0.02, abs=0.02)
    assert s["epsilon"]["mean"] == pytest.approx(truth_e.mean, rel=0.02, abs=0.02)
    assert s["epsilon"]["max"] == pytest.approx(truth_e.max, rel=0.02, abs=0.02)
    assert s["uavs"] == kw["uavs"] and s["formation"] == kw["formation"]
