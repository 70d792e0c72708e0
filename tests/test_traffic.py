"""TrafficRoad's per-step neighbour queries give exactly highway-env's neighbours and trajectories."""

import gymnasium as gym
import numpy as np
import pytest
from highway_env.road.lane import SineLane, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Landmark, Obstacle

import selfevo_lite  # noqa: F401
from selfevo_lite.sim.env import ENV_ID
from selfevo_lite.sim.road_users import Pedestrian, TrafficVehicle
from selfevo_lite.sim.rule_driver import RuleDriver
from selfevo_lite.sim.scenarios import ScenarioEnv
from selfevo_lite.sim.traffic import TrafficRoad
from selfevo_lite.train_config import variant_env_config


def _state(road) -> np.ndarray:
    """Every vehicle's [x, y, heading, speed] and (for traffic) its lane and target lane ids, shape (n, 6)."""
    rows = []
    for v in road.vehicles:
        tl = getattr(v, "target_lane_index", None)
        rows.append([*v.position, v.heading, v.speed, v.lane_index[2], -1 if tl is None else tl[2]])
    return np.array(rows, dtype=float)


def _probe(road, seen: list) -> None:
    """Compare both queries, during ``road.act``, for every entity and every lane (and its own lane)."""
    lanes = [None] + [("a", "b", i) for i in range(len(road.network.graph["a"]["b"]))]
    for v in road.vehicles + road.objects:
        for li in lanes:
            if li is None and not getattr(v, "lane_index", None):
                continue
            fast = TrafficRoad.neighbour_vehicles(road, v, li)
            ref = Road.neighbour_vehicles(road, v, li)
            assert fast[0] is ref[0] and fast[1] is ref[1], (li, v, fast, ref)
            seen.append(fast)


def _drive(fast: bool, seed: int, n: int, controls=None, config=None, probe=None, env_cls=None):
    """States after every sim step of a seeded episode (rule driver, or scripted [accel, steer] actions)."""
    cfg = dict(config or {}, fast_neighbours=fast)
    env = env_cls(cfg) if env_cls else gym.make(ENV_ID, config=cfg).unwrapped
    env.reset(seed=seed)
    assert isinstance(env.road, TrafficRoad) and env.road.fast_neighbours is fast
    drv = RuleDriver()
    states, changed, crossing = [_state(env.road)], False, False
    for t in range(n):
        if probe is not None:
            ego = env.vehicle
            ego.act = lambda action=None, road=env.road: _probe(road, probe)
        a = drv.act(env.scene()) if controls is None else controls(t, env)
        _, _, term, trunc, _ = env.step(a)
        states.append(_state(env.road))
        changed |= any(isinstance(v, TrafficVehicle) and v.lane_index != v.target_lane_index for v in env.road.vehicles)
        crossing |= any(isinstance(v, Pedestrian) and v.state == "crossing" and env.l_min < v.position[1] < env.l_max
                        for v in env.road.vehicles)
        if term or trunc:
            break
    return states, changed, crossing


def _same(a, b) -> bool:
    return len(a) == len(b) and all(x.shape == y.shape and np.array_equal(x, y) for x, y in zip(a, b))


def _weave(t: int, env) -> np.ndarray:
    """Scripted ego: a lane-keeping controller whose target lane cycles 2, 1, 0, 1 every 40 decisions."""
    ego = env.vehicle
    y_t = (2, 1, 0, 1)[(t // 40) % 4] * env.env_cfg.lane_width_m
    steer = np.clip(0.04 * (y_t - ego.position[1]) - 0.8 * ego.heading, -0.3, 0.3)
    return np.array([0.2 if ego.speed < 10.0 else 0.0, steer], dtype=np.float32)


@pytest.mark.parametrize("seed", [0, 3, 11])
def test_rule_driver_episodes_bit_identical(seed):
    fast, changed, crossing = _drive(True, seed, 260, config=dict(pedestrian_start_window_s=(0.0, 8.0)))
    slow, _, _ = _drive(False, seed, 260, config=dict(pedestrian_start_window_s=(0.0, 8.0)))
    assert len(fast) > 100 and _same(fast, slow)
    assert changed and crossing  # the episodes contain MOBIL lane changes and pedestrians on the road


@pytest.mark.parametrize("seed", [1023, 1092])
def test_calibrated_variant_episodes_bit_identical(seed):
    """The same equality in the calibrated variant (close step-outs: traffic brakes for pedestrians in its lane)."""
    cfg = variant_env_config("calibrated")
    fast, changed, crossing = _drive(True, seed, 200, config=cfg)
    slow, _, _ = _drive(False, seed, 200, config=cfg)
    assert len(fast) > 10 and _same(fast, slow)  # (decisions of 0.5 s: a short episode is still 50+ sim steps)
    assert crossing


def test_scripted_ego_lane_changes_and_dense_traffic_bit_identical():
    cfg = dict(vehicles_count=20, ego_lane=1, pedestrian_start_window_s=(0.0, 5.0), decision_steps=2,
               obstacles=[dict(x=260.0, y=8.0, length=4.0, width=2.0)])
    fast, changed, crossing = _drive(True, 5, 150, controls=_weave, config=cfg)
    slow, _, _ = _drive(False, 5, 150, controls=_weave, config=cfg)
    assert _same(fast, slow) and changed and crossing
    ego_lanes = {int(s[0, 4]) for s in fast}
    assert len(ego_lanes) >= 2  # the ego changed lanes


def test_cut_in_scenario_bit_identical():
    cut = dict(scripted={"pedestrians": [dict(x_m=200.0, side="left", speed_mps=1.2)],
                         "cut_in": dict(activate_x_m=60.0)}, vehicles_count=10)
    fast, _, _ = _drive(True, 2, 200, config=cut, env_cls=ScenarioEnv)
    slow, _, _ = _drive(False, 2, 200, config=cut, env_cls=ScenarioEnv)
    assert _same(fast, slow)
    assert max(len(s) for s in fast) > len(fast[0])  # the cut-in vehicle appeared


def test_neighbours_equal_on_recorded_scenes():
    seen: list = []
    for seed in (1, 7):
        _drive(True, seed, 120, config=dict(vehicles_count=16, pedestrian_start_window_s=(0.0, 4.0)), probe=seen)
    assert len(seen) > 5000
    assert sum(f is not None for f, _ in seen) > 1000 and sum(r is not None for _, r in seen) > 1000


def _hand_road(network) -> TrafficRoad:
    return TrafficRoad(network=network, np_random=np.random.RandomState(0))


def _straight_net(n=3, w=4.0, length=580.0) -> RoadNetwork:
    net = RoadNetwork()
    for i in range(n):
        net.add_lane("a", "b", StraightLane([0.0, i * w], [length, i * w], width=w))
    return net


def _check_all(road, extra_lanes=()) -> int:
    """Both queries for every entity on every lane of the network, inside ``act``; the count compared."""
    lanes = [li for li in road.network.lanes_dict()] + list(extra_lanes)
    count = [0]

    def probe(action=None):
        for v in road.vehicles + road.objects:
            for li in lanes + [None]:
                if li is None and not getattr(v, "lane_index", None):
                    continue
                fast = road.neighbour_vehicles(v, li)
                ref = Road.neighbour_vehicles(road, v, li)
                assert fast[0] is ref[0] and fast[1] is ref[1], (li, v.position, fast, ref)
                count[0] += 1

    first = road.vehicles[0]
    first.act = probe
    road.act()
    return count[0]


def test_ties_edges_objects_and_landmarks():
    road = _hand_road(_straight_net())
    xs = [50.0, 50.0, 50.0, 80.0, 80.0, -5.0, -5.000001, 584.999, 585.0, 0.0, -0.0]
    ys = [0.0, 0.0, 0.0, 4.0, 4.0, 0.0, 0.0, 8.0, 8.0, 3.0, 1.0]
    for x, y in zip(xs, ys):
        road.vehicles.append(Vehicle(road, [x, y], 0.0, 5.0))
    for y in (-3.0, -3.0000001, 11.0, 2.0 + 1e-12, 6.0):  # the 1 m on-lane margin's edges (|lat| <= w/2 + 1)
        road.vehicles.append(Vehicle(road, [120.0, y], 0.0, 5.0))
    road.objects.append(Obstacle(road, [50.0, 0.0]))
    road.objects.append(Obstacle(road, [80.0, 4.0]))
    road.objects.append(Landmark(road, [60.0, 0.0]))
    assert _check_all(road) == 4 * 19  # 16 vehicles, 2 obstacles, 1 landmark; 3 lanes + their own


def test_random_crowded_scenes_and_other_lane_shapes():
    rng = np.random.default_rng(0)
    net = _straight_net()
    net.add_lane("b", "c", StraightLane([580.0, 0.0], [800.0, 40.0], width=4.0))  # oblique: highway-env's own path
    net.add_lane("c", "d", SineLane([0.0, 20.0], [400.0, 20.0], 2.0, 0.05, 0.0, width=4.0))
    total = 0
    for _ in range(30):
        road = _hand_road(net)
        for _k in range(int(rng.integers(2, 25))):
            x = float(rng.choice([rng.uniform(-10, 600), rng.integers(0, 8) * 10.0]))
            y = float(rng.choice([rng.uniform(-4, 25), rng.integers(0, 3) * 4.0]))
            road.vehicles.append(Vehicle(road, [x, y], float(rng.uniform(-0.3, 0.3)), 5.0))
        if rng.random() < 0.5:
            road.objects.append(Obstacle(road, [float(rng.uniform(0, 580)), float(rng.integers(0, 3) * 4.0)]))
        total += _check_all(road)
    assert total > 2000


def test_switch_and_cost():
    """fast_neighbours=False is highway-env's scan; True projects each entity about once per lane and step."""
    calls = {}
    orig = StraightLane.local_coordinates

    def counting(self, position):
        calls["n"] = calls.get("n", 0) + 1
        return orig(self, position)

    for fast in (True, False):
        env = gym.make(ENV_ID, config=dict(fast_neighbours=fast, vehicles_count=14)).unwrapped
        env.reset(seed=4)
        calls["n"] = 0
        StraightLane.local_coordinates = counting
        try:
            for _ in range(20):
                env.step(np.array([0.1, 0.0], dtype=np.float32))
        finally:
            StraightLane.local_coordinates = orig
        calls[fast] = calls["n"]
    assert calls[True] * 3 < calls[False]
    with pytest.raises(ValueError, match="fast_neighbours"):
        gym.make(ENV_ID, config=dict(fast_neighbours=1))
