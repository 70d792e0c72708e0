"""Graded exercises: ``check("ch01.reward_terms", my_reward_terms)`` prints a verdict and a score.

Each chapter's checker lives in ``selfevo_lite/exercises/chNN.py`` and registers its exercises with
:func:`selfevo_lite.exercises.grader.exercise` (with a learning objective, a difficulty 1–3, the expected
minutes, and the package functions and library shortcuts it forbids; :func:`list_exercises` returns
them). Reference solutions for instructors live apart from the student notebooks, in
``chapters/solutions/``. ``python -m selfevo_lite grade`` / ``grade-all``
(:mod:`selfevo_lite.exercises.submission`) execute students' notebooks and write the grades as files.

=================  ===========================================================================
module             what it holds
=================  ===========================================================================
``grader``         :func:`exercise`, :func:`check`, cases, hidden inputs and forbidden shortcuts
``ch00``–``ch08``  each chapter's checkers: ``ch00``, ``ch01``, ``ch02``, ``ch03``, ``ch04``,
                   ``ch05``, ``ch06``, ``ch07``, ``ch08``
``program``        what the grader process runs of a submission: the graded definition and its needs
``sandbox``        the process that runs a submission's graded code (``python -I -S``)
``isolated``       one exercise of a submission graded out of the student's reach
``kernel_client``  the notebook client (nbclient's, with its waits cut into 1 s polls)
``submission``     ``grade`` and ``grade-all``: a notebook executed headless, its grades as files
``kit``            ``student-pack`` and ``autograder``: what students get, what Gradescope runs
=================  ===========================================================================

``answer_key/`` holds the instructor's checkers that the student pack leaves out.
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
