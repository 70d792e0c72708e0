"""Chapter-1 graders: pass on the reference solutions, fail with a helpful message on wrong ones."""

import math

from selfevo_lite.exercises.grader import check
from _solutions import failure_messages as _msgs, load_solutions  # noqa: E402

sol = load_solutions("ch01")


def test_reference_solutions_pass():
    for name, fn in [("ch01.reward_terms", sol.reward_terms), ("ch01.lidar_ray", sol.ray_index)]:
        v = check(name, fn, verbose=False)
        assert v.passed, v.report()


def test_reward_terms_template_fails_cleanly():
    def template(x_prev, x_next, speed, v_max, crashed, arrived, cfg):
        raise NotImplementedError("write the four terms")

    v = check("ch01.reward_terms", template, verbose=False)
    assert v.score == 0 and "NotImplementedError" in v.report()


def test_reward_terms_wrong_speed_term_and_sign():
    def no_normalise(x_prev, x_next, speed, v_max, crashed, arrived, cfg):
        t = sol.reward_terms(x_prev, x_next, speed, v_max, crashed, arrived, cfg)
        t["r_v"] = cfg.c_v * speed
        t["total"] = t["r_d"] + t["r_v"] + t["r_c"] + t["r_s"]
        return t

    v = check("ch01.reward_terms", no_normalise, verbose=False)
    assert not v.passed and "r_v = c_v · v_t / v_max" in _msgs(v)

    def hard_coded(x_prev, x_next, speed, v_max, crashed, arrived, cfg):  # ignores cfg
        r_c = -5.0 if crashed else 0.0
        r_s = 10.0 if arrived else 0.0
        r_d, r_v = 1.5 * (x_next - x_prev), 0.5 * speed / v_max
        return {"r_d": r_d, "r_v": r_v, "r_c": r_c, "r_s": r_s, "total": r_d + r_v + r_c + r_s}

    v = check("ch01.reward_terms", hard_coded, verbose=False)
    assert not v.passed
    failed = [n for n, ok, _ in v.results if not ok]
    assert failed == ["coefficients come from cfg"]

    def missing_total(*a):
        t = sol.reward_terms(*a)
        del t["total"]
        return t

    v = check("ch01.reward_terms", missing_total, verbose=False)
    assert v.score == 0 and "exactly the keys" in _msgs(v)


def test_lidar_ray_counter_clockwise_is_explained():
    def ccw(ex, ey, h, px, py):
        a = -(math.atan2(py - ey, px - ex) - h)
        return int(round((a % (2 * math.pi)) / (2 * math.pi / 240))) % 240

    v = check("ch01.lidar_ray", ccw, verbose=False)
    assert not v.passed and "counter-clockwise" in _msgs(v) and "ray 60" in _msgs(v)
    assert [ok for _, ok, _ in v.results][0]  # straight ahead is still right


def test_lidar_ray_forgotten_heading_floor_and_degrees():
    def no_heading(ex, ey, h, px, py):
        return sol.ray_index(ex, ey, 0.0, px, py)

    v = check("ch01.lidar_ray", no_heading, verbose=False)
    assert not v.passed and "heading" in _msgs(v)

    def floor(ex, ey, h, px, py):
        a = (math.atan2(py - ey, px - ex) - h) % (2 * math.pi)
        return int(math.floor(a / (2 * math.pi / 240))) % 240

    v = check("ch01.lidar_ray", floor, verbose=False)
    assert not v.passed and "NEAREST" in _msgs(v)

    def out_of_range(*a):
        return 240

    v = check("ch01.lidar_ray", out_of_range, verbose=False)
    assert v.score == 0 and "0..239" in _msgs(v)


def test_package_answers_are_refused():
    from selfevo_lite.sim import reward, state
    from selfevo_lite.sim.reward import reward_terms  # what a student may import at the top of the notebook

    def via_name(x_prev, x_next, speed, v_max, crashed, arrived, cfg):
        return reward_terms(x_prev, x_next, speed, v_max, crashed, arrived, cfg)

    def via_module(*args):
        return reward.reward_terms(*args)

    for shortcut in (reward_terms, via_name, via_module):
        v = check("ch01.reward_terms", shortcut, verbose=False)
        assert v.score == 0 and "implement this yourself" in _msgs(v), v.report()
        assert "selfevo_lite.sim.reward.reward_terms" in _msgs(v)
    assert reward.reward_terms is reward_terms  # restored

    v = check("ch01.lidar_ray", lambda *a: state.ray_index_of_point(*a), verbose=False)
    assert v.score == 0 and "selfevo_lite.sim.state.ray_index_of_point" in _msgs(v)
    v = check("ch01.lidar_ray", state.ray_index_of_point, verbose=False)
    assert v.score == 0 and "implement this yourself" in _msgs(v)
