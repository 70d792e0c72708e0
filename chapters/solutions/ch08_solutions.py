"""Reference solutions of the chapter-8 exercises (instructors; the notebook's templates raise
NotImplementedError). The open parts of each exercise are graded by the rubric in the instructor edition.

    from selfevo_lite.exercises.grader import check
    from chapters.solutions.ch08_solutions import safe_approach_speed
    check("ch08.safe_speed", safe_approach_speed)
"""

from __future__ import annotations

import math

import numpy as np

REACTION_S, DECEL_MPS2 = 0.5, 5.0  # chapter 7's attentive driver
KERB_BAND_M, STOP_MARGIN_M, COMMIT_M = 3.5, 2.0, 10.0


def safe_approach_speed(distance_m, reaction_s, decel_mps2):
    """v t_r + v²/(2b) = d  →  v = b (−t_r + √(t_r² + 2d/b)); 0 when there is no room."""
    if distance_m <= 0:
        return 0.0
    return decel_mps2 * (-reaction_s + math.sqrt(reaction_s ** 2 + 2 * distance_m / decel_mps2))


def kerb_cap(v_target, dx_m, dy_m):
    """Cap the target at the speed that stops STOP_MARGIN_M short of a pedestrian ahead in the kerb band,
    held from COMMIT_M on (closer, the ego passes at that speed)."""
    if dx_m <= 0 or abs(dy_m) > KERB_BAND_M:
        return v_target
    return min(v_target, safe_approach_speed(max(dx_m, COMMIT_M) - STOP_MARGIN_M, REACTION_S, DECEL_MPS2))


def lateral_consistency(d_mix, d_closest):
    d_mix, d_closest = np.asarray(d_mix, float), np.asarray(d_closest, float)
    switches = np.abs(np.diff(d_closest)) > 1e-3
    return {"switch_rate": float(switches.mean()) if switches.size else 0.0,
            "mean_offset_m": float(np.mean(np.abs(d_closest - d_mix)))}


def caution_term(speed_mps, dx_m, dy_m, weight):
    """−weight · (excess over the kerb pedestrian's safe approach speed)², 0 where no one needs caution."""
    if dx_m <= 0 or abs(dy_m) > KERB_BAND_M:
        return 0.0
    excess = speed_mps - safe_approach_speed(max(dx_m, COMMIT_M) - STOP_MARGIN_M, REACTION_S, DECEL_MPS2)
    return -weight * excess ** 2 if excess > 0 else 0.0


def episodes_for_zero_claim(rate, confidence):
    """The fewest n with 1 − (1 − confidence)^(1/n) ≤ rate, i.e. (1 − rate)^n ≤ 1 − confidence."""
    n = 1
    while (1 - rate) ** n > 1 - confidence:
        n += 1
    return n


def fisher_one_sided(k1, n1, k2, n2):
    """Σ_{i ≥ k1} C(n1, i) C(n2, k − i) / C(n1 + n2, k), k = k1 + k2."""
    k = k1 + k2
    return sum(math.comb(n1, i) * math.comb(n2, k - i) for i in range(k1, min(k, n1) + 1)) / math.comb(n1 + n2, k)


if __name__ == "__main__":
    from selfevo_lite.exercises.grader import check

    for name, fn in [("ch08.safe_speed", safe_approach_speed), ("ch08.kerb_rule", kerb_cap),
                     ("ch08.eta_consistency", lateral_consistency), ("ch08.caution_reward", caution_term),
                     ("ch08.zero_claim", episodes_for_zero_claim), ("ch08.fisher", fisher_one_sided)]:
        check(name, fn)
