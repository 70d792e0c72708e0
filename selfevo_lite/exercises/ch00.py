"""Chapter 0 exercise: which part of the method does what (a conceptual check).

| exercise | the student writes | checked against |
|---|---|---|
| ``ch00.method_roles`` | a dict ``{question: part}``, each part one of :data:`PARTS` | the method as chapter 0 describes it |
"""

from __future__ import annotations

from selfevo_lite.exercises.grader import Case, GradeError, exercise

#: the parts of the method a question can name
PARTS = ("basic_model", "sac_actor", "mixing", "discretisation", "rho")

#: question → (the part that answers it, the hint shown for a wrong answer)
_QUESTIONS = {
    "guarantees_safety": (
        "rho", "whatever the networks propose, the car only executes what the receding-horizon optimiser "
               "found feasible (its obstacle constraints): safety lives there, not in a learnt network"),
    "frozen_during_rl": (
        "basic_model", "policy mixing keeps the behaviour-cloned basic model frozen and learns around it: "
                       "nothing it knows is overwritten by SAC's gradients"),
    "acts_at_lambda_0": (
        "basic_model", "a_mix = ã(1 − λ) + aλ: at λ = 0 only ã, the basic model's target, is left"),
    "acts_at_lambda_1": (
        "sac_actor", "a_mix = ã(1 − λ) + aλ: at λ = 1 only a, the SAC actor's own action, is left"),
    "chooses_grid_fineness": (
        "sac_actor", "the SAC actor outputs η together with a and λ; the discretisation only applies the "
                     "grid that η chose (n = ⌊κη + σ⌋)"),
}


def _answers(f) -> dict:
    if not isinstance(f, dict):
        raise GradeError(f"hand in a dict {{question: part}}, got {type(f).__name__}")
    missing = sorted(set(_QUESTIONS) - set(f))
    if missing:
        raise GradeError(f"answer every question: missing {missing} (the questions are {sorted(_QUESTIONS)})")
    return f


def _ask(question: str):
    want, hint = _QUESTIONS[question]

    def run(f):
        got = _answers(f)[question]
        if not isinstance(got, str) or got not in PARTS:
            raise GradeError(f"{question}: answer with ONE of {PARTS}, got {got!r}")
        if got != want:
            raise GradeError(f"{question}: not {got!r} — {hint}")

    return run


@exercise("ch00.method_roles", doc="which part of the method guarantees safety, is frozen, acts at λ = 0 / 1",
          objective="name the role of each part of the method: where safety comes from, what stays frozen, "
                    "what the mixing equation executes at its limits λ = 0 and λ = 1",
          difficulty=1, minutes=5)
def _role_cases():
    return [Case(question.replace("_", " "), _ask(question)) for question in _QUESTIONS]
