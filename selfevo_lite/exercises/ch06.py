"""Chapter 6 exercises: why every arrival scores the same return, the collision rate's interval, and whether a
plan that stands is what the optimiser's cost asks for.

| exercise | the student writes | checked against |
|---|---|---|
| ``ch06.arrival_return`` | ``arrival_return(route_m, v_max, dt, cfg) -> float``: the return of an episode that arrives | the reward summed over synthetic episodes with many speed profiles (:func:`selfevo_lite.sim.reward.reward_terms`) |
| ``ch06.wilson`` | ``wilson_interval(k, n) -> (lo, hi)``: the Wilson 95 % interval of k collisions in n episodes | :func:`selfevo_lite.study.stats.wilson` |
| ``ch06.standing_plan`` | ``standing_is_optimal(planner, scene, v_f, d_f) -> bool``: is the plan the RHO just returned the best it can find? | hand-built standing egos whose answer is known (a lower-cost moving plan found, or none), weighed by :func:`selfevo_lite.rho.weigh_last_plan` |
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from selfevo_lite.exercises.grader import Case, GradeError, answer, case_rng, exercise, expect_close
from selfevo_lite.rho import RecedingHorizonOptimizer
from selfevo_lite.rho.weighing import weigh_last_plan
from selfevo_lite.scene import EgoView, Scene


# ------------------------------------------------------------------------------------- arrival return
def _episode_return(speeds: np.ndarray, route_m: float, v_max: float, dt: float, cfg) -> float:
    """Sum of the paper's reward over one synthetic arriving episode.

    Each decision moves the ego v_t·dt along x (``speeds`` (m/s), repeated until the route is done); the
    decision that reaches ``route_m`` moves only what is left (its speed is that distance / dt) and ends
    the episode with ``arrived``.
    """
    from selfevo_lite.sim.reward import reward_terms

    x, total, t = 0.0, 0.0, 0
    while True:
        v = float(speeds[t % len(speeds)])
        arrived = x + v * dt >= route_m
        if arrived:
            v = (route_m - x) / dt
        x_next = route_m if arrived else x + v * dt
        total += reward_terms(x, x_next, v, v_max, False, arrived, cfg=cfg)["total"]
        x, t = x_next, t + 1
        if arrived:
            return total


def _profiles(v_max: float, rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {
        "steady at v_max / 2": np.array([v_max / 2]),
        "slow, 1 m/s": np.array([1.0]),
        "stop-and-go": np.array([0.0, 0.0, 2.0, v_max, 0.5 * v_max, 0.0]),
        "random speeds": rng.uniform(0.0, v_max, 200),
    }


def _diagnose_return(got: float, route_m: float, v_max: float, dt: float, cfg) -> str:
    r_d, r_v, r_s = cfg.c_d * route_m, cfg.c_v * route_m / (v_max * dt), cfg.c_s
    guesses = [
        (r_d + cfg.c_v * route_m / v_max + r_s,
         "your speed term misses Δt: r_v is paid once per decision, and the ego needs distance / (v·Δt) "
         "decisions, so Σ c_v v_t / v_max = c_v · route / (v_max · Δt)"),
        (r_d + r_v, "an arriving episode's last decision also pays the success reward c_s"),
        (r_d + r_s, "the speed term is missing: Σ_t c_v v_t / v_max does not vanish, it telescopes too"),
        (r_d + r_v + r_s + cfg.c_c, "an arriving episode never collides: no c_c"),
    ]
    for value, hint in guesses:
        if math.isclose(got, value, rel_tol=1e-6, abs_tol=1e-6):
            return " — " + hint
    return ""


def _check_return(f, route_m: float, v_max: float, dt: float, cfg, what: str) -> None:
    rng = case_rng(int(route_m * 10) + int(dt * 100))
    got = f(route_m, v_max, dt, cfg)
    try:
        got = float(got)
    except (TypeError, ValueError):
        raise GradeError(f"{what}: return the episode's return as one number, got {got!r}") from None
    for name, speeds in _profiles(v_max, rng).items():
        want = _episode_return(speeds, route_m, v_max, dt, cfg)
        try:
            expect_close(got, want, f"{what}, speed profile '{name}'", atol=1e-6 * max(1.0, abs(want)))
        except GradeError as exc:
            raise GradeError(str(exc) + _diagnose_return(got, route_m, v_max, dt, cfg)) from None


@exercise("ch06.arrival_return", doc="the closed-form return of an episode that arrives",
          objective="show that the paper's reward telescopes, so that every arriving episode scores the same "
                    "return whatever its speed profile, and read the results table with it",
          difficulty=2, minutes=20, forbidden=("selfevo_lite.sim.reward:reward_terms",))
def _arrival_cases():
    from selfevo_lite.sim.reward import RewardConfig

    paper = RewardConfig()
    return [
        Case("the book's road: 410 m, v_max 20 m/s, Δt 0.5 s",
             lambda f: _check_return(f, 410.0, 20.0, 0.5, paper, "410 m")),
        Case("coefficients come from cfg", lambda f: _check_return(
            f, 300.0, 20.0, 0.5, RewardConfig(c_d=2.0, c_v=1.0, c_c=-3.0, c_s=7.0), "cfg = RewardConfig(2, 1, -3, 7)")),
        Case("another decision period: Δt 0.1 s", lambda f: _check_return(f, 410.0, 20.0, 0.1, paper, "Δt = 0.1 s")),
        Case("another v_max and route", lambda f: _check_return(f, 137.5, 15.0, 0.25, paper, "137.5 m, v_max 15 m/s")),
    ]


# ------------------------------------------------------------------------------------------- Wilson
def _call_wilson(f, k: int, n: int) -> tuple[float, float]:
    out = f(k, n)
    try:
        lo, hi = (float(v) for v in out)
    except (TypeError, ValueError):
        raise GradeError(f"wilson_interval({k}, {n}): return two numbers (lo, hi), got {out!r}") from None
    return lo, hi


def _check_wilson(f, pairs, what: str) -> None:
    from selfevo_lite.study.stats import wilson

    z = 1.959963984540054
    for k, n in pairs:
        got = _call_wilson(f, k, n)
        want = wilson(k, n)
        p = k / n
        wald = (p - z * math.sqrt(p * (1 - p) / n), p + z * math.sqrt(p * (1 - p) / n))
        try:
            expect_close(got, want, f"{what}: {k} collisions in {n} episodes", atol=1e-4)
        except GradeError as exc:
            hint = ""
            if np.allclose(got, wald, atol=1e-4) or np.allclose(got, np.clip(wald, 0, 1), atol=1e-4):
                hint = (" — that is the Wald interval p ± z·√(p(1−p)/n): at k = 0 it has zero width"
                        + answer(". Wilson's centre is (p + z²/2n)/(1 + z²/n) and its half-width "
                                 "z·√(p(1−p)/n + z²/4n²)/(1 + z²/n)"))
            elif got[0] > got[1]:
                hint = " — return (lower, upper)"
            raise GradeError(str(exc) + hint) from None


@exercise("ch06.wilson", doc="the Wilson 95 % interval of a collision rate k/n",
          objective="compute the Wilson score interval of a proportion and explain why 0 collisions in 30 "
                    "runs does not mean a collision rate of 0",
          difficulty=1, minutes=15,
          forbidden=("selfevo_lite.study.stats:wilson",))
def _wilson_cases():
    def randomised(f):
        rng = case_rng(6)
        pairs = []
        for _ in range(20):
            n = int(rng.integers(1, 1000))
            pairs.append((int(rng.integers(0, n + 1)), n))
        _check_wilson(f, pairs, "random counts")

    return [
        Case("no collision in 30 runs (the paper's table)", lambda f: _check_wilson(f, [(0, 30)], "k = 0")),
        Case("a few collisions", lambda f: _check_wilson(f, [(1, 30), (3, 300), (7, 100)], "small k")),
        Case("half and all", lambda f: _check_wilson(f, [(15, 30), (30, 30), (1, 1)], "k = n/2 and k = n")),
        Case("20 random counts", randomised),
    ]


# ------------------------------------------------------------------------------------- standing plans
_LANES = dict(l_min=-2.0, l_max=10.0, lane_centers=(0.0, 4.0, 8.0), lane_width=4.0)


@dataclass(frozen=True)
class StandingCase:
    """A standing ego on an empty three-lane road, and whether its plan is the best the grader finds.

    | field | unit | what |
    |---|---|---|
    | name | – | the case's title in the grader's report |
    | ego | (m, m, rad) | (x, y, φ) of the ego at rest |
    | target | (m/s, m) | [v_f, d_f] the planner solves at t = 0.5 s |
    | warm_from | (m/s, m) or None | a target solved half a second earlier, whose standing plan warm-starts it |
    | want | – | True: no plan found costs less; False: a moving plan does (:func:`weigh_last_plan`) |
    | what | – | the short label the feedback starts with |
    """

    name: str
    ego: tuple[float, float, float]
    target: tuple[float, float]
    warm_from: tuple[float, float] | None
    want: bool
    what: str

    @property
    def scene(self) -> Scene:
        """The scene the planner has just solved (t = 0.5 s)."""
        return Scene(0.5, EgoView(*map(float, self.ego), 0.0), (), **_LANES)

    def prepared(self) -> RecedingHorizonOptimizer:
        """A planner that has just solved :attr:`scene` for :attr:`target` (after ``warm_from``, if given)."""
        planner = RecedingHorizonOptimizer()
        if self.warm_from is not None:
            planner.solve(Scene(0.0, EgoView(*map(float, self.ego), 0.0), (), **_LANES), *self.warm_from)
        planner.solve(self.scene, *self.target)
        planner._grader_recipe = (StandingCase.prepared, (self,))  # the grader's sandbox prepares its own
        return planner


STANDING_CASES = (
    StandingCase("at rest, turned 27° away from a lateral target 2.2 m aside", (427.0, 2.22, 0.477), (1.7, 0.0),
                 None, True, "turned away, y 2.22 → 0"),
    StandingCase("the same, mirrored", (300.0, 6.0, -0.45), (1.5, 8.0), None, True, "turned away, y 6 → 8"),
    StandingCase("asked for a crawl", (100.0, 0.0, 0.0), (0.3, 0.0), None, True, "a crawl at 0.3 m/s"),
    StandingCase("warm-started from a standing plan, asked for 1.9 m/s two lanes over", (400.0, -0.2, -0.17),
                 (1.9, 8.0), (0.0, -0.2), False, "warm start, y −0.2 → 8"),
    StandingCase("the same, mirrored", (400.0, 8.2, 0.17), (1.9, 0.0), (0.0, 8.2), False, "warm start, y 8.2 → 0"),
    StandingCase("a cold start stands too", (300.0, 0.0, -0.3), (1.9, 8.0), (0.0, 0.0), False,
                 "warm start, y 0 → 8, heading −0.3"),
)
"""The six cases: three whose plan is the best found, three warm-started at the stationary point v = 0."""


def _check_standing(f, case: StandingCase) -> None:
    planner = case.prepared()
    j, what = planner.last_objective, case.what
    ref = weigh_last_plan(case.prepared(), case.scene, *case.target)  # the grader's own planner: the student's calls cannot change it
    got = f(planner, case.scene, *case.target)
    if not isinstance(got, (bool, np.bool_)):
        raise GradeError(f"{what}: return True or False, got {got!r}")
    if bool(got) == case.want:
        return
    if case.want:
        raise GradeError(f"{what}: no plan the grader finds costs less than the one returned (J = {j:.1f}, the "
                         f"others {ref.best_other:.1f} or more), so it is what the cost asks for — compare with a "
                         "small tolerance (a bound the plan already meets gives its own J back), and read "
                         "planner.last_objective before you solve again: every solve replaces it")
    raise GradeError(f"{what}: a plan that moves costs less (J = {ref.best_other:.1f} against the standing plan's "
                     f"{j:.1f}): the solver stopped at a stationary point. The NLP is not convex, so one try "
                     "can land next to the standing plan"
                     + answer(": try a cold start (planner.reset(), then solve) and speed bounds of 0.5 to 3 m/s "
                              "from step 10, and read planner.last_objective before you solve again"))


@exercise("ch06.standing_plan", doc="is the plan the RHO just returned the best plan it can find?",
          objective="tell a plan that is the optimum of the RHO's non-convex NLP from a stationary point the solver "
                    "stopped at, by comparing objectives of cold starts and speed-bounded solves",
          difficulty=2, minutes=25,
          forbidden=("selfevo_lite.rho.weighing:weigh_last_plan",))
def _standing_cases():
    return [Case(c.name, functools.partial(_check_standing, case=c)) for c in STANDING_CASES]
