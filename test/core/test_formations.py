"""Formation geometry: invariants of linear, matrix, circle and custom formations."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from followme_core.formations import (
    FormationError,
    FormationKind,
    circle_radius,
    load_custom_offsets,
    make_formation,
    matrix_side,
)
from followme_core.headings import body_to_map, map_to_body

KINDS = ["linear", "matrix", "circle"]


@settings(max_examples=60, deadline=None)
@given(kind=st.sampled_from(KINDS), n=st.integers(1, 60), d=st.floats(1.0, 500.0))
def test_min_pairwise_distance_is_at_least_d(kind, n, d):
    f = make_formation(kind, n, d)
    assert f.n_slaves == n
    assert f.min_separation() >= d * (1 - 1e-9)


@pytest.mark.parametrize("kind", KINDS)
def test_master_at_the_centre(kind):
    # full, symmetric formations: the centroid of master + slaves is the master
    n = {"linear": 8, "matrix": 8, "circle": 8}[kind]
    f = make_formation(kind, n, 30.0)
    assert np.allclose(f.offsets.mean(axis=0), 0.0, atol=1e-9)
    assert not np.any(np.all(np.isclose(f.offsets, 0.0), axis=1)), "no slave on the master"


def test_linear_alternates_nearest_first_and_is_mirror_symmetric():
    f = make_formation("linear", 6, 75.0)
    assert f.offsets[:, 0].tolist() == [75, -75, 150, -150, 225, -225]
    assert np.all(f.offsets[:, 1] == 0)


def test_matrix_is_a_square_grid_with_master_in_central_cell():
    f = make_formation("matrix", 8, 75.0)
    cells = {tuple(o) for o in (f.offsets / 75.0).round().astype(int)}
    assert cells == {(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)} - {(0, 0)}
    assert matrix_side(8) == 3 and matrix_side(24) == 5 and matrix_side(48) == 7 and matrix_side(3) == 3
    # partial grid fills the nearest ring first: 4 slaves = the 4 edge neighbours
    part = make_formation("matrix", 4, 10.0).offsets
    assert np.allclose(np.hypot(part[:, 0], part[:, 1]), 10.0)


def test_matrix_is_symmetric_under_point_reflection():
    off = make_formation("matrix", 24, 10.0).offsets
    a = {tuple(o) for o in off.round(6)}
    assert a == {tuple(-o) for o in off.round(6)}


@pytest.mark.parametrize("n", [1, 2, 3, 6, 7, 12, 30])
def test_circle_radius_and_spacing(n):
    d = 50.0
    f = make_formation("circle", n, d)
    r = np.hypot(f.offsets[:, 0], f.offsets[:, 1])
    assert np.allclose(r, r[0])
    assert r[0] == pytest.approx(circle_radius(n, d))
    if n >= 3:
        chord = 2 * r[0] * math.sin(math.pi / n)
        assert chord >= d - 1e-9
        # the smallest such radius: up to 6 slaves the distance to the master is the tight
        # constraint, from 6 on the chord between neighbours (both at 6)
        if n <= 6:
            assert math.isclose(r[0], d)
        if n >= 6:
            assert math.isclose(chord, d)
    assert f.offsets[0] == pytest.approx([0.0, r[0]])  # slave 0 straight ahead


def test_rotation_convention_equation_1():
    # heading north: right = east; heading east: right = south, forward = east
    assert body_to_map([1.0, 0.0], 0.0) == pytest.approx([1.0, 0.0])
    assert body_to_map([1.0, 0.0], math.pi / 2) == pytest.approx([0.0, -1.0])
    assert body_to_map([0.0, 1.0], math.pi / 2) == pytest.approx([1.0, 0.0])
    assert body_to_map([0.0, 1.0], math.pi) == pytest.approx([0.0, -1.0])
    v = np.array([3.0, -4.0])
    assert map_to_body(body_to_map(v, 1.234), 1.234) == pytest.approx(v)


def test_slots_rotate_rigidly_with_heading():
    f = make_formation("matrix", 8, 20.0)
    a = f.slots(np.array([100.0, 50.0]), 0.3)
    b = f.slots(np.array([100.0, 50.0]), 0.3 + math.pi / 2)
    da = np.linalg.norm(a[:, None] - a[None], axis=-1)
    db = np.linalg.norm(b[:, None] - b[None], axis=-1)
    assert np.allclose(da, db)
    assert not np.allclose(a, b)


def test_custom_yaml_and_csv(tmp_path):
    y = tmp_path / "f.yaml"
    y.write_text("offsets:\n  - [10, 0]\n  - {x: -10, y: 5}\n")
    c = tmp_path / "f.csv"
    c.write_text("x,y\n10,0\n-10,5\n")
    assert np.allclose(load_custom_offsets(y), [[10, 0], [-10, 5]])
    assert np.allclose(load_custom_offsets(c), [[10, 0], [-10, 5]])
    f = make_formation("custom", 2, 5.0, custom_path=c)
    assert f.kind is FormationKind.CUSTOM and f.n_slaves == 2


@pytest.mark.parametrize("text,suffix", [("- [1]\n", ".yaml"), ("1,2,3\n", ".csv"), ("a,b\n", ".csv"),
                                        (": : :\n", ".yaml"), ("nan,1\n", ".csv")])
def test_custom_malformed_files_raise_formation_error(tmp_path, text, suffix):
    p = tmp_path / f"bad{suffix}"
    p.write_text(text)
    with pytest.raises(FormationError):
        load_custom_offsets(p)


def test_bad_parameters():
    with pytest.raises(FormationError, match="unknown formation"):
        make_formation("hexagon", 3, 10)
    with pytest.raises(FormationError):
        make_formation("linear", 3, -1)
    with pytest.raises(FormationError):
        make_formation("linear", -2, 10)
    with pytest.raises(FormationError, match="cannot read"):
        make_formation("custom", 2, 10, custom_path="/nonexistent/f.csv")
    with pytest.raises(FormationError):
        make_formation("custom", 3, 10, custom_offsets=np.array([[1.0, 0.0]]))
