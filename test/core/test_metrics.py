"""σ and ε on synthetic tracks with known answers; nearest neighbour; collisions."""
import math

import numpy as np
import pytest

from followme_core.formations import make_formation
from followme_core.headings import body_to_map
from followme_core.metrics import collision_events, common_grid, formation_errors, nearest_neighbour, resample


def _perfect(kind="matrix", n=8, d=50.0, T=200):
    f = make_formation(kind, n, d)
    t = np.linspace(0, 100, T)
    master = np.stack([3 * t, 2 * t], axis=-1)
    heading = 0.2 + 0.01 * t
    slaves = master[:, None, :] + body_to_map(f.offsets[None], heading[:, None])
    return f, t, master, heading, slaves


@pytest.mark.parametrize("kind", ["linear", "matrix", "circle"])
def test_perfect_formation_gives_zero(kind):
    f, t, m, h, s = _perfect(kind)
    e = formation_errors(m, h, s, f.offsets, t)
    assert np.max(e.sigma) < 1e-9 and np.max(e.epsilon) < 1e-9


def test_rigid_shift_gives_eps_5_sigma_0():
    f, t, m, h, s = _perfect()
    shifted = s + np.array([3.0, 4.0])
    e = formation_errors(m, h, shifted, f.offsets, t)
    assert np.allclose(e.epsilon, 5.0)
    assert np.max(e.sigma) < 1e-9
    assert e.epsilon_overall.mean == pytest.approx(5.0) and e.epsilon_overall.std == pytest.approx(0.0, abs=1e-12)


def test_known_rotation_by_hand():
    # 2 slaves at (±10, 0) body; formation rotated by 90° about the master: each slave is
    # |R(90°)o − o| = 10·√2 from its slot; the centroid stays on the master, so σ = ε.
    off = np.array([[10.0, 0.0], [-10.0, 0.0]])
    m = np.zeros((1, 2))
    h = np.zeros(1)
    rotated = body_to_map(off, math.pi / 2)[None]
    e = formation_errors(m, h, rotated, off)
    assert np.allclose(e.epsilon, 10 * math.sqrt(2))
    assert np.allclose(e.sigma, 10 * math.sqrt(2))


def test_sigma_corrects_for_offsets_that_do_not_sum_to_zero():
    # 3 slaves of a linear formation (offsets +d, −d, +2d): mean offset ≠ 0
    f = make_formation("linear", 3, 10.0)
    m = np.array([[5.0, 5.0]])
    h = np.array([0.0])
    s = (m + body_to_map(f.offsets, 0.0))[None] + np.array([1.0, 0.0])
    e = formation_errors(m, h, s, f.offsets)
    assert np.max(e.sigma) < 1e-9
    assert np.allclose(e.epsilon, 1.0)


def test_per_uav_stats_and_table_layout():
    f, t, m, h, s = _perfect(n=3, kind="linear")
    s = s.copy()
    s[:, 2, 0] += 2.0  # only slave 2 is off, by 2 m east
    e = formation_errors(m, h, s, f.offsets, t)
    assert [round(x.mean, 9) for x in e.per_uav_epsilon] == [0.0, 0.0, 2.0]
    assert e.epsilon_overall.max == pytest.approx(2.0)
    assert e.epsilon_overall.mean == pytest.approx(2.0 / 3)


def test_resample_and_grid():
    t1 = np.array([0.0, 1.0, 2.0, 3.0])
    t2 = np.array([0.5, 2.5, 4.0])
    g = common_grid([t1, t2], 0.5)
    assert g[0] == 0.5 and g[-1] == 3.0
    v = resample(g, t1, np.stack([t1, 2 * t1], axis=-1))
    assert np.allclose(v[:, 1], 2 * g)
    ang = resample([0.5], [0.0, 1.0], [2 * math.pi - 0.1, 0.1], angular=True)
    assert float(ang[0]) == pytest.approx(0.0, abs=1e-12) or float(ang[0]) == pytest.approx(2 * math.pi)


def test_nearest_neighbour_and_collisions():
    p = np.array([[[0, 0, 20], [30, 0, 20], [30, 5, 35]],
                  [[0, 0, 20], [8, 0, 20], [30, 5, 35]],
                  [[0, 0, 20], [8, 0, 20], [30, 5, 35]],
                  [[0, 0, 20], [30, 0, 20], [30, 5, 45]]], dtype=float)
    nn = nearest_neighbour(p)
    assert nn[1, 0] == pytest.approx(8.0)
    ev = collision_events(np.arange(4.0), p, 10.0, 20.0)
    # (0,1) enters at t=1 and stays through t=2: one event; (1,2) at t=0: dh 5, dv 15 -> collision
    pairs = [(e.t, e.a, e.b) for e in ev]
    assert (1.0, 0, 1) in pairs and (0.0, 1, 2) in pairs
    assert sum(1 for e in ev if (e.a, e.b) == (0, 1)) == 1
    assert all(not (e.a == 1 and e.b == 2 and e.t == 3.0) for e in ev)  # 25 m vertical at t=3
