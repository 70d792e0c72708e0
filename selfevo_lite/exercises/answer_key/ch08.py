"""The answer key of chapter 8's open-ended exercises (instructor side only; see the package docstring).

Units: distances in m, speeds in m/s, times in s, decelerations in m/s² (positive numbers), rates as
fractions of episodes.
"""

from __future__ import annotations

import math

import numpy as np

#: the attentive driver of chapter 7: reaction time (s) and braking deceleration (m/s²)
REACTION_S = 0.5
DECEL_MPS2 = 5.0
#: a kerb pedestrian counts when standing at most this far (m) beside the ego's lane centre
KERB_BAND_M = 3.5
#: the distance (m) the ego keeps from the crossing point when it has stopped
STOP_MARGIN_M = 2.0
#: closer than this (m) the ego passes at the speed the rule allows here, rather than stopping for ever
COMMIT_M = 10.0


def safe_approach_speed(distance_m: float, reaction_s: float, decel_mps2: float) -> float:
    """The highest speed v (m/s) from which a driver who reacts after ``reaction_s`` and then brakes at
    ``decel_mps2`` stops within ``distance_m``: the positive root of v·t_r + v²/(2b) = d; 0 for d ≤ 0."""
    if distance_m <= 0:
        return 0.0
    t, b = float(reaction_s), float(decel_mps2)
    return b * (-t + math.sqrt(t * t + 2.0 * distance_m / b))


def kerb_limit(dx_m: float, dy_m: float) -> float | None:
    """The speed (m/s) a kerb-caution rule may not exceed for a pedestrian ``dx_m`` ahead and ``dy_m``
    beside the lane centre, or None where the pedestrian asks for no caution (behind, or off the band):
    the speed that stops ``STOP_MARGIN_M`` short of the crossing point, held from ``COMMIT_M`` on."""
    if dx_m <= 0 or abs(dy_m) > KERB_BAND_M:
        return None
    return safe_approach_speed(max(dx_m, COMMIT_M) - STOP_MARGIN_M, REACTION_S, DECEL_MPS2)


def lateral_consistency(d_mix: np.ndarray, d_closest: np.ndarray) -> dict[str, float]:
    """``switch_rate``: the share of decision-to-decision steps on which the snapped lateral target
    ``d_closest`` changes (by more than 1 mm); ``mean_offset_m``: the mean |d_closest − d_mix|, what
    the snapping gives away of the mixed target."""
    d_mix, d_closest = np.asarray(d_mix, float), np.asarray(d_closest, float)
    steps = np.abs(np.diff(d_closest)) > 1e-3
    return {"switch_rate": float(steps.mean()) if steps.size else 0.0,
            "mean_offset_m": float(np.mean(np.abs(d_closest - d_mix))) if d_mix.size else 0.0}


def episodes_for_zero_claim(rate: float, confidence: float) -> int:
    """The fewest collision-free episodes n after which the one-sided Clopper–Pearson upper bound of the
    collision rate, 1 − (1 − confidence)^(1/n), is at most ``rate``."""
    n = math.ceil(math.log(1.0 - confidence) / math.log(1.0 - rate))
    while n > 1 and 1.0 - (1.0 - confidence) ** (1.0 / (n - 1)) <= rate:  # guard the rounding of ceil
        n -= 1
    while 1.0 - (1.0 - confidence) ** (1.0 / n) > rate:
        n += 1
    return n


def fisher_one_sided(k1: int, n1: int, k2: int, n2: int) -> float:
    """P(at least ``k1`` of the k1 + k2 collisions fall into group 1) when both groups share one
    collision rate: the upper tail of the hypergeometric distribution (one-sided Fisher exact test)."""
    k = k1 + k2
    total = math.comb(n1 + n2, k)
    return float(sum(math.comb(n1, i) * math.comb(n2, k - i) for i in range(k1, min(k, n1) + 1)) / total)
