"""Chapter-0 grader: the reference answers pass; guesses and wrong roles fail with a helpful message."""

from selfevo_lite.exercises.ch00 import PARTS
from selfevo_lite.exercises.grader import check
from _solutions import failure_messages as _msgs, load_solutions  # noqa: E402

sol = load_solutions("ch00")


def test_reference_answers_pass():
    v = check("ch00.method_roles", sol.method_roles, verbose=False)
    assert v.passed, v.report()


def test_naming_every_part_at_once_scores_nothing():
    v = check("ch00.method_roles", {q: list(PARTS) for q in sol.method_roles}, verbose=False)
    assert v.score == 0 and "ONE of" in _msgs(v), v.report()


def test_safety_from_the_networks_fails_with_the_reason():
    wrong = dict(sol.method_roles, guarantees_safety="sac_actor", acts_at_lambda_0="sac_actor")
    v = check("ch00.method_roles", wrong, verbose=False)
    assert v.score == v.max_score - 2, v.report()
    assert "optimiser" in _msgs(v) and "λ = 0" in _msgs(v)


def test_the_rho_does_not_guarantee_safety():
    """Chapter 6: the proposed policy collides in 12 of 300 episodes, all pedestrian step-outs its
    constant-velocity prediction did not see; the RHO enforces constraints, it guarantees nothing."""
    v = check("ch00.method_roles", dict(sol.method_roles, guarantees_safety="rho"), verbose=False)
    assert v.score == v.max_score - 1 and "12 of 300" in _msgs(v) and "prediction" in _msgs(v)


def test_the_blank_template_scores_zero_and_student_feedback_gives_no_answer(monkeypatch):
    monkeypatch.setenv("SELFEVO_EDITION", "student")
    blank = {q: "" for q in sol.method_roles}
    assert check("ch00.method_roles", blank, verbose=False).score == 0
    v = check("ch00.method_roles", {q: "mixing" for q in sol.method_roles}, verbose=False)
    assert v.score == 0 and not any(part in _msgs(v) for part in ("'rho'", "'none'", "basic model's", "SAC actor's"))


def test_the_discretisation_does_not_choose_eta():
    v = check("ch00.method_roles", dict(sol.method_roles, chooses_grid_fineness="discretisation"), verbose=False)
    assert not v.passed and "outputs η" in _msgs(v)


def test_missing_answers_are_named():
    v = check("ch00.method_roles", {"guarantees_safety": "none"}, verbose=False)
    assert v.score == 0 and "frozen_during_rl" in _msgs(v)
    v = check("ch00.method_roles", "rho", verbose=False)
    assert v.score == 0 and "dict" in _msgs(v)
