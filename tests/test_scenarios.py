"""Chapter 7 scenarios and episode logs: deterministic construction, the events really happen, the
methods drive the course, sensor traces match the states, logs round-trip."""

import json
import warnings

import numpy as np
import pytest

from selfevo_lite.sim import scenarios
from selfevo_lite.agents import make_env
from selfevo_lite.study.episode_log import (
    EpisodeLog,
    crossing_intervals,
    lateral_acceleration,
    lead_changes,
    record_episode,
    sensor_traces,
    yaw_rate,
)
from selfevo_lite.config import UserError
from selfevo_lite.kinematics import WHEELBASE_M
from selfevo_lite.study.evaluation import run_episode
from selfevo_lite.train_config import book_basic_model
from selfevo_lite.study.stats import summarise

from _fakes_ch03 import FakePlan, PlannerFakeBase


class LaneKeeper(PlannerFakeBase):
    """Test-only 'basic model' + 'planner' pair for the wrapped methods (no learning, no NLP)."""

    def __init__(self, v=8.0, y=0.0, n_p=20):
        self.v, self.y, self.n_p = v, y, n_p

    def predict(self, obs):
        return np.array([self.v, self.y])

    def solve(self, scene, v_f, d_f):
        e = scene.ego
        delta = float(np.clip(0.08 * (d_f - e.y) - 0.8 * e.heading, -0.2, 0.2))

        return FakePlan(np.tile([float(v_f), delta], (self.n_p, 1)), status="test")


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


def test_wrapped_method_records_plans_on_every_decision():
    lk = LaneKeeper(v=8.0, y=0.0)
    log = record_episode("bc_rho", "real_vehicle_test", 0, basic_model=lk, planner=lk, max_decisions=30)
    assert len(log.plans) == len(log.decisions) == 30
    k = log.meta["decision_steps"]
    assert [p["k"] for p in log.plans] == [i * k for i in range(30)]
    p = log.plans[4]
    assert p["states"].shape == (21, 3)
    f = log.frames[p["k"]]["ego"]
    assert np.allclose(p["states"][0], [f["x"], f["y"], f["heading"]], atol=1e-9)
    # the recorded plan is the bicycle rollout of the controls: its first k steps are where the ego went
    f2 = log.frames[p["k"] + k]["ego"]
    assert np.allclose(p["states"][k, :2], [f2["x"], f2["y"]], atol=1e-6)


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


def test_recorded_proposed_episode_drives_with_the_policys_own_basic_model():
    """A proposed policy trained with another basic model than the default is recorded driving with that
    model (found by the sha256 its JSON records), and the log says which one drove."""
    from selfevo_lite import manifest, paths

    pol = paths.DATA / "runs_fast" / "proposed" / "0" / "policy.pt"
    want = json.loads(pol.with_suffix(".json").read_text())["basic_model_sha256"]
    assert want != manifest.sha256_of(paths.MODELS / "basic_model.pt")  # the case this test is about
    log = record_episode("proposed", "real_vehicle_test", 0, policy=pol, max_decisions=2)
    assert log.meta["basic_model_sha256"] == want
    bc = record_episode("bc_rho", "real_vehicle_test", 0, max_decisions=2)  # the book's BC+RHO: its model
    assert bc.meta["basic_model_sha256"] == manifest.sha256_of(book_basic_model())
    assert record_episode("rule", "real_vehicle_test", 0, max_decisions=2).meta["basic_model_sha256"] is None


# ------------------------------------------------------------------------------------------ logs & traces
@pytest.fixture(scope="module")
def rule_log():
    return record_episode("rule", "real_vehicle_test", 0)


@pytest.fixture(scope="module")
def controls_log():
    lk = LaneKeeper(v=9.0, y=0.0)
    return record_episode("bc_rho", "real_vehicle_test", 2, basic_model=lk, planner=lk, max_decisions=40)


def test_sensor_traces_are_consistent_with_the_states(controls_log, rule_log):
    for log in (controls_log, rule_log):
        e = log.ego()
        s = sensor_traces(log)
        K = len(e["t"])
        assert all(len(s[k]) == K - 1 for k in s)
        dphi = np.diff(e["heading"]) / 0.1
        assert np.allclose(np.radians(s["yaw_rate_dps"]), dphi)
        assert np.allclose(s["accel_lon_mps2"], np.diff(e["speed"]) / 0.1)
        assert np.allclose(s["accel_lat_mps2"], e["speed"][1:] * dphi)
        assert np.allclose(s["accel_lon_mps2"], e["accel"][1:], atol=1e-6)  # the env's own Δv/T
        assert np.allclose(np.radians(s["heading_deg"]), e["heading"][1:])
        assert np.abs(s["yaw_rate_dps"]).max() > 0.5, "the episode should turn somewhere"
    # control mode (the RHO's path): yaw rate = v tan(δ_f)/L exactly
    e, s = controls_log.ego(), sensor_traces(controls_log)
    assert np.allclose(np.radians(s["yaw_rate_dps"]), e["speed"][1:] * np.tan(e["steering"][1:]) / WHEELBASE_M)
    assert np.allclose(yaw_rate(e["heading"]), np.diff(e["heading"]) / 0.1)
    assert np.allclose(lateral_acceleration(e["speed"], e["heading"]), s["accel_lat_mps2"])


def test_log_round_trip_and_deterministic_bytes(tmp_path, controls_log):
    p1 = controls_log.save(tmp_path / "a.json.gz")
    p2 = controls_log.save(tmp_path / "b.json.gz")
    assert p1.read_bytes() == p2.read_bytes()
    back = EpisodeLog.load(p1)
    assert len(back.frames) == len(controls_log.frames)
    assert np.allclose(back.ego()["x"], controls_log.ego()["x"], atol=1e-4)
    assert np.allclose(back.plans[3]["states"], controls_log.plans[3]["states"], atol=1e-4)
    assert back.events == json.loads(json.dumps(controls_log.events)) or len(back.events) == len(controls_log.events)
    (tmp_path / "bad.json.gz").write_bytes(b"not gzip")
    with pytest.raises(UserError, match="bad.json.gz"):  # a UserError: one line on the command line
        EpisodeLog.load(tmp_path / "bad.json.gz")
    with pytest.raises(UserError, match="not found"):
        EpisodeLog.load(tmp_path / "missing.json.gz")


def test_event_helpers(rule_log):
    cr = crossing_intervals(rule_log)
    assert len(cr) == 1 and cr[0]["t_end"] > cr[0]["t_start"]
    ch = lead_changes(rule_log)
    cid = rule_log.events_of("cut_in_appears")[0]["id"]
    assert any(c["to"] == cid for c in ch), "the cut-in vehicle should become the lead vehicle"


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


def test_diagnose_reads_the_outcome(rule_log):
    from selfevo_lite.study.episode_log import diagnose

    assert diagnose(rule_log)[0].startswith("Rule based: arrived")
    lk = LaneKeeper(v=6.0, y=4.0)  # keeps the middle lane: the planner stand-in drives into the parked car
    log = record_episode("bc_rho", "real_vehicle_test", 0, basic_model=lk, planner=lk)
    assert log.outcome["crashed"] and "collision with the obstacle" in diagnose(log)[0]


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
