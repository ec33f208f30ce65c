"""bench.real_firmware compares a simulated flight with a SITL one over the same Follow-me span."""
from __future__ import annotations

import pathlib

import pytest

from bench.real_firmware import over_span, span_of, the_mission
from followme_sim.batch import run_batch


def test_a_flight_measured_over_the_first_seconds_of_its_follow_me(tmp_path):
    bag = tmp_path / "flight.mcap"
    summary = run_batch(the_mission("4.7", "predictive", 1.0, 4, 120.0), bag, progress=False).summary()
    t0, t1 = summary["follow_window_s"]
    whole = over_span(bag, t1 - t0 + 50.0)   # longer than the window: the window
    assert whole["span_s"] == pytest.approx(t1 - t0, abs=0.1)
    assert whole["epsilon_mean_m"] == pytest.approx(summary["epsilon"]["mean"], rel=0.02)
    first = over_span(bag, 30.0)
    assert first["span_s"] == pytest.approx(30.0, abs=0.1)
    # the first 30 s are the start and a cruise; the pilot's first stop, about 40 s in, is not in it
    assert first["epsilon_mean_m"] < 0.8 * whole["epsilon_mean_m"]


def test_a_runs_span_is_its_follow_me_window():
    assert span_of({"follow_window_s": [45.9, 220.0]}) == pytest.approx(174.1)
    assert span_of({}) is None
    assert over_span(pathlib.Path("/nonexistent.mcap"), 10.0) is None


def test_a_whole_trace_flight_that_ended_early_is_marked():
    from bench.real_firmware import _ended_early

    batch = {"follow_window_s": [46.8, 703.6]}
    assert _ended_early({"follow_window_s": [53.5, 524.1]}, batch)
    assert not _ended_early({"follow_window_s": [53.3, 700.0]}, batch)
    assert not _ended_early({}, batch)


def test_the_information_delay_is_read_from_the_bag(tmp_path):
    """The batch engine's slaves act on Coordinates as they arrive; with 0.15 s more radio latency
    the setpoints are made from news 0.15 s older, and the same flight at that delay flies worse."""
    import dataclasses

    from bench.real_firmware import at_delay, information_delay

    m = the_mission("4.7", "predictive", 1.0, 4, 120.0)
    bag = tmp_path / "flight.mcap"
    summary = run_batch(m, bag, progress=False).summary()
    own = information_delay(bag)
    slow = tmp_path / "slow.mcap"
    run_batch(dataclasses.replace(m, extra_latency_s=0.15), slow, progress=False)
    assert information_delay(slow) == pytest.approx(own + 0.15, abs=0.01)
    span = span_of(summary)
    delayed = at_delay(m, 0.15, tmp_path, span)
    assert delayed["extra_latency_s"] == 0.15
    assert delayed["epsilon_mean_m"] > over_span(bag, span)["epsilon_mean_m"]
    assert information_delay(pathlib.Path("/nonexistent.mcap")) is None
