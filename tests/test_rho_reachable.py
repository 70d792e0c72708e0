"""The RHO's set-based pedestrian prediction and its verified emergency brake (chapter 5, "A safety layer that
keeps the promise"): the reachable sets, the stated model's two parameters, the brake that never steers into a
set, and the guarantee itself, as properties over random scenes inside the model and in the ``adversarial`` env."""

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from selfevo_lite import paths, rho
from selfevo_lite.method_setup import SetupChanges
from selfevo_lite.rho.pedestrian_model import braking_reach_m, safe_approach_speed
from selfevo_lite.scene import EgoView, Participant, Scene
from selfevo_lite.sim.env import MixedTrafficEnv
from selfevo_lite.sim.env_config import EnvConfig, env_variant
from selfevo_lite.study.ablation import parse_rho_overrides
from selfevo_lite.study.evaluation import evaluate

LANES = dict(l_min=-2.0, l_max=10.0, lane_centers=(0.0, 4.0, 8.0), lane_width=4.0)
KERB_LEFT, KERB_RIGHT = -3.5, 11.5  # the env's kerbs: 1.5 m outside the road edges
T = 0.1 * np.arange(1, 21)


def _scene(ego, parts=(), t=0.0):
    return Scene(t, ego, tuple(parts), **LANES)


def _ped(pid, x, y, speed=0.0, heading=math.pi / 2):
    return Participant("pedestrian", pid, x, y, 0.6, 0.6, heading, speed)


# ------------------------------------------------------------------------------------------- the sets
def test_a_standing_kerb_pedestrian_occupies_what_she_can_reach_until_the_ego_is_within_d():
    # ego at 10 m/s (τ = v/b = 2.5 s); she stands at the left kerb. 37.2 m ahead (> D = 15 m) she may step
    # out: her box grows by v_p·t_i along x and by v_p·(t_i + τ) along y. 12.2 m ahead (< D) she is predicted
    # standing; one who walks, or stands on the road, grows wherever she is; one behind the ego's centre not
    opt = rho.RecedingHorizonOptimizer()
    ego = EgoView(20.0, 0.0, 0.0, 10.0)
    far, near = _ped(1, 60.0, KERB_LEFT), _ped(2, 35.0, KERB_LEFT)
    walking = _ped(3, 36.0, KERB_LEFT + 1.0, speed=1.0)
    on_road = _ped(4, 34.0, 6.0)
    passed = _ped(5, 18.0, 2.8, speed=1.5)
    p = opt._predict(_scene(ego, [far, near, walking, on_road, passed]))
    j = {int(i): k for k, i in enumerate(p.ids)}
    tau = 10.0 / opt.cfg.terminal_brake_mps2
    np.testing.assert_allclose(p.ymax[j[1]], KERB_LEFT + 0.3 + 2.0 * (T + tau))
    np.testing.assert_allclose(p.xmin[j[1]], 60.0 - 0.3 - 20.0 - 2.0 * T)
    assert p.reach_mps[j[1]] == 2.0
    np.testing.assert_allclose(p.ymax[j[2]], KERB_LEFT + 0.3)  # within D: standing
    np.testing.assert_allclose(p.xmin[j[2]], 35.0 - 0.3 - 20.0)
    assert p.reach_mps[j[2]] == 0.0
    for k in (3, 4):
        assert p.reach_mps[j[k]] == 2.0 and p.ymin[j[k], -1] < p.ymin[j[k], 0] < p.ymax[j[k], 0] < p.ymax[j[k], -1]
    assert p.reach_mps[j[5]] == 0.0  # she is behind the car's centre: constant velocity only
    # the constant-velocity option predicts every standing pedestrian as standing for good
    cv = rho.RecedingHorizonOptimizer(rho.RHOConfig(**rho.CONSTANT_VELOCITY))._predict(_scene(ego, [far]))
    np.testing.assert_allclose(cv.ymax[0], KERB_LEFT + 0.3)
    # D = 0: she may step out at any moment until the ego has passed her
    d0 = rho.RecedingHorizonOptimizer(rho.RHOConfig(pedestrian_no_step_out_m=0.0))._predict(_scene(ego, [near]))
    assert d0.reach_mps[0] == 2.0


def test_the_pedestrian_model_is_validated_and_named():
    for name in ("pedestrian_speed_max_mps", "pedestrian_no_step_out_m"):
        for bad in (-1.0, math.nan, math.inf):
            with pytest.raises(ValueError, match=name):
                rho.RHOConfig(**{name: bad})
        with pytest.raises(ValueError, match=name):
            parse_rho_overrides([f"{name}=-2"])
    with pytest.raises(ValueError, match="pedestrian_prediction"):
        rho.RHOConfig(pedestrian_prediction="psychic")
    cfg = rho.RHOConfig()
    # the defaults are the scenario's stated pedestrian model: her top walking speed and its closest step-out
    assert cfg.pedestrian_prediction == "reachable" and cfg.fallback_lateral == "verified"
    assert cfg.pedestrian_speed_max_mps == EnvConfig().pedestrian_speed_range_mps[1]
    assert cfg.pedestrian_no_step_out_m == EnvConfig().close_step_out_min_m
    # a record written without the field (the shipped policies' rho blocks) meant constant velocity
    rec = {k: v for k, v in rho.rho_from_record({}).__dict__.items() if k != "pedestrian_prediction"}
    assert rho.rho_from_record(rec).pedestrian_prediction == "constant_velocity"
    assert rho.rho_from_record({"pedestrian_prediction": "reachable"}).pedestrian_prediction == "reachable"


def test_safe_approach_speed_solves_the_stopping_condition():
    cfg = rho.RHOConfig()
    g = np.array([5.0, 15.0, 30.0, 70.0])
    v = safe_approach_speed(g, cfg)
    b = cfg.terminal_brake_mps2
    lhs = v**2 / (2 * b) + braking_reach_m(v, cfg) + cfg.margin_lon_m
    np.testing.assert_allclose(lhs[v < cfg.v_max_mps], g[v < cfg.v_max_mps], rtol=1e-9)
    assert np.all(np.diff(v) > 0) and 8.0 < v[1] < 9.5 and v[-1] == cfg.v_max_mps
    assert safe_approach_speed(0.5, cfg) == 0.0  # too close even for a standing ego
    assert safe_approach_speed(15.0, rho.RHOConfig(pedestrian_speed_max_mps=0.0)) > v[1]


def _approach(cfg, ego_y, steps=110):
    """Drive the RHO alone (no env) at 20 m/s towards a pedestrian standing at the left kerb 80 m ahead;
    rows of (gap ego front → her near side (m), speed (m/s), status)."""
    opt = rho.RecedingHorizonOptimizer(cfg)
    x, y, phi, v, d, t, out = 0.0, ego_y, 0.0, 20.0, 0.0, 0.0, []
    for _ in range(steps):
        res = opt.solve(_scene(EgoView(x, y, phi, v, d), [_ped(1, 80.0, KERB_LEFT)], t=t), 20.0, ego_y)
        v, d = (float(u) for u in res.controls[0])
        x, y, phi = rho.bicycle_step(np.array([x, y, phi]), np.array([v, d]))
        t += 0.1
        out.append((80.0 - 0.3 - (x + 2.5), v, res.status))
    return out


def test_the_ego_approaches_a_kerb_pedestrian_no_faster_than_it_can_stop_for_her():
    cfg = rho.RHOConfig()
    rows = _approach(cfg, 0.0)
    assert all(s == "optimal" for _, _, s in rows)
    before = [(g, v) for g, v, _ in rows if g > cfg.pedestrian_no_step_out_m]
    # at every step she may still step out, braking at b from now stops the ego before where she can get
    for g, v in before:
        assert v <= safe_approach_speed(g, cfg) + 0.35, (g, v)  # the 0.1 s step between two checks
    v_d = min(v for g, v in before if g < cfg.pedestrian_no_step_out_m + 3.0)
    assert 6.0 < v_d < safe_approach_speed(cfg.pedestrian_no_step_out_m + 3.0, cfg)
    assert rows[-1][0] < -5.0 and rows[-1][1] > v_d + 2.0  # past her, it speeds up again
    # the constant-velocity prediction does not slow down at all
    cv = _approach(rho.RHOConfig(**rho.CONSTANT_VELOCITY), 0.0, steps=40)
    assert min(v for _, v, _ in cv) > 19.0


# ----------------------------------------------------------------------------------------- the brake
#: half-way through a lane change from lane 0 towards lane 1 at 19 m/s, a pedestrian 30 m ahead walks out of
#: the left kerb at 1.35 m/s: no brake candidate keeps the clearances, and the nearest lane centre (lane 0) is
#: on her side (the shape of the shipped proposed policy's train seed 2, episode 1047)
HALF_WAY = (EgoView(20.0, 1.9, 0.12, 19.0, 0.02), [_ped(1, 52.5, -1.2, speed=1.35)])


def _lateral_move(plan, ego):
    return float(plan.states[-1, 1] - ego.y)


def test_the_verified_brake_never_steers_towards_a_crossing_pedestrian():
    ego, parts = HALF_WAY
    sc = _scene(ego, parts)
    moves = {}
    for lat in ("verified", "clearest"):
        opt = rho.RecedingHorizonOptimizer(rho.RHOConfig(fallback_lateral=lat))
        res = opt._fallback(sc, np.array([19.0, 4.0]), None, "forced", False, 0.0, 0, 0.0, None)
        assert res.status == "fallback_brake"
        moves[lat] = (_lateral_move(res, ego), res.safe)
    hold = rho.emergency_brake(sc, rho.RHOConfig(), y_target=ego.y)
    assert not moves["verified"][1]  # nothing keeps the clearances here ...
    assert moves["verified"][0] > -0.1, moves  # ... and the verified brake holds its y (she is at −y)
    np.testing.assert_allclose(
        rho.RecedingHorizonOptimizer()._fallback(sc, np.array([19.0, 4.0]), None, "", False, 0.0, 0, 0.0,
                                                  None).controls, hold)
    assert moves["clearest"][0] < -0.5, moves  # the largest-gap rule steers back into lane 0, towards her


@settings(max_examples=25 if paths.quick() else 150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(y=st.floats(-1.0, 9.0), heading=st.floats(-0.15, 0.15), speed=st.floats(0.0, 20.0),
       px=st.floats(8.0, 60.0), py=st.floats(-3.5, 11.5), ps=st.floats(0.3, 2.0),
       up=st.booleans())
def test_the_brake_is_verified_or_holds_its_lateral_position(y, heading, speed, px, py, ps, up):
    sc = _scene(EgoView(20.0, y, heading, speed), [_ped(1, 20.0 + px, py, ps, math.pi / 2 if up else -math.pi / 2)])
    opt = rho.RecedingHorizonOptimizer()
    res = opt._fallback(sc, np.array([speed, y]), None, "forced", False, 0.0, 0, 0.0, None)
    if res.safe:
        ok, _ = rho.predict.check_plan(res.states, sc, opt._predict(sc), opt.cfg.margin_lon_m - 1e-3,
                                        opt.cfg.margin_lat_m - 1e-3)
        assert ok
    else:  # the current y: no unverified lateral move
        lo, hi = rho.predict.road_band(sc, 0.0)
        np.testing.assert_allclose(res.controls, rho.emergency_brake(sc, opt.cfg, y_target=float(np.clip(y, lo, hi))))


# -------------------------------------------------------------------------------- the guarantee, as properties
def _oracle_boxes(sc, cfg):
    """The reachable sets written out again, independently of :func:`rho._predict`: per pedestrian, (N, 4)
    [x_min, x_max, y_min, y_max] (absolute x) of what she can reach, with her constant-velocity box."""
    ego, vp, D = sc.ego, cfg.pedestrian_speed_max_mps, cfg.pedestrian_no_step_out_m
    tau = max(ego.speed, 0.0) / cfg.terminal_brake_mps2
    out = []
    for p in sc.participants:
        if p.kind != "pedestrian":
            continue
        h = 0.3
        cx, cy = p.x + p.vx * T, p.y + p.vy * T
        box = np.stack([cx - h, cx + h, cy - h, cy + h], axis=1)
        on_road = p.y + h > sc.l_min and p.y - h < sc.l_max
        gap = p.x - h - (ego.x + ego.length / 2)
        if p.x + h > ego.x and (abs(p.speed) > 0.05 or on_road or gap > D):
            rx, ry = vp * T, vp * (T + tau)
            box = np.stack([np.minimum(box[:, 0], p.x - h - rx), np.maximum(box[:, 1], p.x + h + rx),
                            np.minimum(box[:, 2], p.y - h - ry), np.maximum(box[:, 3], p.y + h + ry)], axis=1)
        out.append(box)
    return out


def _enters(plan, sc, boxes, cfg):
    """Does the plan's footprint come closer than the margins to a box at some step? (the exact footprint)"""
    x, y, phi = plan.states[1:, 0], plan.states[1:, 1], plan.states[1:, 2]
    c, s = np.abs(np.cos(phi)), np.abs(np.sin(phi))
    ex, ey = 0.5 * (c * sc.ego.length + s * sc.ego.width), 0.5 * (s * sc.ego.length + c * sc.ego.width)
    for b in boxes:
        sx = np.maximum(b[:, 0] - (x + ex), (x - ex) - b[:, 1])
        sy = np.maximum(b[:, 2] - (y + ey), (y - ey) - b[:, 3])
        if np.any((sx < cfg.margin_lon_m - 2e-3) & (sy < cfg.margin_lat_m - 2e-3)):
            return True
    return False


pedestrian = st.tuples(st.floats(0.0, 90.0), st.sampled_from(["kerb", "road"]), st.floats(0.0, 1.0),
                       st.floats(0.0, 2.0), st.booleans())


@settings(max_examples=30 if paths.quick() else 200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(y=st.floats(-1.0, 9.0), heading=st.floats(-0.1, 0.1), speed=st.floats(0.0, 20.0),
       v_f=st.floats(0.0, 20.0), d_f=st.sampled_from([0.0, 4.0, 8.0]), peds=st.lists(pedestrian, max_size=3))
def test_an_applied_plan_never_enters_a_reachable_set(y, heading, speed, v_f, d_f, peds):
    parts = []
    for i, (dx, where, u, ps, up) in enumerate(peds):
        if where == "kerb":  # standing at either kerb
            parts.append(_ped(i + 1, 20.0 + dx, KERB_LEFT if up else KERB_RIGHT))
        else:  # walking or standing on the road
            parts.append(_ped(i + 1, 20.0 + dx, -2.0 + 12.0 * u, ps, math.pi / 2 if up else -math.pi / 2))
    sc = _scene(EgoView(20.0, y, heading, speed), parts)
    opt = rho.RecedingHorizonOptimizer()
    res = opt.solve(sc, v_f, d_f)
    assert not res.solver_status.startswith("error"), res.solver_status  # the RHO never raises
    assert np.all(np.isfinite(res.controls))
    if res.status != "fallback_brake" or res.safe:  # every plan the RHO calls safe keeps out of every set
        assert res.safe and not _enters(res, sc, _oracle_boxes(sc, opt.cfg), opt.cfg), res.status


def _drive_adversarial(seed: int, targets: np.ndarray, cfg: rho.RHOConfig, **env_keys) -> tuple[str | None, bool, int]:
    """Drive the adversarial env (decisions of 0.1 s) with the RHO towards a random target per second;
    returns (what the ego collided with, arrived, pedestrians who stepped out)."""
    env = MixedTrafficEnv({**env_variant("adversarial"), "decision_steps": 1, "vehicles_count": 0,
                           "duration_s": 60.0, **env_keys})
    env.reset(seed=seed)
    opt = rho.RecedingHorizonOptimizer(cfg)
    info = {"collided_with": None, "arrived": False}
    for k in range(600):
        v_f, d_f = targets[(k // 10) % len(targets)]
        res = opt.solve(env.scene(), float(v_f), float(d_f))
        _, _, term, trunc, info = env.step_controls(res.controls[:1])
        if term or trunc:
            break
    out = sum(p.state != "waiting" for p in env.pedestrians())
    env.close()
    return info["collided_with"] if info.get("crashed") else None, bool(info["arrived"]), out


@pytest.mark.slow  # three whole adversarial episodes of 600 RHO solves
@settings(max_examples=3 if paths.quick() else 20, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), targets=st.lists(st.tuples(st.floats(5.0, 20.0), st.sampled_from([0.0, 4.0, 8.0])),
                                                    min_size=1, max_size=6))
def test_no_pedestrian_collision_in_the_adversarial_env(seed, targets):
    crashed, _, stepped_out = _drive_adversarial(seed, np.array(targets), rho.RHOConfig())
    assert crashed is None, (crashed, stepped_out)


def test_the_adversarial_env_is_outside_what_constant_velocity_covers():
    # the same drive with the constant-velocity prediction: a driver that asks for 20 m/s in lane 0 meets
    # the first kerb pedestrian stepping out 15 m ahead and hits her; the reachable sets pass all three
    targets = np.array([[20.0, 0.0]])
    seed = 3
    crashed, _, _ = _drive_adversarial(seed, targets, rho.RHOConfig(**rho.CONSTANT_VELOCITY), ego_lane=0)
    assert crashed == "pedestrian"
    crashed, arrived, stepped_out = _drive_adversarial(seed, targets, rho.RHOConfig(), ego_lane=0)
    assert crashed is None and arrived and stepped_out == 3


#: the table episodes in which the emergency brake with the largest-gap rule steered the braking car towards
#: the pedestrian (train seed, episode seed): two avoidable collisions and two it contributed to
FALLBACK_CRASHES = ((2, 1043), (2, 1047), (0, 1015), (0, 1071))


@pytest.mark.slow
@pytest.mark.parametrize("train_seed,seed", FALLBACK_CRASHES)
def test_the_table_episodes_the_old_brake_lost_arrive_with_the_safety_layer(train_seed, seed):
    shipped = json.loads((paths.RESULTS / "eval_proposed.json").read_text())["episode_records"]
    rec = next(r for r in shipped if (r["train_seed"], r["seed"]) == (train_seed, seed))
    assert rec["crashed"]  # the table's collision
    pol = [(train_seed, paths.RUNS / "proposed" / str(train_seed) / "policy.pt")]
    got = evaluate("proposed", 1, seed=seed, policies=pol, changes=SetupChanges(rho={}),
                   progress=False)["episode_records"][0]
    assert not got["crashed"] and got["arrived"], got
