"""The formation law and the turn governor on whole batch-engine flights, against the previous law."""
import math

import numpy as np
import pytest

from followme_sim.batch import BatchEngine, run_batch
from followme_sim.mission import Mission
from followme_sim.pilot.remote import TurningPilot

# the first turn of the turning pilot starts 60 s into the pilot's trace and lasts 18 s at 5°/s
TURNING = dict(uavs=9, distance_m=75.0, pilot="turns", duration_s=110.0, collision_horizontal_m=5.0)


def _closest_pair(engine: BatchEngine, window) -> float:
    tr = engine.recorder.tracks()
    sel = (tr.t >= window[0]) & (tr.t <= window[1])
    best = np.inf
    for p in tr.pos[sel]:
        d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
        np.fill_diagonal(d, np.inf)
        best = min(best, d.min())
    return float(best)


@pytest.fixture(scope="module")
def turning(tmp_path_factory):
    out = {}
    for name, kw in {"predictive": dict(controller="predictive"),
                     "formation": dict(controller="formation"),
                     "governed": dict(controller="formation", governor=True)}.items():
        eng = BatchEngine(Mission(**TURNING, **kw), tmp_path_factory.mktemp(name) / "f.mcap")
        res = eng.run()
        out[name] = (eng, res)
    return out


def test_turning_pilot_turns_90_degrees_at_5_degrees_a_second(turning):
    eng, res = turning["predictive"]
    tr = eng.recorder.tracks()
    start = eng.world.pilot.start_time
    h = np.unwrap(tr.heading[:, 0])
    t = tr.t
    before = h[np.searchsorted(t, start + 59.0)]
    after = h[np.searchsorted(t, start + 80.0)]
    assert abs(math.degrees(after - before)) == pytest.approx(90.0, abs=6.0)
    rate = np.gradient(h, t)[(t > start + 63) & (t < start + 75)]
    assert np.degrees(np.abs(rate)).mean() == pytest.approx(5.0, abs=0.5)


def test_formation_law_with_governor_beats_predictive_on_a_turn(turning):
    pred = turning["predictive"][1].errors
    gov = turning["governed"][1].errors
    assert gov.epsilon_overall.mean < 0.5 * pred.epsilon_overall.mean
    assert gov.series_epsilon.max < 0.5 * pred.series_epsilon.max
    eng, res = turning["governed"]
    assert _closest_pair(eng, res.follow_window_s) >= 75.0 / 2


def test_formation_law_alone_is_no_worse_than_predictive_on_a_turn(turning):
    pred = turning["predictive"][1].errors.epsilon_overall.mean
    form = turning["formation"][1].errors.epsilon_overall.mean
    assert form <= pred


def test_governor_limits_the_masters_yaw_rate_and_the_pilot_keeps_turning_90_degrees(turning):
    eng, res = turning["governed"]
    assert any("pilot limits" in line for line in eng.logs)
    allowed = float(eng.world.model.profile.p("PILOT_Y_RATE"))
    assert allowed < 5.0
    pilot = eng.world.pilot
    assert isinstance(pilot, TurningPilot) and pilot.pilot_y_rate_dps == pytest.approx(allowed)
    tr = eng.recorder.tracks()
    # the heading over whole seconds: the yaw the pilot commands, plus the little a change of tilt
    # carries with it (a body yaw rate of 0 is not a still heading while the airframe re-tilts)
    h = np.interp(np.arange(tr.t[0], tr.t[-1], 1.0), tr.t, np.unwrap(tr.heading[:, 0]))
    rate = np.degrees(np.abs(np.diff(h)))
    assert rate.max() <= allowed * 1.05
    # the turn is longer, not smaller: 90° at the allowed rate
    start, end, _stick = pilot.turn_windows()[0]
    assert end - start == pytest.approx(90.0 / allowed)


def test_paper_law_flight_is_unchanged(tmp_path):
    """The paper reproduction: these figures are the paper law's before the formation law and the
    governor existed (same mission, same seed).  Only a change to the simulator itself may move them."""
    r = run_batch(Mission(uavs=9, duration_s=120.0), tmp_path / "p.mcap")
    assert r.errors.sigma_overall.mean == pytest.approx(0.10977230142875607, rel=1e-9)
    assert r.errors.epsilon_overall.mean == pytest.approx(10.749228171254959, rel=1e-9)
    assert r.errors.series_epsilon.max == pytest.approx(14.348509647553715, rel=1e-9)


def test_paper_flight_sends_the_papers_message_and_no_reevaluation():
    eng = BatchEngine(Mission(uavs=3, duration_s=5.0), None)
    assert not eng.master.config.send_motion and eng.master.config.governor is None
    assert all(s.config.resend_period_s is None for s in eng.slaves)
    formation = BatchEngine(Mission(uavs=3, duration_s=5.0, controller="formation"), None)
    assert formation.master.config.send_motion
    assert all(s.config.resend_period_s for s in formation.slaves)
