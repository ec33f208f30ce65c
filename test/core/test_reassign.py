"""Formation change in flight: minimum-travel slot assignment and a transition never closer than d/2."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from followme_core.formations import make_formation
from followme_core.reassign import assign_slots, closest_approach_m, plan_change

KINDS = ("linear", "matrix", "circle")


def _offsets(kind: str, n: int, d: float) -> np.ndarray:
    return np.asarray(make_formation(kind, n, d).offsets, float)


def test_assignment_minimises_total_travel_against_every_permutation():
    rng = np.random.default_rng(3)
    for _ in range(20):
        old, new = rng.uniform(-100, 100, (6, 2)), rng.uniform(-100, 100, (6, 2))
        a = assign_slots(old, new)
        cost = np.linalg.norm(old - new[a], axis=1).sum()
        best = min(np.linalg.norm(old - new[list(p)], axis=1).sum() for p in itertools.permutations(range(6)))
        assert sorted(a.tolist()) == list(range(6)) and cost == pytest.approx(best)


def test_same_formation_keeps_every_slot():
    old = _offsets("matrix", 8, 75.0)
    plan = plan_change(old, old, 37.5)
    assert plan.assignment.tolist() == list(range(8)) and plan.total_travel_m == 0.0 and not plan.layered


def test_a_move_through_the_master_crosses_on_another_layer():
    old, new = np.array([[0.0, -60.0]]), np.array([[0.0, 60.0]])  # from behind to ahead, over the master
    plan = plan_change(old, new, 30.0)
    assert plan.straight_min_separation_m == pytest.approx(0.0) and plan.layers_m[0] >= 30.0
    assert closest_approach_m(old, new, plan) >= 30.0 - 1e-6


def _spread(rng, n: int, sep: float, box: float) -> np.ndarray:
    """n random points, every two (and the origin) at least sep apart."""
    pts: list = []
    while len(pts) < n:
        p = rng.uniform(-box, box, 2)
        if np.hypot(*p) >= sep and all(np.hypot(*(p - q)) >= sep for q in pts):
            pts.append(p)
    return np.array(pts)


def test_random_changes_stay_apart_layering_where_the_straight_move_would_not():
    rng = np.random.default_rng(7)
    layered = 0
    for _ in range(150):
        n = int(rng.integers(2, 9))
        old, new = _spread(rng, n, 30.0, 150.0), _spread(rng, n, 30.0, 150.0)
        plan = plan_change(old, new, 30.0)
        assert closest_approach_m(old, new, plan, samples=100) >= 30.0 - 1e-6
        assert plan.layered == (plan.straight_min_separation_m < 30.0)
        layered += plan.layered
    assert layered >= 5  # the layers were exercised, not only safe straight moves


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(KINDS), st.sampled_from(KINDS), st.integers(2, 12), st.floats(20.0, 100.0),
       st.floats(20.0, 100.0))
def test_every_change_between_standard_formations_stays_above_half_the_new_distance(a, b, n, d_old, d_new):
    old, new = _offsets(a, n, d_old), _offsets(b, n, d_new)
    sep = min(d_old, d_new) / 2.0  # the slots of both formations are at least that far apart
    plan = plan_change(old, new, sep)
    assert closest_approach_m(old, new, plan) >= sep - 1e-6
    assert plan.total_travel_m == pytest.approx(np.linalg.norm(old - new[plan.assignment], axis=1).sum())


def test_slots_closer_than_the_separation_are_refused():
    with pytest.raises(ValueError, match="less than the separation"):
        plan_change([[0.0, 10.0], [0.0, 20.0]], [[0.0, 50.0], [0.0, 100.0]], 25.0)
