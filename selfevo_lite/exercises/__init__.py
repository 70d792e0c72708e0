"""Graded exercises: ``check("ch01.reward_terms", my_reward_terms)`` prints a verdict and a score.

Each chapter's checker lives in ``selfevo_lite/exercises/chNN.py`` and registers its exercises with
:func:`selfevo_lite.exercises.grader.exercise`. Reference solutions for instructors live apart from the
student notebooks, in ``chapters/solutions/``.
"""

from selfevo_lite.exercises.grader import (  # noqa: F401
    Case,
    GradeError,
    Verdict,
    check,
    exercise,
    expect_close,
    expect_equal,
    list_exercises,
)
