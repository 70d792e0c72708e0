"""Chapter 8's open-ended exercises: a rubric in the instructor edition grades the reasoning, these
checks grade the numeric parts.

| exercise | the student writes | checked against |
|---|---|---|
| ``ch08.safe_speed`` | ``safe_approach_speed(distance_m, reaction_s, decel_mps2) -> float`` (m/s) | the answer key |
| ``ch08.kerb_rule`` | ``kerb_cap(v_target, dx_m, dy_m) -> float`` (m/s), a speed cap for a kerb pedestrian | its properties, with the key's safe speed |
| ``ch08.eta_consistency`` | ``lateral_consistency(d_mix, d_closest) -> dict`` | the answer key |
| ``ch08.caution_reward`` | ``caution_term(speed_mps, dx_m, dy_m, weight) -> float`` (≤ 0), a reward term | its properties, with the key's safe speed |
| ``ch08.zero_claim`` | ``episodes_for_zero_claim(rate, confidence) -> int`` | the answer key |
| ``ch08.fisher`` | ``fisher_one_sided(k1, n1, k2, n2) -> float`` | the answer key |

The references live in :mod:`selfevo_lite.exercises.answer_key.ch08`, which the student pack leaves
out: there, a case that needs it fails with "checked when graded", and only the cases that need no
reference run as practice.
"""

from __future__ import annotations

import math

import numpy as np

from selfevo_lite.exercises.grader import Case, GradeError, answer, case_rng, exercise, expect_close, hidden

try:  # the instructor's side: the repository and the autograder kit
    from selfevo_lite.exercises.answer_key import ch08 as _key
except ImportError:  # the student pack
    _key = None

_KEY = "selfevo_lite.exercises.answer_key.ch08"
#: beyond this lateral distance (m) from the lane centre a pedestrian is off the road: no caution
OFF_ROAD_M = 6.0


def key():
    """The answer key, or :class:`GradeError` in the student edition (which does not carry it)."""
    if _key is None:
        raise GradeError("checked when graded: the answer key of this case is not part of the student edition")
    return _key


def _number(out, what: str) -> float:
    if isinstance(out, np.ndarray) and out.size == 1:
        out = out.item()
    if isinstance(out, bool) or not isinstance(out, (int, float, np.integer, np.floating)):
        raise GradeError(f"{what}: return one number, got {out!r}")
    if not math.isfinite(float(out)):
        raise GradeError(f"{what}: got {out!r}, expected a finite number")
    return float(out)


# --------------------------------------------------------------------------------- safe approach speed
def _check_speed(f, cases, what: str) -> None:
    for d, t, b in cases:
        got = _number(f(d, t, b), f"{what}: safe_approach_speed({d:.3g}, {t:.3g}, {b:.3g})")
        want = key().safe_approach_speed(d, t, b)
        if abs(got - want) <= 1e-6 * max(1.0, want):
            continue
        why = ""
        if d > 0 and t > 0 and math.isclose(got, math.sqrt(2 * b * d), rel_tol=1e-6):
            why = " — the distance covered during the reaction time is missing"
        elif d > 0 and math.isclose(got, want * 3.6, rel_tol=1e-6):
            why = " — the units are wrong (km/h instead of m/s?)"
        elif d > 0 and got > want:
            why = " — from this speed the driver does not stop within the distance"
        elif got < 0:
            why = " — a speed limit is never negative"
        raise GradeError(f"{what}: {d:.3g} m, reaction {t:.3g} s, braking {b:.3g} m/s²: your speed {got:.4g} m/s "
                         "is not the highest one that stops in time" + why + answer(f" (expected {want:.6g})"))


@exercise("ch08.safe_speed", doc="the highest speed from which a driver stops before a kerb pedestrian's crossing point",
          objective="derive a safe approach speed from the stopping distance (reaction and braking) and "
                    "state what it assumes of the pedestrian",
          difficulty=1, minutes=15, forbidden=(f"{_KEY}:safe_approach_speed", f"{_KEY}:kerb_limit"))
def _safe_speed_cases():
    def drawn(base, n, d=None, t=None, b=None):
        rng = case_rng(base)
        return [(float(rng.uniform(4, 80)) if d is None else d, float(rng.uniform(0.3, 1.5)) if t is None else t,
                 float(rng.uniform(3, 8)) if b is None else b) for _ in range(n)]

    return [
        Case("the attentive driver, 25 m", lambda f: _check_speed(
            f, drawn(800, 2) if hidden() else [(25.0, 0.5, 5.0)], "an approach")),
        Case("no reaction time", lambda f: _check_speed(f, drawn(801, 2, t=0.0) if hidden() else [(20.0, 0.0, 6.0)],
                                                        "an instant reaction")),
        Case("no room left: 0 m/s", lambda f: _check_speed(f, [(0.0, 0.5, 5.0), (-3.0, 0.7, 4.0)], "no room")),
        Case("20 random approaches", lambda f: _check_speed(f, drawn(802, 20), "random")),
    ]


# ------------------------------------------------------------------------------------------ kerb rule
def _scenes(base: int, n: int, band: bool) -> list[tuple[float, float, float]]:
    """(v_target, dx, dy): pedestrians ahead in the kerb band (``band``), or behind / off the road."""
    rng = case_rng(base)
    out = []
    for _ in range(n):
        v = float(rng.uniform(3, 20))
        if band:
            out.append((v, float(rng.uniform(3, 80)), float(rng.uniform(-3.5, 3.5))))
        elif rng.integers(2):
            out.append((v, float(rng.uniform(-30, -0.5)), float(rng.uniform(-3.5, 3.5))))
        else:
            out.append((v, float(rng.uniform(-30, 80)), float(rng.choice([-1, 1]) * rng.uniform(OFF_ROAD_M, 20))))
    return out


def _caps(f, scenes, what):
    return [(v, dx, dy, _number(f(v, dx, dy), f"{what}: kerb_cap({v:.3g}, {dx:.3g}, {dy:.3g})")) for v, dx, dy in scenes]


def _rule_bounded(f):
    for v, dx, dy, cap in _caps(f, _scenes(810, 15, True) + _scenes(811, 15, False), "any scene"):
        if cap > v + 1e-9 or cap < 0:
            raise GradeError(f"a pedestrian {dx:.3g} m ahead, {dy:.3g} m aside, target {v:.3g} m/s: the cap "
                             f"{cap:.4g} m/s is " + ("above the target (a cap only lowers it)" if cap > v else "negative"))


def _rule_untouched(f):
    for v, dx, dy, cap in _caps(f, _scenes(812, 30, False), "behind or off the road"):
        if abs(cap - v) > 1e-6:
            raise GradeError(f"a pedestrian {dx:.3g} m ahead, {dy:.3g} m aside (behind the ego or more than "
                             f"{OFF_ROAD_M:g} m off the lane centre) asks for no caution, but the target "
                             f"{v:.3g} m/s became {cap:.4g} m/s")


def _rule_stops(f):
    for v, dx, dy, cap in _caps(f, _scenes(813, 40, True), "a kerb pedestrian"):
        limit = key().kerb_limit(dx, dy)
        if cap > limit + 1e-6:
            raise GradeError(f"a pedestrian {dx:.3g} m ahead, {dy:.3g} m aside: from your cap {cap:.4g} m/s the "
                             f"attentive driver ({key().REACTION_S:g} s, {key().DECEL_MPS2:g} m/s²) does not stop "
                             f"{key().STOP_MARGIN_M:g} m short of the crossing point"
                             + (f" (closer than {key().COMMIT_M:g} m: the speed allowed at {key().COMMIT_M:g} m)"
                                if dx < key().COMMIT_M else "") + answer(f" (at most {limit:.4g})"))


def _rule_targeted(f):
    for v, dx, dy, cap in _caps(f, _scenes(814, 40, True), "a kerb pedestrian"):
        need = min(v, key().kerb_limit(dx, dy))
        if cap < 0.8 * need - 1e-9:
            raise GradeError(f"a pedestrian {dx:.3g} m ahead, {dy:.3g} m aside, target {v:.3g} m/s: your cap "
                             f"{cap:.4g} m/s gives away more than a fifth of the speed that is safe here "
                             "(caution that is not targeted)" + answer(f" (safe: {need:.4g})"))


@exercise("ch08.kerb_rule", doc="a kerb-caution rule for the safety layer: cap the target speed near a kerb pedestrian",
          objective="design a speed cap that stops in time for a kerb pedestrian and costs nothing elsewhere, "
                    "and measure what it costs",
          difficulty=2, minutes=30, forbidden=(f"{_KEY}:safe_approach_speed", f"{_KEY}:kerb_limit"))
def _kerb_rule_cases():
    return [
        Case("never above the target, never negative", _rule_bounded),
        Case("behind the ego or off the road: the target stands", _rule_untouched),
        Case("a kerb pedestrian ahead: the driver stops in time", _rule_stops, points=2.0),
        Case("targeted: no slower than a fifth below the safe speed", _rule_targeted),
    ]


# ---------------------------------------------------------------------------------- lateral consistency
def _call_consistency(f, d_mix, d_closest, what):
    out = f(np.array(d_mix, float), np.array(d_closest, float))
    if not isinstance(out, dict) or set(out) != {"switch_rate", "mean_offset_m"}:
        raise GradeError(f"{what}: return a dict with exactly the keys ['mean_offset_m', 'switch_rate'], got {out!r}")
    return out


def _check_consistency(f, d_mix, d_closest, what):
    got = _call_consistency(f, d_mix, d_closest, what)
    want = key().lateral_consistency(d_mix, d_closest)
    for k in ("switch_rate", "mean_offset_m"):
        expect_close(got[k], want[k], f"{what}: {k}", atol=1e-9)


def _snapped(base: int, n: int, step: float, jitter: float = 0.0):
    rng = case_rng(base)
    d_mix = np.cumsum(rng.normal(0, 0.6, n)) + 4.0
    d_closest = np.clip(np.round(d_mix / step) * step, -2, 10) + rng.uniform(-jitter, jitter, n)
    return d_mix, d_closest


@exercise("ch08.eta_consistency", doc="how often the snapped lateral target switches, and what snapping gives away",
          objective="measure lateral consistency (target switches per decision) against optimality (the offset "
                    "from the mixed target) and read what the learned η does to both",
          difficulty=2, minutes=25, forbidden=(f"{_KEY}:lateral_consistency",))
def _eta_cases():
    return [
        Case("a standing target: no switch", lambda f: _check_consistency(
            f, *(_snapped(820, 6, 50.0) if hidden() else ([3.6, 4.1, 4.4, 3.9], [4.0, 4.0, 4.0, 4.0])), "one target")),
        Case("one switch in four steps", lambda f: _check_consistency(
            f, [0.2, 0.4, 2.5, 2.2, 2.7], [0.0, 0.0, 4.0, 4.0, 4.0], "a lane change")),
        Case("a change below 1 mm is no switch", lambda f: _check_consistency(
            f, *_snapped(821, 30, 4.0, jitter=4e-4), "solver noise")),
        Case("random targets on a 2 m grid", lambda f: _check_consistency(f, *_snapped(822, 80, 2.0), "random")),
    ]


# ------------------------------------------------------------------------------------- caution reward
def _term(f, v, dx, dy, w, what):
    return _number(f(v, dx, dy, w), f"{what}: caution_term({v:.3g}, {dx:.3g}, {dy:.3g}, {w:.3g})")


def _reward_quiet(f):
    for v, dx, dy in _scenes(830, 30, False):
        got = _term(f, v, dx, dy, 1.0, "no one to heed")
        if got != 0.0:
            raise GradeError(f"a pedestrian {dx:.3g} m ahead, {dy:.3g} m aside (behind or off the road), speed "
                             f"{v:.3g} m/s: the term is {got:.4g}, expected no penalty (caution only where it is needed)")


def _reward_slow_enough(f):
    rng = case_rng(832)
    for _, dx, dy in _scenes(831, 30, True):
        v = 0.9 * key().kerb_limit(dx, dy) * float(rng.uniform(0, 1))
        got = _term(f, v, dx, dy, 1.0, "slow enough")
        if got != 0.0:
            raise GradeError(f"a kerb pedestrian {dx:.3g} m ahead, {dy:.3g} m aside, speed {v:.3g} m/s, from which "
                             f"the driver stops in time: the term is {got:.4g}; a driver this slow is not penalised")


def _reward_penalises(f):
    rng = case_rng(834)
    for _, dx, dy in _scenes(833, 30, True):
        v = key().kerb_limit(dx, dy) + float(rng.uniform(1, 8))
        got = _term(f, v, dx, dy, 1.0, "too fast")
        if not got < 0:
            raise GradeError(f"a kerb pedestrian {dx:.3g} m ahead, {dy:.3g} m aside, speed {v:.3g} m/s, too fast to "
                             f"stop in time: the term is {got:.4g}; it must be negative")


def _reward_shaped(f):
    for _, dx, dy in _scenes(835, 20, True):
        limit = key().kerb_limit(dx, dy)
        v1, v2 = limit + 1.0, limit + 4.0
        t1, t2 = _term(f, v1, dx, dy, 1.0, "excess"), _term(f, v2, dx, dy, 1.0, "excess")
        if not t2 < t1:
            raise GradeError(f"a kerb pedestrian {dx:.3g} m ahead: at {v2:.3g} m/s the term ({t2:.4g}) is not below "
                             f"the one at {v1:.3g} m/s ({t1:.4g}); more excess speed must cost more")
        t1w = _term(f, v1, dx, dy, 2.5, "weight")
        if not math.isclose(t1w, 2.5 * t1, rel_tol=1e-6, abs_tol=1e-12):
            raise GradeError(f"weight 2.5 gives {t1w:.4g}, weight 1 gives {t1:.4g}: the term is not proportional to "
                             "its weight (off by a constant factor?)")


@exercise("ch08.caution_reward", doc="a reward term that teaches caution near kerb pedestrians and nowhere else",
          objective="shape a reward term that penalises only the speed a kerb pedestrian makes unsafe, and test "
                    "it on short approach runs",
          difficulty=3, minutes=40, forbidden=(f"{_KEY}:safe_approach_speed", f"{_KEY}:kerb_limit"))
def _reward_cases():
    return [
        Case("behind the ego or off the road: no penalty", _reward_quiet, points=2.0),
        Case("slow enough to stop: no penalty", _reward_slow_enough, points=2.0),
        Case("too fast to stop: a penalty", _reward_penalises),
        Case("more excess costs more, in proportion to the weight", _reward_shaped),
    ]


# ---------------------------------------------------------------------------------------- zero claim
def _check_claim(f, cases, what):
    for rate, conf in cases:
        out = f(rate, conf)
        if isinstance(out, bool) or not isinstance(out, (int, np.integer)) and not (
                isinstance(out, float) and out.is_integer()):
            raise GradeError(f"{what}: return a whole number of episodes, got {out!r}")
        got, want = int(out), key().episodes_for_zero_claim(rate, conf)
        if got == want:
            continue
        why = ""
        if math.isclose(got, 3.0 / rate, rel_tol=0.02) or got == math.ceil(3.0 / rate):
            why = " — that is the rule of three, an approximation; count the episodes exactly"
        elif got == want - 1:
            why = " — off by one: after that many the bound is still above the rate"
        elif got == want + 1:
            why = " — off by one: one episode fewer already suffices"
        raise GradeError(f"{what}: a claim of a collision rate ≤ {rate:.4g} at {100 * conf:.3g} % confidence: {got} "
                         "episodes is not the fewest that supports it" + why + answer(f" (expected {want})"))


@exercise("ch08.zero_claim", doc="how many collision-free episodes a claim of a collision rate below p needs",
          objective="turn 0 collisions in n episodes into an upper confidence bound (Clopper–Pearson, the rule of "
                    "three) and say what the paper's 0 % in 30 runs supports",
          difficulty=1, minutes=15, forbidden=(f"{_KEY}:episodes_for_zero_claim",))
def _claim_cases():
    def drawn(base, n, conf=None):
        rng = case_rng(base)
        return [(float(rng.uniform(0.002, 0.2)), float(rng.choice([0.9, 0.95, 0.99])) if conf is None else conf)
                for _ in range(n)]

    return [
        Case("1 % at 95 % confidence", lambda f: _check_claim(f, drawn(840, 2, 0.95) if hidden() else [(0.01, 0.95)],
                                                               "one claim")),
        Case("more confidence needs more episodes", lambda f: _check_claim(
            f, drawn(841, 3, 0.99) if hidden() else [(0.05, 0.99), (0.05, 0.9)], "confidence")),
        Case("a rate of 10 % or more", lambda f: _check_claim(f, [(0.1, 0.95), (0.25, 0.95), (0.5, 0.9)], "large rates")),
        Case("20 random claims", lambda f: _check_claim(f, drawn(842, 20), "random")),
    ]


# -------------------------------------------------------------------------------------------- Fisher
def _check_fisher(f, tables, what):
    for k1, n1, k2, n2 in tables:
        got = _number(f(k1, n1, k2, n2), f"{what}: fisher_one_sided({k1}, {n1}, {k2}, {n2})")
        want = key().fisher_one_sided(k1, n1, k2, n2)
        if math.isclose(got, want, rel_tol=1e-6, abs_tol=1e-12):
            continue
        why = ""
        k = k1 + k2
        point = math.comb(n1, k1) * math.comb(n2, k2) / math.comb(n1 + n2, k) if k2 >= 0 else 0.0
        if math.isclose(got, point, rel_tol=1e-6) and not math.isclose(point, want, rel_tol=1e-6):
            why = " — that is the probability of the observed table alone; the p-value sums the whole tail"
        elif math.isclose(got, want - point, rel_tol=1e-6, abs_tol=1e-12):
            why = " — the observed table belongs to the tail (at least k1, not more than k1)"
        elif not 0 <= got <= 1:
            why = " — a probability lies in [0, 1]"
        raise GradeError(f"{what}: {k1} of {n1} against {k2} of {n2}: your p-value {got:.6g} is not the expected one"
                         + why + answer(f" (expected {want:.6g})"))


@exercise("ch08.fisher", doc="the one-sided Fisher exact test: are k1/n1 collisions more than k2/n2?",
          objective="test whether two methods' collision counts differ (one-sided Fisher exact test) and read "
                    "what 12 of 300 against 0 of 100 shows",
          difficulty=2, minutes=20, forbidden=(f"{_KEY}:fisher_one_sided",))
def _fisher_cases():
    def drawn(base, n):
        rng = case_rng(base)
        out = []
        for _ in range(n):
            n1, n2 = int(rng.integers(10, 300)), int(rng.integers(10, 300))
            out.append((int(rng.integers(0, min(n1, 15) + 1)), n1, int(rng.integers(0, min(n2, 15) + 1)), n2))
        return out

    return [
        Case("no collision anywhere: p = 1", lambda f: _check_fisher(f, [(0, 30, 0, 30), (0, 300, 0, 100)], "none")),
        Case("every collision in group 1", lambda f: _check_fisher(
            f, [(k1, n1, 0, n2) for k1, n1, _, n2 in drawn(850, 2)] if hidden() else [(12, 300, 0, 100)], "one-sided")),
        Case("the observed table is in the tail", lambda f: _check_fisher(f, [(3, 10, 1, 10), (5, 40, 2, 60)], "small")),
        Case("20 random tables", lambda f: _check_fisher(f, drawn(852, 20), "random")),
    ]
