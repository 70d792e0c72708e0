"""The RHO (paper V): quintic, bicycle, the NLP's clearances, the fallback, determinism, the closed loop."""

import json
import math
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from selfevo_lite import kinematics, paths, rho
from selfevo_lite.agents import WRAPPED, rho_config, rho_record
from selfevo_lite.config import UserError, from_dict
from selfevo_lite.scene import EgoView, Participant, Scene
from selfevo_lite.sim.env import MixedTrafficEnv
from selfevo_lite.sim.env_config import EnvConfig
from selfevo_lite.study import rho_bench
from selfevo_lite.train_config import load_train_config

LANES = dict(l_min=-2.0, l_max=10.0, lane_centers=(0.0, 4.0, 8.0), lane_width=4.0)
#: the weaker stopping settings the tests compare against: one safe-stop row at the horizon's end
#: (``safe_stop='terminal'``), the participant ahead assumed to brake no harder than the ego may
#: (``obstacle_decel_mps2=None``), the emergency brake steering to the nearest lane centre
TERMINAL_STOP = {"safe_stop": "terminal", "obstacle_decel_mps2": None, "fallback_lateral": "nearest"}


def _scene(ego, parts=(), t=0.0):
    return Scene(t, ego, tuple(parts), **LANES)


#: the scenes below were built for the constant-velocity prediction of pedestrians (a walking pedestrian
#: 12–20 m ahead of an ego at 10–16 m/s); under the reachable sets they start outside the fail-safe states
#: (she could reach the ego's path before it stops), which tests/test_rho_reachable.py covers
CV = rho.CONSTANT_VELOCITY


@pytest.fixture(scope="module")
def opt():
    return rho.RecedingHorizonOptimizer(CV)


# ------------------------------------------------------------------------------------------ imports


def test_rho_never_imports_the_env():
    """Every module of ``selfevo_lite.rho``, imported in a fresh interpreter, leaves neither highway-env nor the
    chapter-1 env in ``sys.modules``: the optimiser reads scenes only (the bench that records scenes by driving
    the env is ``selfevo_lite.study.rho_bench``, outside the package)."""
    code = ("import importlib, pkgutil, sys\nimport selfevo_lite.rho as rho\n"
            "names = [m.name for m in pkgutil.iter_modules(rho.__path__, 'selfevo_lite.rho.')]\n"
            "for name in names:\n    importlib.import_module(name)\n"
            "print(len(names), [m for m in ('highway_env', 'selfevo_lite.sim.env') if m in sys.modules])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    n, loaded = r.stdout.strip().splitlines()[-1].split(" ", 1)
    assert int(n) >= 10 and loaded == "[]", r.stdout


# ------------------------------------------------------------------------------------------ quintic
def test_quintic_boundary_conditions():
    rng = np.random.default_rng(1)
    for _ in range(50):
        p0, v0, a0, p1, v1, a1 = rng.uniform(-10, 10, 6)
        T = float(rng.uniform(0.5, 5.0))
        c = rho.quintic(p0, v0, a0, p1, v1, a1, T)
        assert c.shape == (6,)
        for t, (p, v, a) in ((0.0, (p0, v0, a0)), (T, (p1, v1, a1))):
            assert rho.quintic_eval(c, t) == pytest.approx(p, abs=1e-9)
            assert rho.quintic_eval(c, t, 1) == pytest.approx(v, abs=1e-9)
            assert rho.quintic_eval(c, t, 2) == pytest.approx(a, abs=1e-8)
        np.testing.assert_allclose(rho.quintic_fast(p0, v0, a0, p1, v1, a1, T), c, rtol=1e-9, atol=1e-9)


def test_quintic_rest_to_rest_is_the_minimum_jerk_profile_and_bad_input():
    c = rho.quintic(0, 0, 0, 1, 0, 0, 1)  # 10t³ − 15t⁴ + 6t⁵
    np.testing.assert_allclose(c, [0, 0, 0, 10, -15, 6], atol=1e-12)
    with pytest.raises(ValueError, match="T"):
        rho.quintic(0, 0, 0, 1, 0, 0, 0.0)
    with pytest.raises(ValueError, match="p1"):
        rho.quintic(0, 0, 0, float("nan"), 0, 0, 1.0)
    with pytest.raises(ValueError, match="derivative"):
        rho.quintic_eval(c, 0.5, 3)


def test_reference_reaches_target_and_gives_zeta_des():
    sc = _scene(EgoView(20.0, 4.0, 0.0, 10.0))
    ref = rho.reference(sc, 14.0, 8.0, 20, 0.1)
    assert ref.x.shape == (21,) and ref.t[-1] == pytest.approx(2.0)
    assert ref.y[0] == 4.0 and ref.y[-1] == pytest.approx(8.0)
    assert ref.x[-1] == pytest.approx(20.0 + 0.5 * (10.0 + 14.0) * 2.0)  # s_f = (v + v_f)/2 · T_c
    assert ref.v[-1] == pytest.approx(14.0)
    np.testing.assert_allclose(ref.zeta_des, [ref.x[-1], 8.0, 0.0], atol=1e-9)
    assert np.all(np.diff(ref.y) >= -1e-12)  # monotone lateral move


# ------------------------------------------------------------------------------------------ bicycle
def test_bicycle_step_by_hand_and_is_the_envs_model():
    assert rho.bicycle_step is kinematics.bicycle_step
    z = rho.bicycle_step([1.0, 2.0, 0.1], [10.0, 0.2], 0.1, 2.5)
    hand = [1.0 + 0.1 * 10.0 * math.cos(0.1), 2.0 + 0.1 * 10.0 * math.sin(0.1), 0.1 + 0.1 * 10.0 * math.tan(0.2) / 2.5]
    np.testing.assert_allclose(z, hand, rtol=0, atol=1e-15)
    np.testing.assert_allclose(z, [1.9950042, 2.0998334, 0.1810840], atol=1e-7)


def test_symbolic_bicycle_equals_numpy_and_rollout():
    zs, us = ca.SX.sym("z", 3), ca.SX.sym("u", 2)
    f = ca.Function("f", [zs, us], [rho.bicycle_sx(zs, us, 0.1, 2.5)])
    rng = np.random.default_rng(2)
    for _ in range(20):
        z = rng.uniform([-50, -5, -0.5], [50, 5, 0.5])
        u = rng.uniform([0, -0.5], [20, 0.5])
        np.testing.assert_allclose(np.asarray(f(z, u)).ravel(), rho.bicycle_step(z, u, 0.1, 2.5), atol=1e-12)
    assert rho.bicycle_rollout is kinematics.bicycle_rollout  # one rollout: the env's own step


# ------------------------------------------------------------------------------------------ clearances
def _independent_clearance_ok(plan, scene, cfg, dt=0.1):
    """Re-check a plan from the footprint corners (Participant.corners, shifted by v·t)."""
    ego = scene.ego
    for i in range(1, len(plan.states)):
        x, y, phi = plan.states[i]
        ec = Participant("vehicle", -1, x, y, ego.length, ego.width, phi, 0.0).corners()
        exs, eys = [c[0] for c in ec], [c[1] for c in ec]
        for p in scene.participants:
            if p.x <= ego.x and abs(p.y - ego.y) < 0.5 * (abs(math.sin(p.heading)) * p.length
                                                         + abs(math.cos(p.heading)) * p.width) + ego.width / 2:
                continue  # a follower in our band: not the RHO's to avoid
            oc = [(cx + p.vx * i * dt, cy + p.vy * i * dt) for cx, cy in p.corners()]
            oxs, oys = [c[0] for c in oc], [c[1] for c in oc]
            sx = max(min(oxs) - max(exs), min(exs) - max(oxs))
            sy = max(min(oys) - max(eys), min(eys) - max(oys))
            if not (sx >= cfg.margin_lon_m - 2e-3 or sy >= cfg.margin_lat_m - 2e-3):
                return False, (i, p.id, sx, sy)
    return True, None


def _check_plan_bounds(plan, scene, cfg):
    c = plan.controls
    assert c.shape == (cfg.horizon_steps, 2) and plan.states.shape == (cfg.horizon_steps + 1, 3)
    prev = np.vstack([[scene.ego.speed, scene.ego.steering], c[:-1]])
    du = c - prev
    T = cfg.dt_s
    assert np.all(du[:, 0] <= cfg.accel_max_mps2 * T + 1e-6) and np.all(du[:, 0] >= -cfg.decel_max_mps2 * T - 1e-6)
    assert np.all(np.abs(du[:, 1]) <= cfg.steer_rate_max_radps * T + 1e-6)
    assert np.all(c[:, 0] >= -1e-9) and np.all(np.abs(c[:, 1]) <= cfg.steer_max_rad + 1e-9)
    # zero model mismatch: the predicted states are the env's Euler bicycle under the planned inputs
    np.testing.assert_allclose(plan.states, kinematics.bicycle_rollout(plan.states[0], c), atol=1e-9)


SCENES = {
    # static obstacle in our lane 30 m ahead, we want to stay in the lane: stop behind it
    "ahead_static": (EgoView(20.0, 4.0, 0.0, 12.0), [Participant("obstacle", 1, 45.0, 4.0, 4.0, 2.0, 0.0, 0.0)], 12.0, 4.0),
    # slow car ahead, overtake to the left lane
    "ahead_overtake": (EgoView(20.0, 4.0, 0.0, 12.0), [Participant("vehicle", 1, 38.0, 4.0, 5.0, 2.0, 0.0, 5.0)], 14.0, 0.0),
    # a car beside us in the target lane: the lane change must wait
    "beside": (EgoView(20.0, 4.0, 0.0, 10.0), [Participant("vehicle", 1, 21.0, 8.0, 5.0, 2.0, 0.0, 10.0)], 10.0, 8.0),
    # a pedestrian crossing into our lane ahead
    "crossing": (EgoView(20.0, 4.0, 0.0, 10.0),
                 [Participant("pedestrian", 1, 42.0, 7.0, 0.6, 0.6, -math.pi / 2, 1.5)], 10.0, 4.0),
    # mixed: lead car, car beside on the left, pedestrian on the right kerb walking in
    "mixed": (EgoView(20.0, 4.0, 0.02, 11.0, 0.01), [Participant("vehicle", 1, 40.0, 4.0, 5.0, 2.0, 0.0, 7.0),
                                                     Participant("vehicle", 2, 18.0, 0.0, 5.0, 2.0, 0.0, 11.0),
                                                     Participant("pedestrian", 3, 35.0, 11.0, 0.6, 0.6, -math.pi / 2, 1.2)],
              12.0, 0.0),
}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_solved_plans_keep_the_clearances(opt, name):
    ego, parts, v_f, d_f = SCENES[name]
    sc = _scene(ego, parts)
    opt.reset()
    plan = opt.solve(sc, v_f, d_f)
    assert plan.status == "optimal", (plan.status, plan.solver_status)
    assert plan.success and not plan.fallback and plan.safe
    _check_plan_bounds(plan, sc, opt.cfg)
    ok, where = _independent_clearance_ok(plan, sc, opt.cfg)
    assert ok, where
    assert plan.min_clearance_m >= min(opt.cfg.margin_lon_m, opt.cfg.margin_lat_m) - 2e-3
    ok2, _ = rho.plan_clearance(plan.states, sc, opt.cfg.margin_lon_m - 1e-3, opt.cfg.margin_lat_m - 1e-3)
    assert ok2
    assert plan.active["obstacle_rows"] > 0  # the obstacle was constrained


def test_constraints_shape_the_plans(opt):
    cfg = opt.cfg
    # stop behind the static obstacle: the front stays m_lon behind its rear (without the static detour,
    # which would move the target off its lane: test_static_detour_moves_a_target_off_a_parked_car)
    ego, parts, v_f, d_f = SCENES["ahead_static"]
    plan = rho.RecedingHorizonOptimizer(rho.RHOConfig(static_detour=False)).solve(_scene(ego, parts), v_f, d_f)
    assert plan.states[-1, 0] + 2.5 <= 43.0 - cfg.margin_lon_m + 1e-3
    assert plan.active["obstacle"] > 0  # the behind-rows bind
    assert abs(plan.states[-1, 1] - 4.0) < 0.3
    # the lane change next to a car: while beside it we stay out of its band (y + w/2 ≤ 7 − m_lat);
    # we only enter its lane once behind it (it may brake to merge behind, but never cut into it)
    ego, parts, v_f, d_f = SCENES["beside"]
    opt.reset()
    plan = opt.solve(_scene(ego, parts), v_f, d_f)
    t = np.arange(1, 21) * 0.1
    car_rear = 21.0 + 10.0 * t - 2.5
    beside = plan.states[1:, 0] + 2.5 > car_rear - cfg.margin_lon_m
    assert beside[0] and np.all(plan.states[1:, 1][beside] + 1.0 <= 7.0 - cfg.margin_lat_m + 1e-3)
    # overtaking: the ego ends in the left lane, having gone round the slow car
    ego, parts, v_f, d_f = SCENES["ahead_overtake"]
    opt.reset()
    plan = opt.solve(_scene(ego, parts), v_f, d_f)
    assert plan.states[-1, 1] < 1.0


def test_free_road_follows_the_quintic_target(opt):
    sc = _scene(EgoView(20.0, 0.0, 0.0, 10.0))
    opt.reset()
    plan = opt.solve(sc, 13.0, 4.0)
    assert plan.status == "optimal"
    assert abs(plan.states[-1, 1] - 4.0) < 0.25 and abs(plan.states[-1, 2]) < 0.05
    assert abs(plan.controls[-1, 0] - 13.0) < 1.0
    _check_plan_bounds(plan, sc, opt.cfg)


# ------------------------------------------------------------------------------------------ fallback
def test_fallback_on_an_infeasible_scene(opt):
    # an obstacle 3 m in front of our bumper at 15 m/s: no admissible braking stops in time
    sc = _scene(EgoView(20.0, 4.0, 0.0, 15.0), [Participant("obstacle", 1, 20.0 + 2.5 + 3.0 + 2.0, 4.0, 4.0, 2.0, 0.0, 0.0)])
    opt.reset()
    plan = opt.solve(sc, 15.0, 4.0)
    assert plan.fallback and plan.status == "fallback_brake" and not plan.success
    assert plan.solver_status.startswith("infeasible_precheck")  # no admissible braking meets the behind rows
    assert np.all(np.diff(np.r_[15.0, plan.controls[:, 0]]) <= 1e-12)  # braking
    np.testing.assert_allclose(plan.controls[:5, 0], 15.0 - 0.5 * np.arange(1, 6))
    assert plan.solve_time_ms > 0 and np.isfinite(plan.states).all()


def test_fallback_shifted_plan_when_the_solver_fails():
    good = rho.RecedingHorizonOptimizer()
    bad = rho.RecedingHorizonOptimizer({"max_iter": 1, "retry": False})
    ego = EgoView(20.0, 4.0, 0.0, 10.0)
    p = Participant("vehicle", 1, 60.0, 0.0, 5.0, 2.0, 0.0, 8.0)
    plan0 = good.solve(_scene(ego, [p]), 10.0, 4.0)
    assert plan0.status == "optimal"
    # one step later, exactly where the plan said we would be
    x1, y1, phi1 = plan0.states[1]
    ego1 = EgoView(x1, y1, phi1, plan0.controls[0, 0], plan0.controls[0, 1])
    p1 = Participant("vehicle", 1, 60.0 + 0.8, 0.0, 5.0, 2.0, 0.0, 8.0)
    bad._prev = good._prev  # the failing solver inherits the previous plan
    plan1 = bad.solve(_scene(ego1, [p1], t=0.1), 10.0, 4.0)
    assert plan1.status == "fallback_shifted" and plan1.fallback and plan1.safe
    np.testing.assert_allclose(plan1.controls[:-1], plan0.controls[1:])


def test_never_raises(opt):
    sc = _scene(EgoView(20.0, 4.0, 0.0, 10.0))
    for v_f, d_f in ((float("nan"), 4.0), (10.0, float("inf")), ("fast", None)):
        plan = opt.solve(sc, v_f, d_f)
        assert plan.controls.shape == (20, 2) and np.isfinite(plan.controls).all()
    assert "not finite" in opt.solve(sc, float("nan"), 4.0).solver_status
    plan = opt.solve(None, 10.0, 4.0)  # not even a scene
    assert plan.status == "fallback_brake" and plan.fallback and plan.solver_status.startswith("error")


# ------------------------------------------------------------------------------------------ determinism
def test_determinism_and_rebuild_agree():
    a, b = rho.RecedingHorizonOptimizer(), rho.RecedingHorizonOptimizer()
    ego, parts, v_f, d_f = SCENES["mixed"]
    seq = []
    for t in range(3):
        e = EgoView(ego.x + 1.1 * t, ego.y, ego.heading, ego.speed, ego.steering)
        seq.append(_scene(e, [Participant(p.kind, p.id, p.x + p.vx * 0.1 * t, p.y + p.vy * 0.1 * t, p.length, p.width,
                                          p.heading, p.speed) for p in parts], t=0.1 * t))
    ra = [a.solve(s, v_f, d_f) for s in seq]
    rb = [b.solve(s, v_f, d_f) for s in seq]
    for x, y in zip(ra, rb):
        assert np.array_equal(x.controls, y.controls) and x.status == y.status
    naive = rho.RecedingHorizonOptimizer(rebuild_every_solve=True)
    a.reset()
    np.testing.assert_allclose(naive.solve(seq[0], v_f, d_f).controls, a.solve(seq[0], v_f, d_f).controls, atol=1e-9)


def test_standstill_cold_start_leaves_a_standing_warm_start():
    """A standing ego whose previous plan stood still, asked for 1.9 m/s two lanes over: warm-started from
    that plan, IPOPT accepts the stationary point v = 0 (the plan does not move); with standstill_cold_start
    the solve starts cold and the plan drives off. A moving ego's plans are the same with either setting."""
    moved = {}
    for cold in (False, True):
        planner = rho.RecedingHorizonOptimizer({"standstill_cold_start": cold})
        ego = EgoView(400.0, -0.2, -0.17, 0.0)
        planner.solve(_scene(ego), 0.0, -0.2)  # stand: the plan that warm-starts the next solve
        plan = planner.solve(_scene(ego, t=0.5), 1.9, 8.0)
        assert plan.status == "optimal", plan.solver_status
        moved[cold] = plan.states[-1, 0] - plan.states[0, 0]
    assert moved[False] < 0.01 and moved[True] > 3.0, moved
    ego, parts, v_f, d_f = SCENES["mixed"]
    seq = [_scene(EgoView(ego.x + 1.1 * t, ego.y, ego.heading, ego.speed, ego.steering), parts, t=0.1 * t)
           for t in range(3)]
    a, b = rho.RecedingHorizonOptimizer(), rho.RecedingHorizonOptimizer({"standstill_cold_start": True})
    for sc in seq:
        np.testing.assert_array_equal(a.solve(sc, v_f, d_f).controls, b.solve(sc, v_f, d_f).controls)


def test_objective_with_min_speed_tells_an_optimum_from_a_stationary_point():
    """Two standing egos on an empty road (chapter 6's stalled RL+RHO episodes). One points 27° away from its
    lateral target 2.2 m to the side: within the 2 s horizon every plan that moves takes it further from the
    target, so standing is the NLP's optimum and every speed bound costs more. The other was warm-started from
    a standing plan and asked for 1.9 m/s two lanes over: the solver stops at the stationary point v = 0, and
    a bound that makes the plan move finds a lower J. A moving plan that meets the bound keeps its J."""
    planner = rho.RecedingHorizonOptimizer({"standstill_cold_start": True, **CV})
    j0, status0 = planner.objective_with_min_speed(1.0)
    assert math.isnan(planner.last_objective) and math.isnan(j0) and status0 == "no solve"
    plan = planner.solve(_scene(EgoView(427.0, 2.22, 0.477, 0.0)), 1.7, 0.0)  # cold: nothing to warm-start from
    assert plan.status == "optimal", plan.solver_status
    assert plan.states[-1, 0] - plan.states[0, 0] < 0.01  # it stands
    j = planner.last_objective
    for v_min in (0.5, 1.0, 2.0):
        j_moving, status = planner.objective_with_min_speed(v_min, from_step=10)
        assert status == "Solve_Succeeded" and j_moving > j + 1.0, (v_min, j, j_moving)
    trapped = rho.RecedingHorizonOptimizer()  # standstill_cold_start off: the standing plan warm-starts
    ego = EgoView(400.0, -0.2, -0.17, 0.0)
    trapped.solve(_scene(ego), 0.0, -0.2)
    plan = trapped.solve(_scene(ego, t=0.5), 1.9, 8.0)
    assert plan.status == "optimal" and plan.states[-1, 0] - plan.states[0, 0] < 0.01
    j_moving, status = trapped.objective_with_min_speed(2.0, from_step=10)
    assert status == "Solve_Succeeded" and j_moving < trapped.last_objective - 1.0, (trapped.last_objective, j_moving)
    ego, parts, v_f, d_f = SCENES["mixed"]
    planner.reset()
    plan = planner.solve(_scene(ego, parts), v_f, d_f)
    v_min = float(np.min(plan.controls[9:, 0])) - 0.05  # already met by the plan from step 10 on
    j_met, status = planner.objective_with_min_speed(v_min, from_step=10)
    assert status == "Solve_Succeeded" and j_met == pytest.approx(planner.last_objective, rel=1e-3, abs=1e-3)
    with pytest.raises(ValueError, match="from_step"):
        planner.objective_with_min_speed(1.0, from_step=0)


def test_weigh_last_plan_finds_the_cheaper_plan_a_warm_start_missed():
    """The stationary point of the test above, weighed: a converged bounded solve or the cold start costs less,
    so the plan is not the best; the ego turned away from its target is (every plan found costs more). The
    weighing leaves the planner cold-started, and a planner that has not solved anything is refused."""
    trapped = rho.RecedingHorizonOptimizer()
    ego = EgoView(400.0, -0.2, -0.17, 0.0)
    trapped.solve(_scene(ego), 0.0, -0.2)
    trapped.solve(_scene(ego, t=0.5), 1.9, 8.0)
    j_standing = trapped.last_objective
    w = rho.weigh_last_plan(trapped, _scene(ego, t=0.5), 1.9, 8.0)
    assert w.j_plan == j_standing and not w.plan_is_best and w.best_other < j_standing - 1.0, w
    assert len(w.plan_bounded) == len(w.cold_bounded) == len(w.bounds_mps) == 4
    assert w.best_other in w.found and trapped.last_objective == pytest.approx(w.cold_bounded[-1][0])
    assert "stationary point" in w.summary() and f"{w.j_cold:.1f}" in w.summary()
    turned = rho.RecedingHorizonOptimizer()
    turned.solve(_scene(EgoView(427.0, 2.22, 0.477, 0.0)), 1.7, 0.0)
    w = rho.weigh_last_plan(turned, _scene(EgoView(427.0, 2.22, 0.477, 0.0)), 1.7, 0.0)
    assert w.plan_is_best and w.best_other > w.j_plan - w.tol and "what the cost asks for" in w.summary(), w
    assert abs(w.cold_moves_m) < 0.01
    with pytest.raises(ValueError, match="no solver call"):
        rho.weigh_last_plan(rho.RecedingHorizonOptimizer(), _scene(ego), 1.9, 8.0)
    # a bounded solve that did not converge is no plan found, however low its J
    fake = rho.PlanWeighing(j_plan=10.0, bounds_mps=(1.0,), from_step=10, plan_bounded=((1.0, "Maximum_Iterations_Exceeded"),),
                            j_cold=12.0, cold_moves_m=0.0, cold_bounded=((11.0, "Solve_Succeeded"),))
    assert fake.found == (12.0, 11.0) and fake.plan_is_best


def test_fatrop_backend_agrees_with_ipopt(opt):
    fat = rho.RecedingHorizonOptimizer({"solver": "fatrop", **CV})
    for name in ("ahead_static", "crossing"):
        ego, parts, v_f, d_f = SCENES[name]
        sc = _scene(ego, parts)
        opt.reset()
        a, b = opt.solve(sc, v_f, d_f), fat.solve(sc, v_f, d_f)
        fat.reset()
        assert a.status == b.status == "optimal", b.solver_status
        np.testing.assert_allclose(a.controls, b.controls, atol=5e-3)  # both stop at tol = 1e-4


# ------------------------------------------------------------------------------------------ config
def test_config_validation():
    for bad in (dict(horizon_steps=1), dict(dt_s=0.0), dict(q_terminal=(1, 2)), dict(r_du=(1, -1)),
                dict(solver="osqp"), dict(warm_start="dual"), dict(max_obstacles=-1), dict(heading_max_rad=2.0),
                dict(hessian="bfgs"), dict(solver="fatrop", hessian="gauss_newton"), dict(obstacle_decel_mps2=0.0),
                dict(fallback_lateral="left"), dict(stop_rows_per_step=-1)):
        with pytest.raises(ValueError, match=next(iter(bad))):
            rho.RHOConfig(**bad)
    with pytest.raises(ValueError, match="unknown config key"):
        rho.RecedingHorizonOptimizer({"horizon": 20})
    assert from_dict(rho.RHOConfig, {"max_obstacles": 3}).horizon_s == pytest.approx(2.0)


# ------------------------------------------------------------------------------------------ closed loop
def test_closed_loop_in_the_env_and_controller():
    env = MixedTrafficEnv({"pedestrians_count": 2, "vehicles_count": 10})
    log = rho.drive(env, rho.gap_target, steps=60, seed=3)
    assert len(log["x"]) == 60 and log["steps_per_s"] > 0
    assert not log["crashed"].any()
    assert np.mean(log["status"] == "optimal") > 0.9
    assert log["x"][-1] > log["x"][0] + 30
    # zero mismatch: one env step of the planned controls lands where the plan predicted
    env.reset(seed=5)
    ctl = rho.RHOController(env.env_cfg.__dict__ if hasattr(env, "env_cfg") else {})
    sc = env.scene()
    u = ctl.act(sc, 12.0, sc.ego.y)
    assert u.shape == (ctl.decision_steps, 2)
    env.step_controls(u)
    e = env.scene().ego
    np.testing.assert_allclose([e.x, e.y, e.heading], ctl.last.states[len(u)], atol=1e-9)


def test_terminal_safe_stop_behind_a_standing_pedestrian(opt):
    # a pedestrian standing in our lane 40 m ahead, we come at 16 m/s: the 2 s horizon alone would let us
    # keep speed; the terminal row makes the plan end where braking at b_term still stops in time
    ped = Participant("pedestrian", 1, 60.0, 4.0, 0.6, 0.6, -math.pi / 2, 0.0)
    sc = _scene(EgoView(20.0, 4.0, 0.0, 16.0), [ped])
    opt.reset()
    plan = opt.solve(sc, 16.0, 4.0)
    assert plan.status == "optimal"
    xN, vN = plan.states[-1, 0], plan.controls[-1, 0]
    b = opt.cfg.terminal_brake_mps2
    assert xN + 2.5 + vN**2 / (2 * b) <= 60.0 - 0.3 - opt.cfg.margin_lon_m + 1e-2
    assert vN < 15.0  # it has started braking
    free = rho.RecedingHorizonOptimizer({"terminal_brake_mps2": 0.0, **CV}).solve(sc, 16.0, 4.0)
    assert free.controls[-1, 0] > vN + 1.0  # without the terminal row it would not


def test_terminal_row_assumes_the_leader_may_brake_at_obstacle_decel():
    # safe_stop 'terminal': a vehicle 15 m ahead in our lane at 10 m/s, we come at 16 m/s: the
    # harder the leader may brake (b_o), the nearer its stopping point, the slower our plan must end
    lead = Participant("vehicle", 1, 35.0, 4.0, 5.0, 2.0, 0.0, 10.0)
    sc = _scene(EgoView(20.0, 4.0, 0.0, 16.0), [lead])
    ends = {}
    for bo in (3.0, 8.0):
        plan = rho.RecedingHorizonOptimizer({**TERMINAL_STOP, "obstacle_decel_mps2": bo}).solve(sc, 16.0, 4.0)
        assert plan.status == "optimal", (bo, plan.status)
        xN, vN = plan.states[-1, 0], plan.controls[-1, 0]
        xo = 35.0 + 10.0 * 2.0 - 2.5  # the leader's rear at the horizon's end (constant velocity)
        assert xN + 2.5 + vN**2 / 8.0 <= xo - 1.0 + 10.0**2 / (2 * bo) + 1e-2
        ends[bo] = vN
    assert ends[8.0] < ends[3.0] - 0.5, ends


def _stop_margin(plan, x_stop, cfg):
    """Per step i ≥ 1: (x_stop − m_lon − L/2) − (x_i + (w/2)|φ_i| + v_i²/(2b)) (m; ≥ 0: the safe-stop row holds)."""
    x, phi, v = plan.states[1:, 0], plan.states[1:, 2], plan.controls[:, 0]
    return (x_stop - cfg.margin_lon_m - 2.5) - (x + 1.0 * np.abs(phi) + v**2 / (2 * cfg.terminal_brake_mps2))


def test_every_step_rows_keep_the_plan_able_to_stop_behind_the_leaders_worst_case_stop():
    # a leader 30 m ahead at 10 m/s, we come at 16 m/s. The terminal row does not see it at all (outside the
    # 2 s reach) and the plan ends at ~16 m/s; with safe_stop 'every_step' every state of the plan can still
    # stop behind where the leader stops if it brakes at b_o = 6 m/s² now
    lead = Participant("vehicle", 1, 50.0, 4.0, 5.0, 2.0, 0.0, 10.0)
    sc = _scene(EgoView(20.0, 4.0, 0.0, 16.0), [lead])
    cfg = rho.RHOConfig()
    assert cfg.safe_stop == "every_step" and cfg.obstacle_decel_mps2 == 6.0
    plan = rho.RecedingHorizonOptimizer(cfg).solve(sc, 16.0, 4.0)
    assert plan.status == "optimal", plan.solver_status
    x_stop = 50.0 - 2.5 + 10.0**2 / (2 * 6.0)
    assert _stop_margin(plan, x_stop, cfg).min() >= -1e-3
    assert plan.controls[-1, 0] < 13.0  # it brakes
    terminal = rho.RecedingHorizonOptimizer(TERMINAL_STOP).solve(sc, 16.0, 4.0)
    assert terminal.status == "optimal"
    assert terminal.controls[-1, 0] > 15.0 and _stop_margin(terminal, x_stop, cfg).min() < -3.0


@pytest.mark.parametrize("decel", [3.0, 6.0])
def test_closed_loop_behind_a_leader_braking_to_a_stop(decel):
    # 0.5 s decisions, the leader brakes to a stop 1 s in; the RHO only ever predicts it at constant
    # velocity. The rows at every step keep at least the margin; the terminal row runs into it
    for gap in (15.0, 25.0, 40.0):
        res = rho.braking_leader(None, leader_decel_mps2=decel, gap_m=gap)
        assert res["min_gap_m"] >= rho.RHOConfig().margin_lon_m - 0.05, (gap, res["min_gap_m"], res["status"])
        assert res["ego_v_mps"][-1] < 0.5 and res["lead_v_mps"][-1] == 0.0
    terminal = rho.braking_leader(TERMINAL_STOP, leader_decel_mps2=decel, gap_m=25.0)
    assert terminal["min_gap_m"] < 0.0


def test_emergency_brake_does_not_steer_into_a_car_beside_it():
    # half-way into a lane change to the right (y = 6.2, nearest centre 8), a car level with us at y = 8:
    # 'clearest' brakes holding the lateral position or going back; 'nearest' steers into it
    car = Participant("vehicle", 1, 21.0, 8.8, 5.0, 2.0, 0.0, 10.0)
    ego = EgoView(20.0, 6.2, 0.0, 10.0)
    sc = _scene(ego, [car])
    for name, cfg in (("clearest", rho.RHOConfig()), ("nearest", rho.RHOConfig(fallback_lateral="nearest"))):
        opt = rho.RecedingHorizonOptimizer(cfg)
        plan = opt._fallback(sc, np.array([10.0, 8.0]), None, "test", False, 0.0, 0, 0.0, None)
        assert plan.status == "fallback_brake"
        if name == "clearest":
            assert plan.safe and plan.states[-1, 1] < 6.5, plan.states[-1]
        else:
            assert not plan.safe and plan.states[-1, 1] > 7.0


def test_no_cutting_in_front_of_a_fast_follower():
    # a car 7 m behind us (centres; 2 m bumper gap) in the right lane at 12 m/s, we drive 10 m/s and want
    # that lane: braking at b = 4 it could not stop behind where we stop braking at 5 (needs 8 m), so
    # the default RHO keeps our side; with the terminal row it cuts in front of it
    fol = Participant("vehicle", 1, 13.0, 8.0, 5.0, 2.0, 0.0, 12.0)
    sc = _scene(EgoView(20.0, 4.0, 0.0, 10.0), [fol])
    plan = rho.RecedingHorizonOptimizer().solve(sc, 10.0, 8.0)
    assert not plan.fallback and plan.safe
    y_side = 8.0 - 1.0 - 0.3 - 1.0  # its left edge − m_lat − our half width: we stay on our side of it
    assert plan.states[:, 1].max() <= y_side + 1e-3, plan.states[:, 1]
    terminal = rho.RecedingHorizonOptimizer(TERMINAL_STOP).solve(sc, 10.0, 8.0)
    assert terminal.states[:, 1].max() > y_side + 0.5, terminal.states[:, 1]


def test_checkpoint_rho_config_roundtrip():
    cfg = rho_config("proposed", {"margin_lon_m": 2.0})
    full = rho_record(cfg)
    assert full["margin_lon_m"] == 2.0 and full["safe_stop"] == "every_step"
    assert from_dict(rho.RHOConfig, full) == cfg == rho.RHOConfig(margin_lon_m=2.0)
    assert rho_config("rl") is None and rho_record(None) is None
    with pytest.raises(ValueError, match="safe_stop"):
        rho.RHOConfig(safe_stop="sometimes")


def test_rho_bench_writes_the_timing_json(tmp_path):
    """``rho-bench`` end to end on a handful of scenes: the JSON has the promised keys (written outside data/:
    no MANIFEST line)."""
    out = tmp_path / "b.json"
    assert rho_bench.cli_rho_bench(["--scenes", "12", "--rebuild", "2", "--closed-loop-steps", "5", "--no-progress",
                                 "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    for key in ("n_scenes", "median_ms", "p99_ms", "converged_rate", "fallback_rate", "rebuild_median_ms",
                "speedup_vs_rebuild", "closed_loop_steps_per_s", "speedup_vs_opti", "p99_over_median",
                "unsafe_returned_rate", "solver_converged_rate"):
        assert key in res and np.isfinite(res[key]), key
        assert key == "n_scenes" or np.isfinite(res["fast"].get(key, res[key])), key
    assert res["fast"]["config"] == rho.FAST and set(res["goals"]) == {"default", "fast", "default_vs_previous"}
    assert set(res["goals"]["fast"]) == set(rho_bench.GOALS)
    assert set(res["goals"]["default_vs_previous"]) == set(rho_bench.PREVIOUS_GOALS)
    assert res["previous_default"]["config"] == rho.CONSTANT_VELOCITY and res["median_over_previous"] > 0
    assert res["n_scenes"] == 12 and 0.0 <= res["converged_rate"] <= 1.0
    assert res["rebuild_median_ms"] > 0 and len(res["samples"]["wall_ms"]) == 12
    assert res["provenance"]["command"].startswith("python -m selfevo_lite rho-bench --scenes 12")
    with pytest.raises(UserError, match="must be >= 1"):  # one line, exit 2 on the command line
        rho_bench.cli_rho_bench(["--scenes", "0", "--out", str(out)])


# ------------------------------------------------------------------------------ re-check, merge guard
def test_merge_guard_grows_a_far_lane_car_towards_the_ego_only():
    # ego in the left lane (y = 8); a car two lanes away (y = 0) level with it, one in the middle lane, one
    # two lanes away but 60 m ahead: only the first grows towards the ego, by 2 m/s·t up to one lane (4 m)
    far = Participant("vehicle", 1, 21.0, 0.0, 5.0, 2.0, 0.0, 10.0)
    mid = Participant("vehicle", 2, 10.0, 4.0, 5.0, 2.0, 0.0, 10.0)
    ahead = Participant("vehicle", 3, 80.0, 0.0, 5.0, 2.0, 0.0, 10.0)
    ped = Participant("pedestrian", 4, 22.0, 0.0, 0.6, 0.6, 0.0, 0.0)
    sc = _scene(EgoView(20.0, 8.0, 0.0, 10.0), [far, mid, ahead, ped])
    off = rho.predict_boxes(sc, 20, 0.1)
    on = rho.predict_boxes(sc, 20, 0.1, merge_guard_mps=2.0)
    t = 0.1 * np.arange(1, 21)
    np.testing.assert_allclose(on.ymax[0] - off.ymax[0], np.minimum(2.0 * t, 4.0))
    np.testing.assert_allclose(on.ymin, off.ymin)
    for j in (1, 2, 3):
        np.testing.assert_allclose(on.ymax[j], off.ymax[j])
    # mirrored: ego in the right lane, the car two lanes to the left grows downwards
    sc2 = _scene(EgoView(20.0, 0.0, 0.0, 10.0), [Participant("vehicle", 1, 18.0, 8.0, 5.0, 2.0, 0.0, 10.0)])
    on2, off2 = rho.predict_boxes(sc2, 20, 0.1, merge_guard_mps=2.0), rho.predict_boxes(sc2, 20, 0.1)
    np.testing.assert_allclose(off2.ymin[0] - on2.ymin[0], np.minimum(2.0 * t, 4.0))
    # a car two lanes away that already drifts towards the middle lane grows no further than that lane
    # (grown into the ego's own lane instead, it would leave the ego no plan at all)
    drift = Participant("vehicle", 1, 28.0, 7.3, 5.0, 2.0, -0.27, 10.2)
    sc3 = _scene(EgoView(20.0, 0.0, 0.0, 18.0), [drift])
    on3, off3 = rho.predict_boxes(sc3, 20, 0.1, merge_guard_mps=2.0), rho.predict_boxes(sc3, 20, 0.1)
    assert on3.ymin.min() >= 4.0 - on3.ey[0] - 1e-9 and np.all(on3.ymin <= off3.ymin)
    with pytest.raises(ValueError, match="merge_guard_mps"):
        rho.RHOConfig(merge_guard_mps=-1.0)


def test_merge_guard_keeps_the_ego_out_of_the_lane_between():
    # the trace of evaluation seed 1084 (proposed, seed 0) in small: ego in the left lane asks for the
    # middle one while a car in the right lane is level with it (MOBIL may move it there at any moment)
    car = Participant("vehicle", 1, 21.0, 0.0, 5.0, 2.0, 0.0, 9.0)
    sc = _scene(EgoView(20.0, 8.0, 0.0, 10.0), [car])
    free = rho.RecedingHorizonOptimizer(rho.RHOConfig(merge_guard_mps=0.0)).solve(sc, 10.0, 4.0)
    guard = rho.RecedingHorizonOptimizer(rho.RHOConfig(merge_guard_mps=2.0)).solve(sc, 10.0, 4.0)
    assert free.states[-1, 1] < 5.0, free.states[:, 1]  # without the guard it goes
    assert guard.safe and guard.states[:, 1].min() > 6.0, guard.states[:, 1]  # with it, it waits


def test_merge_guard_boundary_cap_blocks_the_lane_between():
    # 'boundary': the box of the car two lanes away grows at 4 m/s up to the edge of the ego's lane (y = 6 for
    # lanes at 0, 4, 8); 'centre': only to the middle lane's centre plus its half width (y = 5)
    car = Participant("vehicle", 1, 21.0, 0.0, 5.0, 2.0, 0.0, 9.0)
    sc = _scene(EgoView(20.0, 8.0, 0.0, 10.0), [car])
    t = 0.1 * np.arange(1, 21)
    off = rho.predict_boxes(sc, 20, 0.1)
    b = rho.predict_boxes(sc, 20, 0.1, merge_guard_mps=4.0, merge_guard_cap="boundary")
    c = rho.predict_boxes(sc, 20, 0.1, merge_guard_mps=4.0, merge_guard_cap="centre")
    np.testing.assert_allclose(b.ymax[0], np.minimum(off.ymax[0] + 4.0 * t, 6.0))
    np.testing.assert_allclose(c.ymax[0], np.minimum(off.ymax[0] + 4.0 * t, 5.0))
    assert rho.RHOConfig().merge_guard_cap == "boundary" and rho.RHOConfig().merge_guard_mps == 4.0
    # the plan (the episode-1037 situation in small: ego in the left lane asks for the right one while the
    # car there is level with it) keeps the ego's footprint out of the middle lane: y ≥ 6 + m_lat + half width
    cfg = rho.RHOConfig()
    plan = rho.RecedingHorizonOptimizer(cfg).solve(sc, 10.0, 0.0)
    assert plan.safe and plan.states[:, 1].min() >= 6.0 + cfg.margin_lat_m + 1.0 - 1e-2, plan.states[:, 1]
    centre = rho.RecedingHorizonOptimizer(rho.RHOConfig(merge_guard_mps=2.0, merge_guard_cap="centre")).solve(sc, 10.0, 0.0)
    assert centre.states[:, 1].min() < plan.states[:, 1].min() - 0.3, (centre.states[:, 1], plan.states[:, 1])
    with pytest.raises(ValueError, match="merge_guard_cap"):
        rho.RHOConfig(merge_guard_cap="lane")


def test_static_detour_moves_a_target_off_a_parked_car():
    # the chapter-7 course in small: a parked car in the left lane (y = 8), nose turned into the middle lane
    # (axis-aligned box y in [4.7, 8.1]), 25 m ahead; the policy asks for the left lane
    car = Participant("obstacle", 1, 45.0, 6.4, 4.6, 1.9, -0.36, 0.0)
    sc = _scene(EgoView(20.0, 8.0, 0.0, 10.0), [car])
    opt = rho.RecedingHorizonOptimizer()
    d = opt.static_detour(sc, 8.0)
    half = 1.0 + opt.cfg.margin_lat_m + opt.cfg.select_margin_m
    ey = 0.5 * (abs(np.sin(-0.36)) * 4.6 + abs(np.cos(-0.36)) * 1.9)
    assert d <= 6.4 - ey - half + 1e-9 and d > 6.4 - ey - half - 0.06, d  # the nearest clear y, below it
    plan = opt.solve(sc, 10.0, 8.0)
    assert plan.detour_m == pytest.approx(d - 8.0) and "static detour" in plan.solver_status
    assert plan.safe and plan.states[-1, 1] < 7.0, plan.states[:, 1]  # on its way round
    # a clear target, a car already passed, one beyond the window, or a vehicle: nothing moves
    assert opt.static_detour(sc, 0.0) == 0.0
    assert opt.static_detour(_scene(EgoView(60.0, 8.0, 0.0, 10.0), [car]), 8.0) == 8.0
    far = Participant("obstacle", 1, 200.0, 6.4, 4.6, 1.9, -0.36, 0.0)
    assert opt.static_detour(_scene(EgoView(20.0, 8.0, 0.0, 10.0), [far]), 8.0) == 8.0
    veh = Participant("vehicle", 1, 45.0, 8.0, 5.0, 2.0, 0.0, 0.0)
    assert opt.static_detour(_scene(EgoView(20.0, 8.0, 0.0, 10.0), [veh]), 8.0) == 8.0
    # the whole road blocked: the target stays (the ego stops behind it)
    wall = Participant("obstacle", 1, 45.0, 4.0, 2.0, 12.0, 0.0, 0.0)
    assert opt.static_detour(_scene(EgoView(20.0, 8.0, 0.0, 10.0), [wall]), 8.0) == 8.0
    # switched off, the plan stays in the blocked lane and brakes
    off = rho.RecedingHorizonOptimizer(rho.RHOConfig(static_detour=False)).solve(sc, 10.0, 8.0)
    assert off.detour_m == 0.0 and off.states[:, 1].min() > 7.0
    with pytest.raises(ValueError, match="static_detour_s"):
        rho.RHOConfig(static_detour_s=0.0)


def test_training_envs_have_no_static_obstacles():
    """The static detour never acts in training: it only acts on static obstacles, and the training env of every
    RHO method has none."""
    assert EnvConfig().obstacles == []
    for m in ("rl_rho", "proposed"):  # the SAC runs in the RHO wrapper (bc_rho is not trained in an env)
        assert m in WRAPPED
        assert not load_train_config(m).env.get("obstacles"), m


def test_plan_still_safe_checks_the_rest_of_a_plan_in_a_newer_scene():
    opt = rho.RecedingHorizonOptimizer()
    sc = _scene(EgoView(20.0, 4.0, 0.0, 10.0))
    plan = opt.solve(sc, 10.0, 4.0)
    assert plan.status == "optimal"
    assert opt.plan_still_safe(sc, plan.controls[1:])
    # a car now stands 12 m ahead in our lane: driving on at 10 m/s hits it within the horizon
    blocked = _scene(EgoView(20.0, 4.0, 0.0, 10.0), [Participant("obstacle", 1, 32.0, 4.0, 4.0, 2.0, 0.0, 0.0)])
    assert not opt.plan_still_safe(blocked, plan.controls[1:])
    for bad in (np.zeros((0, 2)), np.full((3, 2), np.nan), "junk"):
        assert opt.plan_still_safe(sc, bad) is False


# ------------------------------------------------------------------------------ pedestrian look-ahead
def test_pedestrian_sweep_covers_the_path_to_the_stopping_time():
    # a pedestrian walking towards -y at 1.35 m/s: with τ = 3.7 s its box at step i reaches down to where it
    # will be at t_i + τ; a standing pedestrian and a lane-changing car are not swept
    walk = Participant("pedestrian", 1, 55.0, 8.6, 0.6, 0.6, -math.pi / 2, 1.35)
    stand = Participant("pedestrian", 2, 60.0, 11.0, 0.6, 0.6, -math.pi / 2, 0.0)
    car = Participant("vehicle", 3, 40.0, 2.0, 5.0, 2.0, 0.1, 10.0)
    sc = _scene(EgoView(20.0, 4.0, 0.0, 14.8), [walk, stand, car])
    off = rho.predict_boxes(sc, 20, 0.1)
    on = rho.predict_boxes(sc, 20, 0.1, pedestrian_sweep_s=3.7)
    t = 0.1 * np.arange(1, 21)
    np.testing.assert_allclose(on.ymin[0], 8.6 - 0.3 - 1.35 * (t + 3.7), atol=1e-9)
    np.testing.assert_allclose(on.ymax[0], off.ymax[0])  # the side it walks away from stays where it is now
    np.testing.assert_allclose(on.xmin[0], off.xmin[0], atol=1e-9)
    for j in (1, 2):
        for f in ("xmin", "xmax", "ymin", "ymax"):
            np.testing.assert_allclose(getattr(on, f)[j], getattr(off, f)[j])
    with pytest.raises(ValueError, match="pedestrian_lookahead"):
        rho.RHOConfig(pedestrian_lookahead="far")


def _stop_x(plan, cfg):
    """Where the ego's front would stop (m): x + L/2 at the horizon's end plus v²/(2b) at the safe-stop rows' b."""
    return plan.states[-1, 0] + 2.5 + plan.controls[-1, 0] ** 2 / (2 * cfg.terminal_brake_mps2)


def test_pedestrian_lookahead_brakes_for_one_that_arrives_after_the_horizon():
    # an evaluation episode in small: ego in the middle lane at 14.8 m/s, a pedestrian
    # 35 m ahead walking into the ego's lane, which its box reaches after 2.7 s (beyond the 2 s horizon; the
    # ego's front is level with it after 2.2 s, a fraction of a second earlier). 'horizon' plans
    # at full speed past it; 'stopping' treats it as ahead in the lane now (behind rows + safe-stop rows) and
    # brakes while it still can stop
    ped = Participant("pedestrian", 1, 55.0, 9.0, 0.6, 0.6, -math.pi / 2, 1.35)
    sc = _scene(EgoView(20.0, 4.0, 0.0, 14.8), [ped])
    horizon = rho.RecedingHorizonOptimizer(rho.RHOConfig(pedestrian_lookahead="horizon", **CV)).solve(sc, 14.8, 4.0)
    stopping = rho.RecedingHorizonOptimizer(rho.RHOConfig(pedestrian_lookahead="stopping", **CV)).solve(sc, 14.8, 4.0)
    assert horizon.success and not (horizon.modes == rho.BEHIND).any()
    assert stopping.success and stopping.safe and (stopping.modes == rho.BEHIND).any(), stopping.solver_status
    assert stopping.controls[-1, 0] < horizon.controls[-1, 0] - 3.0, (stopping.controls[:, 0], horizon.controls[:, 0])
    # and the ego still stops before it: x + L/2 + v²/(2b) at the horizon's end stays behind the pedestrian
    stop_x = _stop_x(stopping, rho.RHOConfig(pedestrian_lookahead="stopping", **CV))
    assert stop_x <= 55.0 - 0.3, stop_x


def test_pedestrian_yield_blocks_the_rest_of_the_crossing_only_where_the_ego_can_stop():
    # 'yield': a walking pedestrian more than s = (stopping distance + margin) ahead of the ego's front
    # occupies, at every step, the rest of its path to the road edge it walks towards; a nearer one (here
    # 12 m ahead with s = 15 m) and one alongside keep the plain τ sweep
    far = Participant("pedestrian", 1, 40.0, 9.0, 0.6, 0.6, -math.pi / 2, 1.2)    # walking down, 17 m ahead
    near = Participant("pedestrian", 4, 35.0, 9.0, 0.6, 0.6, -math.pi / 2, 1.2)   # 12 m ahead
    beside = Participant("pedestrian", 2, 21.0, 7.0, 0.6, 0.6, math.pi / 2, 1.2)  # walking up, alongside
    car = Participant("vehicle", 3, 60.0, 4.0, 5.0, 2.0, 0.0, 10.0)
    sc = _scene(EgoView(20.0, 4.0, 0.0, 10.0), [far, near, beside, car])
    sweep = rho.predict_boxes(sc, 20, 0.1, pedestrian_sweep_s=2.0)
    yld = rho.predict_boxes(sc, 20, 0.1, pedestrian_sweep_s=2.0, pedestrian_yield_m=15.0)
    np.testing.assert_allclose(yld.ymin[0], sc.l_min - 0.3)       # to the far edge, at every step
    np.testing.assert_allclose(yld.ymax[0], sweep.ymax[0])        # the side it has left stays free
    for j in (1, 2, 3):
        for f in ("xmin", "xmax", "ymin", "ymax"):
            np.testing.assert_allclose(getattr(yld, f)[j], getattr(sweep, f)[j])
    assert rho.RHOConfig().pedestrian_lookahead == "stopping"  # 'yield' is an option (chapter 5, 5.5d)
    # the optimiser's s: v²/(2b) + margin_lon_m (10 m/s, b = 4: 12.5 + 1): the far one yields, the near not
    p = rho.RecedingHorizonOptimizer(rho.RHOConfig(pedestrian_lookahead="yield", **CV))._predict(sc)
    assert p.ymin[0, 0] == pytest.approx(sc.l_min - 0.3) and p.ymin[1, 0] > 4.0


def test_pedestrian_yield_stops_before_a_crossing_instead_of_passing_in_front():
    # an evaluation episode in small: ego in lane 0 at 7.7 m/s, a pedestrian 13 m
    # ahead, two lanes over, walking towards the ego's lane (the ego can still stop for it: 10.2 m from the
    # ego's front to its near side > 7.7²/8 + 1 = 8.4 m). 'stopping' sees it reach the ego's band only
    # after the horizon plus the stopping time and plans to speed past in front of it (in the episode the
    # ego then slowed, and braked to a stop in the pedestrian's path); 'yield' stops before its path: at the
    # horizon's end the ego's front plus its braking distance stays behind the pedestrian's near side
    ped = Participant("pedestrian", 1, 33.0, 7.0, 0.6, 0.6, -math.pi / 2, 1.2)
    sc = _scene(EgoView(20.0, 0.0, 0.0, 7.7), [ped])
    stop_x = {}
    for look in ("stopping", "yield"):
        cfg = rho.RHOConfig(pedestrian_lookahead=look, **CV)
        p = rho.RecedingHorizonOptimizer(cfg).solve(sc, 19.0, 0.0)
        assert p.success and p.safe, (look, p.solver_status)
        stop_x[look] = _stop_x(p, cfg)
    assert stop_x["stopping"] > 33.0 + 0.3, stop_x     # past the pedestrian's far side: in front of it
    assert stop_x["yield"] <= 33.0 - 0.3, stop_x


# ------------------------------------------------------------------------------ soft rows, Opti baseline
#: a car in the target lane 6 m ahead of our front bumper, slower than us: no plan can end behind it and
#: still be able to stop behind where it could stop (the hard NLP runs to the iteration cap), and the x-interval
#: pre-check does not see it (a lane change is possible, the conflict is in the safe-stop rows)
SQUEEZE = (EgoView(20.0, 4.0, 0.0, 12.0), [Participant("vehicle", 1, 31.0, 0.0, 5.0, 2.0, 0.0, 11.0)], 12.0, 0.0)


def test_soft_rows_never_apply_a_plan_with_a_positive_slack():
    ego, parts, v_f, d_f = SQUEEZE
    sc = _scene(ego, parts, t=5.0)
    hard = rho.RecedingHorizonOptimizer().solve(sc, v_f, d_f)
    assert hard.status != "optimal" and "precheck" not in hard.solver_status  # infeasible, not pre-checked
    soft = rho.RecedingHorizonOptimizer(rho.FAST)
    # the relaxed NLP itself converges, to a plan that keeps a slack: that plan is not applied
    att = soft._attempt(sc, rho.reference(sc, v_f, d_f), soft._predict(sc, 200.0), np.array([ego.speed, 0.0]),
                        20.0, soft.nlp.solver, cold=True)
    assert att["success"] and att["slack_m"] > soft.cfg.slack_tol_m and not att["ok"]
    plan = soft.solve(sc, v_f, d_f)
    assert plan.status != "optimal" and plan.fallback and not plan.success and plan.safe
    assert "slack" in plan.solver_status and plan.solver_calls >= 1 and plan.solver_converged == plan.solver_calls
    assert rho_bench.returned_plan_safe(plan, sc, soft.cfg)
    assert _independent_clearance_ok(plan, sc, soft.cfg)
    # the slack alone rejects it: without the clearance re-check of solved plans it is still not applied
    unchecked = rho.RecedingHorizonOptimizer(dict(rho.FAST, verify=False)).solve(sc, v_f, d_f)
    assert unchecked.status != "optimal" and "slack" in unchecked.solver_status
    assert rho_bench.returned_plan_safe(unchecked, sc, soft.cfg)


def test_soft_rows_agree_with_the_hard_ones_where_those_are_feasible(opt):
    soft = rho.RecedingHorizonOptimizer({**rho.FAST, **CV})
    for name, (ego, parts, v_f, d_f) in SCENES.items():
        sc = _scene(ego, parts)
        opt.reset()
        soft.reset()
        a, b = opt.solve(sc, v_f, d_f), soft.solve(sc, v_f, d_f)
        assert a.status == b.status, (name, a.solver_status, b.solver_status)
        if a.status == "optimal":
            assert np.array_equal(a.modes, b.modes), name
            np.testing.assert_allclose(a.controls, b.controls, atol=5e-3, err_msg=name)


#: the scenes chapter 5 builds (5.3 obstacle demo, 5.5 box ahead and close behind, merge guard, 5.5c/5.5d
#: pedestrians): target, and the RHOConfig fields the chapter sets
CHAPTER5 = {
    "demo": (EgoView(20.0, 4.0, 0.0, 11.0), [Participant("vehicle", 1, 32.0, 4.0, 5.0, 2.0, 0.0, 6.0),
                                              Participant("vehicle", 2, 16.0, 0.0, 5.0, 2.0, 0.0, 11.0),
                                              Participant("pedestrian", 3, 48.0, 10.5, 0.6, 0.6, -math.pi / 2, 1.4)],
             14.0, 0.0, {}, 0.0),
    "box_ahead": (EgoView(20.0, 4.0, 0.0, 15.0), [Participant("obstacle", 1, 27.5, 4.0, 4.0, 2.0, 0.0, 0.0)],
                  15.0, 4.0, {}, 0.0),
    "close_behind": (EgoView(184.3, 7.9, 0.0, 6.0), [Participant("vehicle", 1, 190.3, 8.0, 5, 2, 0.0, 6.0)],
                     16.0, 3.56, {}, 8.4),
    "merge_guard": (EgoView(20.0, 8.0, 0.0, 10.0), [Participant("vehicle", 1, 21.0, 0.0, 5.0, 2.0, 0.0, 9.0)],
                    10.0, 4.0, {}, 0.0),
    "pedestrian_horizon": (EgoView(20.0, 4.0, 0.0, 14.8),
                           [Participant("pedestrian", 1, 55.0, 9.0, 0.6, 0.6, -np.pi / 2, 1.35)], 14.8, 4.0,
                           {"pedestrian_lookahead": "horizon"}, 0.0),
    "pedestrian_stopping": (EgoView(20.0, 4.0, 0.0, 14.8),
                            [Participant("pedestrian", 1, 55.0, 9.0, 0.6, 0.6, -np.pi / 2, 1.35)], 14.8, 4.0,
                            {"pedestrian_lookahead": "stopping"}, 0.0),
    "yield_stopping": (EgoView(20.0, 0.0, 0.0, 7.7), [Participant("pedestrian", 1, 33.0, 7.0, 0.6, 0.6, -np.pi / 2, 1.2)],
                       19.0, 0.0, {"pedestrian_lookahead": "stopping"}, 0.0),
    "yield_yield": (EgoView(20.0, 0.0, 0.0, 7.7), [Participant("pedestrian", 1, 33.0, 7.0, 0.6, 0.6, -np.pi / 2, 1.2)],
                    19.0, 0.0, {"pedestrian_lookahead": "yield"}, 0.0),
}


@pytest.mark.parametrize("name", sorted(CHAPTER5))
def test_fast_configuration_makes_chapter_5s_decisions(name):
    ego, parts, v_f, d_f, kw, t = CHAPTER5[name]
    sc = Scene(t, ego, tuple(parts), **LANES)
    a = rho.RecedingHorizonOptimizer(kw).solve(sc, v_f, d_f)
    b = rho.RecedingHorizonOptimizer(dict(kw, **rho.FAST)).solve(sc, v_f, d_f)
    assert a.status == b.status and np.array_equal(a.modes, b.modes) and np.array_equal(a.obstacle_ids, b.obstacle_ids)
    np.testing.assert_allclose(a.controls, b.controls, atol=5e-3)
    cfg = rho.RHOConfig(**dict(kw, **rho.FAST))
    assert cfg.soft_constraints and (rho_bench.returned_plan_safe(b, sc, cfg) or b.status == "fallback_brake")


@pytest.mark.parametrize("decel", [3.0, 6.0])
def test_fast_configuration_behind_chapter_5s_braking_leader(decel):
    a = rho.braking_leader(None, leader_decel_mps2=decel, gap_m=25.0)
    b = rho.braking_leader(rho.FAST, leader_decel_mps2=decel, gap_m=25.0)
    assert b["min_gap_m"] >= 0.9 and abs(a["min_gap_m"] - b["min_gap_m"]) < 0.05
    assert list(a["status"]) == list(b["status"])


def test_fast_configuration_never_raises_on_the_bench_scenes():
    """The bench's recorded scenes (quick mode: a few dozen): every plan has finite controls, every returned
    plan but an emergency brake passes the independent clearance check, and the soft NLP always converges."""
    n = 40 if paths.quick() else 200
    scenes, targets, _, _ = rho_bench.record(n, 0, progress=False)
    r = rho_bench.replay(scenes, targets, rho.FAST)
    assert len(r["status"]) == n and set(r["status"]) <= {"optimal", "fallback_lane_keep", "fallback_shifted",
                                                          "fallback_brake"}
    assert np.all(r["checked_safe"] | (r["status"] == "fallback_brake"))
    assert np.sum(r["solver_converged"]) == np.sum(r["solver_calls"])


def test_opti_baseline_solves_the_same_nlp(opt):
    opti = rho.RecedingHorizonOptimizer(CV, opti=True)
    for name in ("ahead_static", "crossing"):
        ego, parts, v_f, d_f = SCENES[name]
        sc = _scene(ego, parts)
        opt.reset()
        a, b = opt.solve(sc, v_f, d_f), opti.solve(sc, v_f, d_f)
        opti.reset()
        assert a.status == b.status == "optimal", b.solver_status
        np.testing.assert_allclose(a.controls, b.controls, atol=5e-3)
    with pytest.raises(ValueError, match="IPOPT"):
        rho.OptiSolver(rho.RHOConfig(solver="fatrop"))


def test_soft_config_validation():
    for bad in (dict(soft_constraints=1), dict(slack_weight=0.0), dict(slack_tol_m=0.1)):
        with pytest.raises(ValueError, match=next(iter(bad))):
            rho.RHOConfig(**bad)
    assert rho.RHOConfig().soft_constraints is False  # the shipped policies' RHO
