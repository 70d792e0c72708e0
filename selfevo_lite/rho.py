"""Chapter 5: the receding horizon optimiser (RHO), the actor approximator's safety layer (paper Section V).

Given a scene (:mod:`selfevo_lite.scene`) and a target ``a_mix = [v_f, δf_closest]`` (m/s, road-frame
y in m) the RHO returns N_p controls ``u = [v, δ_f]`` for the 0.1 s simulation steps to come:

1. **Quintic reference** (:func:`quintic`, :func:`reference`): a fifth-degree polynomial in time from the
   current lateral position/velocity/acceleration to (δf_closest, 0, 0), and another one for the
   longitudinal motion from (0, v, a) to (s_f, v_f, 0), both over T_c = N_p·T. Together they are the
   smooth trajectory f_traj; its end is the terminal target ζ_des = [x, y, φ](T_c). (The lateral move
   per horizon is capped at ``max_lateral_step_m``.)
2. **Bicycle model** (:func:`bicycle_step`, re-exported from :mod:`selfevo_lite.kinematics`):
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
   simple variable bounds and every row belongs to one stage (:class:`_NLP`), which fatrop needs.
4. **Fallback ladder** (never raises): if the NLP for the target fails (infeasible, iteration cap, or its
   plan fails the clearance re-check), the same NLP is solved for the nearest lane centre at no more than
   the current speed (``fallback_lane_keep``); else the previous plan shifted by the elapsed steps is
   used if it still keeps the clearances against the new predictions (``fallback_shifted``); else a
   lane-keeping emergency brake (``fallback_brake``). :class:`PlanResult` says which, with the solver's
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
  braking leader). ``safe_stop='terminal'`` is the legacy single row at i = N_p (:data:`LEGACY_OVERRIDES`).

"Which side" is non-convex; we choose it *before* the solve, per participant and per step, from the
quintic reference (:func:`_mode_sequence`: the region the reference is in, kept consistent over time,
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

Two guards against what constant-velocity predictions miss (session 5; ``recheck``, ``merge_guard_mps``,
and since session 6 ``merge_guard_cap``):
between two decisions of the SAC (0.5 s, five sim steps) the rest of the plan is re-checked against each
sim step's scene and re-solved when it no longer holds (:meth:`RecedingHorizonOptimizer.plan_still_safe`,
called by :class:`~selfevo_lite.mixing.MixedPolicyWrapper`), so a car that starts to brake or change
lanes is answered within 0.1 s; and a car two lanes away and alongside is predicted as if it might move
into the lane between (:func:`_predict`), because MOBIL does not see a lane change the ego has only begun
(highway-env counts a vehicle in the lane its centre is in). Since session 6 that car's box grows up to the
boundary of the ego's own lane (``merge_guard_cap="boundary"``, at 4 m/s, about the peak lateral speed of
the MOBIL lane change traced in the session-5 collision of chapter 5, 5.5b): the ego does not put a wheel
into the lane between while such a car is alongside.

Closed loop: :func:`drive` runs the chapter-1 env with a target function (:func:`gap_target` is a simple
stand-in policy); :class:`RHOController` is the small object a decision loop calls each step.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from selfevo_lite.config import check, finite, from_dict
from selfevo_lite.kinematics import (  # noqa: F401  (bicycle_step is part of this module's API)
    ACCEL_MAX_MPS2,
    DT_S,
    STEER_MAX_RAD,
    WHEELBASE_M,
    _step_scalar,
    bicycle_step,
)
from selfevo_lite.scene import Scene

# mode codes of the obstacle rows
NONE, LEFT, RIGHT, BEHIND, AHEAD = 0, 1, 2, 3, 4
MODE_NAMES = {NONE: "none", LEFT: "left", RIGHT: "right", BEHIND: "behind", AHEAD: "ahead"}
SOLVERS = ("ipopt", "fatrop")
WARM_STARTS = ("none", "primal", "primal_dual")
HESSIANS = ("exact", "gauss_newton")
SAFE_STOPS = ("every_step", "terminal")
FALLBACK_LATERALS = ("clearest", "nearest")

LEGACY_OVERRIDES = {"safe_stop": "terminal", "obstacle_decel_mps2": None, "fallback_lateral": "nearest"}
"""The RHO of the first two sessions (the policies trained before the safe-stop rows of every step):
``RHOConfig(**LEGACY_OVERRIDES)`` reproduces it. A policy JSON without a ``rho`` block was trained with it
(:func:`selfevo_lite.agents.policy_rho_config`)."""
PRE_RECHECK = {"recheck": False, "merge_guard_mps": 0.0, "merge_guard_cap": "centre",
               "pedestrian_lookahead": "horizon"}
"""What the fields added since session 5 (``recheck``, ``merge_guard_mps``, ``merge_guard_cap``,
``pedestrian_lookahead``) were before they existed: a policy's ``rho`` block without them was trained with
these values (:func:`selfevo_lite.agents.policy_rho_config`). A session-5 block has the first two (re-check
on, guard at 2 m/s) but not ``merge_guard_cap``: its guard stopped at the next lane's centre plus the car's
half width (``"centre"``); a session-6 block lacks ``pedestrian_lookahead``: a walking pedestrian's box was
its position at each step only (``"horizon"``)."""
MERGE_GUARD_CAPS = ("centre", "boundary")
PEDESTRIAN_LOOKAHEADS = ("stopping", "horizon", "yield")


def bicycle_rollout(state0: Any, controls: Any, dt: float = DT_S, wheelbase: float = WHEELBASE_M) -> np.ndarray:
    """ζ_0..ζ_k (k+1, 3) from ζ_0 (3,) under ``controls`` (k, 2) = [v, δ_f] rows, by :func:`bicycle_step`'s
    forward Euler (the env's own scalar step, so the prediction is exactly what the env will do)."""
    u = np.asarray(controls, dtype=float).reshape(-1, 2)
    out = np.empty((len(u) + 1, 3))
    x, y, phi = (float(v) for v in np.asarray(state0, dtype=float).reshape(3))
    out[0] = x, y, phi
    for i, (v, d) in enumerate(u.tolist()):
        x, y, phi = _step_scalar(x, y, phi, v, d, dt, wheelbase)
        out[i + 1] = x, y, phi
    return out


# --------------------------------------------------------------------------------------------------
# quintic reference
# --------------------------------------------------------------------------------------------------
def _fin(name: str, v: Any) -> float:
    if not finite(v) and not (isinstance(v, np.floating) and math.isfinite(v)):
        raise ValueError(f"{name} = {v!r}: expected a finite real number")
    return float(v)


def quintic(p0: float, v0: float, a0: float, p1: float, v1: float, a1: float, T: float) -> np.ndarray:
    """Coefficients c_0..c_5 of p(t) = Σ_k c_k t^k meeting p, ṗ, p̈ at t = 0 and t = T (paper's quintic).

    Solves the 6×6 linear system of the six boundary conditions

        p(0) = p0, ṗ(0) = v0, p̈(0) = a0, p(T) = p1, ṗ(T) = v1, p̈(T) = a1.

    Args:
        p0, v0, a0: position (m), velocity (m/s), acceleration (m/s²) at t = 0.
        p1, v1, a1: the same at t = T.
        T: duration (s), > 0.
    Returns:
        float64 array (6,), c_k in m/s^k.
    """
    vals = [_fin(n, v) for n, v in zip(("p0", "v0", "a0", "p1", "v1", "a1", "T"), (p0, v0, a0, p1, v1, a1, T))]
    p0, v0, a0, p1, v1, a1, T = vals
    if T <= 0:
        raise ValueError(f"T = {T!r}: expected a duration > 0 s")
    A = np.array([
        [1, 0, 0, 0, 0, 0],
        [0, 1, 0, 0, 0, 0],
        [0, 0, 2, 0, 0, 0],
        [1, T, T**2, T**3, T**4, T**5],
        [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4],
        [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3],
    ], dtype=float)
    return np.linalg.solve(A, np.array([p0, v0, a0, p1, v1, a1], dtype=float))


def _quintic_fast(p0, v0, a0, p1, v1, a1, T):
    """Closed form of :func:`quintic` (no checks), used every solve."""
    h = p1 - p0
    T2 = T * T
    c3 = (20 * h - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T2) / (2 * T2 * T)
    c4 = (-30 * h + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T2) / (2 * T2 * T2)
    c5 = (12 * h - 6 * (v1 + v0) * T + (a1 - a0) * T2) / (2 * T2 * T2 * T)
    return np.array([p0, v0, 0.5 * a0, c3, c4, c5])


def quintic_eval(c: Any, t: Any, derivative: int = 0) -> np.ndarray:
    """p(t), ṗ(t) or p̈(t) (``derivative`` 0, 1, 2) of the quintic with coefficients ``c`` (6,)."""
    c = np.asarray(c, dtype=float).reshape(6)
    t = np.asarray(t, dtype=float)
    if derivative == 0:
        k = c
    elif derivative == 1:
        k = np.array([c[1], 2 * c[2], 3 * c[3], 4 * c[4], 5 * c[5], 0.0])
    elif derivative == 2:
        k = np.array([2 * c[2], 6 * c[3], 12 * c[4], 20 * c[5], 0.0, 0.0])
    else:
        raise ValueError(f"derivative = {derivative!r}: expected 0, 1 or 2")
    return ((((k[5] * t + k[4]) * t + k[3]) * t + k[2]) * t + k[1]) * t + k[0]


_POWERS: dict = {}


def _powers(N: int, dt: float):
    """t_i = iT (N+1,), and the matrices mapping quintic coefficients to p(t_i) and ṗ(t_i) (cached)."""
    key = (int(N), float(dt))
    if key not in _POWERS:
        t = np.arange(N + 1) * dt
        P0 = t[:, None] ** np.arange(6)[None, :]
        P1 = np.zeros_like(P0)
        P1[:, 1:] = np.arange(1, 6)[None, :] * t[:, None] ** np.arange(5)[None, :]
        _POWERS[key] = (t, P0, P1)
    return _POWERS[key]


@dataclass(frozen=True)
class Reference:
    """The quintic reference f_traj sampled at t_i = iT, i = 0..N_p (road frame, absolute x)."""

    t: np.ndarray        #: (N+1,) s
    x: np.ndarray        #: (N+1,) m
    y: np.ndarray        #: (N+1,) m
    phi: np.ndarray      #: (N+1,) rad, atan2(ẏ, ẋ)
    v: np.ndarray        #: (N+1,) m/s, speed along the path
    coeffs_x: np.ndarray  #: (6,) longitudinal quintic (x relative to the ego's x)
    coeffs_y: np.ndarray  #: (6,) lateral quintic
    zeta_des: np.ndarray  #: (3,) terminal target [x, y, φ] at T_c


def reference(scene: Scene, v_f: float, d_f: float, horizon_steps: int = 20, dt: float = DT_S,
              accel_limit: float = ACCEL_MAX_MPS2) -> Reference:
    """The smooth trajectory f_traj and the terminal target ζ_des of the paper (Section V, cost design).

    Lateral: quintic y(t) from (y, v sin φ, v² tan δ_f cos φ / L) to (d_f, 0, 0) over T_c = N_p·T.
    Longitudinal: quintic s(t) from (0, v cos φ, a) to (s_f, v_f, 0) with s_f = (v cos φ + v_f)/2 · T_c,
    the distance of a smooth speed change (for a = 0 its speed is the smooth-step from v to v_f).
    ζ_des = [x(T_c), y(T_c), atan2(ẏ, ẋ)(T_c)].
    """
    ego = scene.ego
    Tc = horizon_steps * dt
    vx0 = ego.speed * math.cos(ego.heading)
    vy0 = ego.speed * math.sin(ego.heading)
    ay0 = ego.speed**2 * math.tan(ego.steering) / max(ego.wheelbase, 1e-6) * math.cos(ego.heading)
    ax0 = float(np.clip(ego.accel, -accel_limit, accel_limit))
    cy = _quintic_fast(ego.y, vy0, float(np.clip(ay0, -10.0, 10.0)), float(d_f), 0.0, 0.0, Tc)
    s_f = 0.5 * (vx0 + float(v_f)) * Tc
    cx = _quintic_fast(0.0, vx0, ax0, s_f, float(v_f), 0.0, Tc)
    t, P0, P1 = _powers(horizon_steps, dt)
    C = np.stack([cx, cy], axis=1)  # (6, 2)
    xs, ys = (P0 @ C).T
    dxs, dys = (P1 @ C).T
    phi = np.arctan2(dys, np.maximum(dxs, 1e-6))
    v = np.hypot(dxs, dys)
    zeta = np.array([ego.x + xs[-1], ys[-1], phi[-1]])
    return Reference(t, ego.x + xs, ys, phi, v, cx, cy, zeta)


# --------------------------------------------------------------------------------------------------
# configuration and result
# --------------------------------------------------------------------------------------------------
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
    | obstacle_decel_mps2 | 6.0 | m/s² | b_o of those rows: how hard the participant ahead may brake (highway-env's IDM brakes at up to 6; None: decel_max_mps2, the legacy value) |
    | safe_stop | 'every_step' | – | 'every_step': a safe-stop row at every step the plan is behind a participant, against its worst-case stopping point from now (x_obs,min + v_o²/(2 b_o)), for every participant whose stopping point the ego could reach; 'terminal' (legacy): one row at the horizon's end against the constant-velocity prediction there, only for participants inside the 2 s reach |
    | stop_rows_per_step | 2 | – | safe-stop rows per prediction step (the nearest participants the plan is behind) |
    | fallback_lateral | 'clearest' | – | where the emergency brake steers: 'clearest' tries the nearest lane centre, the current y and the second-nearest centre and takes the first whose braking plan keeps the clearances (else the largest gap); 'nearest' (legacy): the nearest lane centre |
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
    | mu_init | 1e-3 | – | IPOPT's initial barrier parameter (small suits warm starts; measured in the benchmark) |
    | ipopt_options | {} | – | extra IPOPT options (e.g. {'mu_strategy': 'adaptive'}) |
    | verify | True | – | re-check a solved plan's clearances before returning it |
    | merge_guard_mps | 4.0 | m/s | a vehicle two lanes away and alongside (within 20 m) may merge towards the ego: its predicted box grows towards the ego at this lateral speed, at most into the next lane (:func:`_predict`); 0 disables it (session 5: 2.0) |
    | static_detour | True | – | a lateral target d_f whose band a *static* obstacle (``kind == "obstacle"``) ahead blocks is moved to the nearest clear y (:meth:`RecedingHorizonOptimizer.static_detour`); the training env has no static obstacles, so this never acts in training; False: the ego stops behind it (session 5) |
    | static_detour_s | 4.0 | s | how far ahead the detour looks: obstacles whose rear is within max(15 m, v·static_detour_s) of the ego's front |
    | merge_guard_cap | 'boundary' | – | how far that box may grow: 'boundary' = up to the next lane's edge towards the ego (the lane between is blocked), 'centre' = the next lane's centre plus the car's half width, growing by at most one lane width (session 5) |
    | pedestrian_lookahead | 'stopping' | – | 'yield' (session 8, an option: the shipped policies were trained with 'stopping', and with 'yield' BC+RHO stops fully more often and its basic model then creeps on at < 1 m/s, chapter 5, 5.5d): as 'stopping', and a walking pedestrian the ego can still stop for (its near side more than v²/(2b) + margin_lon_m ahead of the ego's front) also blocks the rest of its path to the road's edge at every step, so the plan stops before its crossing (or passes behind it) instead of passing in front of it; 'stopping' (session 7): a walking pedestrian's predicted box at step i covers its straight path from t_i to t_i + v/b (v the ego's speed now, b = terminal_brake_mps2: the time the ego needs to stop), so a pedestrian whose path reaches the ego's band before the ego could stop for it constrains the plan now (:func:`_predict`); 'horizon' (session 6): its position at t_i only, so one that reaches the band after the 2 s horizon did not |
    | recheck | True | – | inside one decision (several sim steps), the wrapper re-checks the rest of the current plan against each sim step's fresh scene and re-solves (same target) when it no longer keeps the clearances (:meth:`RecedingHorizonOptimizer.plan_still_safe`); False: the plan's first rows run open loop for the whole decision |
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
    fallback_lateral: str = "clearest"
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
    mu_init: float = 1e-3
    ipopt_options: dict = field(default_factory=dict)
    hessian: str = "exact"
    verify: bool = True
    recheck: bool = True
    merge_guard_mps: float = 4.0
    merge_guard_cap: str = "boundary"
    static_detour: bool = True
    static_detour_s: float = 4.0
    pedestrian_lookahead: str = "stopping"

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
        check(isinstance(self.recheck, bool), C, "recheck", self.recheck, "a bool")
        check(finite(self.merge_guard_mps) and 0 <= self.merge_guard_mps <= 10, C, "merge_guard_mps",
              self.merge_guard_mps, "a finite number in [0, 10] (m/s; 0 disables the merge guard)")
        check(isinstance(self.static_detour, bool), C, "static_detour", self.static_detour, "a bool")
        check(finite(self.static_detour_s) and 0 < self.static_detour_s <= 20, C, "static_detour_s",
              self.static_detour_s, "a finite number in (0, 20] (s)")
        check(self.merge_guard_cap in MERGE_GUARD_CAPS, C, "merge_guard_cap", self.merge_guard_cap,
              f"one of {MERGE_GUARD_CAPS}")
        check(self.pedestrian_lookahead in PEDESTRIAN_LOOKAHEADS, C, "pedestrian_lookahead", self.pedestrian_lookahead,
              f"one of {PEDESTRIAN_LOOKAHEADS}")
        check(isinstance(self.retry, bool), C, "retry", self.retry, "a bool")
        check(isinstance(self.lane_keep_retry, bool), C, "lane_keep_retry", self.lane_keep_retry, "a bool")
        check(self.hessian in HESSIANS, C, "hessian", self.hessian, f"one of {HESSIANS}")
        check(self.hessian == "exact" or self.solver == "ipopt", C, "hessian", self.hessian,
              "'exact' with solver 'fatrop' (casadi's fatrop interface takes no custom Hessian)")

    @property
    def horizon_s(self) -> float:
        """T_c = N_p·T (s)."""
        return self.horizon_steps * self.dt_s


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


# --------------------------------------------------------------------------------------------------
# predictions and clearance check
# --------------------------------------------------------------------------------------------------
@dataclass
class _Pred:
    """Constant-velocity predictions of the participants at steps 1..N (relative x)."""

    ids: np.ndarray     # (J,)
    xmin: np.ndarray    # (J, N) bounding box of the footprint, x relative to the ego's x now
    xmax: np.ndarray
    ymin: np.ndarray
    ymax: np.ndarray
    px0: np.ndarray     # (J,) centre x relative to the ego now
    py0: np.ndarray     # (J,)
    ey: np.ndarray      # (J,) lateral half extent
    vx: np.ndarray      # (J,) velocity along x (m/s)


def _predict(scene: Scene, N: int, dt: float, ahead_m: float | None = None, merge_guard_mps: float = 0.0,
             merge_window_m: float = 20.0, merge_guard_cap: str = "centre", pedestrian_sweep_s: float = 0.0,
             pedestrian_yield_m: float | None = None) -> _Pred:
    """Constant-velocity predictions; a vehicle's lateral drift stops at the next lane centre.

    ``pedestrian_sweep_s`` = τ > 0: a walking pedestrian's box at step i is the bounding box of its
    footprint along its straight path from t_i to t_i + τ (its position at t_i and at t_i + τ; it walks on
    at constant velocity), so it occupies now where it will walk within τ (``RHOConfig.pedestrian_lookahead``).

    ``pedestrian_yield_m`` = s (m), if given: a walking pedestrian whose footprint begins more than s ahead
    of the ego's front now (s: the ego's stopping distance plus a margin, from the caller) also occupies,
    at every step, the rest of its path across the road: from where it is at t_i to the road edge it walks
    towards (``scene.l_min`` / ``l_max``, plus its half width). The plan then cannot pass in front of it,
    only stop before its path (or pass behind it, where it has already walked). One nearer than s keeps
    the τ sweep: the ego could not stop for it any more, and a wall it cannot stop before would leave
    braking into the pedestrian's path as the only plan (the dilemma zone of a traffic light: stop if
    you can, else go on).

    ``merge_guard_mps`` > 0: a vehicle two or more lanes from the ego's lane (nearest centres) and within
    ``merge_window_m`` of the ego along x (centre to centre, beyond half their lengths) may start a lane
    change towards the ego's side at any moment (MOBIL does not see a lane change the ego has begun):
    its predicted box grows towards the ego by ``merge_guard_mps``·t, at most into the next lane (from the
    lane it is in now; a car already drifting there grows no further), so the plan does not enter the lane
    between them while it is alongside. How far: ``merge_guard_cap="centre"`` (session 5) stops the box's
    near edge at the next lane's centre plus the car's half width ey (and grows by at most one lane width);
    ``"boundary"`` stops it at the next lane's edge towards the ego (centre ± w_lane/2), so the ego keeps
    out of the lane between altogether.

    ``ahead_m``: if given, participants that cannot come within [−(L/2 + 5 m), ahead_m] of the ego's x
    during the horizon (from their speed) are left out (they cannot meet the ego: its x advances by at
    most ``ahead_m`` − margins).
    """
    ps = scene.participants
    if ahead_m is not None and ps:
        x0, tc, back = scene.ego.x, N * dt, scene.ego.length / 2 + 5.0
        ps = tuple(p for p in ps if (p.x - x0) - abs(p.speed) * tc - p.length < ahead_m
                   and (p.x - x0) + abs(p.speed) * tc + p.length > -back)
    J = len(ps)
    if J == 0:
        z = np.zeros((0, N))
        return _Pred(np.zeros(0, int), z, z, z, z, np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
    arr = np.array([(p.x, p.y, p.length, p.width, p.heading, p.speed, p.id) for p in ps], dtype=float)
    x, y, L, W, h, v = (arr[:, i] for i in range(6))
    kinds = np.array([p.kind for p in ps])
    c, s = np.abs(np.cos(h)), np.abs(np.sin(h))
    ex = 0.5 * (c * L + s * W)  # half extents of the footprint's axis-aligned bounding box
    ey = 0.5 * (s * L + c * W)
    t = dt * np.arange(1, N + 1)
    vy = v * np.sin(h)
    cx = (x - scene.ego.x)[:, None] + (v * np.cos(h))[:, None] * t
    cy = y[:, None] + vy[:, None] * t
    # vehicles changing lanes stop drifting at the next lane centre in their direction of motion
    # (IDM/MOBIL lane changes end on a lane centre); pedestrians walk straight on, obstacles stand still
    if scene.lane_centers:
        centres = np.sort(np.asarray(scene.lane_centers, dtype=float))
        moving = np.nonzero((np.abs(vy) > 0.2) & (kinds == "vehicle"))[0]
        if moving.size:
            yj, up = y[moving], vy[moving] > 0
            # next lane centre in the direction of motion (beyond the outer centres: no clip)
            hi_idx = np.searchsorted(centres, yj + 0.05, side="right")
            lo_idx = np.searchsorted(centres, yj - 0.05, side="left") - 1
            stop_up = np.where(hi_idx < len(centres), centres[np.minimum(hi_idx, len(centres) - 1)], np.inf)
            stop_dn = np.where(lo_idx >= 0, centres[np.maximum(lo_idx, 0)], -np.inf)
            cy[moving] = np.where(up[:, None], np.minimum(cy[moving], stop_up[:, None]),
                                  np.maximum(cy[moving], stop_dn[:, None]))
    ymin, ymax = cy - ey[:, None], cy + ey[:, None]
    xmin, xmax = cx - ex[:, None], cx + ex[:, None]
    if pedestrian_sweep_s > 0:  # a walking pedestrian's box covers its path over [t_i, t_i + τ]
        walk = np.nonzero((kinds == "pedestrian") & (np.abs(v) > 0.05))[0]
        if walk.size:
            dx = (v * np.cos(h))[walk, None] * pedestrian_sweep_s
            dy = vy[walk, None] * pedestrian_sweep_s
            xmin[walk] = np.minimum(xmin[walk], xmin[walk] + dx)
            xmax[walk] = np.maximum(xmax[walk], xmax[walk] + dx)
            ymin[walk] = np.minimum(ymin[walk], ymin[walk] + dy)
            ymax[walk] = np.maximum(ymax[walk], ymax[walk] + dy)
    if pedestrian_yield_m is not None:  # the rest of its crossing, for one the ego can still stop for
        ahead = (x - scene.ego.x) - ex - 0.5 * scene.ego.length > pedestrian_yield_m
        ped = (kinds == "pedestrian") & ahead
        up, dn = np.nonzero(ped & (vy > 0.05))[0], np.nonzero(ped & (vy < -0.05))[0]
        ymax[up] = np.maximum(ymax[up], scene.l_max + ey[up, None])
        ymin[dn] = np.minimum(ymin[dn], scene.l_min - ey[dn, None])
    if merge_guard_mps > 0 and scene.lane_centers and len(scene.lane_centers) >= 3:  # (centres: sorted, above)
        lane_w = float(np.min(np.diff(centres)))
        ego = scene.ego
        lane_e = int(np.argmin(np.abs(centres - ego.y)))
        lane_p = np.argmin(np.abs(centres[None, :] - y[:, None]), axis=1)
        near = np.abs(x - ego.x) < merge_window_m + 0.5 * (L + ego.length)
        veh = kinds == "vehicle"
        if merge_guard_cap == "boundary":  # up to the next lane's edge towards the ego
            grow = (merge_guard_mps * t)[None, :]  # (1, N)
            reach_hi = reach_lo = np.full_like(ey, 0.5 * lane_w)
        else:  # "centre" (session 5): the next lane's centre plus the car's half width, ≤ one lane width
            grow = np.minimum(merge_guard_mps * t, lane_w)[None, :]
            reach_hi = reach_lo = ey
        below = veh & near & (lane_p <= lane_e - 2)
        above = veh & near & (lane_p >= lane_e + 2)
        # at most into the next lane towards the ego, counted from the lane it is in now (a car already
        # drifting there is not grown any further)
        cap_hi = centres[np.minimum(lane_p + 1, len(centres) - 1)] + reach_hi
        cap_lo = centres[np.maximum(lane_p - 1, 0)] - reach_lo
        ymax = np.where(below[:, None], np.maximum(ymax, np.minimum(ymax + grow, cap_hi[:, None])), ymax)
        ymin = np.where(above[:, None], np.minimum(ymin, np.maximum(ymin - grow, cap_lo[:, None])), ymin)
    return _Pred(arr[:, 6].astype(int), xmin, xmax, ymin, ymax, x - scene.ego.x, y, ey, v * np.cos(h))


def _ego_extents(states_rel: np.ndarray, length: float, width: float):
    """Exact footprint bounding boxes of the ego at the given states (..., 3) → xmin, xmax, ymin, ymax."""
    phi = states_rel[..., 2]
    c, s = np.abs(np.cos(phi)), np.abs(np.sin(phi))
    ex = 0.5 * (c * length + s * width)
    ey = 0.5 * (s * length + c * width)
    x, y = states_rel[..., 0], states_rel[..., 1]
    return x - ex, x + ex, y - ey, y + ey


def _clearances(states_rel: np.ndarray, pred: _Pred, length: float, width: float, mask: np.ndarray | None = None):
    """Per (participant, step): separation along x and along y (m; negative = overlap on that axis)."""
    exmin, exmax, eymin, eymax = _ego_extents(states_rel[1:], length, width)  # (N,)
    sx = np.maximum(pred.xmin - exmax[None], exmin[None] - pred.xmax)
    sy = np.maximum(pred.ymin - eymax[None], eymin[None] - pred.ymax)
    return sx, sy


def plan_clearance(states: np.ndarray, scene: Scene, margin_lon_m: float, margin_lat_m: float,
                   dt: float = DT_S, ignore_followers: bool = True) -> tuple[bool, float]:
    """Does a predicted ego trajectory keep the clearances to every participant's prediction?

    Args:
        states: (N+1, 3) absolute [x, y, φ] (ζ_0 = now).
        scene: the scene the plan was made for (constant-velocity predictions of its participants).
        margin_lon_m, margin_lat_m: required separation along x or along y (m).
        ignore_followers: skip vehicles behind the ego in its own lateral band (not constrained by the RHO).
    Returns:
        (ok, min_gap_m): ok if at every step i ≥ 1 each participant's predicted bounding box is at least
        margin_lon_m away along x or margin_lat_m along y from the ego's exact footprint; min_gap_m is the
        smallest over pairs and steps of the larger of the two axis separations (m, inf without participants,
        negative = overlap).
    """
    st = np.asarray(states, dtype=float)
    return _check_plan(st, scene, _predict(scene, len(st) - 1, dt), margin_lon_m, margin_lat_m, ignore_followers)


def _check_plan(states: np.ndarray, scene: Scene, pred: "_Pred", margin_lon_m: float, margin_lat_m: float,
                ignore_followers: bool = True) -> tuple[bool, float]:
    if len(pred.ids) == 0:
        return True, math.inf
    rel = states.copy()
    rel[:, 0] -= scene.ego.x
    sx, sy = _clearances(rel, pred, scene.ego.length, scene.ego.width)
    ok_pair = (sx >= margin_lon_m - 1e-6) | (sy >= margin_lat_m - 1e-6)
    gap = np.maximum(sx, sy)
    if ignore_followers:
        fol = _followers(scene, pred)
        ok_pair[fol] = True
        gap[fol] = np.inf
    return bool(np.all(ok_pair)), float(np.min(gap)) if gap.size else math.inf


def _followers(scene: Scene, pred: _Pred) -> np.ndarray:
    ego = scene.ego
    lat_overlap0 = np.abs(pred.py0 - ego.y) < pred.ey + ego.width / 2
    return (pred.px0 <= 0.0) & lat_overlap0


# --------------------------------------------------------------------------------------------------
# the NLP
# --------------------------------------------------------------------------------------------------
def _bicycle_sx(z, u, dt, L):
    """The same forward-Euler bicycle as :func:`bicycle_step`, symbolic (CasADi)."""
    import casadi as ca

    return ca.vertcat(z[0] + dt * u[0] * ca.cos(z[2]),  # x' = v cos φ
                      z[1] + dt * u[0] * ca.sin(z[2]),  # y' = v sin φ
                      z[2] + dt * u[0] * ca.tan(u[1]) / L)  # φ' = v tan δ_f / L


SABS_EPS = 1e-2
"""ε of the smooth |φ| ≈ sqrt(φ² + ε²) in the obstacle rows (rad; ≥ |φ|, so the rows stay conservative)."""


class _NLP:
    """The parametric NLP, built once (CasADi SX), solved by IPOPT or fatrop.

    Rate form: the decision variables of stage i are Δu_i = u_i − u_{i−1} and the state
    z_{i+1} = [x, y, φ, v, δ_f]_{i+1}, which carries the input u_i = z_{i+1}[3:5] along. Then the Δu
    bounds, the input bounds, the heading bound and the road band are all *simple bounds* on the
    variables (cheap for an interior-point method), and everything is stage-wise (what fatrop needs):

        w = [Δu_0, z_1, Δu_1, z_2, …, Δu_{N−1}, z_N],     z_0 = [0, y, φ, v, δ_f] (now, a parameter)
        u_i = z_i[3:5] + Δu_i,   z_{i+1} = [f(z_i[0:3], u_i), u_i]      (forward-Euler bicycle)

    x is relative to the ego's x now. Parameters p = [z_0 (5), ζ_des (3), x_ref_1..N, y_ref_1..N,
    A (N × M × 3)]. Constraints, stage-wise: [gap_0, gap_1, obs(z_1), …, gap_{N−1}, obs(z_{N−1}), obs(z_N)]
    with obs(z_i) = M rows a_x x + a_y y + a_φ·sqrt(φ² + ε²) ≥ b (a_φ ≤ 0; rows not in use get b = −∞).
    """

    NZ, NU = 5, 2

    def __init__(self, cfg: RHOConfig, extra_constraint: Callable | None = None):
        import casadi as ca

        self.cfg = cfg
        N, M, T, L = cfg.horizon_steps, cfg.rows_per_step, cfg.dt_s, cfg.wheelbase_m
        S = cfg.stop_rows_per_step if cfg.terminal_brake_mps2 > 0 else 0
        self.N, self.M, self.S = N, M, S
        self.extra_constraint = extra_constraint
        self._rows = 0
        self.obs_start: list[int] = []     # first obstacle row of z_1..z_N
        self.stop_start: list[int] = []    # first safe-stop row of z_1..z_N
        self.extra_rows: list[np.ndarray] = []  # row indices of the extra constraint, per stage
        self.extra_lb: list[np.ndarray] = []
        self.extra_ub: list[np.ndarray] = []
        NZ, NU = self.NZ, self.NU
        z0 = ca.SX.sym("z0", NZ)
        zdes = ca.SX.sym("zdes", 3)
        xref = ca.SX.sym("xref", N)
        yref = ca.SX.sym("yref", N)
        A = ca.SX.sym("A", N * M * 3)
        As = ca.SX.sym("As", N * S * 3)  # the safe-stop rows' coefficients [a_x, a_φ, a_v] per step and slot
        self._As = As
        p = ca.vertcat(z0, zdes, xref, yref, A, As)
        self.np_ = p.shape[0]
        DU = [ca.SX.sym(f"du{i}", NU) for i in range(N)]
        Z = [z0] + [ca.SX.sym(f"z{i + 1}", NZ) for i in range(N)]
        w = []
        for i in range(N):
            w += [DU[i], Z[i + 1]]
        w = ca.vertcat(*w)
        qx, qy, qphi = cfg.q_terminal
        rv, rd = cfg.r_u
        rdv, rdd = cfg.r_du
        wx, wy = cfg.w_track
        J = 0
        g, eq = [], []
        for i in range(N):
            du, z, zn = DU[i], Z[i], Z[i + 1]
            u = z[3:5] + du
            # input cost ||u||²_Ru and rate cost ||Δu||²_Rdu (paper)
            J += rv * u[0] ** 2 + rd * u[1] ** 2 + rdv * du[0] ** 2 + rdd * du[1] ** 2
            if i < N - 1:  # light tracking of the quintic f_traj (our addition; weights 0 = the paper's cost)
                J += wx * (zn[0] - xref[i]) ** 2 + wy * (zn[1] - yref[i]) ** 2
            # gap-closing (dynamics): ζ_{i+1} = f(ζ_i, u_i), u_i carried into z_{i+1}
            g.append(zn - ca.vertcat(_bicycle_sx(z, u, T, L), u))
            eq += [True] * NZ
            if i >= 1:
                self._path(z, i - 1, A, g, eq)
        self._path(Z[N], N - 1, A, g, eq)
        # terminal cost Σ_j ||ζ_{t+Np} − ζ_des^j||²_Qj (m = 1 target)
        zN = Z[N]
        J += qx * (zN[0] - zdes[0]) ** 2 + qy * (zN[1] - zdes[1]) ** 2 + qphi * (zN[2] - zdes[2]) ** 2
        g = ca.vertcat(*g)
        self.ng = g.shape[0]
        self.nw = w.shape[0]
        self.equality = eq
        self.nlp = {"x": w, "p": p, "f": J, "g": g}
        self.hess_lag = None
        if cfg.hessian == "gauss_newton":
            # the cost's own Hessian (constant: a sum of squares of linear terms), constraint curvature dropped:
            # positive semi-definite, so the interior point needs no inertia correction
            lam_f = ca.SX.sym("lam_f")
            lam_g = ca.SX.sym("lam_g", self.ng)
            H = ca.triu(lam_f * ca.hessian(J, w)[0])
            self.hess_lag = ca.Function("hess_gn", [w, p, lam_f, lam_g], [H],
                                        ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
        self.solver = self._make_solver(self.nlp)
        self.robust_solver = self._make_solver(self.nlp, robust=True) if cfg.retry else None
        self._build_bounds()

    def _path(self, z, k, A, g, eq):
        """Append the path rows of state z = z_{k+1}: M obstacle rows, S safe-stop rows, the extra constraint's."""
        import casadi as ca

        start = sum(int(e.shape[0]) for e in g)
        self.obs_start.append(start)
        if self.M:
            g.append(self._obstacle_rows(z, k, A))
            eq += [False] * self.M
        self.stop_start.append(start + self.M)
        if self.S:
            g.append(self._stop_rows(z, k))
            eq += [False] * self.S
        start += self.S
        if self.extra_constraint is not None:
            out = self.extra_constraint(z[0:3], z[3:5])
            if not (isinstance(out, (tuple, list)) and len(out) == 3):
                raise ValueError("extra_constraint(state, control) must return (expression, lower, upper)")
            expr, lo, hi = out
            expr = ca.vertcat(expr) if not isinstance(expr, ca.SX) else expr
            expr = ca.reshape(expr, -1, 1)
            n = int(expr.shape[0])
            lo = np.broadcast_to(np.asarray(lo, dtype=float).reshape(-1), (n,)).copy()
            hi = np.broadcast_to(np.asarray(hi, dtype=float).reshape(-1), (n,)).copy()
            first = start + self.M
            self.extra_rows.append(np.arange(first, first + n))
            self.extra_lb.append(lo)
            self.extra_ub.append(hi)
            g.append(expr)
            eq += [bool(a == b) for a, b in zip(lo, hi)]

    def _obstacle_rows(self, z, k, A):
        """The M obstacle rows on state z = z_{k+1} with the coefficient block of step k."""
        import casadi as ca

        sabs = ca.sqrt(z[2] ** 2 + SABS_EPS**2)  # smooth |φ|
        rows = []
        for j in range(self.M):
            o = (k * self.M + j) * 3
            rows.append(A[o] * z[0] + A[o + 1] * z[1] + A[o + 2] * sabs)
        return ca.vertcat(*rows)

    def _stop_rows(self, z, k):
        """The S safe-stop rows on z = z_{k+1}: a_x x + a_φ·|φ|~ + a_v·v² ≥ b (unused: b = −∞)."""
        import casadi as ca

        sabs = ca.sqrt(z[2] ** 2 + SABS_EPS**2)
        As = self._As
        o = k * self.S * 3
        return ca.vertcat(*[As[o + 3 * j] * z[0] + As[o + 3 * j + 1] * sabs + As[o + 3 * j + 2] * z[3] ** 2
                            for j in range(self.S)])

    def _make_solver(self, nlp, robust: bool = False):
        """The solver; ``robust``: the retry solver (cold start, μ_init = 0.1, adaptive μ for IPOPT)."""
        import casadi as ca

        cfg = self.cfg
        mu = 0.1 if robust else cfg.mu_init
        iters = int(max(cfg.max_iter, 60)) if robust else int(cfg.max_iter)
        if cfg.solver == "ipopt":
            ipopt = {"print_level": 0, "sb": "yes", "tol": cfg.tol, "max_iter": iters,
                     "linear_solver": "mumps", "mu_init": mu,
                     "warm_start_init_point": "yes" if (cfg.warm_start == "primal_dual" and not robust) else "no"}
            if cfg.warm_start == "primal_dual" and not robust:
                ipopt.update({"warm_start_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6})
            ipopt.update(cfg.ipopt_options)
            if robust:
                ipopt["mu_strategy"] = "adaptive"
            opts = {"ipopt": ipopt, "print_time": False, "expand": True, "error_on_fail": False}
            if self.hess_lag is not None:
                opts["hess_lag"] = self.hess_lag
            return ca.nlpsol("rho", "ipopt", nlp, opts)
        fat = {"print_level": 0, "tol": cfg.tol, "max_iter": iters, "mu_init": mu}
        fat.update(cfg.ipopt_options)
        opts = {"structure_detection": "auto", "equality": self.equality, "expand": True, "print_time": False,
                "error_on_fail": False, "fatrop": fat}
        return ca.nlpsol("rho", "fatrop", nlp, opts)

    def _build_bounds(self):
        cfg, N, M = self.cfg, self.N, self.M
        NZ, NU = self.NZ, self.NU
        T = cfg.dt_s
        inf = np.inf
        lbw = np.full((N, NU + NZ), -inf)
        ubw = np.full((N, NU + NZ), inf)
        lbw[:, 0], ubw[:, 0] = -cfg.decel_max_mps2 * T, cfg.accel_max_mps2 * T  # Δv bounds
        lbw[:, 1], ubw[:, 1] = -cfg.steer_rate_max_radps * T, cfg.steer_rate_max_radps * T  # Δδ bounds
        lbw[:, NU + 2], ubw[:, NU + 2] = -cfg.heading_max_rad, cfg.heading_max_rad  # |φ| ≤ φ_max
        lbw[:, NU + 4], ubw[:, NU + 4] = -cfg.steer_max_rad, cfg.steer_max_rad  # |δ| ≤ δ_max
        self.lbw, self.ubw = lbw, ubw  # v ∈ [0, v_max] and the road band on y are set per solve
        # g layout: per stage i: NZ gap rows, then (i ≥ 1) the path rows of z_i (M obstacle rows, then the
        # extra constraint's); finally the path rows of z_N
        self.lbg0, self.ubg0 = np.zeros(self.ng), np.zeros(self.ng)
        self.obs_idx = np.array(self.obs_start)[:, None] + np.arange(M)[None, :]  # (N, M)
        self.stop_idx = np.array(self.stop_start)[:, None] + np.arange(self.S)[None, :]  # (N, S)
        for rows, lo, hi in zip(self.extra_rows, self.extra_lb, self.extra_ub):
            self.lbg0[rows], self.ubg0[rows] = lo, hi
        self.extra_idx = np.concatenate(self.extra_rows) if self.extra_rows else np.zeros(0, int)


# --------------------------------------------------------------------------------------------------
# the optimiser
# --------------------------------------------------------------------------------------------------
_FORBIDDEN = {(BEHIND, AHEAD), (AHEAD, BEHIND), (LEFT, RIGHT), (RIGHT, LEFT)}


def _lateral_reach(ego, v_hi: np.ndarray, cfg: "RHOConfig") -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest centre y the ego can reach at steps 1..N (a necessary condition).

    Steer as fast as the rate limit allows towards one side (to ±δ_max), heading clipped to ±φ_max,
    at the largest admissible speed v_hi (more speed never reaches less far sideways).
    """
    N, T, L = cfg.horizon_steps, cfg.dt_s, cfg.wheelbase_m
    rate, dmax, pmax = cfg.steer_rate_max_radps * T, cfg.steer_max_rad, cfg.heading_max_rad
    out = []
    for sign in (-1.0, 1.0):
        y, phi, d = float(ego.y), float(ego.heading), float(ego.steering)
        ys = np.empty(N)
        for k in range(N):
            v = float(v_hi[k])
            d = min(max(d + sign * rate, -dmax), dmax) if sign > 0 else max(min(d - rate, dmax), -dmax)
            y += T * v * math.sin(phi)
            phi = min(max(phi + T * v * math.tan(d) / L, -pmax), pmax)
            ys[k] = y
        out.append(ys)
    return out[0], out[1]


def _mode_sequence(relevant: np.ndarray, sat: np.ndarray, can_fall_behind: np.ndarray, ahead0: bool,
                   lat_sep0: bool, side0: int, left_ok: np.ndarray, right_ok: np.ndarray,
                   clear_ahead0: bool = False) -> np.ndarray:
    """One obstacle's row mode per step: a region the reference is in, made consistent over time.

    ``sat`` (4, N) says per step whether the reference lies LEFT / RIGHT / BEHIND / AHEAD of the obstacle
    with the selection margin (several can hold at once). The ego can only move between *adjacent*
    regions: behind ↔ left/right ↔ ahead; behind → ahead (or left → right) at once would mean driving
    through it. A side is only available if the lateral corridor that the other obstacles' side rows and
    the road leave has room for it (``left_ok``/``right_ok``). Step by step:

    * participants behind the ego (other band): keep to our current side (no cutting in front of them)
      unless we are already ahead of them by the margins (``clear_ahead0``) and the reference stays
      ahead (then stay ahead);
    * keep the previous region while the reference is still in it (follow behind until the reference
      is really beside it; once ahead of it, stay ahead);
    * otherwise take a region the reference is in and that the previous one may pass to (sides first);
      a forbidden jump keeps us behind/ahead, or falls behind it when braking allows (left ↔ right:
      it crosses our path), else keeps our side;
    * where the reference collides: keep the previous region, except that from a side we fall behind
      it when braking allows (a pedestrian walking into our lane); the first relevant step falls back
      to "behind" for an obstacle ahead in our band and to our current side otherwise (unless braking can
      put us behind it).
    """
    N = sat.shape[1]
    out = np.zeros(N, int)
    cur = NONE
    codes = (LEFT, RIGHT, BEHIND, AHEAD)

    def side_or_behind(side: int, k: int) -> int:
        ok = left_ok[k] if side == LEFT else right_ok[k]
        return side if ok else BEHIND

    satl = sat.T.tolist()  # (N, 4) booleans in the order of ``codes``
    rel = relevant.tolist()
    lok, rok, cfb = left_ok.tolist(), right_ok.tolist(), can_fall_behind.tolist()
    for k in range(N):
        if not rel[k]:
            continue
        sl, sr, sb, sa = satl[k]
        sl, sr = sl and lok[k], sr and rok[k]
        here = (sl, sr, sb, sa)
        if not ahead0:  # behind us (another band): stay on our side, or ahead if we already are clearly
            m = AHEAD if ((sa and clear_ahead0) or cur == AHEAD) else side0
        elif cur == AHEAD or (cur != NONE and here[cur - 1]):  # stay ahead; keep a region we are still in
            m = cur
        elif sl or sr or sb or sa:
            allowed = [c for c, h in zip(codes, here) if h and (cur == NONE or (cur, c) not in _FORBIDDEN)]
            if allowed:
                m = allowed[0]
            elif cur == BEHIND:
                m = BEHIND
            else:  # left ↔ right: it crosses our path
                m = BEHIND if cfb[k] else side_or_behind(cur, k)
        elif cur in (LEFT, RIGHT):  # the reference collides at this step
            m = BEHIND if cfb[k] else side_or_behind(cur, k)
        elif cur == BEHIND:
            m = BEHIND
        else:
            m = BEHIND if (not lat_sep0 or cfb[k]) else side_or_behind(side0, k)
        out[k] = m
        cur = m
    return out


class RecedingHorizonOptimizer:
    """The paper's RHO: build the NLP once, re-solve it every decision step, never raise.

    ``RecedingHorizonOptimizer(cfg).solve(scene, v_f, d_f) -> PlanResult``; ``cfg`` is an
    :class:`RHOConfig`, a dict of its fields, or None. The optimiser remembers its last plan (for the
    warm start and the shifted-plan fallback); call :meth:`reset` between episodes (a time jump or a
    teleported ego is detected and treated as a reset too).

    ``rebuild_every_solve=True`` is the naive variant the benchmark compares against: the NLP and the
    solver are constructed again inside every :meth:`solve`.

    ``extra_constraint(state, control) -> (expression, lower, upper)`` adds your own rows at every
    prediction step i = 1..N_p: ``state`` = [x, y, φ] (x relative to the ego now) and ``control`` =
    [v, δ_f] are CasADi SX symbols of that step (use ``casadi`` functions such as ``ca.tan``); the
    bounds are numbers (or arrays matching the expression). Chapter 5's exercise adds a lateral
    acceleration limit this way; ``PlanResult.active['extra']`` counts the binding rows.
    """

    def __init__(self, cfg: RHOConfig | dict | None = None, rebuild_every_solve: bool = False,
                 extra_constraint: Callable | None = None):
        if cfg is None:
            cfg = RHOConfig()
        elif isinstance(cfg, dict):
            cfg = from_dict(RHOConfig, cfg)
        elif not isinstance(cfg, RHOConfig):
            raise ValueError(f"RecedingHorizonOptimizer: cfg must be an RHOConfig, a dict or None, got {type(cfg).__name__}")
        self.cfg = cfg
        self.rebuild_every_solve = bool(rebuild_every_solve)
        self.extra_constraint = extra_constraint
        t0 = time.perf_counter()
        self.nlp = _NLP(cfg, extra_constraint)
        self.build_time_ms = (time.perf_counter() - t0) * 1e3
        self.reset()

    # -- state ------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the previous plan (new episode)."""
        self._prev: dict | None = None

    # -- public -----------------------------------------------------------------------------------
    def solve(self, scene: Scene, v_f: float, d_f: float) -> PlanResult:
        """Plan N_p controls towards the target [v_f (m/s), d_f (road-frame y, m)]; never raises.

        Non-finite targets are replaced (v_f → current speed, d_f → current y) and reported in
        ``solver_status``; any exception inside is caught and answered with a fallback plan.
        """
        t_start = time.perf_counter()
        self._detour_m = 0.0
        try:
            res = self._solve(scene, v_f, d_f, t_start)
            res.detour_m = self._detour_m
            return res
        except Exception as exc:  # never raise inside the loop
            try:
                return self._fallback(scene, np.array([np.nan, np.nan]), None,
                                      f"error: {type(exc).__name__}: {exc}", False, 0.0, 0, t_start, None)
            except Exception as exc2:  # even the fallback failed: brake, straight wheels
                N = self.cfg.horizon_steps
                try:
                    v0 = float(scene.ego.speed)
                except Exception:
                    v0 = 0.0
                v = np.maximum(0.0, v0 - self.cfg.decel_max_mps2 * self.cfg.dt_s * np.arange(1, N + 1))
                ctrl = np.stack([v, np.zeros(N)], axis=1)
                M = self.cfg.max_obstacles
                return PlanResult("fallback_brake", f"error: {exc}; fallback error: {exc2}", False, True, False,
                                  (time.perf_counter() - t_start) * 1e3, 0.0, 0, ctrl, np.full((N + 1, 3), np.nan),
                                  None, np.array([np.nan, np.nan]), np.zeros((M, N), int), np.full(M, -1, int),
                                  np.full((M, N, 4), np.nan), {}, math.nan)

    def plan_still_safe(self, scene: Scene, controls: Any) -> bool:
        """Does the rest of a plan still hold in a newer scene? Never raises (False on bad input).

        ``controls`` (k, 2) = the plan's rows not yet applied, padded to N_p with its last row; they are
        re-simulated from the scene's ego state and checked like a solved plan (clearances against the
        constant-velocity predictions of *this* scene, road band, |φ|). One rollout and one check, no solve:
        what :class:`~selfevo_lite.mixing.MixedPolicyWrapper` calls between decisions when ``recheck`` is on.
        """
        try:
            cfg, N = self.cfg, self.cfg.horizon_steps
            ctrl = np.asarray(controls, dtype=float).reshape(-1, 2)
            if len(ctrl) == 0 or not np.all(np.isfinite(ctrl)):
                return False
            if len(ctrl) < N:
                ctrl = np.vstack([ctrl, np.repeat(ctrl[-1:], N - len(ctrl), axis=0)])
            ego = scene.ego
            sim = bicycle_rollout([ego.x, ego.y, ego.heading], ctrl[:N], cfg.dt_s, cfg.wheelbase_m)
            pred = self._predict(scene)
            ok, _ = _check_plan(sim, scene, pred, cfg.margin_lon_m - 1e-3, cfg.margin_lat_m - 1e-3)
            return bool(ok and self._road_ok(sim, scene))
        except Exception:  # noqa: BLE001 - a check inside the control loop never raises
            return False

    # -- internals ---------------------------------------------------------------------------------
    def static_detour(self, scene: Scene, d_f: float) -> float:
        """The lateral target (m) with a lane that a static obstacle ahead blocks avoided (``static_detour``).

        Our addition to the paper's RHO (chapter 7): the policies never meet a static obstacle in training
        (the training env has none), and one that asks for the lane of a parked car would stop behind it for
        good (forward-only bicycle: from a standstill 1 m behind it, no plan can steer out). Static
        obstacles (``kind == "obstacle"``) whose rear lies within max(15 m, v·``static_detour_s``) of the
        ego's front and that the ego has not passed give bands [y_min, y_max] (axis-aligned footprint
        boxes). If the ego's band at ``d_f`` (half width + ``margin_lat_m`` + ``select_margin_m``) meets
        one, the target becomes the nearest y to ``d_f`` on a 5 cm grid of the road band that meets none
        (ties: nearest to the ego's y); if there is none, ``d_f`` is kept (the ego stops behind it).
        Returns ``d_f`` unchanged when nothing blocks it.
        """
        cfg, ego = self.cfg, scene.ego
        window = max(15.0, ego.speed * cfg.static_detour_s)
        front, rear = ego.x + ego.length / 2, ego.x - ego.length / 2
        bands = []
        for p in scene.participants:
            if p.kind != "obstacle":
                continue
            xmin, xmax, ymin, ymax = (float(v[0]) for v in _ego_extents(np.array([[p.x, p.y, p.heading]]),
                                                                          p.length, p.width))
            if xmax < rear or xmin - front > window:  # passed, or too far ahead
                continue
            bands.append((ymin, ymax))
        if not bands:
            return d_f
        half = ego.width / 2 + cfg.margin_lat_m + cfg.select_margin_m

        def clear(y):
            return all(y + half <= lo or y - half >= hi for lo, hi in bands)

        if clear(d_f):
            return d_f
        lo_y, hi_y = self._road_band(scene)
        ys = [y for y in np.arange(lo_y, hi_y + 1e-9, 0.05) if clear(y)]
        if not ys:
            return d_f
        return float(min(ys, key=lambda y: (round(abs(y - d_f), 6), abs(y - ego.y))))

    def _predict(self, scene: Scene, ahead_m: float | None = None) -> _Pred:
        """:func:`_predict` over the horizon with this config's merge guard and pedestrian look-ahead."""
        cfg = self.cfg
        sweep, yield_m = 0.0, None
        if cfg.pedestrian_lookahead in ("stopping", "yield") and cfg.terminal_brake_mps2 > 0:
            v = max(0.0, float(scene.ego.speed))
            sweep = v / cfg.terminal_brake_mps2  # τ = v/b: the ego's time to stop
            if cfg.pedestrian_lookahead == "yield":  # yield to the ones it can still stop for: v²/(2b) + margin
                yield_m = v * v / (2 * cfg.terminal_brake_mps2) + cfg.margin_lon_m
        return _predict(scene, cfg.horizon_steps, cfg.dt_s, ahead_m=ahead_m, merge_guard_mps=cfg.merge_guard_mps,
                        merge_guard_cap=cfg.merge_guard_cap, pedestrian_sweep_s=sweep,
                        pedestrian_yield_m=yield_m)

    def _v_max(self, scene: Scene) -> float:
        return min(self.cfg.v_max_mps, float(scene.v_max)) if finite(scene.v_max) else self.cfg.v_max_mps

    def _road_band(self, scene: Scene) -> tuple[float, float]:
        """Bounds on the ego centre's y that keep its width on the road (m)."""
        hy = scene.ego.width / 2 + self.cfg.margin_road_m
        lo, hi = scene.l_min + hy, scene.l_max - hy
        if lo > hi:
            lo = hi = 0.5 * (scene.l_min + scene.l_max)
        return lo, hi

    def _solve(self, scene: Scene, v_f: float, d_f: float, t_start: float) -> PlanResult:
        cfg, nlp = self.cfg, self.nlp
        self._scene_now = scene
        N, T = cfg.horizon_steps, cfg.dt_s
        ego = scene.ego
        notes = []
        v_max = self._v_max(scene)
        try:
            v_f = float(v_f)
        except (TypeError, ValueError):
            v_f = math.nan
        try:
            d_f = float(d_f)
        except (TypeError, ValueError):
            d_f = math.nan
        if not math.isfinite(v_f):
            notes.append("v_f not finite")
            v_f = ego.speed
        if not math.isfinite(d_f):
            notes.append("d_f not finite")
            d_f = ego.y
        lo_y, hi_y = self._road_band(scene)
        v_f = float(np.clip(v_f, 0.0, v_max))
        d_f = float(np.clip(d_f, lo_y, hi_y))
        target = np.array([v_f, d_f])
        d_use = self.static_detour(scene, d_f) if cfg.static_detour else d_f
        if d_use != d_f:
            notes.append(f"static detour: d_f {d_f:.2f} -> {d_use:.2f} m")
            self._detour_m = d_use - d_f
        d_ref = ego.y + float(np.clip(d_use - ego.y, -cfg.max_lateral_step_m, cfg.max_lateral_step_m))
        ref = reference(scene, v_f, d_ref, N, T, cfg.decel_max_mps2)
        # participants that cannot reach the ego's reachable x interval in T_c are left out
        ahead_m = v_max * cfg.horizon_s + ego.length + cfg.margin_lon_m + 5.0
        if cfg.safe_stop == "every_step" and cfg.terminal_brake_mps2 > 0:  # and whatever our stopping distance reaches
            ahead_m += v_max**2 / (2.0 * cfg.terminal_brake_mps2)
        pred = self._predict(scene, ahead_m)
        u_prev = np.array([ego.speed, ego.steering])
        note = " (" + ", ".join(notes) + ")" if notes else ""
        solver, robust = nlp.solver, nlp.robust_solver
        if self.rebuild_every_solve:
            fresh = _NLP(cfg, self.extra_constraint)
            solver, robust = fresh.solver, fresh.robust_solver
        # 1. the requested target, warm-started; 2. the same, cold with robust settings
        att = self._attempt(scene, ref, pred, u_prev, v_max, solver, cold=False)
        first = att
        if not att["ok"] and robust is not None and not att["doomed"]:
            att = self._attempt(scene, ref, pred, u_prev, v_max, robust, cold=True)
            att["status"] = f"retry: {att['status']} (first: {first['status']})"
            att["iters"] += first["iters"]
            att["solver_ms"] += first["solver_ms"]
        if att["ok"]:
            return self._result("optimal", att["status"] + note, True, False, att, ref, target, pred, t_start)
        status, iters, solver_ms = att["status"], att["iters"], att["solver_ms"]
        # 3. abort the manoeuvre: keep the nearest lane centre, at most the current speed, cold start
        if cfg.lane_keep_retry and scene.lane_centers:
            centres = np.asarray(scene.lane_centers, dtype=float)
            y_keep = float(np.clip(centres[np.argmin(np.abs(centres - ego.y))], lo_y, hi_y))
            ref_k = reference(scene, min(v_f, ego.speed), y_keep, N, T, cfg.decel_max_mps2)  # and no speeding up
            lk = self._attempt(scene, ref_k, pred, u_prev, v_max, robust or solver, cold=True)
            iters += lk["iters"]
            solver_ms += lk["solver_ms"]
            if lk["ok"]:  # success stays False: the requested problem did not converge
                lk["iters"], lk["solver_ms"] = iters, solver_ms
                return self._result("fallback_lane_keep", f"lane_keep: {lk['status']} (target: {status})" + note,
                                    False, True, lk, ref_k, target, pred, t_start)
            status = f"{status}; lane_keep: {lk['status']}"
        return self._fallback(scene, target, ref, status + note, first["success"], solver_ms, iters, t_start,
                              (first["modes"], first["slots"], pred))

    def _attempt(self, scene: Scene, ref: Reference, pred: _Pred, u_prev: np.ndarray, v_max: float, solver,
                 cold: bool) -> dict:
        """Choose the obstacle rows for ``ref``, solve, re-simulate and check the plan; never raises."""
        cfg, nlp = self.cfg, self.nlp
        N, T = cfg.horizon_steps, cfg.dt_s
        ego = scene.ego
        modes, slots, A, (As, bS), b, doomed = self._obstacle_rows(scene, ref, pred, u_prev, v_max)
        out = {"ok": False, "doomed": doomed, "modes": modes, "slots": slots, "iters": 0, "solver_ms": 0.0,
               "success": False}
        if doomed:  # a behind/ahead row that no admissible speed profile can meet: skip the solver
            out["status"] = "infeasible_precheck"
            return out
        lo_y, hi_y = self._road_band(scene)
        p = np.concatenate([[0.0, ego.y, ego.heading, u_prev[0], u_prev[1]], ref.zeta_des - [ego.x, 0, 0],
                            ref.x[1:] - ego.x, ref.y[1:], A.reshape(-1), As.reshape(-1)])
        lbg, ubg = nlp.lbg0.copy(), nlp.ubg0.copy()
        if nlp.M:
            lbg[nlp.obs_idx.reshape(-1)] = b.reshape(-1)
            ubg[nlp.obs_idx.reshape(-1)] = np.inf
        if nlp.S:
            lbg[nlp.stop_idx.reshape(-1)] = bS.reshape(-1)
            ubg[nlp.stop_idx.reshape(-1)] = np.inf
        lbw, ubw = nlp.lbw.copy(), nlp.ubw.copy()
        lbw[:, 5], ubw[:, 5] = 0.0, v_max  # 0 ≤ v ≤ v_max
        lbw[:, 3], ubw[:, 3] = lo_y, hi_y  # road band
        w0, lam_g0, lam_w0 = self._initial_guess(scene, ref, u_prev, lbw, ubw, cold=cold)
        args = dict(x0=w0, p=p, lbx=lbw.reshape(-1), ubx=ubw.reshape(-1), lbg=lbg, ubg=ubg)
        if lam_g0 is not None and cfg.warm_start == "primal_dual" and not cold:
            args["lam_g0"], args["lam_x0"] = lam_g0, lam_w0
        t0 = time.perf_counter()
        sol = solver(**args)
        out["solver_ms"] = (time.perf_counter() - t0) * 1e3
        stats = solver.stats()
        success = bool(stats.get("success", False))
        status = str(stats.get("return_status", "unknown"))
        if cfg.solver == "fatrop":
            status = f"fatrop:{status}" + ("" if success else " (failed)")
        out.update(success=success, status=status, iters=int(stats.get("iter_count", -1)))
        W = np.asarray(sol["x"], dtype=float).reshape(N, nlp.NU + nlp.NZ)
        if success and np.all(np.isfinite(W)):
            # re-simulate the planned inputs with the env's own model (= the NLP's states to solver tolerance)
            controls = np.clip(W[:, 5:7], [0.0, -cfg.steer_max_rad], [v_max, cfg.steer_max_rad])
            sim = bicycle_rollout([ego.x, ego.y, ego.heading], controls, T, cfg.wheelbase_m)
            ok, min_clear = _check_plan(sim, scene, pred, cfg.margin_lon_m - 1e-3, cfg.margin_lat_m - 1e-3)
            if ok or not cfg.verify:
                out.update(ok=True, W=W, sol=sol, controls=controls, sim=sim, min_clear=min_clear,
                           activity=self._activity(W, lbw, ubw, np.asarray(sol["g"]).reshape(-1), lbg))
            else:
                out["status"] = f"unsafe_plan ({status})"
        return out

    def _result(self, kind: str, status: str, success: bool, fallback: bool, att: dict, ref: Reference,
                target: np.ndarray, pred: _Pred, t_start: float) -> PlanResult:
        self._remember(self._scene_now, att["W"], att["sol"])
        return PlanResult(kind, status, success, fallback, True, (time.perf_counter() - t_start) * 1e3,
                          att["solver_ms"], att["iters"], att["controls"], att["sim"], ref, target, att["modes"],
                          att["slots"], self._boxes(pred, att["slots"]), att["activity"], float(att["min_clear"]))

    def _boxes(self, pred: _Pred, slots: np.ndarray) -> np.ndarray:
        N = self.cfg.horizon_steps
        out = np.full((len(slots), N, 4), np.nan)
        idx = {int(i): k for k, i in enumerate(pred.ids)}
        ks = np.array([idx.get(int(pid), -1) if pid >= 0 else -1 for pid in slots], dtype=int)
        ok = ks >= 0
        if ok.any():
            k = ks[ok]
            out[ok] = np.stack([pred.xmin[k], pred.xmax[k], pred.ymin[k], pred.ymax[k]], axis=-1)
        return out

    def _activity(self, W, lbw, ubw, g, lbg) -> dict:
        """How many constraints bind at the plan (within 1e-3 of their bound)."""
        tol = 1e-3
        nlp = self.nlp

        cols = [0, 1, 3, 5, 6]  # Δv, Δδ, y (road band), v, δ
        vals, lo, hi = W[:, cols], lbw[:, cols], ubw[:, cols]
        hit = ((np.abs(vals - lo) < tol) | (np.abs(vals - hi) < tol)).sum(axis=0)
        out = {"rate": int(hit[0] + hit[1]), "road": int(hit[2]), "speed": int(hit[3]), "steer": int(hit[4])}
        if nlp.extra_idx.size:
            e = nlp.extra_idx
            out["extra"] = int(np.sum((np.abs(g[e] - lbg[e]) < tol) | (np.abs(g[e] - nlp.ubg0[e]) < tol)))
        if nlp.M or nlp.S:
            obs = np.concatenate([nlp.obs_idx.reshape(-1), nlp.stop_idx.reshape(-1)])  # plain and safe-stop rows
            used = obs[np.isfinite(lbg[obs])]
            out["obstacle_rows"] = int(used.size)
            out["obstacle"] = int(np.sum(np.abs(g[used] - lbg[used]) < tol)) if used.size else 0
        else:
            out["obstacle_rows"] = out["obstacle"] = 0
        return out

    def _obstacle_rows(self, scene: Scene, ref: Reference, pred: _Pred, u_prev: np.ndarray, v_max: float):
        """Choose up to M participants and, per step, the mode of their row.

        Returns modes (M, N), slot ids (M,), A (N, R, 3), (A_s (N, S, 3), b_s (N, S)) of the safe-stop rows,
        b (N, R) and ``doomed`` (a necessary condition fails: no admissible input meets some row).
        """
        cfg = self.cfg
        N, M, T, R = cfg.horizon_steps, cfg.max_obstacles, cfg.dt_s, cfg.rows_per_step
        S = self.nlp.S
        bt = cfg.terminal_brake_mps2
        bo = cfg.decel_max_mps2 if cfg.obstacle_decel_mps2 is None else cfg.obstacle_decel_mps2
        every = cfg.safe_stop == "every_step" and S > 0
        ego = scene.ego
        hx, hy = ego.length / 2, ego.width / 2
        mlon, mlat, sel = cfg.margin_lon_m, cfg.margin_lat_m, cfg.select_margin_m
        A = np.zeros((N, R, 3))
        b = np.full((N, R), -np.inf)
        modes = np.zeros((M, N), int)
        slots = np.full(M, -1, int)
        J = len(pred.ids)
        As, bS = np.zeros((N, S, 3)), np.full((N, S), -np.inf)  # no safe-stop rows yet
        Av = (As, bS)
        if J == 0 or M == 0:
            return modes, slots, A, Av, b, False
        phimax = max(cfg.heading_max_rad, abs(ego.heading))
        # reachable x interval of the ego's centre at steps 1..N (speed bounds and Δv limits)
        i = np.arange(1, N + 1)
        v_lo = np.maximum(0.0, u_prev[0] - cfg.decel_max_mps2 * T * i)
        v_hi = np.minimum(v_max, u_prev[0] + cfg.accel_max_mps2 * T * i)
        cos_lo = np.full(N, math.cos(phimax))
        cos_lo[0] = math.cos(ego.heading)
        x_lo = np.cumsum(T * v_lo * cos_lo)
        x_hi = np.cumsum(T * v_hi)
        ext_x = hx + hy * math.sin(phimax)  # ego half extent along x at any admissible heading
        reach_lon = (pred.xmax + mlon + ext_x >= x_lo[None]) & (pred.xmin - mlon - ext_x <= x_hi[None])
        # the participant's worst-case stopping point: its rear now plus v_o|v_o|/(2 b_o) (it brakes at b_o from now)
        # or, keeping its speed to step i and braking then, its rear at i plus the same distance (J, N)
        brake_o = pred.vx * np.abs(pred.vx) / (2.0 * bo)
        stop_now = pred.xmin[:, 0] - pred.vx * T + brake_o
        stop_cv = pred.xmin + brake_o[:, None]
        if every:  # ahead of us, its stopping point within our own (braking at b from the fastest state): rows needed
            reach_stop = (stop_now - mlon - ext_x)[:, None] <= (x_hi + v_hi**2 / (2.0 * bt))[None]
            reach_lon = reach_lon | (reach_stop & (pred.px0 > 0.0)[:, None])
        reach_lat = (pred.ymin - mlat <= scene.l_max) & (pred.ymax + mlat >= scene.l_min)
        followers = _followers(scene, pred)
        relevant = reach_lon & reach_lat & ~followers[:, None]
        cand = np.nonzero(relevant.any(axis=1))[0]
        if cand.size == 0:
            return modes, slots, A, Av, b, False
        lat_sep0_all = np.abs(pred.py0 - ego.y) >= pred.ey + hy + mlat
        locked = (pred.px0 <= 0.0) & lat_sep0_all  # behind us in another band: they keep us on our side
        cand = cand[np.argsort(np.abs(pred.px0[cand]), kind="stable")][:M]
        cand = cand[np.argsort(~locked[cand], kind="stable")]  # side-locked ones first: they shape the corridor
        xr = ref.x[1:] - ego.x
        yr = ref.y[1:]
        pr = np.sqrt(ref.phi[1:] ** 2 + SABS_EPS**2)  # the reference's |φ| as the rows see it
        can_fall_behind_all = x_lo[None] + ext_x + mlon + sel <= pred.xmin
        if every:  # and, braking hardest, be able to stop behind its worst-case stopping point there
            can_fall_behind_all &= ((x_lo + v_lo**2 / (2.0 * bt))[None] + ext_x + mlon + sel
                                    <= np.minimum(stop_now[:, None], stop_cv))
        lo_c, hi_c = self._road_band(scene)  # the lateral corridor of the ego's centre, per step
        lo_c, hi_c = np.full(N, lo_c), np.full(N, hi_c)
        y_reach_lo, y_reach_hi = _lateral_reach(ego, v_hi, cfg)  # where steering can take us at all
        room = 0.1 + hx * SABS_EPS
        A_s = np.zeros((M, N, 3))
        b_s = np.full((M, N), -np.inf)
        for s, j in enumerate(cand):
            slots[s] = pred.ids[j]
            xmin, xmax, ymin, ymax = pred.xmin[j], pred.xmax[j], pred.ymin[j], pred.ymax[j]
            y_left = ymin - mlat - hy   # largest centre y left of it
            y_right = ymax + mlat + hy  # smallest centre y right of it
            sat = np.stack([  # where the reference is, with the rows' heading terms evaluated on it
                yr + hx * pr + sel <= y_left,             # on the small-y side of it
                yr - hx * pr - sel >= y_right,            # on the large-y side
                xr + hx + hy * pr + mlon + sel <= xmin,   # behind it
                xr - hx - hy * pr - mlon - sel >= xmax])  # ahead of it
            side0 = LEFT if ego.y < pred.py0[j] else RIGHT
            # ahead of it by the margins at t = 0; with safe_stop 'every_step' also far enough that it, braking at
            # b, stops behind where we stop braking at decel_max (so we may stay in front of it)
            need = 0.0
            if every:
                vf = float(pred.vx[j])
                need = max(0.0, vf * abs(vf) / (2.0 * bt) - ego.speed**2 / (2.0 * cfg.decel_max_mps2))
            clear_ahead0 = bool(-hx - hy * abs(ego.heading) - mlon - need >= xmax[0] - (xmax[1] - xmax[0]))
            m = _mode_sequence(relevant[j], sat, can_fall_behind_all[j], bool(pred.px0[j] > 0.0),
                               bool(lat_sep0_all[j]), side0, (y_left - room >= lo_c) & (y_left - room >= y_reach_lo),
                               (y_right + room <= hi_c) & (y_right + room <= y_reach_hi), clear_ahead0)
            hi_c = np.where(m == LEFT, np.minimum(hi_c, y_left), hi_c)
            lo_c = np.where(m == RIGHT, np.maximum(lo_c, y_right), lo_c)
            modes[s] = m
            # row a_x x + a_y y + a_φ·|φ|~ ≥ b  (x relative to the ego now), per step
            for code, a, bb in (
                (LEFT, (0.0, -1.0, -hx), -(ymin - mlat - hy)),    # y + hx|φ| ≤ y_obs,min − m_lat − w/2
                (RIGHT, (0.0, 1.0, -hx), ymax + mlat + hy),       # y − hx|φ| ≥ y_obs,max + m_lat + w/2
                (BEHIND, (-1.0, 0.0, -hy), -(xmin - mlon - hx)),  # x + hy|φ| ≤ x_obs,min − m_lon − L/2
                (AHEAD, (1.0, 0.0, -hy), xmax + mlon + hx),       # x − hy|φ| ≥ x_obs,max + m_lon + L/2
            ):
                k = m == code
                if k.any():
                    A_s[s, k] = a
                    b_s[s, k] = bb[k]
        # safe-stop rows (rows of their own, beside the plain behind rows), b = terminal_brake_mps2, b_o =
        # obstacle_decel_mps2: x_i + hy|φ_i| + v_i²/(2b) ≤ x_stop − m_lon − L/2, where x_stop is where the participant
        # can stop at the latest-worst: 'every_step': min(x_obs,min(0) + v_o|v_o|/(2b_o), x_obs,min(i) + v_o|v_o|/(2b_o))
        # (it brakes now, or keeps its speed to step i and brakes then), at every step i from which the plan stays
        # behind it to the horizon's end;
        # 'terminal' (legacy): x_obs,min(N) + v_o|v_o|/(2b_o) at i = N only. The plan stays able to stop in time.
        nc = len(cand)
        if bt > 0 and S > 0:
            s_cv = stop_cv[cand]  # (nc, N)
            bound = (np.minimum(stop_now[cand][:, None], s_cv) if every else s_cv) - mlon - hx
            # rows from the step on which the plan stays behind it to the horizon's end (following it, stopping
            # for it); not while a plan passes it (behind → beside → ahead) or before it leaves our lane
            beh_k = np.flip(np.logical_and.accumulate(np.flip(modes[:nc] == BEHIND, axis=1), axis=1), axis=1)
            if not every:
                beh_k[:, : N - 1] = False
            order_s = np.argsort(np.abs(pred.px0[cand]), kind="stable")
            used_s = np.zeros(N, int)
            for s in order_s:
                ks = np.nonzero(beh_k[s] & (used_s < S))[0]
                As[ks, used_s[ks]] = (-1.0, -hy, -1.0 / (2.0 * bt))
                bS[ks, used_s[ks]] = -bound[s, ks]
                used_s[ks] += 1
        # fill the R rows of each step with the constrained participants, nearest first
        order = np.argsort(np.abs(pred.px0[cand]), kind="stable")
        used = np.zeros(N, int)
        for s in order:
            ks = np.nonzero((modes[s] != NONE) & (used < R))[0]
            A[ks, used[ks]] = A_s[s, ks]
            b[ks, used[ks]] = b_s[s, ks]
            used[ks] += 1
        # necessary condition: x_lo ≤ x_i ≤ x_hi for every admissible input sequence, so a behind row with
        # x_lo above its bound (or an ahead row with x_hi below) cannot be met: the NLP is infeasible
        tight = hy * SABS_EPS
        beh = (modes == BEHIND).T  # (N, M)
        ahd = (modes == AHEAD).T
        bs = b_s.T  # (N, M): the bound of each participant's row
        fin = np.isfinite(bS)  # safe-stop rows: x_i + v_i²/(2b) ≥ x_lo(i) + v_lo(i)²/(2b) for every admissible input
        doomed_T = False
        if fin.any():
            lo_stop = x_lo + tight + v_lo**2 / (2.0 * bt)  # (N,)
            doomed_T = bool(np.any((lo_stop[:, None] > -bS + 1e-6) & fin))
        doomed = bool(np.any(beh & (x_lo[:, None] > -bs - tight + 1e-6))
                      or np.any(ahd & (x_hi[:, None] < bs + tight - 1e-6)) or doomed_T)
        return modes, slots, A, (As, bS), b, doomed

    def _initial_guess(self, scene: Scene, ref: Reference, u_prev: np.ndarray, lbw: np.ndarray, ubw: np.ndarray,
                       cold: bool = False):
        """Shifted previous solution if it continues the current episode, else a rollout towards the reference."""
        cfg, nlp = self.cfg, self.nlp
        N, T = cfg.horizon_steps, cfg.dt_s
        ego = scene.ego
        prev = self._prev
        if cfg.warm_start != "none" and prev is not None and not cold:
            k = int(round((scene.time_s - prev["time_s"]) / T))
            if 1 <= k < N:
                Wp = prev["W"]
                zk = Wp[k - 1, 2:5] + [prev["x"], 0, 0]  # predicted ego pose at step k vs now
                if abs(zk[0] - ego.x) < 1.0 and abs(zk[1] - ego.y) < 0.5 and abs(zk[2] - ego.heading) < 0.1:
                    W = np.empty_like(Wp)
                    W[: N - k] = Wp[k:]
                    x, y, phi, v, d = Wp[-1, 2:7].tolist()
                    for r in range(N - k, N):  # tail: hold the last input
                        x, y, phi = _step_scalar(x, y, phi, v, d, T, cfg.wheelbase_m)
                        W[r] = 0.0, 0.0, x, y, phi, v, d
                    W[:, 2] -= ego.x - prev["x"]
                    # the first Δu is relative to the input actually applied now
                    W[0, 0:2] = W[0, 5:7] - u_prev
                    W = np.clip(W, lbw, ubw)
                    lam_g = lam_x = None
                    if cfg.warm_start == "primal_dual" and prev.get("lam_g") is not None:
                        lam_g = self._shift_rows(prev["lam_g"], k)
                        lx = prev["lam_x"]
                        lam_x = np.vstack([lx[k:], np.repeat(lx[-1:], k, axis=0)]).reshape(-1)
                    return W.reshape(-1), lam_g, lam_x
        # cold start: follow the reference speed, steering decaying to 0 (within the rate limits)
        W = np.empty((N, nlp.NU + nlp.NZ))
        x, y, phi = 0.0, float(ego.y), float(ego.heading)
        vprev, dprev = float(u_prev[0]), float(u_prev[1])
        dv_lo, dv_hi = -cfg.decel_max_mps2 * T, cfg.accel_max_mps2 * T
        for r, vr in enumerate(ref.v[1:].tolist()):
            v = min(max(vr, vprev + dv_lo), vprev + dv_hi)
            d = dprev * 0.7
            x, y, phi = _step_scalar(x, y, phi, v, d, T, cfg.wheelbase_m)
            W[r] = v - vprev, d - dprev, x, y, phi, v, d
            vprev, dprev = v, d
        W = np.clip(W, lbw, ubw)
        return W.reshape(-1), None, None

    def _shift_rows(self, lam_g: np.ndarray, k: int) -> np.ndarray:
        """Constraint multipliers shifted by k stages (the tail repeats the last stage's)."""
        nlp = self.nlp
        N, NZ, M = nlp.N, nlp.NZ, nlp.M
        out = lam_g.copy()  # rows not shifted below (the extra constraint's) keep their multipliers
        gap = [np.arange(NZ)] + [nlp.obs_start[i - 1] - NZ + np.arange(NZ) for i in range(1, N)]
        for i in range(N):
            out[gap[i]] = lam_g[gap[min(i + k, N - 1)]]
        for idx in (nlp.obs_idx, nlp.stop_idx):
            if idx.shape[1]:
                for i in range(N):
                    out[idx[i]] = lam_g[idx[min(i + k, N - 1)]]
        return out

    def _remember(self, scene: Scene, W: np.ndarray, sol: dict | None) -> None:
        dual = sol is not None and self.cfg.warm_start == "primal_dual"
        self._prev = {"time_s": float(scene.time_s), "x": float(scene.ego.x), "W": W.copy(),
                      "controls": W[:, 5:7].copy(),
                      "lam_g": np.asarray(sol["lam_g"], dtype=float).reshape(-1) if dual else None,
                      "lam_x": np.asarray(sol["lam_x"], dtype=float).reshape(self.cfg.horizon_steps, -1) if dual else None}

    # -- fallback -----------------------------------------------------------------------------------
    def _fallback(self, scene, target, ref, status, success, solver_ms, iters, t_start, rows) -> PlanResult:
        cfg = self.cfg
        N, T, M = cfg.horizon_steps, cfg.dt_s, cfg.max_obstacles
        ego = scene.ego
        modes, slots = (rows[0], rows[1]) if rows else (np.zeros((M, N), int), np.full(M, -1, int))
        pred = rows[2] if rows else self._predict(scene)
        boxes = self._boxes(pred, slots)
        x0 = np.array([ego.x, ego.y, ego.heading])
        v_max = self._v_max(scene)
        prev = self._prev
        if prev is not None:
            k = int(round((scene.time_s - prev["time_s"]) / T))
            if 1 <= k < N:
                ctrl = np.vstack([prev["controls"][k:], np.repeat(prev["controls"][-1:], k, axis=0)])
                if self._controls_ok(ctrl, ego, v_max):
                    sim = bicycle_rollout(x0, ctrl, T, cfg.wheelbase_m)
                    ok, mc = _check_plan(sim, scene, pred, cfg.margin_lon_m - 1e-3, cfg.margin_lat_m - 1e-3)
                    if ok and self._road_ok(sim, scene):
                        # the shifted plan becomes the "previous" one: a further failure shifts it again
                        self._remember(scene, self._w_from(ctrl, x0, ego), None)
                        return PlanResult("fallback_shifted", status, success, True, True,
                                          (time.perf_counter() - t_start) * 1e3, solver_ms, iters, ctrl, sim, ref,
                                          target, modes, slots, boxes, {}, mc)
        best = None
        for y_t in self._brake_targets(scene):
            ctrl = emergency_brake(scene, cfg, y_target=y_t)
            sim = bicycle_rollout(x0, ctrl, T, cfg.wheelbase_m)
            ok, mc = _check_plan(sim, scene, pred, cfg.margin_lon_m - 1e-3, cfg.margin_lat_m - 1e-3)
            if best is None or ok or mc > best[3]:  # the first that keeps the clearances, else the largest gap
                best = (ctrl, sim, ok, mc)
            if ok:
                break
        ctrl, sim, ok, mc = best
        self._prev = None
        return PlanResult("fallback_brake", status, success, True, bool(ok), (time.perf_counter() - t_start) * 1e3,
                          solver_ms, iters, ctrl, sim, ref, target, modes, slots, boxes, {}, mc)

    def _brake_targets(self, scene: Scene) -> list[float]:
        """Lateral targets the emergency brake may steer to, in order of preference (m).

        'nearest': the nearest lane centre only; 'clearest': the nearest lane centre, the current y (hold
        the lateral position, e.g. half-way into a lane change next to a car), the second-nearest centre.
        """
        ego = scene.ego
        centres = np.asarray(scene.lane_centers, dtype=float) if scene.lane_centers else np.array([ego.y])
        order = np.argsort(np.abs(centres - ego.y), kind="stable")
        out = [float(centres[order[0]])]
        if self.cfg.fallback_lateral == "clearest":
            lo, hi = self._road_band(scene)
            out.append(float(np.clip(ego.y, lo, hi)))
            if len(order) > 1:
                out.append(float(centres[order[1]]))
        return out

    def _w_from(self, ctrl: np.ndarray, x0: np.ndarray, ego) -> np.ndarray:
        cfg = self.cfg
        sim = bicycle_rollout(x0, ctrl, cfg.dt_s, cfg.wheelbase_m)
        W = np.empty((len(ctrl), 7))
        W[:, 0:2] = ctrl - np.vstack([[ego.speed, ego.steering], ctrl[:-1]])
        W[:, 2:5] = sim[1:] - [x0[0], 0, 0]
        W[:, 5:7] = ctrl
        return W

    def _controls_ok(self, ctrl: np.ndarray, ego, v_max: float) -> bool:
        cfg, T = self.cfg, self.cfg.dt_s
        du = ctrl - np.vstack([[ego.speed, ego.steering], ctrl[:-1]])
        tol = 1e-6
        return bool(np.all(du[:, 0] >= -cfg.decel_max_mps2 * T - tol) and np.all(du[:, 0] <= cfg.accel_max_mps2 * T + tol)
                    and np.all(np.abs(du[:, 1]) <= cfg.steer_rate_max_radps * T + tol)
                    and np.all(ctrl[:, 0] >= -tol) and np.all(ctrl[:, 0] <= v_max + tol)
                    and np.all(np.abs(ctrl[:, 1]) <= cfg.steer_max_rad + tol))

    def _road_ok(self, sim: np.ndarray, scene: Scene) -> bool:
        lo, hi = self._road_band(scene)
        return bool(np.all(sim[1:, 1] >= lo - 1e-6) and np.all(sim[1:, 1] <= hi + 1e-6)
                    and np.all(np.abs(sim[1:, 2]) <= self.cfg.heading_max_rad + 1e-6))


def emergency_brake(scene: Scene, cfg: RHOConfig | None = None, y_target: float | None = None) -> np.ndarray:
    """The last-resort plan: full braking while steering to a lateral target (N_p, 2).

    v_i = max(0, v − decel·(i+1)·T); δ_i follows a P-law on the lateral error and the heading towards
    ``y_target`` (m; default the nearest lane centre), clipped to ±δ_max and rate-limited to
    steer_rate_max·T per step.
    """
    cfg = cfg or RHOConfig()
    N, T = cfg.horizon_steps, cfg.dt_s
    ego = scene.ego
    if y_target is None:
        centres = np.asarray(scene.lane_centers, dtype=float) if scene.lane_centers else np.array([ego.y])
        yc = float(centres[np.argmin(np.abs(centres - ego.y))])
    else:
        yc = float(y_target)
    x, y, phi = float(ego.x), float(ego.y), float(ego.heading)
    d = float(np.clip(ego.steering, -cfg.steer_max_rad, cfg.steer_max_rad))
    v = float(ego.speed)
    rate = cfg.steer_rate_max_radps * T
    out = np.empty((N, 2))
    for i in range(N):
        v = max(0.0, v - cfg.decel_max_mps2 * T)
        cmd = min(max(-0.08 * (y - yc) - 0.6 * phi, -cfg.steer_max_rad), cfg.steer_max_rad)
        d = d + min(max(cmd - d, -rate), rate)
        out[i] = v, d
        x, y, phi = _step_scalar(x, y, phi, v, d, T, cfg.wheelbase_m)
    return out


# --------------------------------------------------------------------------------------------------
# closed loop
# --------------------------------------------------------------------------------------------------
def gap_target(scene: Scene, v_cruise: float | None = None, switch_gain_m: float = 15.0,
               horizon_m: float = 60.0) -> tuple[float, float]:
    """A simple stand-in for the policy's target [v_f (m/s), d_f (m)]: cruise, pick the freest lane.

    For the ego's lane and its neighbours, the free distance ahead is the gap to the nearest participant
    in that lane (pedestrians crossing count in every lane they overlap); the ego moves to a neighbour
    lane when its gap is ``switch_gain_m`` longer. v_f = ``v_cruise`` (default 0.8·v_max), reduced
    to the lead's speed when the chosen lane's gap is under ``horizon_m``. Used by the chapter-5 demos,
    the tests and the benchmark until the basic model (chapter 2) drives the loop.
    """
    ego = scene.ego
    v_cruise = 0.8 * scene.v_max if v_cruise is None else float(v_cruise)
    centres = np.asarray(scene.lane_centers if scene.lane_centers else (ego.y,), dtype=float)
    cur = int(np.argmin(np.abs(centres - ego.y)))
    half = 0.5 * float(scene.lane_width)
    gaps = np.full(len(centres), np.inf)
    lead_v = np.full(len(centres), v_cruise)
    for p in scene.participants:
        dx = p.x - ego.x
        if dx <= 0:
            continue
        ext = 0.5 * (abs(math.sin(p.heading)) * p.length + abs(math.cos(p.heading)) * p.width)
        for li, c in enumerate(centres):
            if abs(p.y - c) < half + ext:
                if dx < gaps[li]:
                    gaps[li] = dx
                    lead_v[li] = p.vx
    best = cur
    for li in (cur - 1, cur + 1):
        if 0 <= li < len(centres) and gaps[li] > gaps[best] + switch_gain_m:
            best = li
    v_f = v_cruise if gaps[best] > horizon_m else float(np.clip(lead_v[best], 0.0, v_cruise))
    return float(v_f), float(centres[best])


class RHOController:
    """The small object a decision loop (the SAC wrapper, chapter 3) calls every decision step.

    ``RHOController(env_cfg, rho_cfg).act(scene, v_f, d_f) -> controls (k, 2)`` with k the env's
    ``decision_steps``; :attr:`last` is the full :class:`PlanResult`. ``reset()`` between episodes.
    """

    def __init__(self, env_cfg: dict | None = None, rho_cfg: RHOConfig | dict | None = None):
        env_cfg = dict(env_cfg or {})
        self.decision_steps = int(env_cfg.get("decision_steps", 1))
        if self.decision_steps < 1:
            raise ValueError(f"RHOController: env_cfg['decision_steps'] = {self.decision_steps!r}: expected an integer >= 1")
        self.optimizer = RecedingHorizonOptimizer(rho_cfg)
        if self.decision_steps > self.optimizer.cfg.horizon_steps:
            raise ValueError(f"RHOController: decision_steps = {self.decision_steps} exceeds the horizon "
                             f"N_p = {self.optimizer.cfg.horizon_steps}")
        self.last: PlanResult | None = None

    def reset(self) -> None:
        self.optimizer.reset()
        self.last = None

    def act(self, scene: Scene, v_f: float, d_f: float) -> np.ndarray:
        """Controls for the next decision period, shape (decision_steps, 2) = [v (m/s), δ_f (rad)]."""
        self.last = self.optimizer.solve(scene, v_f, d_f)
        return np.asarray(self.last.controls[: self.decision_steps], dtype=float)


#: per-decision fields :func:`drive` records
DRIVE_FIELDS = ("episode", "time_s", "x", "y", "speed", "heading", "v_f", "d_f", "d_target", "status", "solver_status",
                "success",
                "fallback", "solve_ms", "solver_ms", "iterations", "active_obstacle", "obstacle_rows", "active_rate",
                "active_road", "min_gap_m", "reward", "crashed", "arrived")


def drive(env: Any, target_fn: Callable[[Scene], tuple[float, float]] = gap_target, steps: int = 200,
          seed: int = 0, optimizer: RecedingHorizonOptimizer | None = None, eta: float | None = None,
          kappa: float | None = None, sigma: float | None = None, span: str | None = None,
          episodes: int | None = None, keep_plans: bool = False, progress: bool = False) -> dict:
    """Drive the chapter-1 env with the RHO: each decision step target → (optional η snap) → plan → env.

    Args:
        env: a ``MixedTrafficEnv`` (or a gymnasium wrapper of one): ``env.unwrapped.scene()`` and
            ``env.unwrapped.step_controls``; its ``decision_steps`` controls are applied per decision.
        target_fn: scene → (v_f (m/s), d_f (m)), e.g. :func:`gap_target` (default), the basic model, SAC.
        steps: decision steps in total (episodes restart with seed + i on termination/truncation).
        seed: the first episode's seed.
        optimizer: a :class:`RecedingHorizonOptimizer` (default: a new one with the default config).
        eta, kappa, sigma, span: if ``eta`` is given, d_f is snapped to the η grid (chapter 4) first.
        episodes: stop after this many episodes (None: only ``steps`` limits).
        keep_plans: also return the list of :class:`PlanResult` objects.
    Returns:
        dict with one array per :data:`DRIVE_FIELDS` entry (one row per decision), plus ``wall_s``
        (total wall time), ``steps_per_s`` (decisions per second, env + RHO), ``episodes``, ``crashes``,
        ``arrivals`` and, with ``keep_plans``, ``plans``.
    """
    from selfevo_lite import discretise

    if not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"drive: steps = {steps!r}: expected an integer >= 1")
    opt = optimizer or RecedingHorizonOptimizer()
    base = env.unwrapped
    k = int(getattr(base, "config", {}).get("decision_steps", 1)) if isinstance(getattr(base, "config", None), dict) else 1
    kappa = discretise.KAPPA if kappa is None else kappa
    sigma = discretise.SIGMA if sigma is None else sigma
    span = discretise.DEFAULT_SPAN if span is None else span
    rows: dict[str, list] = {f: [] for f in DRIVE_FIELDS}
    plans = []
    ep = 0
    env.reset(seed=seed)
    opt.reset()
    crashes = arrivals = 0
    it = range(int(steps))
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, desc="drive", leave=False)
    t0 = time.perf_counter()
    for _ in it:
        scene = base.scene()
        v_f, d_f = target_fn(scene)
        d_target = d_f
        if eta is not None:
            d_target = discretise.snap_for_scene(scene, d_f, eta, kappa, sigma, span)
        plan = opt.solve(scene, v_f, d_target)
        _, reward, term, trunc, info = base.step_controls(plan.controls[:k])
        if keep_plans:
            plans.append(plan)
        act = plan.active or {}
        for f, v in (("episode", ep), ("time_s", scene.time_s), ("x", scene.ego.x), ("y", scene.ego.y),
                     ("speed", scene.ego.speed), ("heading", scene.ego.heading), ("v_f", v_f), ("d_f", d_f),
                     ("d_target", d_target), ("status", plan.status), ("solver_status", plan.solver_status),
                     ("success", plan.success),
                     ("fallback", plan.fallback), ("solve_ms", plan.solve_time_ms), ("solver_ms", plan.solver_time_ms),
                     ("iterations", plan.iterations), ("active_obstacle", act.get("obstacle", 0)),
                     ("obstacle_rows", act.get("obstacle_rows", 0)), ("active_rate", act.get("rate", 0)),
                     ("active_road", act.get("road", 0)), ("min_gap_m", plan.min_clearance_m), ("reward", reward),
                     ("crashed", bool(info.get("crashed", False))), ("arrived", bool(info.get("arrived", False)))):
            rows[f].append(v)
        if term or trunc:
            crashes += int(bool(info.get("crashed", False)))
            arrivals += int(bool(info.get("arrived", False)))
            ep += 1
            if episodes is not None and ep >= episodes:
                break
            env.reset(seed=seed + ep)
            opt.reset()
    wall = time.perf_counter() - t0
    out = {f: np.asarray(v) for f, v in rows.items()}
    n = len(rows["x"])
    out.update(wall_s=wall, steps_per_s=n / wall if wall > 0 else math.inf, episodes=ep, crashes=crashes,
               arrivals=arrivals)
    if keep_plans:
        out["plans"] = plans
    return out


def braking_leader(cfg: RHOConfig | dict | None = None, leader_decel_mps2: float = 6.0, gap_m: float = 25.0,
                   speed_mps: float = 12.0, brake_at_s: float = 1.0, v_f: float = 14.0, decisions: int = 16,
                   decision_steps: int = 5) -> dict:
    """Car following against a leader that brakes to a stop, in closed loop, without the env.

    The ego (centre at x = 0, lane centre y = 4 m, ``speed_mps``) follows a 5 m long leader whose centre is
    ``gap_m`` ahead at the same speed; from ``brake_at_s`` on the leader brakes at ``leader_decel_mps2`` to a
    stop. Every decision the RHO plans towards [v_f, 4 m] (keep the lane, faster than the leader) from the
    constant-velocity prediction it always uses, and the first ``decision_steps`` controls are applied with
    the bicycle model — open loop for the decision period (0.5 s), as the SAC wrapper ran it before its
    re-check (``recheck``); the leader's braking is what the safe-stop rows alone must answer.

    Returns a dict of arrays over the 0.1 s steps — ``t_s``, ``ego_x_m``, ``ego_v_mps``, ``lead_x_m``,
    ``lead_v_mps``, ``gap_m`` (bumper to bumper; negative = the cars overlap) — plus ``status`` (one RHO status
    per decision) and ``min_gap_m``.
    """
    opt = RecedingHorizonOptimizer(cfg)
    T = opt.cfg.dt_s
    lanes = dict(l_min=-2.0, l_max=10.0, lane_centers=(0.0, 4.0, 8.0), lane_width=4.0)
    from selfevo_lite.scene import EgoView, Participant

    x, y, phi, v, d = 0.0, 4.0, 0.0, float(speed_mps), 0.0
    xl, vl, t = float(gap_m), float(speed_mps), 0.0
    out = {k: [] for k in ("t_s", "ego_x_m", "ego_v_mps", "lead_x_m", "lead_v_mps", "gap_m")}
    status = []
    for _ in range(int(decisions)):
        sc = Scene(t, EgoView(x, y, phi, v, d), (Participant("vehicle", 1, xl, 4.0, 5.0, 2.0, 0.0, vl),), **lanes)
        plan = opt.solve(sc, v_f, 4.0)
        status.append(plan.status)
        for u in plan.controls[:decision_steps]:
            v, d = float(u[0]), float(u[1])
            x, y, phi = _step_scalar(x, y, phi, v, d, T, opt.cfg.wheelbase_m)
            t += T
            if t > brake_at_s + 1e-9:
                vl = max(0.0, vl - leader_decel_mps2 * T)
            xl += vl * T
            for k, val in zip(out, (t, x, v, xl, vl, (xl - 2.5) - (x + 2.5))):
                out[k].append(val)
    res = {k: np.asarray(val) for k, val in out.items()}
    res["status"] = status
    res["min_gap_m"] = float(res["gap_m"].min())
    return res


def cli_rho_bench(argv: list[str]) -> int:
    """``python -m selfevo_lite rho-bench [...]``: run ``bench/rho_bench.py`` (same options, ``--help``)."""
    import importlib.util

    from selfevo_lite import paths

    path = paths.ROOT / "bench" / "rho_bench.py"
    if not path.exists():
        raise ValueError(f"rho-bench: {path} not found (the benchmark ships with the repository, not the package)")
    spec = importlib.util.spec_from_file_location("rho_bench", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return int(mod.main(list(argv)))
