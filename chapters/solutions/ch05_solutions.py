"""Reference solutions of the chapter-5 exercises (instructors; the notebook's templates are incomplete).

    from selfevo_lite.exercises.grader import check
    from chapters.solutions.ch05_solutions import quintic, lateral_accel_constraint
    check("ch05.quintic", quintic); check("ch05.lateral_accel", lateral_accel_constraint)
"""

from __future__ import annotations

import casadi as ca
import numpy as np

A_LAT_MAX = 2.0  # m/s²
WHEELBASE = 2.5  # m


def quintic(p0, v0, a0, p1, v1, a1, T):
    """c_0..c_5 of p(t) = Σ c_k t^k with p, ṗ, p̈ given at t = 0 and t = T: one row per condition."""
    A = np.array([
        [1, 0, 0, 0, 0, 0],                               # p(0)
        [0, 1, 0, 0, 0, 0],                               # ṗ(0)
        [0, 0, 2, 0, 0, 0],                               # p̈(0)
        [1, T, T**2, T**3, T**4, T**5],                   # p(T)
        [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4],      # ṗ(T)
        [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3],           # p̈(T)
    ], dtype=float)
    return np.linalg.solve(A, np.array([p0, v0, a0, p1, v1, a1], dtype=float))


def lateral_accel_constraint(state, control):
    """|a_y| = |v² tan(δ_f) / L| ≤ A_LAT_MAX at every prediction step (CasADi expression)."""
    v, delta = control[0], control[1]
    return v**2 * ca.tan(delta) / WHEELBASE, -A_LAT_MAX, A_LAT_MAX
