"""Chapter-5 graders: pass on the reference solutions, fail helpfully on wrong ones."""

import casadi as ca
import numpy as np

from selfevo_lite.exercises.grader import check
from _solutions import failure_messages as _msgs, load_solutions  # noqa: E402

sol = load_solutions("ch05")


def test_reference_solutions_pass():
    for name, fn in (("ch05.quintic", sol.quintic), ("ch05.lateral_accel", sol.lateral_accel_constraint)):
        v = check(name, fn, verbose=False)
        assert v.passed, v.report()


def test_quintic_without_powers_of_T_fails():
    def t_is_one(p0, v0, a0, p1, v1, a1, T):  # the system written for T = 1 only
        return sol.quintic(p0, v0, a0, p1, v1, a1, 1.0)

    v = check("ch05.quintic", t_is_one, verbose=False)
    assert not v.passed
    assert v.results[0][1]  # rest to rest over 1 s is right by luck …
    assert "powers of T" in _msgs(v)  # … the others say what is wrong


def test_quintic_wrong_shape_fails():
    v = check("ch05.quintic", lambda *a: np.zeros(5), verbose=False)
    assert v.score == 0 and "6 coefficients" in _msgs(v)


def test_constraint_wrong_expression_fails():
    def forgot_square(state, control):
        return control[0] * ca.tan(control[1]) / 2.5, -2.0, 2.0

    v = check("ch05.lateral_accel", forgot_square, verbose=False)
    assert not v.passed and "v² tan(δ_f) / L" in _msgs(v)


def test_constraint_not_a_tuple_or_constant_fails():
    v = check("ch05.lateral_accel", lambda state, control: control[0], verbose=False)
    assert v.score == 0 and "(expression, lower, upper)" in _msgs(v)
    v = check("ch05.lateral_accel", lambda state, control: (0.0, -2.0, 2.0), verbose=False)
    assert not v.passed and "your expression gives 0" in _msgs(v)


def test_constraint_too_loose_does_not_bind():
    def loose(state, control):
        return control[0] ** 2 * ca.tan(control[1]) / 2.5, -20.0, 20.0

    v = check("ch05.lateral_accel", loose, verbose=False)
    assert not v.passed and "bounds" in " ".join(n for n, ok, _ in v.results if not ok)
    assert "still reaches" in _msgs(v)


def test_constraint_on_the_wrong_quantity_is_reported():
    def double(state, control):  # twice a_y: the plan keeps |a_y| ≤ 1, so the limit of 2 never binds
        return 2 * control[0] ** 2 * ca.tan(control[1]) / 2.5, -2.0, 2.0

    v = check("ch05.lateral_accel", double, verbose=False)
    assert not v.passed and "does not bind" in _msgs(v)


def test_quintic_package_answer_is_refused():
    from selfevo_lite import rho

    for shortcut in (rho.quintic, lambda *bc: rho.quintic(*bc)):
        v = check("ch05.quintic", shortcut, verbose=False)
        assert v.score == 0 and "selfevo_lite.rho.quintic" in _msgs(v), v.report()
