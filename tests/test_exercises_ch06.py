"""Chapter-6 graders: the reference solutions pass; shortcuts score 0; typical mistakes fail with a
message that names them."""

import math

import numpy as np

from selfevo_lite.exercises.grader import check
from selfevo_lite.sim.reward import RewardConfig
from _solutions import failure_messages as _msgs, load_solutions  # noqa: E402

sol = load_solutions("ch06")


def test_reference_solutions_pass():
    for name, fn in [("ch06.arrival_return", sol.arrival_return), ("ch06.wilson", sol.wilson_interval),
                     ("ch06.standing_plan", sol.standing_is_optimal)]:
        v = check(name, fn, verbose=False)
        assert v.passed, v.report()


def test_arrival_return_by_simulation_with_the_package_reward_is_refused():
    from selfevo_lite.sim.reward import reward_terms

    def simulated(route_m, v_max, dt, cfg=RewardConfig()):  # sums the package's reward instead of deriving
        x, total, v = 0.0, 0.0, v_max / 2
        while x < route_m:
            step = min(v * dt, route_m - x)
            total += reward_terms(x, x + step, step / dt, v_max, False, x + step >= route_m, cfg=cfg)["total"]
            x += step
        return total

    v = check("ch06.arrival_return", simulated, verbose=False)
    assert v.score == 0 and "implement this yourself" in _msgs(v), v.report()


def test_arrival_return_without_dt_names_the_decision_count():
    def no_dt(route_m, v_max, dt, cfg=RewardConfig()):
        return cfg.c_d * route_m + cfg.c_v * route_m / v_max + cfg.c_s

    v = check("ch06.arrival_return", no_dt, verbose=False)
    assert v.score == 0 and "misses Δt" in _msgs(v), v.report()


def test_arrival_return_without_success_reward_or_with_fixed_coefficients_fails():
    def no_cs(route_m, v_max, dt, cfg=RewardConfig()):
        return cfg.c_d * route_m + cfg.c_v * route_m / (v_max * dt)

    v = check("ch06.arrival_return", no_cs, verbose=False)
    assert v.score == 0 and "success reward c_s" in _msgs(v)

    def paper_numbers(route_m, v_max, dt, cfg=RewardConfig()):
        return 1.5 * route_m + 0.5 * route_m / (v_max * dt) + 10.0

    v = check("ch06.arrival_return", paper_numbers, verbose=False)
    assert not v.passed and "cfg" in " ".join(n for n, ok, _ in v.results if not ok)


def test_wilson_from_the_package_is_refused():
    from selfevo_lite.study import stats
    from selfevo_lite.study.stats import wilson

    def via_table(k, n):  # the package's interval reached through the module
        return tuple(stats.wilson(k, n))

    for shortcut in (wilson, lambda k, n: wilson(k, n), via_table):
        v = check("ch06.wilson", shortcut, verbose=False)
        assert v.score == 0 and "implement this yourself" in _msgs(v), v.report()
    assert stats.wilson(0, 30)[1] > 0.1


def test_wald_interval_fails_with_the_reason():
    def wald(k, n):
        p, z = k / n, 1.96
        h = z * math.sqrt(p * (1 - p) / n)
        return max(0.0, p - h), min(1.0, p + h)

    v = check("ch06.wilson", wald, verbose=False)
    assert not v.passed and "Wald interval" in _msgs(v), v.report()
    assert v.results[0][1] is False  # k = 0: zero width


def test_swapped_bounds_fail():
    v = check("ch06.wilson", lambda k, n: tuple(reversed(sol.wilson_interval(k, n))), verbose=False)
    assert v.score == 0 and "(lower, upper)" in _msgs(v)


def test_closed_form_matches_a_synthetic_episode_by_hand():
    # 3 decisions at 10, 10, 5 m/s with dt 0.5: 5 + 5 + 2.5 = 12.5 m
    cfg = RewardConfig()
    by_hand = cfg.c_d * 12.5 + cfg.c_v * (10 + 10 + 5) / 20 + cfg.c_s
    assert np.isclose(sol.arrival_return(12.5, 20.0, 0.5, cfg), by_hand)


def _failed(v) -> set[str]:
    return {name for name, ok, _ in v.results if not ok}


def test_standing_plan_one_bound_or_a_cold_start_alone_is_not_enough():
    def one_bound(planner, scene, v_f, d_f):  # the notebook's template
        return planner.last_objective <= planner.objective_with_min_speed(1.0, 10)[0]

    v = check("ch06.standing_plan", one_bound, verbose=False)
    assert v.score == 3 and "stationary point" in _msgs(v), v.report()
    assert all(n.startswith(("warm-started", "the same", "a cold start")) for n in _failed(v)), v.report()

    def cold_only(planner, scene, v_f, d_f):
        j = planner.last_objective
        planner.reset()
        planner.solve(scene, v_f, d_f)
        return planner.last_objective >= j - 1e-3

    v = check("ch06.standing_plan", cold_only, verbose=False)
    assert _failed(v) == {"a cold start stands too"}, v.report()


def test_standing_plan_always_true_false_or_not_a_bool_fails():
    v = check("ch06.standing_plan", lambda planner, scene, v_f, d_f: True, verbose=False)
    assert v.score == 3 and "cold start" in _msgs(v)
    v = check("ch06.standing_plan", lambda planner, scene, v_f, d_f: False, verbose=False)
    assert v.score == 3 and "last_objective before you solve again" in _msgs(v)
    v = check("ch06.standing_plan", lambda planner, scene, v_f, d_f: "yes", verbose=False)
    assert v.score == 0 and "return True or False" in _msgs(v)


def test_standing_plan_by_the_package_weighing_is_refused():
    from selfevo_lite import rho
    from selfevo_lite.rho import weigh_last_plan

    def via_package(planner, scene, v_f, d_f):  # the package's answer, reached by two names
        return weigh_last_plan(planner, scene, v_f, d_f).plan_is_best

    def via_module(planner, scene, v_f, d_f):
        return rho.weighing.weigh_last_plan(planner, scene, v_f, d_f).plan_is_best

    for shortcut in (via_package, via_module):
        v = check("ch06.standing_plan", shortcut, verbose=False)
        assert v.score == 0, v.report()
    assert callable(rho.weigh_last_plan) and rho.weigh_last_plan is weigh_last_plan  # restored after grading


def test_standing_cases_expect_what_the_package_weighing_finds():
    """The grader's expected answers are the package's: a drift of IPOPT or of the RHO that changes one shows
    here, as a wrong case rather than a student's wrong answer."""
    from selfevo_lite.exercises.ch06 import STANDING_CASES
    from selfevo_lite.rho import weigh_last_plan

    assert [c.want for c in STANDING_CASES].count(True) == 3 == [c.want for c in STANDING_CASES].count(False)
    for case in STANDING_CASES:
        w = weigh_last_plan(case.prepared(), case.scene, *case.target)
        assert w.plan_is_best == case.want, (case.name, w)
