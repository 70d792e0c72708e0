"""Chapter-3 graders: pass on the reference solutions, fail with a helpful message on wrong ones."""

import numpy as np

from selfevo_lite.exercises.grader import check
from _solutions import failure_messages as _msgs, load_solutions  # noqa: E402

sol = load_solutions("ch03")


def test_reference_solutions_pass():
    for name, fn in [("ch03.mix", sol.mix), ("ch03.action_map", sol.map_action), ("ch03.lambda_trend", sol.lambda_step)]:
        v = check(name, fn, verbose=False)
        assert v.passed, v.report()


def test_mix_swapped_weights_fails():
    v = check("ch03.mix", lambda at, a, lam: np.asarray(at) * lam + np.asarray(a) * (1 - np.asarray(lam)), verbose=False)
    assert not v.passed and "ã(1 − λ) + aλ" in v.report()


def test_mix_without_broadcast_fails_on_batches():
    def no_broadcast(at, a, lam):
        return np.asarray(at) * (1 - np.asarray(lam)) + np.asarray(a) * np.asarray(lam)

    v = check("ch03.mix", no_broadcast, verbose=False)
    assert not v.passed and "batch" in v.report()


def test_mix_template_fails_cleanly():
    def template(at, a, lam):
        raise NotImplementedError("write the mixing equation")

    v = check("ch03.mix", template, verbose=False)
    assert v.score == 0 and "NotImplementedError" in v.report()


def test_action_map_without_clipping_or_wrong_lambda_fails():
    def no_clip(raw, v_max, d_lo, d_hi, e0, e1):
        u = (np.asarray(raw, float) + 1) / 2
        return np.array([u[0] * v_max, d_lo + u[1] * (d_hi - d_lo)]), float(u[2]), float(e0 + u[3] * (e1 - e0))

    v = check("ch03.action_map", no_clip, verbose=False)
    assert not v.passed and "clipped" in v.report()

    def raw_lambda(raw, v_max, d_lo, d_hi, e0, e1):
        a, _, eta = sol.map_action(raw, v_max, d_lo, d_hi, e0, e1)
        return a, float(np.clip(raw[2], 0, 1)), eta

    v = check("ch03.action_map", raw_lambda, verbose=False)
    assert not v.passed and "λ = (raw[2] + 1)/2" in v.report()


def test_lambda_step_wrong_sign_fails_the_trend():
    def descent(at, a, ast, lam, lr):  # gradient *descent* on r: λ runs the wrong way
        return 2 * lam - sol.lambda_step(at, a, ast, lam, lr)

    v = check("ch03.lambda_trend", descent, verbose=False)
    assert not v.passed and "dr/dλ" in v.report()

    def unprojected(at, a, ast, lam, lr):
        at, a, ast = (np.asarray(x, float) for x in (at, a, ast))
        a_mix = at * (1 - lam) + a * lam
        return lam + lr * (-2.0 * float(np.dot(a_mix - ast, a - at)))

    v = check("ch03.lambda_trend", unprojected, verbose=False)
    assert not v.passed and "projected" in v.report()


def test_action_map_hard_coded_ranges_fail():
    def book_ranges_only(raw, v_max, d_lo, d_hi, e0, e1):  # ignores the range arguments
        return sol.map_action(raw, 20.0, 0.0, 8.0, 1.0, 12.0)

    v = check("ch03.action_map", book_ranges_only, verbose=False)
    assert [n for n, ok, _ in v.results if not ok] == ["other ranges: v_max = 30 m/s, d_f ∈ [-2, 10] m, η ∈ [2, 20]"]
    assert "from the arguments" in _msgs(v)


def test_package_answers_are_refused():
    from selfevo_lite import mixing
    from selfevo_lite.exercises import ch03

    v = check("ch03.mix", lambda at, a, lam: mixing.mix(at, a, lam), verbose=False)
    assert v.score == 0 and "selfevo_lite.mixing.mix" in _msgs(v)

    def map_shortcut(raw, v_max, d_lo, d_hi, e0, e1):
        return mixing.map_action(raw, mixing.ActionMap(v_max, d_lo, d_hi, e0, e1))

    v = check("ch03.action_map", map_shortcut, verbose=False)
    assert v.score == 0 and "selfevo_lite.mixing.map_action" in _msgs(v)
    v = check("ch03.lambda_trend", ch03._ref_step, verbose=False)
    assert v.score == 0 and "implement this yourself" in _msgs(v)
