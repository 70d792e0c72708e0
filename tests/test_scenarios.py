"""Chapter 7 scenarios: deterministic construction, the events really happen, the methods drive the course,
and a crash report says what was hit (the recorded episodes' tests are in ``test_episode_log.py``)."""

import json
import warnings

import numpy as np
import pytest

from selfevo_lite.agents import make_env
from selfevo_lite.sim import scenarios
from selfevo_lite.study.episode_log import record_episode
from selfevo_lite.study.evaluation import run_episode
from selfevo_lite.study.stats import summarise


def drive_constant(env, v=8.0, ghost=False, max_steps=2000):
    """Drive the bare ScenarioEnv at constant speed, straight (lane keeping without steering)."""
    env.reset(seed=env._test_seed)
    if ghost:
        env.vehicle.collidable = False
    info = {}
    for _ in range(max_steps):
        _, _, term, trunc, info = env.step_controls([[v, 0.0]])
        if term or trunc:
            break
    return info


def make(seed=0, **cfg):
    env = scenarios.ScenarioEnv(cfg, scenario="real_vehicle_test")
    env._test_seed = seed
    return env


# ------------------------------------------------------------------------------------------ construction
def test_scenario_configs_are_deterministic_and_seeded():
    a, b = scenarios.real_vehicle_test(3), scenarios.real_vehicle_test(3)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    c = scenarios.real_vehicle_test(4)
    assert a["obstacles"][0]["x"] != c["obstacles"][0]["x"]
    n0, n1 = scenarios.real_vehicle_test(0, jitter=False), scenarios.real_vehicle_test(99, jitter=False)
    assert n0 == n1
    assert n0["obstacles"][0]["x"] == 100.0 and n0["scripted"]["pedestrians"][0]["x_m"] == 200.0
    assert n0["road_length_m"] == 430.0
    for s in range(20):  # jitter stays inside the documented ranges
        cfg = scenarios.real_vehicle_test(s)
        assert 95.0 <= cfg["obstacles"][0]["x"] <= 105.0
        assert 195.0 <= cfg["scripted"]["pedestrians"][0]["x_m"] <= 205.0
        assert 245.0 <= cfg["scripted"]["cut_in"]["activate_x_m"] <= 255.0
    assert set(scenarios.SCENARIOS) == {"real_vehicle_test", "mixed_traffic"}


def test_same_seed_same_episode_different_seed_different():
    e1, e2, e3 = make(5), make(5), make(6)
    for e in (e1, e2, e3):
        drive_constant(e, ghost=True)
    assert json.dumps(e1.frames) == json.dumps(e2.frames)
    assert e1.events == e2.events
    assert json.dumps(e1.frames) != json.dumps(e3.frames)
    # reset(seed) re-derives the scenario from the seed: same env object, seed 5 again == e1
    e3._test_seed = 5
    drive_constant(e3, ghost=True)
    assert json.dumps(e3.frames) == json.dumps(e1.frames)


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="scenario"):
        make_env("rule", scenario="no_such_scenario")
    with pytest.raises(ValueError, match="scripted"):
        scenarios.ScenarioEnv({"scripted": {"pedestrian": []}})
    with pytest.raises(ValueError, match="speed_mps"):
        scenarios.ScenarioEnv({"scripted": {"pedestrians": [{"x_m": 50.0, "speed_mps": -1.0}]}})
    with pytest.raises(ValueError, match="side"):
        scenarios.ScenarioEnv({"scripted": {"cut_in": {"side": "up"}}})
    with pytest.raises(ValueError, match="road_length_m"):
        scenarios.ScenarioEnv({"road_length_m": 100.0, "scripted": {"pedestrians": [{"x_m": 150.0}]}})


# ------------------------------------------------------------------------------------------ the events
def _lane_band(env, lane):
    w = env.env_cfg.lane_width_m
    return lane * w - w / 2, lane * w + w / 2


def test_obstacle_intrudes_diagonally_into_the_ego_lane():
    for seed in (0, 1, 2):
        env = make(seed)
        env.reset(seed=seed)
        obs = [p for p in env.scene().participants if p.kind == "obstacle"]
        assert len(obs) == 1
        o = obs[0]
        lo, hi = _lane_band(env, env.env_cfg.ego_lane)
        ys = [c[1] for c in o.corners()]
        assert abs(o.heading) > 0.25, "not diagonal"
        assert min(ys) < hi - 1.0, f"intrudes only {hi - min(ys):.2f} m into the ego's lane"
        assert max(ys) > hi, "should stand mostly in the next lane"
        assert lo < min(ys), "should not block the whole lane"


def test_non_reacting_ego_hits_the_obstacle_then_the_pedestrian():
    info = drive_constant(make(0))
    assert info["crashed"] and info["collided_with"] == "obstacle"
    info = drive_constant(make(0, ego_lane=0))  # a lane clear of the obstacle: the pedestrian is next
    assert info["crashed"] and info["collided_with"] == "pedestrian"


def test_pedestrian_steps_out_suddenly_and_crosses_the_ego_path():
    for seed in (0, 1):
        env = make(seed)
        drive_constant(env, ghost=True)
        out = [e for e in env.events if e["kind"] == "pedestrian_steps_out"]
        assert len(out) == 1
        t_out, x_p = out[0]["t"], out[0]["x"]
        f_out = next(f for f in env.frames if f["t"] >= t_out)
        gap = x_p - (f_out["ego"]["x"] + 2.5)
        assert 5.0 < gap < 60.0, f"steps out {gap:.1f} m ahead of the ego's front"
        # when the (non-reacting) ego's front reaches the crossing, she is inside its lane
        lo, hi = _lane_band(env, 1)
        f_hit = next(f for f in env.frames if f["ego"]["x"] + 2.5 >= x_p - 0.3)
        ped = next(p for p in f_hit["parts"] if p[1] == "pedestrian")
        assert ped[3] + 0.3 > lo and ped[3] - 0.3 < hi, f"pedestrian at y={ped[3]:.2f}, lane [{lo}, {hi}]"
        assert any(e["kind"] == "pedestrian_in_ego_lane" for e in env.events)
        # and she crosses the whole road
        last = next(p for p in env.frames[-1]["parts"] if p[1] == "pedestrian")
        assert last[8] == "done" and last[3] > env.l_max


def test_cut_in_vehicle_changes_into_the_ego_lane_ahead_of_it():
    for seed in (0, 3):
        env = make(seed)
        drive_constant(env, ghost=True)
        kinds = [e["kind"] for e in env.events]
        assert kinds.index("cut_in_appears") < kinds.index("cut_in_start") < kinds.index("cut_in_done")
        cid = next(e["id"] for e in env.events if e["kind"] == "cut_in_appears")
        lanes_ahead = []
        for f in env.frames:
            p = next((p for p in f["parts"] if p[0] == cid), None)
            if p is None:
                continue
            lanes_ahead.append((env.lane_of(p[3]), env.lane_of(f["ego"]["y"]), p[2] - f["ego"]["x"]))
        first_lane, ego_lane, _ = lanes_ahead[0]
        assert first_lane != ego_lane, "appears next to the ego, not in its lane"
        inside = [(l, el, dx) for l, el, dx in lanes_ahead if l == el]
        assert inside, "never entered the ego's lane"
        assert inside[0][2] > 5.0, f"entered the ego's lane only {inside[0][2]:.1f} m ahead"


def test_mixed_traffic_is_dense_with_random_pedestrians():
    env = make_env("rule", scenario="mixed_traffic", seed=0)
    xs = []
    for seed in (0, 1):
        env.reset(seed=seed)
        parts = env.scene().participants
        assert sum(p.kind == "vehicle" for p in parts) >= 16
        peds = [p for p in parts if p.kind == "pedestrian"]
        assert len(peds) == 5
        xs.append(sorted(p.x for p in peds))
    assert xs[0] != xs[1]


# ------------------------------------------------------------------------------------------ methods
def test_rule_driver_completes_real_vehicle_test_without_collision():
    for seed in (0, 1):
        log = record_episode("rule", "real_vehicle_test", seed)
        assert not log.outcome["crashed"], log.outcome
        assert log.outcome["arrived"]
        assert log.events_of("cut_in_done") and log.events_of("pedestrian_steps_out")


def _shipped_proposed():
    from selfevo_lite import paths

    pols = sorted((paths.RUNS / "proposed").glob("*/policy.pt"))
    return pols


def test_proposed_completes_real_vehicle_test_without_collision():
    """Every shipped proposed policy drives the course to its end without collision (both hard). Without the
    RHO's static detour (``RHOConfig.static_detour``) a policy that asks for the parked car's lane stops behind
    it for good; the detour moves such a target off the blocked band."""
    pols = _shipped_proposed()
    if not pols:
        msg = ("no trained proposed policy shipped under data/runs/proposed/*/policy.pt: the "
               "collision-free real_vehicle_test check of the proposed method did NOT run")
        warnings.warn(msg)
        pytest.skip(msg)
    from selfevo_lite import paths

    stuck = []
    for pol in pols:
        meta = json.loads(pol.with_suffix(".json").read_text())
        for seed in range(paths.scale(3, 1)):
            log = record_episode("proposed", "real_vehicle_test", seed, policy=pol)
            o = log.outcome
            tail = [(round(d["t"], 1), round(log.frames[d["k"]]["ego"]["speed"], 1), d.get("rho_status"))
                    for d in log.decisions[-6:]]
            assert not o["crashed"], (f"proposed ({pol}, {meta.get('num_timesteps')} training decisions) collided "
                                      f"with {o['collided_with']} at t={o['sim_time_s']} s, seed {seed}; last "
                                      f"decisions (t s, speed m/s, RHO status): {tail}")
            if not o["arrived"]:
                stuck.append(f"{pol.parent.name} ({meta.get('num_timesteps')} decisions) on seed {seed}: "
                             f"x = {log.frames[-1]['ego']['x']:.0f} m after {o['sim_time_s']:.0f} s")
    assert not stuck, ("no collisions, but these shipped proposed policies did not reach the end of the course "
                       "(see chapter 7, 'stops short'): " + "; ".join(stuck))


# ------------------------------------------------------------------------------------------ logs & traces


def test_policy_env_config_fills_in_but_never_moves_the_course():
    env = make_env("rule", {"decision_steps": 5, "pedestrians_count": 3, "vehicles_count": 10, "v_max_mps": 18.0},
                   scenario="real_vehicle_test", seed=0)
    env.reset(seed=0)
    assert env.env_cfg.decision_steps == 5 and env.env_cfg.v_max_mps == 18.0
    kinds = [p.kind for p in env.scene().participants]
    assert kinds.count("vehicle") == 0 and kinds.count("pedestrian") == 1, kinds
    env = scenarios.ScenarioEnv({"ego_lane": 0}, scenario="real_vehicle_test")  # explicit config does override
    env.reset(seed=0)
    assert env.env_cfg.ego_lane == 0


def test_crash_report_says_what_was_hit_and_how():
    class Straight:  # no throttle, no steering: the ego rolls on in its lane
        def reset(self):
            pass

        def act(self, obs, env):
            return np.zeros(2)

    eps = [run_episode(make(0), Straight(), 0), run_episode(make(0, ego_lane=0), Straight(), 0)]
    rep = [e["crash"] for e in eps]
    assert rep[0]["with"] == "obstacle" and rep[0]["cause"] == "obstacle ahead, in lane", rep[0]
    assert rep[1]["with"] == "pedestrian" and rep[1]["dx_m"] > 0 and not rep[1]["lane_change"], rep[1]
    assert summarise("rule", eps)["crash_causes"] == {rep[0]["cause"]: 1, rep[1]["cause"]: 1}
