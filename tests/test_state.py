"""The 259-d state: layout, ranges and the lidar's ray geometry (ray 0 ahead, clockwise)."""

import math

import gymnasium as gym
import numpy as np
import pytest

from selfevo_lite.scene import EgoView, Participant, Scene
from selfevo_lite.sim import state
import selfevo_lite.sim.env  # noqa: F401  (registers selfevo_lite/MixedTraffic-v0)

CELL = 2 * math.pi / state.LIDAR_DIM


def test_layout():
    assert state.STATE_DIM == 259 == state.EGO_DIM + state.NAVI_DIM + state.LIDAR_DIM
    assert (state.EGO_DIM, state.NAVI_DIM, state.LIDAR_DIM) == (9, 10, 240)
    assert len(state.EGO_FEATURES) == 9 and len(state.NAVI_FEATURES) == 10 and len(state.STATE_NAMES) == 259
    assert state.EGO == slice(0, 9) and state.NAVI == slice(9, 19) and state.LIDAR == slice(19, 259)


@pytest.mark.parametrize("px, py, ray", [(10, 0, 0), (0, 10, 60), (-10, 0, 120), (0, -10, 180), (10, 10, 30), (-7, -7, 150)])
def test_ray_index_of_point(px, py, ray):
    assert state.ray_index_of_point(0.0, 0.0, 0.0, px, py) == ray


def test_ray_index_turns_with_heading():
    # heading +90° (towards +y): a point at +y is straight ahead, a point at -x is on the ego's right
    assert state.ray_index_of_point(0, 0, math.pi / 2, 0, 5) == 0
    assert state.ray_index_of_point(0, 0, math.pi / 2, -5, 0) == 60


@pytest.mark.parametrize("dx, dy, ray", [(12, 0, 0), (0, 12, 60), (-12, 0, 120), (0, -12, 180)])
def test_lidar_scan_box_positions_and_distance(dx, dy, ray):
    box = np.array([[dx, dy, 2.0, 2.0, 0.0]])  # a 2 m × 2 m box, near face 11 m from the origin
    d = state.lidar_scan(0.0, 0.0, 0.0, box)
    assert d.shape == (240,)
    assert np.argmin(d) == ray or d[ray] == d.min()
    assert d[ray] == pytest.approx(11.0, abs=1e-9)
    # the box subtends about ±atan(1/11) ≈ ±5.2° ≈ ±3.5 rays; far rays see nothing
    assert d[(ray + 120) % 240] == state.LIDAR_RANGE_M
    hit = np.flatnonzero(d < state.LIDAR_RANGE_M)
    assert set(hit) <= {(ray + k) % 240 for k in range(-4, 5)}
    assert len(hit) >= 5


def test_lidar_exact_slant_distance_and_rotated_box():
    # ray 10 (15° clockwise) against a wall x = 20 (a tall thin box): distance 20 / cos 15°
    wall = np.array([[20.5, 0.0, 1.0, 40.0, 0.0]])
    d = state.lidar_scan(0.0, 0.0, 0.0, wall)
    assert d[10] == pytest.approx(20.0 / math.cos(10 * CELL), rel=1e-9)
    assert d[230] == pytest.approx(20.0 / math.cos(10 * CELL), rel=1e-9)
    # the same wall rotated by 90° and moved to y = +20 is seen at ray 60 at 20 m
    wall_r = np.array([[0.0, 20.5, 1.0, 40.0, math.pi / 2]])
    d = state.lidar_scan(0.0, 0.0, 0.0, wall_r)
    assert d[60] == pytest.approx(20.0, abs=1e-9)
    # out of range and origin-inside cases
    assert np.all(state.lidar_scan(0, 0, 0, np.array([[80.0, 0, 2, 2, 0]])) == state.LIDAR_RANGE_M)
    assert np.all(state.lidar_scan(0, 0, 0, np.array([[0.0, 0, 4, 4, 0]])) == 0.0)
    assert np.all(state.lidar_scan(0, 0, 0, np.zeros((0, 5))) == state.LIDAR_RANGE_M)


def _scene(**kw):
    ego = EgoView(x=kw.pop("x", 100.0), y=kw.pop("y", 4.0), heading=kw.pop("heading", 0.0),
                  speed=kw.pop("speed", 10.0), steering=kw.pop("steering", 0.0))
    return Scene(time_s=0.0, ego=ego, **kw)


def test_ego_and_navi_features_normalised():
    sc = _scene(y=4.0, speed=10.0)  # centre lane of the default 3 × 4 m road, half of v_max = 20
    f = dict(zip(state.EGO_FEATURES, state.ego_features(sc, (0.0, 0.0))))
    assert f["dist_left_edge"] == pytest.approx(0.5) and f["dist_right_edge"] == pytest.approx(0.5)
    assert f["speed"] == pytest.approx(0.5) and f["heading_error"] == pytest.approx(0.5)
    assert f["lane_lateral"] == pytest.approx(0.5) and f["steering"] == pytest.approx(0.5)
    assert f["last_accel"] == pytest.approx(0.5) and f["yaw_rate"] == pytest.approx(0.5)
    sc = _scene(y=-1.0, heading=0.2, speed=30.0, steering=0.1)
    f = dict(zip(state.EGO_FEATURES, state.ego_features(sc, (1.0, -1.0))))
    assert f["dist_left_edge"] == pytest.approx(1 / 12) and f["dist_right_edge"] == pytest.approx(11 / 12)
    assert f["speed"] == 1.0 and f["heading_error"] > 0.5 and f["lane_lateral"] == pytest.approx(0.25)
    assert f["last_accel"] == 1.0 and f["last_steer"] == 0.0 and f["steering"] > 0.5 and f["yaw_rate"] > 0.5
    nav = state.navi_features(_scene(x=120.0, y=4.0))
    # checkpoints at x = 150 and 200 on the ego's lane: dx = 30, 80 m → 0.5 + 0.5·dx/100
    assert nav[0] == pytest.approx(0.65) and nav[5] == pytest.approx(0.9)
    assert nav[1] == pytest.approx(0.5) and nav[6] == pytest.approx(0.5)
    nav_end = state.navi_features(_scene(x=420.0))
    assert nav_end[0] == pytest.approx(0.55) and nav_end[5] == pytest.approx(0.55)  # both capped at x = 430


def test_build_state_from_scene_matches_lidar():
    p = Participant("vehicle", 1, 112.0, 4.0, 5.0, 2.0, 0.0, 5.0)
    sc = _scene(participants=(p,))
    s = state.build_state(sc)
    assert s.dtype == np.float32 and s.shape == (259,)
    assert s[state.LIDAR][0] == pytest.approx((12.0 - 2.5) / 50.0, abs=1e-6)
    assert np.all((s >= 0) & (s <= 1))
    with pytest.raises(ValueError, match="259"):
        state.describe(np.zeros(10))


def test_env_lidar_geometry_with_obstacles():
    """In the env: boxes right (+y), behind, left (−y) and ahead of the ego land in rays 60, 120, 180, 0."""
    obstacles = [
        dict(x=35.0, y=4.0, length=2.0, width=2.0),   # ahead, near face 14 m from the ego centre
        dict(x=20.0, y=14.0, length=2.0, width=2.0),  # right (+y), 9 m
        dict(x=0.0, y=4.0, length=2.0, width=2.0),    # behind, 19 m
        dict(x=20.0, y=-8.0, length=2.0, width=2.0),  # left (−y), 11 m
    ]
    env = gym.make("selfevo_lite/MixedTraffic-v0", config=dict(vehicles_count=0, pedestrians_count=0, ego_lane=1,
                                                                obstacles=obstacles))
    obs, _ = env.reset(seed=0)
    lid = obs[state.LIDAR] * state.LIDAR_RANGE_M
    for ray, dist in ((0, 14.0), (60, 9.0), (120, 19.0), (180, 11.0)):
        assert lid[ray] == pytest.approx(dist, abs=1e-4), (ray, lid[ray])
        assert lid[ray] == lid[max(0, ray - 3):ray + 4].min()
    assert lid[30] == pytest.approx(state.LIDAR_RANGE_M) and lid[90] == pytest.approx(state.LIDAR_RANGE_M)
    kinds = {p.kind for p in env.unwrapped.scene().participants}
    assert kinds == {"obstacle"}
