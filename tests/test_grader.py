"""The exercise grader itself: verdicts, helpful messages, time limits, unknown names, forbidden
shortcuts, the machine-readable record."""

import functools
import math
import time
from math import sqrt as imported_sqrt

import pytest

from selfevo_lite.exercises import grader
from selfevo_lite.exercises.grader import (
    Case,
    GradeError,
    ShortcutError,
    check,
    exercise,
    expect_close,
    expect_equal,
    forbid,
)

REAL = {"sqrt": math.sqrt}  # a dict entry: forbid patches module globals, not containers
ORIGINAL_SQRT = REAL["sqrt"]


@exercise("chtest.square", doc="square a number", objective="multiply", difficulty=1, minutes=1)
def _square_cases():
    def case(f):
        expect_close(f(3.0), 9.0, "f(3.0)")

    def slow(f):
        f(-1.0)

    return [Case("three", case), Case("negative input returns quickly", slow, time_limit_s=0.5)]


def test_reference_passes(capsys):
    v = check("chtest.square", lambda x: x * x)
    assert v.passed and v.score == v.max_score == 2
    assert "2/2 points" in capsys.readouterr().out


def test_wrong_answer_gets_message(monkeypatch):
    monkeypatch.setenv("SELFEVO_EDITION", "instructor")
    v = check("chtest.square", lambda x: x * 2 if x > 0 else 0.0, verbose=False)
    assert not v.passed and v.score == 1
    name, ok, msg = v.results[0]
    assert not ok and "expected 9.0" in msg and "got 6.0" in msg


def test_student_feedback_names_the_mistake_without_the_answer(monkeypatch):
    monkeypatch.delenv("SELFEVO_EDITION", raising=False)
    v = check("chtest.square", lambda x: x * 2 if x > 0 else 0.0, verbose=False)
    msg = v.results[0][2]
    assert "6.0" in msg and "9" not in msg and "not the expected one" in msg
    cases = {  # (got, want) -> what the student is told
        "the sign is flipped": ([-1.0, 2.0], [1.0, -2.0]),
        "units are wrong (degrees instead of radians?)": (math.degrees(0.3), 0.3),
        "off by a constant factor": ([2.0, 4.0], [1.0, 2.0]),
        "shifted by one along axis 0": ([0.0, 1.0, 2.0, 3.0, 4.0], [1.0, 2.0, 3.0, 4.0, 5.0]),
        "off by one along axis 0": ([1.0, 2.0], [1.0, 2.0, 3.0]),
        "the axes are swapped": ([[1.0, 2.0, 3.0]], [[1.0], [2.0], [3.0]]),
    }
    for told, (got, want) in cases.items():
        with pytest.raises(GradeError) as exc:
            expect_close(got, want, "v")
        assert told in str(exc.value) and repr(want) not in str(exc.value), str(exc.value)
    with pytest.raises(GradeError, match="off by one") as exc:
        expect_equal(4, 3, "n")
    assert "3" not in str(exc.value).split("got")[1].replace("4", "")


def test_exception_in_student_code_is_reported():
    def bad(x):
        raise NotImplementedError("todo")

    v = check("chtest.square", bad, verbose=False)
    assert v.score == 0
    assert "NotImplementedError" in v.results[0][2]


def test_time_limit():
    def slow(x):
        if x < 0:
            time.sleep(3)
        return x * x

    v = check("chtest.square", slow, verbose=False)
    assert v.results[1][1] is False and "longer than" in v.results[1][2]


def test_unknown_exercise():
    with pytest.raises(KeyError, match="unknown exercise"):
        check("chtest.nope", lambda x: x)


def test_expect_helpers_messages(monkeypatch):
    monkeypatch.setenv("SELFEVO_EDITION", "instructor")
    with pytest.raises(GradeError, match="expected shape"):
        expect_close([1, 2], [1, 2, 3], "v")
    with pytest.raises(GradeError, match="expected 3, got 4"):
        expect_equal(4, 3, "n")
    expect_close([1.0, 2.0], [1.0, 2.0 + 1e-9], "close")


def test_bad_name_and_metadata():
    with pytest.raises(ValueError):
        grader.exercise("nodot", objective="x", difficulty=1, minutes=1)
    with pytest.raises(ValueError, match="difficulty"):
        grader.exercise("chtest.x", objective="x", difficulty=4, minutes=1)
    with pytest.raises(ValueError, match="minutes"):
        grader.exercise("chtest.x", objective="x", difficulty=1, minutes=0)
    with pytest.raises(ValueError, match="module:attribute"):
        grader.exercise("chtest.x", objective="x", difficulty=1, minutes=1, forbidden=("math.sqrt",))


@exercise("chtest.root", doc="a square root without math.sqrt", objective="Newton's method", difficulty=2,
          minutes=5, forbidden=("math:sqrt",))
def _root_cases():
    return [Case("sqrt(9)", lambda f: expect_close(f(9.0), 3.0, "root(9)")),
            Case("sqrt(2)", lambda f: expect_close(f(2.0), 2.0 ** 0.5, "root(2)", atol=1e-9))]


def newton(x):
    r = x
    for _ in range(60):
        r = 0.5 * (r + x / r)
    return r


def test_own_code_passes_a_forbidding_exercise():
    assert check("chtest.root", newton, verbose=False).passed
    assert math.sqrt is ORIGINAL_SQRT


def _shortcut_failed(v):
    return v.score == 0 and all("implement this yourself" in m and "math.sqrt" in m for _, _, m in v.results)


def test_shortcut_through_the_module_attribute_fails():
    v = check("chtest.root", lambda x: math.sqrt(x), verbose=False)
    assert _shortcut_failed(v), v.report()
    assert math.sqrt is ORIGINAL_SQRT


def test_shortcut_handed_in_directly_or_wrapped_fails():
    for shortcut in (math.sqrt, functools.partial(math.sqrt)):
        v = check("chtest.root", shortcut, verbose=False)
        assert _shortcut_failed(v), v.report()


def test_shortcut_imported_by_name_fails():
    def via_import(x):  # `from math import sqrt as imported_sqrt` at the top of this file
        return imported_sqrt(x)

    def via_default(x, _s=math.sqrt):
        return _s(x)

    def outer():
        s = math.sqrt

        def inner(x):
            return s(x)
        return inner

    for shortcut in (via_import, via_default, outer()):
        v = check("chtest.root", shortcut, verbose=False)
        assert _shortcut_failed(v), v.report()
    assert imported_sqrt is ORIGINAL_SQRT and via_default.__defaults__[0] is ORIGINAL_SQRT


def test_forbid_restores_even_on_error():
    with pytest.raises(RuntimeError):
        with forbid(("math:sqrt",), newton, "chtest.root"):
            assert math.sqrt is not REAL["sqrt"]
            with pytest.raises(ShortcutError, match="implement this yourself"):
                math.sqrt(4.0)
            raise RuntimeError("a failing case")
    assert math.sqrt is REAL["sqrt"] and imported_sqrt is REAL["sqrt"] and ORIGINAL_SQRT is REAL["sqrt"]


def test_hidden_inputs_differ_per_seed_and_leave_the_public_ones_alone():
    from selfevo_lite.exercises.grader import case_rng, hidden, hidden_inputs

    public = case_rng(1).uniform(size=3)
    with hidden_inputs(11, "ch01.reward_terms"):
        assert hidden()
        a = case_rng(1).uniform(size=3)
    with hidden_inputs(12, "ch01.reward_terms"):
        b = case_rng(1).uniform(size=3)
    with hidden_inputs(11, "ch01.lidar_ray"):
        c = case_rng(1).uniform(size=3)
    assert not hidden() and (case_rng(1).uniform(size=3) == public).all()
    assert len({tuple(public), tuple(a), tuple(b), tuple(c)}) == 4
    with hidden_inputs(11, "ch01.reward_terms"):
        assert (case_rng(1).uniform(size=3) == a).all()  # the same submission draws the same inputs
