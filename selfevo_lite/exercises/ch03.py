"""Chapter 3 exercises: the mixing equation, the SAC action map, and λ's trend.

| exercise | the student writes | checked against |
|---|---|---|
| ``ch03.mix`` | ``mix(a_tilde, a, lam) -> a_mix`` (numpy; λ scalar or one per row) | the paper's ã(1 − λ) + aλ |
| ``ch03.action_map`` | ``map_action(raw, v_max, d_lo, d_hi, eta_min, eta_max) -> (a, lam, eta)`` | :func:`selfevo_lite.mixing.map_action` |
| ``ch03.lambda_trend`` | ``lambda_step(a_tilde, a, a_star, lam, lr) -> lam_next`` (projected gradient ascent on r = −‖a_mix − a*‖²) | the analytic gradient, and where λ goes when ã or a is right |
"""

from __future__ import annotations

import numpy as np

from selfevo_lite.exercises.grader import Case, GradeError, answer, case_rng, exercise, expect_close


# ------------------------------------------------------------------------------------------- mix
@exercise("ch03.mix", doc="the policy-mixing equation a_mix = ã(1 − λ) + aλ",
          objective="implement the paper's policy-mixing equation, vectorised over a batch with one λ per row",
          difficulty=1, minutes=10, forbidden=("selfevo_lite.mixing:mix",))
def _mix_cases():
    def scalar(f):
        expect_close(f(np.array([10.0, 4.0]), np.array([20.0, 0.0]), 0.25), [12.5, 3.0],
                     "mix([10, 4], [20, 0], λ=0.25) — a_mix = ã(1 − λ) + aλ")

    def ends(f):
        at, a = np.array([8.0, 1.0]), np.array([15.0, 7.0])
        expect_close(f(at, a, 0.0), at, "λ = 0 must give the basic model's ã")
        expect_close(f(at, a, 1.0), a, "λ = 1 must give the SAC's a")

    def batch(f):
        rng = case_rng(3)
        at, a, lam = rng.normal(size=(6, 2)), rng.normal(size=(6, 2)), rng.uniform(size=6)
        want = at * (1 - lam[:, None]) + a * lam[:, None]
        expect_close(f(at, a, lam), want, "a batch of 6 rows with one λ per row (shape (6,)) — broadcast λ over "
                     "the two action components", atol=1e-9)

    def no_mutation(f):
        at, a = np.array([1.0, 2.0]), np.array([3.0, 4.0])
        f(at, a, 0.5)
        if not (np.array_equal(at, [1.0, 2.0]) and np.array_equal(a, [3.0, 4.0])):
            raise GradeError("mix changed its inputs in place; return a new array instead")

    return [Case("scalar λ", scalar), Case("λ = 0 and λ = 1", ends), Case("batch, λ per row", batch),
            Case("inputs unchanged", no_mutation)]


# ------------------------------------------------------------------------------------ action map
def _ref_map(raw, v_max, d_lo, d_hi, eta_min, eta_max):
    from selfevo_lite.mixing import ActionMap, map_action

    return map_action(raw, ActionMap(v_max, d_lo, d_hi, eta_min, eta_max), "proposed")


#: the book's ranges: v_max (m/s), d_f ∈ [d_lo, d_hi] (m), η ∈ [eta_min, eta_max]
BOOK_RANGES = (20.0, 0.0, 8.0, 1.0, 12.0)


def _check_map(f, raw, what, args=BOOK_RANGES):
    v_max, d_lo, d_hi, e0, e1 = args
    out = f(np.asarray(raw, dtype=float), *args)
    if not (isinstance(out, tuple) and len(out) == 3):
        raise GradeError(f"{what}: return a tuple (a, lam, eta), got {type(out).__name__}")
    a, lam, eta = out
    wa, wl, we = _ref_map(raw, *args)
    expect_close(a, wa, f"{what}: a = [v_f, d_f] for raw {list(np.round(raw, 3))} (v_f ∈ [0, {v_max:g}] m/s, "
                 f"d_f ∈ [{d_lo:g}, {d_hi:g}] m, from the arguments)", atol=1e-6)
    expect_close(lam, wl, f"{what}: λ = (raw[2] + 1)/2", atol=1e-6)
    expect_close(eta, we, f"{what}: η ∈ [{e0:g}, {e1:g}] from raw[3]", atol=1e-6)


@exercise("ch03.action_map", doc="map the 4-d SAC action in [-1, 1] to (a, λ, η)",
          objective="map a squashed SAC action onto the physical ranges of (a, λ, η), clipping what "
                    "leaves [-1, 1]",
          difficulty=1, minutes=10,
          forbidden=("selfevo_lite.mixing:map_action", "selfevo_lite.mixing:unmap_action"))
def _map_cases():
    rng = case_rng(7)
    return [
        Case("all −1 (the lower bounds)", lambda f: _check_map(f, [-1, -1, -1, -1], "all −1")),
        Case("all +1 (the upper bounds)", lambda f: _check_map(f, [1, 1, 1, 1], "all +1")),
        Case("the centre", lambda f: _check_map(f, [0, 0, 0, 0], "all 0")),
        Case("random actions", lambda f: [_check_map(f, r, "random") for r in rng.uniform(-1, 1, (5, 4))]),
        Case("out-of-range actions are clipped to [-1, 1]", lambda f: _check_map(f, [1.7, -3.0, 2.0, -1.2], "clipped")),
        Case("other ranges: v_max = 30 m/s, d_f ∈ [-2, 10] m, η ∈ [2, 20]",
             lambda f: [_check_map(f, r, "other ranges", args=(30.0, -2.0, 10.0, 2.0, 20.0))
                        for r in ([-1, -1, -1, -1], [1, 1, 1, 1], [0.3, -0.4, 0.1, 0.6])]),
    ]


# ---------------------------------------------------------------------------------- λ's trend
def _ref_step(a_tilde, a, a_star, lam, lr):
    at, aa, ast = (np.asarray(x, dtype=float) for x in (a_tilde, a, a_star))
    a_mix = at * (1 - lam) + aa * lam
    grad = -2.0 * float(np.dot(a_mix - ast, aa - at))  # dr/dλ for r = −‖a_mix − a*‖²
    return float(np.clip(lam + lr * grad, 0.0, 1.0))


@exercise("ch03.lambda_trend", doc="one projected gradient-ascent step on λ; where does λ go?",
          objective="derive dr/dλ of a quadratic reward, take a projected gradient step and predict "
                    "where λ converges when ã or a is right",
          difficulty=2, minutes=20, forbidden=("selfevo_lite.exercises.ch03:_ref_step",))
def _trend_cases():
    def gradient(f):
        rng = case_rng(11)
        for _ in range(5):
            at, a, ast = rng.normal(size=(3, 2))
            lam = float(rng.uniform(0.2, 0.8))
            got = f(at, a, ast, lam, 0.01)
            expect_close(got, _ref_step(at, a, ast, lam, 0.01),
                         "the projected step λ + lr·dr/dλ" + answer(" with r = −‖a_mix − a*‖², dr/dλ = −2 (a_mix − a*)·(a − ã)"),
                         atol=1e-9)

    def projection(f):
        got = f(np.array([0.0, 0.0]), np.array([10.0, 0.0]), np.array([10.0, 0.0]), 0.9, 1.0)
        expect_close(got, 1.0, "a big step past 1 must be projected back to λ = 1", atol=1e-12)
        got = f(np.array([0.0, 0.0]), np.array([10.0, 0.0]), np.array([0.0, 0.0]), 0.1, 1.0)
        expect_close(got, 0.0, "a big step below 0 must be projected back to λ = 0", atol=1e-12)

    def trend(f):
        at, a = np.array([9.0, 4.0]), np.array([14.0, 0.0])
        for a_star, want, story in ((at, 0.0, "the basic model is right (a* = ã)"),
                                    (a, 1.0, "the SAC's action is right (a* = a)")):
            lam = 0.5
            for _ in range(200):
                lam = float(f(at, a, a_star, lam, 0.01))
            if abs(lam - want) > 1e-3:
                raise GradeError(f"when {story}, 200 steps from λ = 0.5 should reach λ = {want:g}; yours reached {lam:.4f}")

    return [Case("the gradient step", gradient), Case("projection onto [0, 1]", projection),
            Case("λ → 0 where ã is good, λ → 1 where it is not", trend)]
