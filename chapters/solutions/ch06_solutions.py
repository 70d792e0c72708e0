"""Reference solutions of the chapter-6 exercises (instructors; the notebook's templates are incomplete).

    from selfevo_lite.exercises.grader import check
    from chapters.solutions.ch06_solutions import arrival_return, standing_is_optimal, wilson_interval
    check("ch06.arrival_return", arrival_return); check("ch06.wilson", wilson_interval)
    check("ch06.standing_plan", standing_is_optimal)
"""

from __future__ import annotations

import math

from selfevo_lite.sim.reward import RewardConfig


def arrival_return(route_m, v_max, dt, cfg=RewardConfig()):
    """Return of an episode that arrives after ``route_m`` metres (decision period ``dt`` s).

    Σ r_d = c_d Σ (x_{t+1} − x_t) = c_d · route (telescopes); each decision moves v_t·dt, so
    Σ r_v = c_v Σ v_t / v_max = c_v · route / (v_max · dt); the last decision adds c_s; no c_c.
    """
    return cfg.c_d * route_m + cfg.c_v * route_m / (v_max * dt) + cfg.c_s


def wilson_interval(k, n):
    """Wilson 95 % score interval (lo, hi) of the proportion k/n."""
    z = 1.959963984540054  # the 97.5 % normal quantile
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def standing_is_optimal(planner, scene, v_f, d_f, tol=1e-3):
    """Is the plan ``planner`` just returned for (scene, v_f, d_f) the lowest-cost plan found?

    J of that plan first (every solve replaces ``last_objective``), then the objectives of other plans: the
    last NLP with speed bounds 0.5–3 m/s from step 10, a cold start, and the cold start's NLP with the same
    bounds. The NLP is not convex, so each is one try: a lower J from any of them means the solver stopped
    at a stationary point; none lower means standing is the best plan found.
    """
    j = planner.last_objective
    found = [planner.objective_with_min_speed(v, 10)[0] for v in (0.5, 1.0, 2.0, 3.0)]
    planner.reset()
    planner.solve(scene, v_f, d_f)
    found.append(planner.last_objective)
    found += [planner.objective_with_min_speed(v, 10)[0] for v in (0.5, 1.0, 2.0, 3.0)]
    return all(f >= j - tol for f in found if math.isfinite(f))
