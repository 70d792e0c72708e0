"""Chapter-7 graders: pass on the reference solutions, fail with a helpful message on wrong ones."""

import numpy as np

from selfevo_lite.exercises.grader import check
from _solutions import failure_messages as _msgs, load_solutions  # noqa: E402

sol = load_solutions("ch07")


def _failed(v):
    return [n for n, ok, _ in v.results if not ok]


def test_reference_solutions_pass():
    for name, fn in [("ch07.sensor_signals", sol.sensor_signals), ("ch07.two_pedestrians", sol.two_pedestrians)]:
        v = check(name, fn, verbose=False)
        assert v.passed, v.report()


def test_two_pedestrians_grades_the_scenario_alone():
    # no case drives a shipped policy: every case name is about the config
    v = check("ch07.two_pedestrians", sol.two_pedestrians, verbose=False)
    assert [n for n, _, _ in v.results] == [
        "a valid config with two pedestrians, well placed", "deterministic in the seed, and seeded",
        "both pedestrians cross a non-reacting ego's path", "each step-out leaves an attentive driver room to stop"]
    assert v.max_score == 5


def test_two_pedestrians_unavoidable_step_out_fails():
    def unavoidable(seed):  # a sprinter whose step-out rule lets her appear right in front of the bumper
        cfg = sol.two_pedestrians(seed)
        cfg["scripted"]["pedestrians"][1].update(speed_mps=8.0, brake_mps2=40.0, margin_m=0.0, reaction_s=0.0)
        return cfg

    v = check("ch07.two_pedestrians", unavoidable, verbose=False)
    assert _failed(v) == ["each step-out leaves an attentive driver room to stop"] and v.score == 3
    assert "No driver could avoid her" in _msgs(v) and "needs" in _msgs(v)


def test_sensor_signals_package_answer_is_refused():
    from selfevo_lite.study import episode_log

    def shortcut(t, heading, speed):
        r = episode_log.yaw_rate(np.unwrap(heading), float(np.diff(t)[0]))
        return r, np.asarray(speed)[1:] * r

    v = check("ch07.sensor_signals", shortcut, verbose=False)
    assert v.score == 0 and "selfevo_lite.study.episode_log.yaw_rate" in _msgs(v), v.report()


def test_sensor_signals_template_fails_cleanly():
    def template(t, heading, speed):
        raise NotImplementedError("compute the yaw rate and the lateral acceleration")

    v = check("ch07.sensor_signals", template, verbose=False)
    assert v.score == 0 and "NotImplementedError" in v.report()


def test_sensor_signals_wrong_answers_get_specific_hints():
    def degrees(t, heading, speed):
        r, ay = sol.sensor_signals(t, heading, speed)
        return np.degrees(r), ay

    v = check("ch07.sensor_signals", degrees, verbose=False)
    assert not v.passed and "deg/s" in _msgs(v)
    assert "straight line: zero yaw rate and a_lat" not in _failed(v)  # zero is zero in any unit

    def padded(t, heading, speed):
        r, ay = sol.sensor_signals(t, heading, speed)
        return np.r_[0.0, r], np.r_[0.0, ay]

    v = check("ch07.sensor_signals", padded, verbose=False)
    assert v.score == 0 and "K − 1" in _msgs(v)

    def fixed_dt(t, heading, speed):
        r = np.diff(np.unwrap(heading)) / 0.1
        return r, np.asarray(speed)[1:] * r

    v = check("ch07.sensor_signals", fixed_dt, verbose=False)
    assert _failed(v) == ["Δt from the time stamps"] and "time stamps" in _msgs(v)

    def no_unwrap(t, heading, speed):
        r = np.diff(heading) / np.diff(t)
        return r, np.asarray(speed)[1:] * r

    v = check("ch07.sensor_signals", no_unwrap, verbose=False)
    assert _failed(v) == ["heading wraps through ±π"] and "np.unwrap" in _msgs(v)

    def start_speed(t, heading, speed):
        r, _ = sol.sensor_signals(t, heading, speed)
        return r, np.asarray(speed)[:-1] * r

    v = check("ch07.sensor_signals", start_speed, verbose=False)
    assert "braking S-bend (speed changes)" in _failed(v) and "speed[1:]" in _msgs(v)

    def v_squared(t, heading, speed):
        r, _ = sol.sensor_signals(t, heading, speed)
        return r, np.asarray(speed)[1:] ** 2 * r

    v = check("ch07.sensor_signals", v_squared, verbose=False)
    assert not v.passed and "not v² · r" in _msgs(v)


def test_two_pedestrians_wrong_scenarios_fail_helpfully():
    from selfevo_lite.sim.scenarios import real_vehicle_test

    v = check("ch07.two_pedestrians", real_vehicle_test, verbose=False)  # the template: one pedestrian
    assert "expected 2 scripted pedestrians" in _msgs(v) and not v.passed

    def same_place(seed):
        cfg = sol.two_pedestrians(seed)
        p = cfg["scripted"]["pedestrians"]
        p[1]["x_m"] = p[0]["x_m"] + 10.0
        return cfg

    v = check("ch07.two_pedestrians", same_place, verbose=False)
    assert "at least 30 m" in _msgs(v)

    rng = np.random.default_rng()

    def unseeded(seed):
        cfg = sol.two_pedestrians(seed)
        cfg["scripted"]["pedestrians"][0]["x_m"] = 160.0 + float(rng.uniform(-5, 5))
        return cfg

    v = check("ch07.two_pedestrians", unseeded, verbose=False)
    assert _failed(v) == ["deterministic in the seed, and seeded"] and "default_rng(seed)" in _msgs(v)

    def bad_key(seed):
        cfg = sol.two_pedestrians(seed)
        cfg["scripted"]["pedestrians"][0]["speed"] = 1.0
        return cfg

    v = check("ch07.two_pedestrians", bad_key, verbose=False)
    assert v.score == 0 or "rejects the config" in _msgs(v)
    assert "speed" in _msgs(v)

    def too_slow_to_matter(seed):  # a pedestrian behind the ego's start
        cfg = sol.two_pedestrians(seed)
        cfg["scripted"]["pedestrians"][0]["x_m"] = 10.0
        return cfg

    v = check("ch07.two_pedestrians", too_slow_to_matter, verbose=False)
    assert "40 m ahead" in _msgs(v)
