"""Chapter 0 exercise: which part of the method does what (a conceptual check).

| exercise | the student writes | checked against |
|---|---|---|
| ``ch00.method_roles`` | a dict ``{question: part}``, each part one of :data:`PARTS` | the method as chapters 0 and 6 find it |
"""

from __future__ import annotations

from selfevo_lite.exercises.grader import Case, GradeError, answer, exercise

#: the parts of the method a question can name, and "none" (no part does it)
PARTS = ("basic_model", "sac_actor", "mixing", "discretisation", "rho", "none")

#: question → (the part that answers it, a nudge for a wrong answer, the explanation the instructor edition adds)
_QUESTIONS = {
    "enforces_constraints": (
        "rho", "which part turns a target into controls, and what does it check on the way?",
        "the receding-horizon optimiser checks every target against the road, the vehicles' and the "
        "pedestrians' predicted positions over its horizon and executes a feasible plan (or a fallback)"),
    "guarantees_safety": (
        "none", "what does the optimiser know about a pedestrian who has not stepped out yet, or who moves "
                "differently from its prediction?",
        "no part guarantees it: the optimiser is only safe against what its constant-velocity prediction "
        "sees within the horizon. Chapter 6's proposed policy collides in 12 of 300 table episodes, every "
        "one a pedestrian step-out that prediction did not see"),
    "frozen_during_rl": (
        "basic_model", "which network is trained by behaviour cloning before SAC starts, and then kept?",
        "policy mixing keeps the behaviour-cloned basic model frozen and learns around it: nothing it "
        "knows is overwritten by SAC's gradients"),
    "acts_at_lambda_0": (
        "basic_model", "put λ = 0 into a_mix = ã(1 − λ) + aλ: which term is left, and whose output is it?",
        "a_mix = ã(1 − λ) + aλ: at λ = 0 only ã, the basic model's target, is left"),
    "acts_at_lambda_1": (
        "sac_actor", "put λ = 1 into a_mix = ã(1 − λ) + aλ: which term is left, and whose output is it?",
        "a_mix = ã(1 − λ) + aλ: at λ = 1 only a, the SAC actor's own action, is left"),
    "chooses_grid_fineness": (
        "sac_actor", "the discretisation applies n = ⌊κη + σ⌋: where does η come from?",
        "the SAC actor outputs η together with a and λ; the discretisation only applies the grid that η "
        "chose (n = ⌊κη + σ⌋)"),
}


def _answers(f) -> dict:
    if not isinstance(f, dict):
        raise GradeError(f"hand in a dict {{question: part}}, got {type(f).__name__}")
    missing = sorted(set(_QUESTIONS) - set(f))
    if missing:
        raise GradeError(f"answer every question: missing {missing} (the questions are {sorted(_QUESTIONS)})")
    return f


def _ask(question: str):
    want, nudge, why = _QUESTIONS[question]

    def run(f):
        got = _answers(f)[question]
        if not isinstance(got, str) or got not in PARTS:
            raise GradeError(f"{question}: answer with ONE of {PARTS}, got {got!r}")
        if got != want:
            raise GradeError(f"{question}: not {got!r} — " + (answer(why) or nudge))

    return run


@exercise("ch00.method_roles", doc="which part of the method enforces constraints, guarantees safety, is frozen, acts at λ = 0 / 1",
          objective="name the role of each part of the method: what the optimiser enforces and what no part "
                    "guarantees, what stays frozen, what the mixing equation executes at λ = 0 and λ = 1",
          difficulty=1, minutes=5)
def _role_cases():
    return [Case(question.replace("_", " "), _ask(question)) for question in _QUESTIONS]
