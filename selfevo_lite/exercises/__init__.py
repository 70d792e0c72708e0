"""Graded exercises: ``check("ch01.reward_terms", my_reward_terms)`` prints a verdict and a score.

Each chapter's checker lives in ``selfevo_lite/exercises/chNN.py`` and registers its exercises with
:func:`selfevo_lite.exercises.grader.exercise` (with a learning objective, a difficulty 1–3, the expected
minutes, and the package functions and library shortcuts it forbids; :func:`list_exercises` returns
them). Reference solutions for instructors live apart from the student notebooks, in
``chapters/solutions/``. ``python -m selfevo_lite grade`` / ``grade-all``
(:mod:`selfevo_lite.exercises.submission`) execute students' notebooks and write the grades as files.
"""

from selfevo_lite.exercises.grader import (  # noqa: F401
    Case,
    ExerciseInfo,
    GradeError,
    ShortcutError,
    Verdict,
    check,
    exercise,
    expect_close,
    expect_equal,
    case_rng,
    forbid,
    hidden,
    hidden_inputs,
    list_exercises,
)
