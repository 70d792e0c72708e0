"""Chapter 5: the receding horizon optimiser (RHO), the actor approximator's safety layer (paper Section V).

Given a scene (:mod:`selfevo_lite.scene`) and a target ``a_mix = [v_f, δf_closest]`` (m/s, road-frame
y in m) the RHO returns N_p controls ``u = [v, δ_f]`` for the 0.1 s simulation steps to come:

1. **Quintic reference** (:func:`quintic`, :func:`reference`): a fifth-degree polynomial in time from the
   current lateral position/velocity/acceleration to (δf_closest, 0, 0), and another one for the
   longitudinal motion from (0, v, a) to (s_f, v_f, 0), both over T_c = N_p·T. Together they are the
   smooth trajectory f_traj; its end is the terminal target ζ_des = [x, y, φ](T_c). (The lateral move
   per horizon is capped at ``max_lateral_step_m``.)
2. **Bicycle model** (:func:`bicycle_step` and its rollout :func:`bicycle_rollout`, re-exported from :mod:`selfevo_lite.kinematics`):
   ζ_{i+1} = f(ζ_i, u_i) by *forward Euler* with T = 0.1 s at the vehicle centre, ζ = [x, y, φ],
   u = [v, δ_f]; the env integrates exactly this model, so planner and plant agree.
3. **The NLP** (:class:`RecedingHorizonOptimizer`; built once with CasADi SX, ``expand=True``, the scene
   as parameters and bounds; solved with IPOPT, or fatrop)::

       min  Σ_j ||ζ_{N_p} − ζ_des^j||²_{Q_j}  +  Σ_i ||u_i||²_{R_u}  +  Σ_i ||Δu_i||²_{R_du}
            (+ w_track Σ_i ||[x_i, y_i] − f_traj(iT)||²   light tracking of the quintic, our addition)
       s.t. ζ_{i+1} = f(ζ_i, u_i)                         bicycle dynamics
            Δu_min ≤ u_i − u_{i−1} ≤ Δu_max             accel / steer-rate limits (u_{−1} = current v, δ_f)
            0 ≤ v_i ≤ v_max,  |δ_i| ≤ δ_max,  |φ_i| ≤ φ_max
            l_min + w/2 ≤ y_i ≤ l_max − w/2              road band of the ego's centre
            obstacle rows (below) at every prediction step i = 1..N_p
            (+ ``extra_constraint`` rows of your own)

   In *rate form* (decision variables Δu_i and z_{i+1} = [x, y, φ, v, δ_f]) all the bounds above are
   simple variable bounds and every row belongs to one stage (:class:`NLP`), which fatrop needs.
4. **Fallback ladder** (never raises): if the NLP for the target fails (infeasible, iteration cap, or its
   plan fails the clearance re-check), the same NLP is solved for the nearest lane centre at no more than
   the current speed (``fallback_lane_keep``); else the previous plan shifted by the elapsed steps is
   used if it still keeps the clearances against the new predictions (``fallback_shifted``); else an
   emergency brake (``fallback_brake``) whose lateral target is verified against the same predictions: the
   first of the nearest lane centre, the current y and the second-nearest centre that keeps every
   clearance, else the current y (``fallback_lateral='verified'``). :class:`PlanResult` says which, with the solver's
   own status, the solve time and the predicted trajectory.

**Obstacle constraints (our extension of the paper's).** The paper constrains only the horizon end: for
an obstacle that overlaps the ego longitudinally at t+N_p, the ego's lateral position (with a heading
term Δx·φ) must stay on one side of the obstacle's lateral band. We apply the same kind of row at
*every* prediction step i = 1..N_p, to *moving* participants predicted with constant velocity (a
vehicle's lateral drift stops at the next lane centre), and add longitudinal rows:

* ``LEFT`` / ``RIGHT``: ``y_i + w/2 + (L/2)|φ_i| ≤ y_obs,min − m_lat`` (or the mirror image);
* ``BEHIND``: ``x_i + L/2 + (w/2)|φ_i| ≤ x_obs,min − m_lon`` (car following, stopping for a pedestrian);
* ``AHEAD``: ``x_i − L/2 − (w/2)|φ_i| ≥ x_obs,max + m_lon`` (after overtaking);
* safe-stop rows (``safe_stop='every_step'``): at every step from which the plan stays behind a participant
  to the horizon's end, ``x_i + (w/2)|φ_i| + v_i²/(2b) ≤ x_stop − m_lon − L/2`` with x_stop its worst-case
  stopping point (``x_obs,min`` now + v_o|v_o|/(2 b_o)), for participants beyond the 2 s reach too: the
  plan stays able to stop in time whatever the participant ahead does (recursive feasibility against a
  braking leader). ``safe_stop='terminal'`` puts a single row at i = N_p instead,
  against the constant-velocity prediction there.

"Which side" is non-convex; we choose it *before* the solve, per participant and per step, from the
quintic reference (:func:`mode_sequence`: the region the reference is in, kept consistent over time,
with room checks against the lateral corridor other rows leave and the steering reach) — no integer
variables, no big-M. Followers in our own band are not constrained (IDM brakes for us); steps at which
a participant lies outside the ego's reachable x interval, or off the road, need no row. |φ| enters as
the smooth sqrt(φ² + ε²) ≥ |φ| (and |sin φ| ≤ |φ|, cos φ ≤ 1), so the rows are conservative; their
coefficients are NLP parameters filled into ``rows_per_step`` rows per step, unused rows get infinite
bounds. Because the choice is fixed before the solve, **a plan the solver reports feasible keeps the
clearances** (separation ≥ m_lon along x or ≥ m_lat along y from every predicted bounding box at every
step); :meth:`RecedingHorizonOptimizer.solve` re-simulates the plan with the env's model and re-checks
this (:func:`plan_clearance`) before returning it. A necessary condition on the reachable x interval
skips the solver when a behind/ahead row cannot be met (``infeasible_precheck``).

**Pedestrians by what they can reach** (``pedestrian_prediction='reachable'``, the default;
:mod:`~selfevo_lite.rho.pedestrian_model` states the model): every pedestrian who walks, is on the road, or stands
at the kerb with the ego's front more than ``pedestrian_no_step_out_m`` away is a box grown at
``pedestrian_speed_max_mps`` over the horizon (across the road also over the ego's stopping time), and the
safe-stop rows add her walk while the ego brakes; inside that model no applied plan can meet her
(``tests/test_rho_reachable.py``). ``'constant_velocity'`` predicts her like a vehicle, so one who stands at the
kerb is predicted standing (:data:`CONSTANT_VELOCITY`: the RHO the shipped policies were trained with).

Two guards against what constant-velocity predictions miss (``recheck``, ``merge_guard_mps``,
``merge_guard_cap``): between two decisions of the SAC (0.5 s, five sim steps) the rest of the plan is
re-checked against each sim step's scene and re-solved when it no longer holds
(:meth:`RecedingHorizonOptimizer.plan_still_safe`, called by :class:`~selfevo_lite.mixing.MixedPolicyWrapper`),
so a car that starts to brake or change lanes is answered within 0.1 s; and a car two lanes away and
alongside is predicted as if it might move into the lane between (:func:`predict_boxes`), because MOBIL does not
see a lane change the ego has only begun (highway-env counts a vehicle in the lane its centre is in). That
car's box grows at 4 m/s (about the peak lateral speed of a MOBIL lane change, chapter 5, 5.5b) up to the
boundary of the ego's own lane (``merge_guard_cap="boundary"``): the ego does not put a wheel into the lane
between while such a car is alongside.

Closed loop: :func:`drive` runs the chapter-1 env with a target function (:func:`gap_target` is a simple
stand-in policy); :class:`RHOController` is the small object a decision loop calls each step.

The package reads scenes only and never loads the env (a test checks it); the benchmark behind
``python -m selfevo_lite rho-bench``, which records scenes by driving the env, is :mod:`selfevo_lite.study.rho_bench`,
outside it.

The package, in the order of the method:

| module | what |
|---|---|
| :mod:`~selfevo_lite.rho.reference` | the quintic reference and ζ_des |
| :mod:`~selfevo_lite.rho.config` | :class:`RHOConfig`, :class:`PlanResult` |
| :mod:`~selfevo_lite.rho.predict` | rollout, constant-velocity predictions, the pedestrians' reachable sets, clearance check |
| :mod:`~selfevo_lite.rho.pedestrian_model` | the stated pedestrian model and its safe approach speed (:func:`safe_approach_speed`) |
| :mod:`~selfevo_lite.rho.nlp` | the parametric NLP (CasADi) |
| :mod:`~selfevo_lite.rho.opti` | the same NLP through CasADi's ``Opti`` stack, the comparison baseline |
| :mod:`~selfevo_lite.rho.rows` | the side/behind/ahead choice and the obstacle rows |
| :mod:`~selfevo_lite.rho.optimizer` | :class:`RecedingHorizonOptimizer` and the fallback ladder |
| :mod:`~selfevo_lite.rho.brake` | :func:`emergency_brake`, the ladder's last rung |
| :mod:`~selfevo_lite.rho.weighing` | :func:`weigh_last_plan`: is the last plan the best the NLP has? (:class:`PlanWeighing`) |
| :mod:`~selfevo_lite.rho.closed_loop` | :func:`gap_target`, :class:`RHOController`, :func:`drive`, :func:`braking_leader` |
"""

from selfevo_lite.kinematics import bicycle_rollout, bicycle_step
from selfevo_lite.rho.brake import emergency_brake
from selfevo_lite.rho.closed_loop import DRIVE_FIELDS, RHOController, braking_leader, drive, gap_target
from selfevo_lite.rho.config import (
    CONSTANT_VELOCITY,
    FALLBACK_LATERALS,
    HESSIANS,
    MERGE_GUARD_CAPS,
    PEDESTRIAN_LOOKAHEADS,
    PEDESTRIAN_PREDICTIONS,
    SAFE_STOPS,
    FAST,
    SOLVERS,
    WARM_STARTS,
    PlanResult,
    RHOConfig,
    rho_from_record,
)
from selfevo_lite.rho.nlp import NLP, SABS_EPS, bicycle_sx
from selfevo_lite.rho.opti import OptiSolver
from selfevo_lite.rho.optimizer import RecedingHorizonOptimizer
from selfevo_lite.rho.pedestrian_model import braking_reach_m, safe_approach_speed
from selfevo_lite.rho.predict import plan_clearance, predict_boxes, predict_for
from selfevo_lite.rho.reference import Reference, quintic_fast, quintic, quintic_eval, reference
from selfevo_lite.rho.rows import AHEAD, BEHIND, LEFT, MODE_NAMES, NONE, RIGHT, mode_sequence
from selfevo_lite.rho.weighing import PlanWeighing, weigh_last_plan

__all__ = [
    "AHEAD", "BEHIND", "CONSTANT_VELOCITY", "DRIVE_FIELDS", "FALLBACK_LATERALS", "FAST", "HESSIANS", "LEFT", "MERGE_GUARD_CAPS", "MODE_NAMES",
    "NONE", "PEDESTRIAN_LOOKAHEADS", "PEDESTRIAN_PREDICTIONS", "RIGHT", "SABS_EPS", "SAFE_STOPS", "SOLVERS", "WARM_STARTS",
    "OptiSolver", "PlanResult", "PlanWeighing", "Reference", "RHOConfig", "RHOController", "RecedingHorizonOptimizer",
    "bicycle_rollout", "bicycle_step", "predict_for", "braking_leader", "drive", "emergency_brake", "gap_target", "plan_clearance",
    "quintic", "quintic_eval", "reference", "rho_from_record", "weigh_last_plan", "braking_reach_m",
    "safe_approach_speed",
    # the pieces chapter 5 shows one by one
    "NLP", "bicycle_sx", "mode_sequence", "predict_boxes", "quintic_fast",
]
