"""The grader process and its sandbox on every kind of answer the exercises take (a dict, floats,
torch tensors, CasADi expressions, a prepared RHO planner handed over by recipe, a scenario config):
each reference solution, run as a submission's code, scores full marks on hidden inputs, and a blank
answer scores 0."""

import re
from pathlib import Path

import pytest

from selfevo_lite.exercises import list_exercises
from selfevo_lite.exercises.isolated import grade_exercise

#: these tests grade notebooks through Jupyter kernels and sandboxes, minutes in all: make test-fast leaves them out
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
KINDS = ["ch00.method_roles", "ch01.lidar_ray", "ch02.attention", "ch05.lateral_accel", "ch06.standing_plan",
         "ch06.wilson", "ch07.two_pedestrians"]


def _program(exercise: str) -> str:
    """A reference solution's module source, as a submission's code, with the object it checks."""
    chapter = exercise.split(".")[0]
    text = (ROOT / "chapters" / "solutions" / f"{chapter}_solutions.py").read_text()
    obj = re.search(rf'check\("{re.escape(exercise)}", (\w+)\)', text).group(1)
    return text + f"\n__graded__ = ({obj})\n"


@pytest.mark.parametrize("exercise", KINDS)
def test_the_reference_scores_full_marks_on_hidden_inputs(exercise):
    v = grade_exercise(exercise, _program(exercise), seed=20240817)
    assert v.passed, v.report()


def test_a_blank_answer_scores_zero():
    v = grade_exercise("ch01.reward_terms", "def reward_terms(*args, **kwargs):\n    pass\n__graded__ = reward_terms\n",
                       seed=1)
    assert v.score == 0 and v.max_score == list_exercises("ch01")["ch01.reward_terms"].points


def test_code_that_fails_on_its_own_is_told_so():
    v = grade_exercise("ch01.reward_terms", "reward_terms = kernel_only_name\n__graded__ = reward_terms\n", seed=1)
    assert v.score == 0 and "NameError" in v.results[0][2] and "top level" in v.results[0][2]


@pytest.mark.parametrize("exercise", sorted(list_exercises()))
def test_the_untouched_template_scores_zero(exercise):
    """Every exercise's template, as the student notebook ships it, graded on hidden inputs: 0 points
    (a template that computes part of the answer would hand out points for nothing)."""
    import nbformat

    from selfevo_lite.exercises.program import graded_program

    nb = nbformat.read(next((ROOT / "chapters").glob(f"{exercise[2:4]}_*.ipynb")), as_version=4)
    program = graded_program([c.source for c in nb.cells if c.cell_type == "code"], exercise)
    v = grade_exercise(exercise, program, seed=7)
    assert v.score == 0, v.report()
