"""Reference answers of the chapter-0 exercise (instructors; the notebook's template is blank).

    from selfevo_lite.exercises.grader import check
    from chapters.solutions.ch00_solutions import method_roles
    check("ch00.method_roles", method_roles)
"""

#: question → the part of the method that answers it (one of selfevo_lite.exercises.ch00.PARTS)
method_roles = {
    "enforces_constraints": "rho",          # it checks targets against the predicted scene over its horizon
    "guarantees_safety": "none",            # only against what its constant-velocity prediction sees (ch. 6)
    "frozen_during_rl": "basic_model",      # policy mixing learns around the frozen basic model
    "acts_at_lambda_0": "basic_model",      # a_mix = ã(1 − λ) + aλ = ã
    "acts_at_lambda_1": "sac_actor",        # a_mix = a
    "chooses_grid_fineness": "sac_actor",   # η is the actor's third output; the discretisation applies it
}
