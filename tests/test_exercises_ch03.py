"""Chapter-3 graders: pass on the reference solutions, fail with a helpful message on wrong ones."""

import numpy as np

from selfevo_lite.exercises.grader import check
from _solutions import load_solutions  # noqa: E402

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
