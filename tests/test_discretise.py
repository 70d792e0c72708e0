"""η discretisation (paper IV.D): layer count, grid, snapping — against the equations and their edge cases."""

import math

import numpy as np
import pytest

from selfevo_lite import discretise
from selfevo_lite.scene import EgoView, Scene


def _brute_snap(d, lo, hi, n):
    grid = np.array([lo + i * (hi - lo) / n for i in range(n + 1)])
    return float(grid[int(np.argmin(np.abs(grid - d)))])  # argmin: first minimiser on a tie


def test_layer_count_is_floor_of_kappa_eta_plus_sigma():
    assert discretise.layer_count(3.7) == 3  # defaults κ = 1, σ = 0
    assert discretise.layer_count(0.5, kappa=10, sigma=1) == 6  # ⌊5 + 1⌋
    assert discretise.layer_count(0.29, kappa=10, sigma=0.0) == 2
    assert discretise.layer_count(0.3, kappa=10, sigma=0.0) == 3  # 10·0.3 = 2.9999… in floats, still 3
    for eta in np.linspace(-3, 20, 97):
        assert discretise.layer_count(eta, 2.0, 0.5) == max(1, math.floor(2.0 * eta + 0.5 + 1e-9))


def test_layer_count_at_least_one_and_bad_input():
    assert discretise.layer_count(0.0) == 1
    assert discretise.layer_count(-5.0) == 1
    assert discretise.layer_count(discretise.ETA_MIN) == 1 and discretise.layer_count(discretise.ETA_MAX) == 12
    for bad in (float("nan"), float("inf"), None, "2"):
        with pytest.raises(ValueError, match="eta"):
            discretise.layer_count(bad)
    with pytest.raises(ValueError, match="kappa"):
        discretise.layer_count(1.0, kappa=float("nan"))


def test_lateral_grid_matches_the_equation():
    g = discretise.lateral_grid(-2.0, 10.0, 4)
    assert g.shape == (5,)
    np.testing.assert_allclose(g, [-2.0, 1.0, 4.0, 7.0, 10.0])
    for n in (1, 2, 3, 7, 50):
        g = discretise.lateral_grid(0.3, 8.1, n)
        dx = (8.1 - 0.3) / n
        np.testing.assert_allclose(g, 0.3 + dx * np.arange(n + 1), atol=1e-12)
        assert g[0] == 0.3 and g[-1] == 8.1


def test_n_equal_one_gives_the_two_span_ends():
    np.testing.assert_allclose(discretise.lateral_grid(-2.0, 10.0, 1), [-2.0, 10.0])
    assert discretise.snap_lateral(3.9, -2.0, 10.0, 1) == -2.0
    assert discretise.snap_lateral(4.1, -2.0, 10.0, 1) == 10.0
    assert discretise.snap_lateral(4.0, -2.0, 10.0, 1) == -2.0  # exact tie → the lower index


def test_snap_against_brute_force_argmin():
    rng = np.random.default_rng(0)
    for _ in range(500):
        lo = float(rng.uniform(-5, 2))
        hi = lo + float(rng.uniform(0.5, 15))
        n = int(rng.integers(1, 30))
        d = float(rng.uniform(lo - 3, hi + 3))
        assert discretise.snap_lateral(d, lo, hi, n) == pytest.approx(_brute_snap(d, lo, hi, n), abs=1e-12)


def test_snap_vectorised_and_outside_targets():
    d = np.array([[-10.0, 0.9], [5.2, 99.0]])
    out = discretise.snap_lateral(d, -2.0, 10.0, 4)
    assert out.shape == (2, 2)
    np.testing.assert_allclose(out, [[-2.0, 1.0], [4.0, 10.0]])
    assert isinstance(discretise.snap_lateral(0.9, -2.0, 10.0, 4), float)


def test_large_n_is_near_continuous():
    for n in (100, 1000, 10000):
        dx = 12.0 / n
        for d in np.linspace(-2.0, 10.0, 37):
            assert abs(discretise.snap_lateral(d, -2.0, 10.0, n) - d) <= dx / 2 + 1e-12


def test_bad_spans_and_layer_counts_raise():
    for lo, hi in ((4.0, 4.0), (5.0, 1.0), (float("nan"), 1.0), (0.0, float("inf"))):
        with pytest.raises(ValueError, match="l_m"):
            discretise.lateral_grid(lo, hi, 3)
        with pytest.raises(ValueError, match="l_m"):
            discretise.snap_lateral(1.0, lo, hi, 3)
    for n in (0, -1, 2.5, float("nan"), True, "3"):
        with pytest.raises(ValueError, match="n ="):
            discretise.lateral_grid(0.0, 1.0, n)
    assert discretise.lateral_grid(0.0, 1.0, 2.0).shape == (3,)  # an integral float is accepted
    with pytest.raises(ValueError, match="d_f"):
        discretise.snap_lateral(float("nan"), 0.0, 1.0, 2)


def _scene(lanes=3, w=4.0):
    centres = tuple(i * w for i in range(lanes))
    return Scene(0.0, EgoView(0.0, 0.0, 0.0, 5.0), (), -w / 2, (lanes - 1) * w + w / 2, centres, w)


def test_spans_edges_vs_lane_centres():
    sc = _scene()
    assert discretise.grid_span(sc, "edges") == (-2.0, 10.0)
    assert discretise.grid_span(sc, "lane_centres") == (0.0, 8.0)
    # n = lanes − 1 on the lane-centre span hits every lane centre exactly …
    lo, hi = discretise.grid_span(sc, "lane_centres")
    np.testing.assert_allclose(discretise.lateral_grid(lo, hi, 2), sc.lane_centers)
    # … while on the edge span the same n puts points on the road edges
    lo, hi = discretise.grid_span(sc, "edges")
    np.testing.assert_allclose(discretise.lateral_grid(lo, hi, 2), [-2.0, 4.0, 10.0])
    with pytest.raises(ValueError, match="span"):
        discretise.grid_span(sc, "middle")


def test_one_lane_road_falls_back_to_edges_and_snap_for_scene():
    sc = _scene(lanes=1)
    assert discretise.grid_span(sc, "lane_centres") == (-2.0, 2.0)
    sc3 = _scene(lanes=3)
    assert discretise.snap_for_scene(sc3, 3.1, eta=2.0) == 4.0  # n = 2 on the lane centres
    assert discretise.snap_for_scene(sc3, 3.1, eta=2.0, span="edges") == 4.0
    assert discretise.snap_for_scene(sc3, 0.9, eta=2.0, span="edges") == -2.0
    assert discretise.snap_for_scene(sc3, 1.1, eta=1.0) == 0.0  # n = 1: the outer lane centres only
