"""The RHO's settings (:class:`RHOConfig`) and what one solve returns (:class:`PlanResult`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from selfevo_lite.config import check, finite, from_dict
from selfevo_lite.kinematics import ACCEL_MAX_MPS2, DT_S, STEER_MAX_RAD, WHEELBASE_M
from selfevo_lite.rho.reference import Reference

#: the values of the string options of :class:`RHOConfig`
SOLVERS = ("ipopt", "fatrop")
WARM_STARTS = ("none", "primal", "primal_dual")
HESSIANS = ("exact", "gauss_newton")
SAFE_STOPS = ("every_step", "terminal")
FALLBACK_LATERALS = ("verified", "clearest", "nearest")
MERGE_GUARD_CAPS = ("centre", "boundary")
PEDESTRIAN_LOOKAHEADS = ("stopping", "horizon", "yield")
PEDESTRIAN_PREDICTIONS = ("reachable", "constant_velocity")
STANDSTILL_MPS = 0.05  # m/s: a plan whose every speed is below this stands still (nuPlan's stopped threshold)


@dataclass
class RHOConfig:
    """Settings of the receding horizon optimiser (validated).

    | field | default | unit | meaning |
    |---|---|---|---|
    | horizon_steps | 20 | – | N_p (T_c = N_p·T = 2 s, the BC label horizon) |
    | dt_s | 0.1 | s | T, sampling interval = the env's sim step |
    | wheelbase_m | 2.5 | m | L (kinematics.WHEELBASE_M) |
    | steer_max_rad | π/6 | rad | |δ_f| bound (kinematics.STEER_MAX_RAD) |
    | steer_rate_max_radps | 0.6 | rad/s | |Δδ_f| ≤ this·T per step |
    | accel_max_mps2 | 3.0 | m/s² | Δv ≤ this·T per step |
    | decel_max_mps2 | 5.0 | m/s² | Δv ≥ −this·T per step (kinematics.ACCEL_MAX_MPS2); also the emergency brake |
    | heading_max_rad | 0.6 | rad | |φ| bound (keeps the reachable-x interval finite) |
    | v_max_mps | 20.0 | m/s | speed bound (the scene's v_max, if smaller, wins) |
    | q_terminal | (1, 4, 20) | 1/m², 1/m², 1/rad² | Q on ζ_{N_p} − ζ_des = [x, y, φ] |
    | r_u | (0.001, 1.0) | s²/m², 1/rad² | R_u on u = [v, δ_f] (the paper's input cost ||u||²) |
    | r_du | (0.5, 200.0) | s²/m², 1/rad² | R_du on Δu per step |
    | w_track | (0.05, 0.5) | 1/m² | light tracking of the quintic's intermediate x, y (0, 0 = the paper's terminal-only cost) |
    | max_lateral_step_m | 4.5 | m | the quintic's lateral move per horizon is capped to this (a two-lane jump becomes two lane changes) |
    | terminal_brake_mps2 | 4.0 | m/s² | b of the safe-stop rows: behind a participant the plan must stay able to stop behind where it can stop, braking at b; 0 disables them |
    | obstacle_decel_mps2 | 6.0 | m/s² | b_o of those rows: how hard the participant ahead may brake (highway-env's IDM brakes at up to 6); None: as hard as the ego may (decel_max_mps2), a milder assumption that lets the ego follow closer |
    | safe_stop | 'every_step' | – | 'every_step': a safe-stop row at every step the plan is behind a participant, against its worst-case stopping point from now (x_obs,min + v_o²/(2 b_o)), for every participant whose stopping point the ego could reach; 'terminal': one row at the horizon's end against the constant-velocity prediction there, only for participants inside the 2 s reach — fewer rows, but a leader braking to a stop is seen too late (chapter 5, :func:`~selfevo_lite.rho.closed_loop.braking_leader`) |
    | stop_rows_per_step | 2 | – | safe-stop rows per prediction step (the nearest participants the plan is behind) |
    | fallback_lateral | 'verified' | – | where the emergency brake steers, each candidate re-simulated and checked against the same predictions (with 'reachable': the pedestrians' reachable sets) as a solved plan: 'verified' tries the nearest lane centre (braking in lane), the current y (holding the lateral position) and the second-nearest centre, applies the first that keeps every clearance, and when none does holds the lateral position (an unverified lateral move is never taken, so the brake never steers into a pedestrian's reachable set); 'clearest': the same candidates, but when none keeps the clearances the one with the largest smallest gap to any prediction (it can steer the braking car towards a crossing pedestrian); 'nearest': the nearest lane centre only |
    | margin_lon_m | 1.0 | m | longitudinal clearance kept to obstacles |
    | margin_lat_m | 0.3 | m | lateral clearance kept to obstacles |
    | margin_road_m | 0.0 | m | clearance of the footprint to the road edges |
    | select_margin_m | 0.5 | m | extra clearance the *reference* needs for a side/behind/ahead choice |
    | max_obstacles | 8 | – | participants considered (the nearest relevant ones), each with a row mode per step |
    | rows_per_step | 4 | – | obstacle rows per prediction step in the NLP (filled with the nearest constrained participants) |
    | solver | 'ipopt' | – | 'ipopt' (the paper's) or 'fatrop' (casadi's structure-exploiting solver) |
    | tol | 1e-4 | – | solver tolerance (IPOPT's ``tol``; its constraint tolerance is 1e-4 too) |
    | max_iter | 30 | – | solver iteration cap (hit → fallback; successful solves take ≤ 25 here, median 5) |
    | retry | False | – | after a failed solve, retry once cold-started with robust settings (μ_init 0.1, adaptive μ); measured to rescue almost nothing, so off |
    | lane_keep_retry | True | – | then solve once more with the nearest lane centre and min(v_f, v) as the target (abort the manoeuvre) |
    | warm_start | 'primal' | – | 'none', 'primal' (shifted previous solution) or 'primal_dual' (with multipliers) |
    | standstill_cold_start | False | – | False: the previous plan warm-starts the next solve even when it stands still; True: a previous plan whose every speed is below STANDSTILL_MPS, while the reference asks for more, is not used and the solve starts cold (a rollout towards the reference speed). At v = 0 the bicycle's motion does not depend on steering, so a standing warm start is a stationary point that IPOPT accepts as solved, and the ego can stand for good with a target ahead of it (chapter 6's stalled RL+RHO runs); the shipped runs were trained with False |
    | mu_init | 1e-3 | – | IPOPT's initial barrier parameter (small suits warm starts; measured in the benchmark) |
    | ipopt_options | {} | – | extra IPOPT options (e.g. {'mu_strategy': 'adaptive'}) |
    | hessian | 'exact' | – | IPOPT's Hessian of the Lagrangian: 'exact', or 'gauss_newton' (the cost's constant Hessian, the constraints' curvature dropped: positive semi-definite, no inertia correction; compared in the benchmark) |
    | verify | True | – | re-check a solved plan's clearances before returning it |
    | merge_guard_mps | 4.0 | m/s | a vehicle two lanes away and alongside (within 20 m) may merge towards the ego: its predicted box grows towards the ego at this lateral speed (4 m/s: about the peak lateral speed of a MOBIL lane change), at most into the next lane (:func:`predict_boxes`); 0 disables it (the plain constant-velocity prediction; smaller values guard less) |
    | static_detour | True | – | a lateral target d_f whose band a *static* obstacle (``kind == "obstacle"``) ahead blocks is moved to the nearest clear y (:meth:`RecedingHorizonOptimizer.static_detour`); the training env has no static obstacles, so this never acts in training; False: the RHO plans exactly the target it is given, and the ego stops behind a parked car in its target lane |
    | static_detour_s | 4.0 | s | how far ahead the detour looks: obstacles whose rear is within max(15 m, v·static_detour_s) of the ego's front |
    | merge_guard_cap | 'boundary' | – | how far that box may grow: 'boundary' = up to the next lane's edge towards the ego (the lane between is blocked while such a car is alongside); 'centre' = the next lane's centre plus the car's half width, growing by at most one lane width (the ego may still put a wheel into the lane between: less cautious, more lane changes) |
    | pedestrian_lookahead | 'stopping' | – | how far ahead in time a walking pedestrian is seen: 'horizon': its constant-velocity position at t_i only, so one that reaches the ego's band after the 2 s horizon does not constrain the plan yet; 'stopping': its predicted box at step i covers its straight path from t_i to t_i + v/b (v the ego's speed now, b = terminal_brake_mps2: the time the ego needs to stop), so a pedestrian whose path reaches the ego's band before the ego could stop for it constrains the plan now (:func:`predict_boxes`); 'yield': as 'stopping', and a walking pedestrian the ego can still stop for (its near side more than v²/(2b) + margin_lon_m ahead of the ego's front) also blocks the rest of its path to the road's edge at every step, so the plan stops before its crossing (or passes behind it) instead of passing in front of it — a stricter yield rule; the shipped policies were trained with 'stopping', and under 'yield' BC+RHO stops fully more often (chapter 5, 5.5d) |
    | pedestrian_prediction | 'reachable' | – | how a pedestrian is predicted: 'reachable': as the set of positions she can reach (set-based, in the manner of SPOT's reachable occupancy): at step i her box grows on every side by pedestrian_speed_max_mps·(t_i + τ), τ = v/terminal_brake_mps2 the ego's time to stop from its speed now, united with her constant-velocity box (and its ``pedestrian_lookahead`` sweep); this holds for every pedestrian who walks, who is on the road, or who stands off the road while the ego's front is more than pedestrian_no_step_out_m ahead of her (and she is ahead of the ego's centre); one who stands at the kerb with the ego's front within that distance is predicted standing (the stated assumption: nobody steps out in front of a car that close); 'constant_velocity': her constant-velocity box only, so one who stands is predicted to stand for good (the prediction the shipped runs were trained with) |
    | pedestrian_speed_max_mps | 2.0 | m/s | v_ped,max of 'reachable': the fastest a pedestrian walks (the scenario's pedestrians walk at 0.5–2 m/s) |
    | pedestrian_no_step_out_m | 15.0 | m | D of 'reachable': a pedestrian at the kerb does not step out while the ego's front is within D of her near side (the env's closest step-out, ``EnvConfig.close_step_out_min_m`` = 15 m); 0: she may step out at any moment before the ego has passed her |
    | soft_constraints | False | – | False: the obstacle, safe-stop and road-edge rows are hard, and a target whose NLP is infeasible runs IPOPT into its restoration phase and the iteration cap; True: each prediction step gets one slack σ_i ≥ 0 (m) that relaxes all its obstacle, safe-stop and road-edge rows, with the exact L1 penalty slack_weight·Σσ_i in the cost, so the NLP is always feasible and converges in a few iterations; a plan is applied only when every σ_i ≤ slack_tol_m (else the fallback ladder runs), so no relaxed plan is ever returned (where the hard NLP is feasible its solution is the soft one's while slack_weight exceeds the rows' multipliers) |
    | slack_weight | 1000.0 | 1/m | the L1 penalty on σ (cost units per metre of violation); the penalty is exact while it exceeds the rows' multipliers, else a sub-millimetre slack stays and the plan goes to the fallback (rare here; 1e4 removes those cases but takes more iterations and some solves hit the cap) |
    | slack_tol_m | 1e-4 | m | largest slack a plan may keep and still be applied (numerically zero) |
    | recheck | True | – | inside one decision (several sim steps), the wrapper re-checks the rest of the current plan against each sim step's fresh scene and re-solves (same target) when it no longer keeps the clearances (:meth:`RecedingHorizonOptimizer.plan_still_safe`); False: the plan's first rows run open loop for the whole decision (one solve per decision, cheaper, but a car that starts to brake or change lanes is answered only at the next decision) |
    """

    horizon_steps: int = 20
    dt_s: float = DT_S
    wheelbase_m: float = WHEELBASE_M
    steer_max_rad: float = STEER_MAX_RAD
    steer_rate_max_radps: float = 0.6
    accel_max_mps2: float = 3.0
    decel_max_mps2: float = ACCEL_MAX_MPS2
    heading_max_rad: float = 0.6
    v_max_mps: float = 20.0
    q_terminal: tuple = (1.0, 4.0, 20.0)
    r_u: tuple = (0.001, 1.0)
    r_du: tuple = (0.5, 200.0)
    w_track: tuple = (0.05, 0.5)
    max_lateral_step_m: float = 4.5
    terminal_brake_mps2: float = 4.0
    obstacle_decel_mps2: float | None = 6.0
    safe_stop: str = "every_step"
    stop_rows_per_step: int = 2
    fallback_lateral: str = "verified"
    margin_lon_m: float = 1.0
    margin_lat_m: float = 0.3
    margin_road_m: float = 0.0
    select_margin_m: float = 0.5
    max_obstacles: int = 8
    rows_per_step: int = 4
    solver: str = "ipopt"
    tol: float = 1e-4
    max_iter: int = 30
    retry: bool = False
    lane_keep_retry: bool = True
    warm_start: str = "primal"
    standstill_cold_start: bool = False
    mu_init: float = 1e-3
    ipopt_options: dict = field(default_factory=dict)
    hessian: str = "exact"
    verify: bool = True
    recheck: bool = True
    soft_constraints: bool = False
    slack_weight: float = 1000.0
    slack_tol_m: float = 1e-4
    merge_guard_mps: float = 4.0
    merge_guard_cap: str = "boundary"
    static_detour: bool = True
    static_detour_s: float = 4.0
    pedestrian_lookahead: str = "stopping"
    pedestrian_prediction: str = "reachable"
    pedestrian_speed_max_mps: float = 2.0
    pedestrian_no_step_out_m: float = 15.0

    def __post_init__(self) -> None:
        C = "RHOConfig"
        check(isinstance(self.horizon_steps, (int, np.integer)) and not isinstance(self.horizon_steps, bool)
              and 2 <= self.horizon_steps <= 200, C, "horizon_steps", self.horizon_steps, "an integer in [2, 200]")
        for name in ("dt_s", "wheelbase_m", "steer_max_rad", "steer_rate_max_radps", "accel_max_mps2",
                     "decel_max_mps2", "heading_max_rad", "v_max_mps", "tol"):
            v = getattr(self, name)
            check(finite(v) and v > 0, C, name, v, "a finite number > 0")
        check(self.heading_max_rad < math.pi / 2, C, "heading_max_rad", self.heading_max_rad, "< π/2 rad")
        for name, n in (("q_terminal", 3), ("r_u", 2), ("r_du", 2), ("w_track", 2)):
            v = getattr(self, name)
            check(isinstance(v, (tuple, list)) and len(v) == n and all(finite(x) and x >= 0 for x in v), C, name, v,
                  f"{n} finite weights >= 0")
            setattr(self, name, tuple(float(x) for x in v))
        check(finite(self.terminal_brake_mps2) and self.terminal_brake_mps2 >= 0, C, "terminal_brake_mps2",
              self.terminal_brake_mps2, "a finite number >= 0 (m/s²; 0 disables the terminal safe-stop rows)")
        check(self.obstacle_decel_mps2 is None or (finite(self.obstacle_decel_mps2) and self.obstacle_decel_mps2 > 0), C,
              "obstacle_decel_mps2", self.obstacle_decel_mps2, "None or a finite number > 0 (m/s²)")
        check(self.safe_stop in SAFE_STOPS, C, "safe_stop", self.safe_stop, f"one of {SAFE_STOPS}")
        check(self.fallback_lateral in FALLBACK_LATERALS, C, "fallback_lateral", self.fallback_lateral,
              f"one of {FALLBACK_LATERALS}")
        check(isinstance(self.stop_rows_per_step, (int, np.integer)) and not isinstance(self.stop_rows_per_step, bool)
              and 0 <= self.stop_rows_per_step <= 16, C, "stop_rows_per_step", self.stop_rows_per_step,
              "an integer in [0, 16]")
        check(finite(self.max_lateral_step_m) and self.max_lateral_step_m > 0, C, "max_lateral_step_m",
              self.max_lateral_step_m, "a finite number > 0 (m)")
        for name in ("margin_lon_m", "margin_lat_m", "margin_road_m", "select_margin_m"):
            v = getattr(self, name)
            check(finite(v) and v >= 0, C, name, v, "a finite number >= 0 (m)")
        check(isinstance(self.max_obstacles, (int, np.integer)) and not isinstance(self.max_obstacles, bool)
              and 0 <= self.max_obstacles <= 64, C, "max_obstacles", self.max_obstacles, "an integer in [0, 64]")
        check(isinstance(self.rows_per_step, (int, np.integer)) and not isinstance(self.rows_per_step, bool)
              and 0 <= self.rows_per_step <= 64, C, "rows_per_step", self.rows_per_step, "an integer in [0, 64]")
        check(self.solver in SOLVERS, C, "solver", self.solver, f"one of {SOLVERS}")
        check(isinstance(self.max_iter, (int, np.integer)) and self.max_iter >= 1, C, "max_iter", self.max_iter,
              "an integer >= 1")
        check(self.warm_start in WARM_STARTS, C, "warm_start", self.warm_start, f"one of {WARM_STARTS}")
        check(finite(self.mu_init) and self.mu_init > 0, C, "mu_init", self.mu_init, "a finite number > 0")
        check(isinstance(self.ipopt_options, dict), C, "ipopt_options", self.ipopt_options, "a dict")
        check(isinstance(self.verify, bool), C, "verify", self.verify, "a bool")
        check(isinstance(self.standstill_cold_start, bool), C, "standstill_cold_start", self.standstill_cold_start,
              "a bool")
        check(isinstance(self.recheck, bool), C, "recheck", self.recheck, "a bool")
        check(isinstance(self.soft_constraints, bool), C, "soft_constraints", self.soft_constraints, "a bool")
        check(finite(self.slack_weight) and self.slack_weight > 0, C, "slack_weight", self.slack_weight,
              "a finite number > 0 (cost per m)")
        check(finite(self.slack_tol_m) and 0 < self.slack_tol_m <= 0.01, C, "slack_tol_m", self.slack_tol_m,
              "a finite number in (0, 0.01] (m)")
        check(finite(self.merge_guard_mps) and 0 <= self.merge_guard_mps <= 10, C, "merge_guard_mps",
              self.merge_guard_mps, "a finite number in [0, 10] (m/s; 0 disables the merge guard)")
        check(isinstance(self.static_detour, bool), C, "static_detour", self.static_detour, "a bool")
        check(finite(self.static_detour_s) and 0 < self.static_detour_s <= 20, C, "static_detour_s",
              self.static_detour_s, "a finite number in (0, 20] (s)")
        check(self.merge_guard_cap in MERGE_GUARD_CAPS, C, "merge_guard_cap", self.merge_guard_cap,
              f"one of {MERGE_GUARD_CAPS}")
        check(self.pedestrian_lookahead in PEDESTRIAN_LOOKAHEADS, C, "pedestrian_lookahead", self.pedestrian_lookahead,
              f"one of {PEDESTRIAN_LOOKAHEADS}")
        check(self.pedestrian_prediction in PEDESTRIAN_PREDICTIONS, C, "pedestrian_prediction",
              self.pedestrian_prediction, f"one of {PEDESTRIAN_PREDICTIONS}")
        check(finite(self.pedestrian_speed_max_mps) and 0 <= self.pedestrian_speed_max_mps <= 10, C,
              "pedestrian_speed_max_mps", self.pedestrian_speed_max_mps, "a finite speed in [0, 10] (m/s)")
        check(finite(self.pedestrian_no_step_out_m) and 0 <= self.pedestrian_no_step_out_m <= 200, C,
              "pedestrian_no_step_out_m", self.pedestrian_no_step_out_m, "a finite distance in [0, 200] (m)")
        check(isinstance(self.retry, bool), C, "retry", self.retry, "a bool")
        check(isinstance(self.lane_keep_retry, bool), C, "lane_keep_retry", self.lane_keep_retry, "a bool")
        check(self.hessian in HESSIANS, C, "hessian", self.hessian, f"one of {HESSIANS}")
        check(self.hessian == "exact" or self.solver == "ipopt", C, "hessian", self.hessian,
              "'exact' with solver 'fatrop' (casadi's fatrop interface takes no custom Hessian)")

    @property
    def horizon_s(self) -> float:
        """T_c = N_p·T (s)."""
        return self.horizon_steps * self.dt_s


#: The RHO the shipped policies were trained with, as overrides of the defaults: pedestrians predicted at
#: constant velocity (one who stands is predicted to stand for good) and an emergency brake that, when no
#: candidate keeps the clearances, takes the one with the largest gap. ``--rho`` takes these keys; the
#: benchmark times this configuration beside the defaults (``previous_default``).
CONSTANT_VELOCITY = {"pedestrian_prediction": "constant_velocity", "fallback_lateral": "clearest"}

#: Keys an RHO record written before they existed lacks, with the value that record meant: a policy's or an
#: evaluation's ``rho`` block without ``pedestrian_prediction`` predicted pedestrians at constant velocity
#: (:func:`rho_from_record`).
RECORD_MEANING = {"pedestrian_prediction": "constant_velocity"}


def rho_from_record(block: dict) -> "RHOConfig":
    """The :class:`RHOConfig` an RHO record (a policy's, a run's or an evaluation's ``rho`` block) describes:
    its fields, and for a field it does not name the value of :data:`RECORD_MEANING` where there is one (what
    the record meant when it was written), else the default. ``ValueError`` on a bad field."""
    return from_dict(RHOConfig, {**RECORD_MEANING, **dict(block)})


#: The fast configuration (``python -m selfevo_lite rho-bench`` times it beside the default): soft rows with
#: exact L1 slacks, so the NLP is always feasible and no solve runs to the iteration cap (a plan that keeps a
#: slack is never applied: the fallback ladder runs), and IPOPT's adaptive barrier update, which takes the
#: soft NLP's infeasible-target solves to their slack optimum in a few iterations (with the monotone update
#: some still take 30–50). The shipped policies were trained and evaluated with the defaults; a retraining
#: adopts this with ``RHOConfig(**FAST)`` (or the same keys in a policy's ``rho`` block).
FAST = {"soft_constraints": True, "ipopt_options": {"mu_strategy": "adaptive"}}


@dataclass
class PlanResult:
    """What :meth:`RecedingHorizonOptimizer.solve` returns (never raises).

    | field | shape/unit | meaning |
    |---|---|---|
    | status | – | 'optimal' (the NLP's plan for the target), 'fallback_lane_keep' (the NLP's plan for the nearest lane centre), 'fallback_shifted' or 'fallback_brake' |
    | solver_status | – | the solver's return status ('Solve_Succeeded', 'Infeasible_Problem_Detected', …), 'unsafe_plan' or 'error: …' |
    | success | – | the solver converged on the requested target's NLP (status 'optimal') |
    | fallback | – | a fallback plan was returned |
    | safe | – | the returned plan passed the clearance check against the predictions |
    | solve_time_ms | ms | wall time of the whole ``solve`` call (set-up, solver, check) |
    | solver_time_ms | ms | wall time of the solver call alone |
    | iterations | – | solver iterations |
    | controls | (N_p, 2) | u_i = [v (m/s), δ_f (rad)]; ``controls[:k]`` go to ``env.step_controls`` |
    | states | (N_p+1, 3) | predicted ζ_i = [x, y, φ] (m, m, rad), ζ_0 = now |
    | reference | :class:`Reference` | the quintic f_traj and ζ_des |
    | target | (2,) | [v_f (m/s), d_f (m)] asked for |
    | modes | (M, N_p) int | per obstacle slot and step: 0 none, 1 left, 2 right, 3 behind, 4 ahead |
    | obstacle_ids | (M,) | participant ids of the slots (−1 empty) |
    | obstacle_boxes | (M, N_p, 4) | predicted [x_min, x_max, y_min, y_max] (m) of the slots |
    | active | dict | counts of binding rows at the plan: 'obstacle', 'road', 'rate', 'obstacle_rows' (rows in use) |
    | min_clearance_m | m | smallest clearance of the plan to any predicted participant (inf if none) |
    | detour_m | m | how far the static detour moved the lateral target (d used − d_f asked; 0: not moved) |
    | solver_calls | – | NLP solves this call ran (0 when the pre-check sent the target and the lane keep straight on) |
    | solver_converged | – | how many of them the solver reports converged (a converged soft NLP may still keep a slack) |
    """

    status: str
    solver_status: str
    success: bool
    fallback: bool
    safe: bool
    solve_time_ms: float
    solver_time_ms: float
    iterations: int
    controls: np.ndarray
    states: np.ndarray
    reference: Reference | None
    target: np.ndarray
    modes: np.ndarray
    obstacle_ids: np.ndarray
    obstacle_boxes: np.ndarray
    active: dict
    min_clearance_m: float
    detour_m: float = 0.0
    solver_calls: int = 0
    solver_converged: int = 0
