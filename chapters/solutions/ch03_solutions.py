"""Reference solutions of the chapter-3 exercises (instructors; the notebook's templates are incomplete).

    from selfevo_lite.exercises.grader import check
    check("ch03.mix", mix); check("ch03.action_map", map_action); check("ch03.lambda_trend", lambda_step)
"""

from __future__ import annotations

import numpy as np


def mix(a_tilde, a, lam):
    """a_mix = ã(1 − λ) + aλ; λ a scalar or one per row of a batch."""
    at, aa, lm = np.asarray(a_tilde, float), np.asarray(a, float), np.asarray(lam, float)
    if lm.ndim == aa.ndim - 1 and lm.ndim > 0:
        lm = lm[..., None]
    return at * (1.0 - lm) + aa * lm


def map_action(raw, v_max, d_lo, d_hi, eta_min, eta_max):
    """raw ∈ [-1, 1]^4 → (a = [v_f, d_f], λ, η): each component lo + (r + 1)/2 (hi − lo); λ = (r + 1)/2."""
    r = np.clip(np.asarray(raw, float), -1.0, 1.0)
    u = (r + 1.0) / 2.0
    a = np.array([u[0] * v_max, d_lo + u[1] * (d_hi - d_lo)])
    return a, float(u[2]), float(eta_min + u[3] * (eta_max - eta_min))


def lambda_step(a_tilde, a, a_star, lam, lr):
    """One projected gradient-ascent step on r(λ) = −‖a_mix(λ) − a*‖²."""
    at, aa, ast = (np.asarray(x, float) for x in (a_tilde, a, a_star))
    a_mix = at * (1 - lam) + aa * lam
    grad = -2.0 * float(np.dot(a_mix - ast, aa - at))
    return float(np.clip(lam + lr * grad, 0.0, 1.0))
