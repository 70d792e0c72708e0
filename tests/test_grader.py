"""The exercise grader itself: verdicts, helpful messages, time limits, unknown names."""

import time

import pytest

from selfevo_lite.exercises import grader
from selfevo_lite.exercises.grader import Case, GradeError, check, exercise, expect_close, expect_equal


@exercise("chtest.square", doc="square a number")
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


def test_wrong_answer_gets_message():
    v = check("chtest.square", lambda x: x * 2 if x > 0 else 0.0, verbose=False)
    assert not v.passed and v.score == 1
    name, ok, msg = v.results[0]
    assert not ok and "expected 9.0" in msg and "got 6.0" in msg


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


def test_expect_helpers_messages():
    with pytest.raises(GradeError, match="expected shape"):
        expect_close([1, 2], [1, 2, 3], "v")
    with pytest.raises(GradeError, match="expected 3, got 4"):
        expect_equal(4, 3, "n")
    expect_close([1.0, 2.0], [1.0, 2.0 + 1e-9], "close")


def test_bad_name():
    with pytest.raises(ValueError):
        grader.exercise("nodot")
