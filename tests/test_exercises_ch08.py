"""Chapter 8's open-ended exercises: the reference solutions score full marks (in this process and in the
grader's sandbox on hidden inputs), the usual mistakes are named, a submission that calls the answer key
scores 0, and without the answer key (the student pack) only the cases that need none are checked."""

import pytest

from selfevo_lite.exercises import check, list_exercises
from selfevo_lite.exercises import ch08
from selfevo_lite.exercises.isolated import grade_exercise

from _solutions import ROOT, failure_messages, load_solutions

sol = load_solutions("ch08")
SOLVED = {"ch08.safe_speed": sol.safe_approach_speed, "ch08.kerb_rule": sol.kerb_cap,
          "ch08.eta_consistency": sol.lateral_consistency, "ch08.caution_reward": sol.caution_term,
          "ch08.zero_claim": sol.episodes_for_zero_claim, "ch08.fisher": sol.fisher_one_sided}


def test_six_open_exercises_are_registered():
    assert sorted(list_exercises("ch08")) == sorted(SOLVED)


@pytest.mark.parametrize("name", sorted(SOLVED))
def test_the_reference_solution_scores_full_marks(name):
    v = check(name, SOLVED[name], verbose=False)
    assert v.passed, v.report()


@pytest.mark.parametrize("name", sorted(SOLVED))
def test_the_reference_scores_full_marks_in_the_sandbox_on_hidden_inputs(name):
    program = (ROOT / "chapters" / "solutions" / "ch08_solutions.py").read_text()
    v = grade_exercise(name, program + f"\n__graded__ = {SOLVED[name].__name__}\n", seed=808)
    assert v.passed, v.report()


def test_calling_the_answer_key_scores_zero_when_graded():
    program = ("from selfevo_lite.exercises.answer_key.ch08 import safe_approach_speed as mine\n"
               "__graded__ = mine\n")
    v = grade_exercise("ch08.safe_speed", program, seed=1)
    assert v.score == 0 and "implement this yourself" in failure_messages(v), v.report()


def test_a_forgotten_reaction_distance_is_named():
    v = check("ch08.safe_speed", lambda d, t, b: (2 * b * max(d, 0)) ** 0.5, verbose=False)
    assert 0 < v.score < v.max_score and "reaction" in failure_messages(v)


def test_the_rule_of_three_is_not_the_exact_count():
    v = check("ch08.zero_claim", lambda p, c: round(3 / p), verbose=False)
    assert not v.passed and "rule of three" in failure_messages(v)


def test_the_point_probability_is_not_the_tail():
    import math

    def point(k1, n1, k2, n2):
        return math.comb(n1, k1) * math.comb(n2, k2) / math.comb(n1 + n2, k1 + k2)

    v = check("ch08.fisher", point, verbose=False)
    assert not v.passed and "whole tail" in failure_messages(v)


def test_a_rule_that_never_slows_or_always_stops_loses_points():
    keep = check("ch08.kerb_rule", lambda v, dx, dy: v, verbose=False)
    stop = check("ch08.kerb_rule", lambda v, dx, dy: 0.0, verbose=False)
    assert keep.score < keep.max_score and "does not stop" in failure_messages(keep)
    assert stop.score < stop.max_score and "not targeted" in failure_messages(stop)


def test_a_penalty_everywhere_is_not_targeted_caution():
    v = check("ch08.caution_reward", lambda s, dx, dy, w: -w * s, verbose=False)
    assert v.score <= v.max_score / 3 and "caution only where it is needed" in failure_messages(v), v.report()


def test_without_the_answer_key_only_the_cases_that_need_none_run(monkeypatch):
    monkeypatch.setattr(ch08, "_key", None)
    v = check("ch08.kerb_rule", sol.kerb_cap, verbose=False)
    passed = {n for n, ok, _ in v.results if ok}
    assert passed == {"never above the target, never negative", "behind the ego or off the road: the target stands"}
    assert "checked when graded" in failure_messages(v)
    assert check("ch08.safe_speed", sol.safe_approach_speed, verbose=False).score == 0
