"""Is the plan the RHO just returned the best plan it can find? A plan weighed against other plans.

The RHO's NLP is not convex: IPOPT returns a point where the first-order conditions hold, which may be the
optimum of the horizon or a stationary point next to the initial guess (chapter 6: a plan that stands
while a plan that drives off costs less). :func:`weigh_last_plan` compares the objective J of the last
solver call with the objectives of other plans for the same scene and target:

| plans tried | how | why |
|---|---|---|
| the last NLP with speed bounds | :meth:`RecedingHorizonOptimizer.objective_with_min_speed` for each bound | a start pushed away from standing, in the plan's own NLP (same rows, same initial guess) |
| a cold start | ``reset()`` then ``solve`` | the rollout towards the reference as the initial guess, not the previous plan |
| the cold start's NLP with the same bounds | as the first row, after the cold start | its rows and initial guess may differ from the plan's |

A plan that costs less shows that the returned one is *not* the optimum; none found is evidence, not a
proof, that it is. Chapter 6 prints a :class:`PlanWeighing` for each stalled episode; the grader of the
exercise ``ch06.standing_plan`` uses it as its reference answer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from selfevo_lite.rho.optimizer import RecedingHorizonOptimizer
from selfevo_lite.scene import Scene

BOUNDS_MPS = (0.5, 1.0, 2.0, 3.0)
"""Speed bounds (m/s) tried by default: from a crawl to a walk's pace and beyond."""
FROM_STEP = 10
"""First horizon step the bound applies to (of N_p = 20 steps of 0.1 s: one second in; at the default
accel_max_mps2 = 3 m/s² a plan from rest can reach every default bound by then)."""
CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
"""IPOPT's statuses of a converged solve: only these bounded solves count as plans found."""


@dataclass(frozen=True)
class PlanWeighing:
    """The objectives J (the NLP's cost units) of the last plan and of the other plans tried for its scene.

    | field | unit | what |
    |---|---|---|
    | j_plan | cost | J of the plan weighed (the planner's ``last_objective`` before any other solve) |
    | bounds_mps | m/s | the speed bounds tried, each from step ``from_step`` on |
    | from_step | – | first horizon step with the bound |
    | plan_bounded | (cost, status) per bound | the plan's NLP with each bound: J and IPOPT's status |
    | j_cold | cost | J of a cold-started solve of the same scene and target |
    | cold_moves_m | m | how far the cold-started plan drives along x over the horizon |
    | cold_bounded | (cost, status) per bound | the cold start's NLP with each bound |
    | tol | cost | a plan found counts as cheaper only below ``j_plan − tol`` (a bound the plan meets gives its J back) |
    """

    j_plan: float
    bounds_mps: tuple[float, ...]
    from_step: int
    plan_bounded: tuple[tuple[float, str], ...]
    j_cold: float
    cold_moves_m: float
    cold_bounded: tuple[tuple[float, str], ...]
    tol: float = 1e-3

    @property
    def found(self) -> tuple[float, ...]:
        """J of every other plan found: the cold start and the converged bounded solves (cost units)."""
        bounded = [j for j, status in self.plan_bounded + self.cold_bounded if status in CONVERGED]
        return tuple(j for j in [self.j_cold, *bounded] if math.isfinite(j))

    @property
    def best_other(self) -> float:
        """The lowest J among the other plans found (cost units); inf when none was found."""
        return min(self.found, default=math.inf)

    @property
    def plan_is_best(self) -> bool:
        """True when no plan found costs less than the weighed one (within ``tol``)."""
        return self.best_other >= self.j_plan - self.tol

    def summary(self) -> str:
        """One line: J of the plan, of the cold start (and how far it drives), of the cold NLP's bounded solves,
        and the verdict."""
        verdict = ("no plan found costs less: standing is what the cost asks for" if self.plan_is_best else
                   f"a plan that moves costs less (J = {self.best_other:.1f}): the solver stopped at a stationary point")
        bounded = ", ".join(f"{v:g}: {j:.1f}" for v, (j, _) in zip(self.bounds_mps, self.cold_bounded))
        return (f"J of the last plan {self.j_plan:.1f}; cold-started {self.j_cold:.1f} (moves {self.cold_moves_m:.1f} m); "
                f"with v ≥ {bounded} m/s from step {self.from_step}; {verdict}")


def weigh_last_plan(planner: RecedingHorizonOptimizer, scene: Scene, v_f: float, d_f: float,
                    bounds_mps: tuple[float, ...] = BOUNDS_MPS, from_step: int = FROM_STEP,
                    tol: float = 1e-3) -> PlanWeighing:
    """Weigh the plan ``planner`` returned last for ``scene`` and the target [v_f (m/s), d_f (road-frame y, m)].

    Tries the plans of the module's table and returns their objectives. It solves again, so the planner's
    state changes: afterwards its last plan is the cold start's and its warm start is gone (call it when
    the episode is over, or on a planner prepared for it). Not for the control loop: each call runs
    1 + 2·len(bounds_mps) solver calls, and bad arguments raise ``ValueError``.
    """
    if not math.isfinite(planner.last_objective):
        raise ValueError("weigh_last_plan: the planner has no solver call to weigh (solve a scene first)")
    j_plan = planner.last_objective
    plan_bounded = tuple(planner.objective_with_min_speed(v, from_step) for v in bounds_mps)
    planner.reset()  # forget the warm start
    cold = planner.solve(scene, v_f, d_f)
    j_cold = planner.last_objective
    cold_bounded = tuple(planner.objective_with_min_speed(v, from_step) for v in bounds_mps)
    return PlanWeighing(j_plan=j_plan, bounds_mps=tuple(float(v) for v in bounds_mps), from_step=from_step,
                        plan_bounded=plan_bounded, j_cold=j_cold,
                        cold_moves_m=float(cold.states[-1, 0] - cold.states[0, 0]),
                        cold_bounded=cold_bounded, tol=tol)
