"""MixedTraffic-v0: registration, determinism, spaces, the ego's bicycle, pedestrians, termination, config errors."""

import math

import gymnasium as gym
import numpy as np
import pytest

from selfevo_lite.config import UserError
from selfevo_lite.kinematics import ACCEL_MAX_MPS2, STEER_MAX_RAD, WHEELBASE_M, bicycle_rollout, bicycle_step
from selfevo_lite.scene import Scene
from selfevo_lite.sim.env import MixedTrafficEnv
from selfevo_lite.sim.env_config import EnvConfig, env_variant
from selfevo_lite.sim.road_users import Pedestrian, TrafficVehicle
from selfevo_lite.sim.rule_driver import RuleDriver, drive_rule_episode
from selfevo_lite.train_config import book_env_config, variant_env_config

ID = "selfevo_lite/MixedTraffic-v0"
QUIET = dict(vehicles_count=0, pedestrians_count=0)
CLOSE_SEED = 1023
"""A calibrated episode (evaluation seed) with a close step-out."""
HARD_SEEDS = (1023, 1092)
"""Calibrated evaluation seeds on which the rule driver at 12 m/s hits a close pedestrian."""


def _rollout(seed, n=120, config=None):
    """The rule driver's episode ``seed`` (at most ``n`` decisions) as one array: observations, rewards, x, y, speed."""
    env = gym.make(ID, config=config) if config is not None else gym.make(ID)
    obs, _ = env.reset(seed=seed)
    drv = RuleDriver()
    out = [obs]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(drv.act(env.unwrapped.scene()))
        out += [obs, np.array([r, info["x"], info["y"], info["speed"]])]
        if term or trunc:
            break
    return np.concatenate(out)


def test_registered_and_seeded_determinism():
    assert ID in gym.registry and gym.registry[ID].entry_point == "selfevo_lite.sim.env:MixedTrafficEnv"
    a, b, c = _rollout(7), _rollout(7), _rollout(8)
    assert np.array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_spaces_obs_and_info():
    env = gym.make(ID)
    obs, info = env.reset(seed=1)
    assert isinstance(env.unwrapped, MixedTrafficEnv)
    assert env.observation_space.shape == (259,) and env.action_space.shape == (2,)
    assert obs.dtype == np.float32 and obs.shape == (259,)
    for _ in range(60):
        obs, r, term, trunc, info = env.step(env.action_space.sample() * 0.2)
        assert obs.dtype == np.float32 and obs.shape == (259,)
        assert np.all(obs >= 0.0) and np.all(obs <= 1.0)
        if term or trunc:
            break
    for k in ("rewards", "crashed", "arrived", "speed", "x", "y", "off_road", "collided_with"):
        assert k in info
    assert set(info["rewards"]) == {"r_d", "r_v", "r_c", "r_s", "total"}


def test_scene_view():
    env = gym.make(ID, config=dict(obstacles=[dict(x=200.0, y=0.0, length=3.0, width=1.5, heading=0.1)]))
    env.reset(seed=2)
    sc = env.unwrapped.scene()
    assert isinstance(sc, Scene)
    assert sc.l_min == pytest.approx(-2.0) and sc.l_max == pytest.approx(10.0) and sc.l_min < sc.l_max
    assert sc.lane_centers == (0.0, 4.0, 8.0) and sc.road_length == 430.0 and sc.v_max == 20.0
    assert {p.kind for p in sc.participants} == {"vehicle", "pedestrian", "obstacle"}
    ob = [p for p in sc.participants if p.kind == "obstacle"][0]
    assert (ob.x, ob.y, ob.length, ob.width, ob.heading, ob.speed) == (200.0, 0.0, 3.0, 1.5, 0.1, 0.0)
    assert sc.ego.wheelbase == WHEELBASE_M and sc.ego.length == 5.0
    assert len({p.id for p in sc.participants}) == len(sc.participants)


def test_bicycle_step_equations():
    z = bicycle_step([1.0, 2.0, 0.3], [10.0, 0.1], 0.1, 2.5)
    assert z == pytest.approx([1 + math.cos(0.3), 2 + math.sin(0.3), 0.3 + math.tan(0.1) / 2.5])
    batch = bicycle_step(np.zeros((4, 3)), np.array([[1.0, 0.0]] * 4), 0.1)
    assert batch.shape == (4, 3) and np.allclose(batch[:, 0], 0.1)
    with pytest.raises(ValueError):
        bicycle_step([0, 0], [1, 0])


def test_ego_integrates_exactly_the_bicycle_in_both_modes():
    env = gym.make(ID, config=dict(QUIET, decision_steps=4))
    u = env.unwrapped
    env.reset(seed=3)
    e = u.vehicle
    z0 = np.array([e.position[0], e.position[1], e.heading])
    ctrl = np.array([[8.0, 0.05], [8.5, 0.02], [9.0, -0.03], [9.0, 0.0]])
    _, _, _, _, info = u.step_controls(ctrl)
    want = bicycle_rollout(z0, ctrl, 0.1, WHEELBASE_M)[-1]
    assert [e.position[0], e.position[1], e.heading] == pytest.approx(list(want), abs=1e-12)
    assert info["speed"] == 9.0 and info["time_s"] == pytest.approx(0.4)
    # accel/steer mode: x uses v_i, then v_{i+1} = v_i + a T
    env.reset(seed=3)
    e = u.vehicle  # reset builds a new ego
    z, v = np.array([e.position[0], e.position[1], e.heading]), e.speed
    env.step(np.array([0.4, -0.5]))
    for _ in range(4):
        z = bicycle_step(z, [v, -0.5 * STEER_MAX_RAD], 0.1)
        v += 0.4 * ACCEL_MAX_MPS2 * 0.1
    assert [e.position[0], e.position[1], e.heading] == pytest.approx(list(z), abs=1e-12)
    assert e.speed == pytest.approx(v)
    # clipping: speed in [0, v_max], steering to ±STEER_MAX_RAD; k = 1 row accepted
    u.step_controls(np.array([[99.0, 3.0]]))
    assert e.speed == 20.0 and e.steering == STEER_MAX_RAD
    with pytest.raises(ValueError, match="controls"):
        u.step_controls(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([np.nan, 0.0]))


def test_pedestrian_crosses_and_traffic_brakes_for_it():
    env = gym.make(ID, config=dict(vehicles_count=0, pedestrians_count=1, pedestrian_start_window_s=(0.0, 0.0),
                                   pedestrian_speed_range_mps=(2.0, 2.0), ego_initial_speed_range_mps=(0.0, 0.0)))
    u = env.unwrapped
    env.reset(seed=5)
    (ped,) = u.pedestrians()
    assert ped in u.road.vehicles and isinstance(ped, Pedestrian)
    y0 = ped.position[1]
    assert y0 < u.l_min or y0 > u.l_max
    states = set()
    for _ in range(120):  # the ego stands still, far away: the pedestrian walks kerb to kerb (15 m at 2 m/s)
        env.unwrapped.step_controls(np.array([[0.0, 0.0]]))
        states.add(ped.state)
    assert states >= {"crossing", "done"} and ped.state == "done"
    assert (ped.position[1] - u.l_max) * (y0 - u.l_max) < 0 or (ped.position[1] - u.l_min) * (y0 - u.l_min) < 0
    # an IDM vehicle heading for a pedestrian standing in its lane sees it as its leader and stops short
    env.reset(seed=5)
    (ped,) = u.pedestrians()
    ped.position = np.array([150.0, 8.0]); ped.state = "crossing"; ped.walk_speed = ped.speed = 1e-3
    car = TrafficVehicle(u.road, [100.0, 8.0], 0.0, 10.0, target_lane_index=("a", "b", 2), target_speed=10.0)
    car.sl_id, car.enable_lane_change = 99, False
    u.road.vehicles.append(car)
    assert u.road.neighbour_vehicles(car)[0] is ped
    for _ in range(150):
        u.step_controls(np.array([[0.0, 0.0]]))
    assert car.speed < 0.1 and car.position[0] + car.LENGTH / 2 < 150.0 - 0.3


def test_pedestrian_gate_keeps_stopping_distance():
    """Normal mode: a pedestrian steps out only while every vehicle is beyond v²/(2b) + margin."""
    env = gym.make(ID, config=dict(pedestrians_count=4, pedestrian_start_window_s=(0.0, 20.0)))
    u = env.unwrapped
    b, margin = 3.0, 10.0
    for seed in range(2):
        env.reset(seed=seed)
        drv = RuleDriver()
        waiting = {p: True for p in u.pedestrians()}
        for _ in range(300):
            before = {p: p.state for p in waiting}
            _, _, term, trunc, _ = env.step(drv.act(u.scene()))
            for p, st in before.items():
                if st == "waiting" and p.state != "waiting":
                    for v in u.road.vehicles:
                        if isinstance(v, Pedestrian):
                            continue
                        # positions moved one step since the gate check: allow one step of travel (v·0.1 s)
                        gap = p.position[0] - p.LENGTH / 2 - (v.position[0] + v.LENGTH / 2) + v.speed * 0.1
                        assert gap < -(v.LENGTH + p.LENGTH) or gap > v.speed ** 2 / (2 * b) + margin - 1e-6
            if term or trunc:
                break


def test_collision_with_pedestrian_terminates_with_r_c():
    env = gym.make(ID, config=dict(vehicles_count=0, pedestrians_count=1, ego_lane=1))
    u = env.unwrapped
    env.reset(seed=0)
    (ped,) = u.pedestrians()
    ped.position = np.array([u.vehicle.position[0] + 12.0, 4.0])
    ped.state, ped.speed = "crossing", 0.5
    sc = u.scene()
    assert [p.kind for p in sc.participants] == ["pedestrian"]
    for _ in range(40):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0]))
        if term:
            break
    assert term and not trunc and info["crashed"] and info["collided_with"] == "pedestrian"
    assert info["rewards"]["r_c"] == -5.0 and r == pytest.approx(info["rewards"]["total"]) and r < 0


def test_obstacle_collision_offroad_arrival_and_time_limit():
    env = gym.make(ID, config=dict(QUIET, ego_lane=0, obstacles=[dict(x=40.0, y=0.0, length=2.0, width=2.0)]))
    env.reset(seed=0)
    for _ in range(50):
        _, _, term, _, info = env.step(np.array([0.5, 0.0]))
        if term:
            break
    assert info["crashed"] and info["collided_with"] == "obstacle" and info["rewards"]["r_c"] == -5.0
    # leaving the road
    env = gym.make(ID, config=dict(QUIET, ego_lane=0))
    env.reset(seed=0)
    for _ in range(50):
        _, _, term, _, info = env.step(np.array([0.0, -1.0]))
        if term:
            break
    assert term and info["off_road"] and info["crashed"] and info["rewards"]["r_c"] == -5.0
    # arrival: the ego's front passes the destination
    env = gym.make(ID, config=dict(QUIET, road_length_m=60.0))
    env.reset(seed=0)
    for _ in range(100):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0]))
        if term:
            break
    assert term and info["arrived"] and not info["crashed"] and info["rewards"]["r_s"] == 10.0
    assert info["x"] + 2.5 >= 60.0
    # time limit → truncated, not terminated
    env = gym.make(ID, config=dict(QUIET, duration_s=1.0, decision_steps=2))
    env.reset(seed=0)
    flags = [env.step(np.array([0.0, 0.0]))[2:4] for _ in range(5)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


@pytest.mark.parametrize("bad, key", [
    ({"lanes_count": -1}, "lanes_count"),
    ({"lanes_count": 2.5}, "lanes_count"),
    ({"road_length_m": 0}, "road_length_m"),
    ({"lane_width_m": -4}, "lane_width_m"),
    ({"no_such_key": 1}, "no_such_key"),
    ({"decision_steps": 0}, "decision_steps"),
    ({"pedestrians_count": -2}, "pedestrians_count"),
    ({"pedestrian_speed_range_mps": (2.0, 0.5)}, "pedestrian_speed_range_mps"),
    ({"obstacles": [{"x": 1.0}]}, "obstacles"),
    ({"simulation_frequency": 15}, "simulation_frequency"),
    ({"ego_lane": 3}, "ego_lane"),
    ({"v_max_mps": 0.0}, "v_max_mps"),
])
def test_bad_config_raises_value_error_naming_the_key(bad, key):
    with pytest.raises(ValueError, match=key):
        MixedTrafficEnv(bad)


def test_zero_pedestrians_and_reset_options_config():
    env = gym.make(ID, config={"pedestrians_count": 0})
    env.reset(seed=0)
    assert env.unwrapped.pedestrians() == []
    env.reset(seed=0, options={"config": {"pedestrians_count": 2}})
    assert len(env.unwrapped.pedestrians()) == 2


def test_rule_driver_two_seeds_collision_free_and_arrives():
    env = gym.make(ID)
    for seed in (0, 1):
        r = drive_rule_episode(env, seed=seed)
        assert not r["crashed"] and r["arrived"], (seed, r["collided_with"])
        assert r["rewards"][-1]["r_s"] == 10.0
    drv = RuleDriver()
    env.reset(seed=0)
    ctrl = drv.controls(env.unwrapped.scene(), k=3)
    assert ctrl.shape == (3, 2) and np.all(ctrl[:, 0] >= 0)
    a = drv.act(env.unwrapped.scene())
    assert a.shape == (2,) and np.all(np.abs(a) <= 1)


def test_sudden_pedestrians_step_out_close_to_the_ego():
    env = gym.make(ID, config=dict(vehicles_count=0, pedestrians_count=1, sudden_pedestrians=True, decision_steps=2))
    u = env.unwrapped
    assert u.config["decision_steps"] == 2  # other modules read the decision period from env.config
    gaps = []
    for seed in range(3):
        env.reset(seed=seed)
        (p,) = u.pedestrians()
        for _ in range(1000):
            before = p.state
            _, _, term, trunc, _ = env.step(np.array([0.0, 0.0]))
            if before == "waiting" and p.state == "crossing":
                e = u.vehicle
                gaps.append((p.position[0] - p.LENGTH / 2 - (e.position[0] + e.LENGTH / 2), e.speed))
            if term or trunc:
                break
    assert len(gaps) == 3
    for g, v in gaps:  # triggered 10–35 m ahead of the ego (checked up to one decision = 2 × 0.1 s earlier)
        assert 10.0 - 2 * 0.1 * v - 1e-9 <= g <= 35.0 + 1e-9


def test_step_control_fn_is_step_controls_in_closed_loop():
    """A control function that returns the same rows as a fixed (k, 2) array gives the same step (state,
    observation, reward, info); it is called once per sim step with that moment's scene; bad rows raise."""
    ctrl = np.array([[8.0, 0.05], [8.5, 0.02], [9.0, -0.03], [9.0, 0.0]])
    env_a, env_b = (gym.make(ID, config=dict(decision_steps=4)) for _ in range(2))
    env_a.reset(seed=5)
    env_b.reset(seed=5)
    seen = []

    def fn(i, scene):
        seen.append((i, scene.time_s, scene.ego.x))
        return ctrl[i]

    out_a = env_a.unwrapped.step_controls(ctrl)
    out_b = env_b.unwrapped.step_control_fn(fn, 4)
    np.testing.assert_array_equal(out_a[0], out_b[0])
    assert out_a[1:4] == out_b[1:4] and out_a[4]["x"] == out_b[4]["x"]
    assert [s[0] for s in seen] == [0, 1, 2, 3]
    assert [s[1] for s in seen] == pytest.approx([0.0, 0.1, 0.2, 0.3])
    assert len({s[2] for s in seen}) == 4  # each call saw the ego where it was then (no stale scene)
    with pytest.raises(ValueError, match="control_fn"):
        env_b.unwrapped.step_control_fn(lambda i, sc: [np.nan, 0.0], 2)
    with pytest.raises(ValueError, match="k must be"):
        env_b.unwrapped.step_control_fn(fn, 0)


# ------------------------------------------------------------------------------- the env variants
def _variant_rollout(variant, seed, n=60):
    return _rollout(seed, n, config=variant_env_config(variant))


def test_env_variants_valid_named_and_deterministic():
    defaults = EnvConfig()
    gated, cal = env_variant("gated"), env_variant("calibrated")
    assert gated.keys() == cal.keys() and all(getattr(defaults, k) == v for k, v in gated.items())
    assert EnvConfig(**cal).pedestrian_close_share > 0  # the calibrated variant has close step-outs
    # the book trains and evaluates in the calibrated scenario
    assert variant_env_config("calibrated") == book_env_config() == {**book_env_config(), **cal}
    with pytest.raises(UserError, match="'hard'.*calibrated.*gated"):
        env_variant("hard")
    a, b, c = _variant_rollout("calibrated", 4), _variant_rollout("calibrated", 4), _variant_rollout("calibrated", 5)
    assert np.array_equal(a, b) and (a.shape != c.shape or not np.array_equal(a, c))
    # the calibrated variant is the book's env: the same episode
    assert np.array_equal(_variant_rollout("calibrated", 4), _rollout(4, 60, book_env_config()))


@pytest.mark.parametrize("bad", [dict(pedestrian_close_share=1.5), dict(pedestrian_cautious_speed_mps=0.0),
                                 dict(pedestrian_close_reaction_s=-0.1), dict(pedestrian_close_decel_mps2=-1.0)])
def test_close_step_out_config_checked(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        MixedTrafficEnv(bad)


def _step_outs(cfg, seed, driver):
    """(pedestrian, ego gap m, ego speed m/s) of every step-out of a seeded episode, and its last info."""
    env = gym.make(ID, config=cfg)
    u = env.unwrapped
    env.reset(seed=seed)
    driver.reset()
    while True:
        _, _, term, trunc, info = env.step(driver.act(u.scene()))
        if term or trunc:
            break
    return [(p, p.ego_gap_at_step_out_m, p.ego_speed_at_step_out_mps) for p in u.pedestrians()
            if p.ego_gap_at_step_out_m is not None], info, u.env_cfg


def test_calibrated_episode_has_a_close_step_out_the_gate_forbids():
    """The property that makes the variant hard: a pedestrian steps out inside the ego's comfortable
    stopping distance v²/(2b) + margin (the gated variant's gate), yet never closer than d_min."""
    outs, _, cfg = _step_outs(variant_env_config("calibrated"), CLOSE_SEED, RuleDriver())
    close = [(g, v) for p, g, v in outs if p.close and g > 0]
    assert close
    b, margin = cfg.pedestrian_brake_decel_mps2, cfg.pedestrian_margin_m
    assert any(g < v * v / (2 * b) + margin for g, v in close)
    assert all(g >= cfg.close_step_out_min_m - 1e-9 for g, v in close)
    gated_outs, _, _ = _step_outs(variant_env_config("gated"), CLOSE_SEED, RuleDriver())
    assert gated_outs and not any(p.close for p, _, _ in gated_outs)


def test_calibrated_is_fair_the_cautious_driver_stops():
    """On seeds where the rule driver (12 m/s) hits a close pedestrian, the cautious one (v_c) does not."""
    cfg = variant_env_config("calibrated")
    v_c = EnvConfig(**cfg).pedestrian_cautious_speed_mps
    hits = 0
    for seed in HARD_SEEDS:
        _, info, _ = _step_outs(cfg, seed, RuleDriver())
        hits += info["crashed"] and info["collided_with"] == "pedestrian"
        # the info says which pedestrian: one of the close step-outs
        assert info["collided_close_step_out"] is (info["crashed"] and info["collided_with"] == "pedestrian")
        _, info, _ = _step_outs(cfg, seed, RuleDriver(target_speed_mps=v_c))
        assert not info["crashed"], (seed, info["collided_with"])
    assert hits >= 1


def _ped_walks_into(config, ego_speed, side):
    """One pedestrian walking at 1.5 m/s into the ego's ``side`` ('front' or 'rear' half) from the left
    while the ego holds ``ego_speed`` straight on; returns the env's last info."""
    env = gym.make(ID, config=dict(config, vehicles_count=0, pedestrians_count=1, ego_lane=1,
                                   ego_initial_speed_range_mps=(ego_speed, ego_speed)))
    u = env.unwrapped
    env.reset(seed=0)
    (ped,) = u.pedestrians()
    e = u.vehicle
    dx = 1.5 if side == "front" else -1.5
    ped.position = np.array([e.position[0] + dx + ego_speed * 1.0, e.position[1] - 3.0])
    ped.heading, ped.state, ped.walk_speed, ped.speed, ped.y_target = math.pi / 2, "crossing", 1.5, 1.5, 20.0
    info = {}
    for _ in range(40):
        _, _, term, _, info = env.step(np.array([0.0, 0.0]))
        if term:
            break
    return info


@pytest.mark.parametrize("speed, side, counted", [(0.0, "front", False), (0.0, "rear", False),
                                                  (4.0, "rear", False), (4.0, "front", True)])
def test_at_fault_only_counts_what_the_ego_drives_into(speed, side, counted):
    """pedestrian_at_fault_only: a touch counts only when the ego moves and she is ahead of its centre;
    with the default every touch counts."""
    info = _ped_walks_into({"pedestrian_at_fault_only": True}, speed, side)
    assert bool(info["crashed"]) is counted
    assert info["collided_close_step_out"] is False  # a gated pedestrian, not a close step-out
    assert _ped_walks_into({}, speed, side)["crashed"] and env_variant("calibrated")["pedestrian_at_fault_only"]


def test_steer_rate_limit_on_direct_control():
    """steer_rate_max_radps: δ_f follows the command at r·T per 0.1 s step; without it δ_f jumps."""
    env = gym.make(ID, config=dict(QUIET, decision_steps=5, steer_rate_max_radps=0.6))
    u = env.unwrapped
    env.reset(seed=3)
    env.step(np.array([0.0, 1.0]))
    assert u.vehicle.steering == pytest.approx(5 * 0.06)
    env.step(np.array([0.0, -1.0]))
    assert u.vehicle.steering == pytest.approx(0.0, abs=1e-12)
    u.step_controls(np.array([[8.0, 0.4]]))  # the RHO's inputs are not limited here
    assert u.vehicle.steering == pytest.approx(0.4)
    free = gym.make(ID, config=dict(QUIET, decision_steps=5))
    free.reset(seed=3)
    free.step(np.array([0.0, 1.0]))
    assert free.unwrapped.vehicle.steering == pytest.approx(STEER_MAX_RAD)
    with pytest.raises(ValueError, match="steer_rate_max_radps"):
        MixedTrafficEnv(dict(steer_rate_max_radps=0.0))


def test_direct_steer_range():
    """direct_steer_max_rad: a[1] = ±1 ↦ ± that angle on step(); the RHO's controls keep the full range."""
    env = gym.make(ID, config=dict(QUIET, direct_steer_max_rad=0.1))
    u = env.unwrapped
    env.reset(seed=3)
    env.step(np.array([0.0, -0.5]))
    assert u.vehicle.steering == pytest.approx(-0.05)
    u.step_controls(np.array([[8.0, 0.4]]))
    assert u.vehicle.steering == pytest.approx(0.4)
    with pytest.raises(ValueError, match="direct_steer_max_rad"):
        MixedTrafficEnv(dict(direct_steer_max_rad=-1.0))
