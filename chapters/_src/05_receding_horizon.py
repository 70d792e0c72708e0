# %% [markdown]
# # 5 · The receding horizon optimiser: safe controls from a target
#
# The actor approximator of the paper (Sec. V) ends in a **receding horizon optimiser** (RHO). It gets the
# mixed, discretised target $a_{mix} = [v_f,\ \delta f_{closest}]$ — "be at speed $v_f$ and lateral
# position $\delta f_{closest}$ in $T_c = 2$ s" — and returns the controls $u = [v, \delta_f]$ (speed and
# front-wheel angle) for the next 0.1 s steps, obeying the car's kinematics, its actuator limits, the road
# edges and the other road users. Every decision step it solves a nonlinear program (NLP) over a horizon of
# $N_p$ steps, applies the first control(s), and solves again from the new state: *receding* horizon.
# (Between two decisions of the SAC it re-checks the plan every 0.1 s and solves again when it fails, 5.5b.)
#
# This chapter builds it piece by piece — model, reference, cost, constraints — with the equations next to
# the code of `selfevo_lite.rho`, then drives the chapter-1 environment with it, measures how fast it is,
# and shows what happens when no safe plan exists.

# %%
%matplotlib inline
from selfevo_lite import paths

QUICK = paths.quick()
print("quick mode:", QUICK)

# %%
import inspect
import json
import math
from collections import Counter

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Rectangle

from selfevo_lite import kinematics, rho
from selfevo_lite.exercises.grader import check
from selfevo_lite.figures import bev
from selfevo_lite.figures.figstyle import COLORS
from selfevo_lite.rho.pedestrian_model import safe_approach_speed
from selfevo_lite.scene import EgoView, Participant, Scene
from selfevo_lite.sim.env import MixedTrafficEnv
from selfevo_lite.study import stats

LANES = dict(l_min=-2.0, l_max=10.0, lane_centers=(0.0, 4.0, 8.0), lane_width=4.0)


def road(ax, x0, x1):
    """The three-lane road of LANES in [x0, x1] (bev.draw_road: y grows downwards, to the car's right)."""
    return bev.draw_road(ax, x0, x1, LANES["l_min"], LANES["l_max"], LANES["lane_centers"], pad_m=1.0)


# %% [markdown]
# ## 5.1 The kinematic bicycle model
#
# The paper's model (Sec. V.B.1), with $L$ the wheelbase:
#
# $$\dot x = v\cos\varphi,\qquad \dot y = v\sin\varphi,\qquad \dot\varphi = v\,\frac{\tan\delta_f}{L},$$
#
# and its discrete form $\zeta_{i+1} = f(\zeta_i, u_i)$ with $\zeta = [x, y, \varphi]^T$,
# $u = [v, \delta_f]^T$ and sampling interval $T = 0.1$ s. The paper does not say how it discretises; we
# use **forward Euler** at the vehicle's centre. The chapter-1 ego car integrates *exactly this function*
# (`selfevo_lite.kinematics.bicycle_step`, re-exported as `rho.bicycle_step`), so the optimiser's
# prediction and the simulated car agree to the last bit — no model mismatch, a deliberate simplification
# (highway-env's own vehicle model has a slip angle; see chapter 1).

# %%
print(inspect.getsource(kinematics.bicycle_step).split('"""')[2].strip())
print("rho.bicycle_step is kinematics.bicycle_step:", rho.bicycle_step is kinematics.bicycle_step)
z = rho.bicycle_step([1.0, 2.0, 0.1], [10.0, 0.2], 0.1, 2.5)
by_hand = [1 + 0.1 * 10 * math.cos(0.1), 2 + 0.1 * 10 * math.sin(0.1), 0.1 + 0.1 * 10 * math.tan(0.2) / 2.5]
print("one step from [1, 2, 0.1] with u = [10 m/s, 0.2 rad]:", np.round(z, 6), "by hand:", np.round(by_hand, 6))

# %% [markdown]
# ## 5.2 The reference: a fifth-degree polynomial to the target
#
# The paper turns $a_{mix}$ into the desired terminal state $\zeta_{des}$ by fitting "a fifth-degree
# polynomial" from the current state to the target, meeting the initial and final **position, velocity and
# acceleration**. Six conditions, six coefficients of $p(t) = \sum_{k=0}^{5} c_k t^k$:
#
# $$\begin{bmatrix} 1&0&0&0&0&0\\ 0&1&0&0&0&0\\ 0&0&2&0&0&0\\ 1&T&T^2&T^3&T^4&T^5\\ 0&1&2T&3T^2&4T^3&5T^4\\
#   0&0&2&6T&12T^2&20T^3 \end{bmatrix} \begin{bmatrix}c_0\\ \vdots\\ c_5\end{bmatrix} =
#   \begin{bmatrix}p_0\\ v_0\\ a_0\\ p_1\\ v_1\\ a_1\end{bmatrix}.$$
#
# We use two of them over $T = T_c = N_p T_s = 2$ s (the same horizon the BC labels of chapter 2 use):
#
# * **lateral** $y(t)$: from the current $y$, $\dot y = v\sin\varphi$, $\ddot y$ (from the steering) to
#   $(\delta f_{closest}, 0, 0)$ — arrive at the target lateral position, parallel to the road;
# * **longitudinal** $s(t)$: from $(0, v\cos\varphi, a)$ to $(s_f, v_f, 0)$, with
#   $s_f = \tfrac12(v\cos\varphi + v_f)\,T_c$, the distance of a smooth speed change.
#
# Together they are the smooth trajectory $f_{traj}$; its end gives $\zeta_{des} = [x(T_c), y(T_c),
# \operatorname{atan2}(\dot y, \dot x)(T_c)]$. **Our additions:** a lateral move is capped at
# `max_lateral_step_m` = 4.5 m per horizon (a two-lane jump becomes two lane changes), and the quintic's
# intermediate points enter the cost lightly (next section).

# %%
sc_free = Scene(0.0, EgoView(20.0, 0.0, 0.0, 10.0), (), **LANES)
ref = rho.reference(sc_free, 14.0, 4.0)
print("c_y =", np.round(ref.coeffs_y, 4), "  c_s =", np.round(ref.coeffs_x, 4))
print("zeta_des =", np.round(ref.zeta_des, 3))
fig, axs = plt.subplots(1, 3, figsize=(12, 3.2))
t = np.linspace(0, 2, 101)
axs[0].plot(t, rho.quintic_eval(ref.coeffs_y, t)); axs[0].set_title("lateral y(t) (m)")
axs[1].plot(t, rho.quintic_eval(ref.coeffs_y, t, 1)); axs[1].set_title("lateral velocity ẏ(t) (m/s)")
axs[2].plot(t, rho.quintic_eval(ref.coeffs_x, t, 1)); axs[2].set_title("speed ṡ(t) (m/s)")
for a in axs:
    a.set_xlabel("t (s)")
plt.tight_layout()
plt.show()

# %% [markdown]
# :::{exercise} Solve the quintic's linear system
# :label: ch05-quintic
#
# Write `quintic(p0, v0, a0, p1, v1, a1, T)` returning the six coefficients (an array): write the six
# boundary conditions at $t = 0$ and $t = T$ as a linear system and solve it.
# :::

# %%
def quintic(p0, v0, a0, p1, v1, a1, T):
    """The coefficients c_0 … c_5 of p(t) = Σ c_i t^i meeting position, velocity, acceleration at 0 and T."""
    raise NotImplementedError("the 6 × 6 system of the boundary conditions, then its solution")


try:
    check("ch05.quintic", quintic)
except Exception as exc:  # the notebook keeps running whatever happens
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch05-quintic
# :class: dropdown
# ```
#
# One row per boundary condition: $p$, $\dot p$, $\ddot p$ of $\sum_k c_k t^k$ at $t = 0$ and at $t = T$.

# %% tags=["solution"]
def solution_quintic(p0, v0, a0, p1, v1, a1, T):
    A = np.array([[1, 0, 0, 0, 0, 0],                               # p(0)
                  [0, 1, 0, 0, 0, 0],                               # ṗ(0)
                  [0, 0, 2, 0, 0, 0],                               # p̈(0)
                  [1, T, T**2, T**3, T**4, T**5],                   # p(T)
                  [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4],      # ṗ(T)
                  [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3]], dtype=float)  # p̈(T)
    return np.linalg.solve(A, np.array([p0, v0, a0, p1, v1, a1], dtype=float))


assert check("ch05.quintic", solution_quintic).passed  # the solution scores full marks

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# ## 5.3 Cost and constraints
#
# The paper's problem (Sec. V.B.2–3), with $m = 1$ target:
#
# $$J = \big\|\zeta_{t+N_p|t} - \zeta_{des}\big\|^2_{Q} + \sum_{i} \|u_{i|t}\|^2_{R_u}
#      + \sum_{i} \|\Delta u_{i|t}\|^2_{R_{du}}$$
#
# subject to the dynamics $\zeta_{i+1} = f(\zeta_i, u_i)$, rate bounds
# $\Delta a_{min} < \Delta u_i < \Delta a_{max}$ and the obstacle-avoidance constraints. The paper gives no
# weights; ours are in `RHOConfig` (printed below). What we added or changed, all visible in the code:
#
# * **input bounds** $0 \le v \le v_{max}$, $|\delta_f| \le 30°$, a heading bound $|\varphi| \le 0.6$ rad, and
#   the **road band** $l_{min} + w/2 \le y_i \le l_{max} - w/2$ on the ego's centre (the env ends the
#   episode when the centre leaves the road; the footprint's heading term is not included here);
# * $\Delta u$ bounds from the actuators: $-5$ to $+3$ m/s² of acceleration, 0.6 rad/s of steering rate;
# * a **light tracking cost** $w_{track}\sum_i \|[x_i, y_i] - f_{traj}(iT)\|^2$ of the quintic's
#   intermediate points (`w_track`; set it to (0, 0) for the paper's terminal-only cost). It keeps the
#   speed profile close to the quintic's and makes IPOPT converge in fewer iterations;
# * $N_c = N_p = 20$ (the paper names both horizons but uses them interchangeably).
#
# **How it is built.** The NLP is written once with CasADi `SX` symbols, in *rate form*: the decision
# variables of step $i$ are $\Delta u_i$ and the next state $z_{i+1} = [x, y, \varphi, v, \delta_f]$, which
# carries the input along. Then the rate bounds, input bounds, heading bound and road band are simple
# variable bounds (cheap for an interior-point solver), and every constraint touches one stage only — the
# structure the second back-end, fatrop, needs. Everything that changes from one decision to the next
# (current state, $\zeta_{des}$, $f_{traj}$, obstacle rows) is a **parameter** or a bound, so the solver
# (`expand=True`, exact Hessian) is built once and re-solved each step, warm-started from the previous
# plan shifted by the elapsed steps.

# %%
print(rho.RHOConfig.__doc__.split("|---|---|---|---|")[1].split('"""')[0])
src = inspect.getsource(rho.NLP.__init__)
print(src[src.index("        for i in range(N):"):src.index("        g = ca.vertcat(*g)")])

# %% [markdown]
# ## 5.4 Obstacles: the paper's lateral bands, at every step, for moving participants
#
# The paper's constraint keeps the ego on one side of an obstacle that overlaps it longitudinally **at the
# end of the horizon**: $y + \Delta x\,\varphi - w/2 > y_{obs,r} + w_{obs}/2$ (or the mirror image on
# the other side). We keep that form but
#
# 1. apply it at **every prediction step** $i = 1..N_p$, not only at $t + N_p$;
# 2. predict moving participants with **constant velocity** (a vehicle's lateral drift stops at the next
#    lane centre: IDM/MOBIL lane changes end there; pedestrians walk straight on);
# 3. add **longitudinal** rows: *behind* ($x_i + L/2 + (w/2)|\varphi_i| \le x_{obs,min} - m_{lon}$, car
#    following, stopping for a pedestrian) and *ahead* (after overtaking), and **safe-stop rows**: at every
#    step $i$ from which the plan stays behind a participant to the horizon's end, the car must still be
#    able to stop, braking at $b = 4$ m/s², behind the point where that participant stops if it brakes
#    at $b_o = 6$ m/s² *now* (highway-env's IDM cars brake at up to 6 m/s²):
#    $x_i + \tfrac{w}{2}|\varphi_i| + v_i^2/(2b) \le x_{obs,min}(0) + v_o|v_o|/(2 b_o) - m_{lon} - L/2$.
#    This holds for participants far beyond the 2 s reach too, as long as our stopping distance reaches
#    their stopping point. It is what keeps the loop safe: a 2 s horizon with constant-velocity
#    predictions "sees" a pedestrian standing 40 m ahead only as a bound it can reach at full speed, and a
#    leader that brakes is always predicted further ahead than it will be (see 5.4b below);
# 4. make the non-convex choice — left, right, behind or ahead — **before** the solve, per obstacle and
#    per step, from the quintic reference: the region the reference is in, kept consistent over time (no
#    jump from behind to ahead, or from left to right, without passing through a region in between), with
#    room checks against the other obstacles and the steering reach. No integer variables, no big-M.
#
# Each row is linear in $x, y$ plus a smooth $|\varphi| \approx \sqrt{\varphi^2 + \varepsilon^2}$ term
# (conservative, like the paper's $\Delta x\,\varphi$), with margins $m_{lon} = 1$ m, $m_{lat} = 0.3$ m.
# Because the choice is fixed before the solve, **a plan IPOPT reports feasible keeps the clearances**; the
# optimiser re-simulates the plan with the env's model and re-checks them against the predictions anyway.

# %%
print(rho.mode_sequence.__doc__)

# %% [markdown]
# ### 5.4b Why the safe-stop rows sit at every step: a leader braking to a stop
#
# The plan predicts every participant at constant velocity. The simplest safety row asks for one thing at
# the horizon's end: that the ego could still stop behind the leader's *predicted* position there, and only
# for participants inside the 2 s reach (`safe_stop='terminal'` with the leader assumed to brake no harder than the ego: `TERMINAL_STOP` below).
# That row trusts the prediction, and a braking leader breaks it: the prediction keeps promising room that
# the leader is taking away. `safe_stop='every_step'` puts a row at every prediction step instead, against
# the leader's **worst-case stopping point** (where it would stand if it braked at $b$ from now on), so the
# plan keeps a gap that is safe whatever the leader does next.
# `rho.braking_leader` isolates the situation without the env: we follow a car at 12 m/s, it brakes to
# a stop 1 s later, and the RHO, which always predicts it at constant velocity, re-plans every 0.5 s.

# %%
# one safe-stop row at the horizon's end, the leader assumed to brake no harder than the ego, brake to the nearest lane
TERMINAL_STOP = {"safe_stop": "terminal", "obstacle_decel_mps2": None, "fallback_lateral": "nearest"}
fig, axs = plt.subplots(1, 2, figsize=(11, 3.2))
for decel, ls in ((3.0, "-"), (6.0, "--")):
    for name, cfg, col in (("safe_stop='every_step'", None, "C0"),
                           ("safe_stop='terminal'", TERMINAL_STOP, "C3")):
        res = rho.braking_leader(cfg, leader_decel_mps2=decel, gap_m=25.0)
        lab = f"{name}, leader brakes {decel:g} m/s²"
        axs[0].plot(res["t_s"], res["gap_m"], ls=ls, color=col, label=lab)
        axs[1].plot(res["t_s"], res["ego_v_mps"], ls=ls, color=col, label=lab)
        print(f"{lab}: min bumper gap {res['min_gap_m']:.2f} m; statuses {dict(Counter(res['status']))}")
axs[0].axhline(0.0, color="k", lw=0.8)
axs[0].set_ylim(-15, 25)
axs[0].set_xlabel("t (s)"); axs[0].set_ylabel("bumper gap (m; < 0: collision)")
axs[1].set_xlabel("t (s)"); axs[1].set_ylabel("ego speed (m/s)"); axs[1].legend(fontsize=7)
plt.tight_layout()
plt.show()

# %% [markdown]
# With the terminal row the gap goes negative for either braking rate: the constant-velocity prediction
# keeps promising room that the braking leader takes away, and when the NLP finally turns infeasible the
# emergency brake starts too late. With the rows at every step, against the leader's worst-case stopping
# point, the ego brakes early and ends at the 1 m margin. The same change has two companions
# (`RHOConfig` documents all three): a lane change may only end *in front of* a car behind in the target
# lane if that car, braking at $b$, could stop behind where we stop braking at 5 m/s²; and the emergency
# brake keeps its lateral position (or goes back) when steering to the nearest lane centre would hit a
# car beside it (`fallback_lateral='clearest'`). Switch to `'terminal'` to see the failure in the
# closed loop; the price of the rows at every step is a longer gap to the car ahead, which the plan keeps
# whether or not that car brakes.

# %% [markdown]
# One call of the optimiser, drawn: a slow car 12 m ahead in our lane, a car just behind us in the left
# lane, a pedestrian stepping in from the right kerb, and a target in the left lane at 14 m/s. The left
# lane is not free (the car there is level with us), and the status line under the figure says what the
# optimiser did with it: its pre-check finds no plan to that target that keeps the clearances, so the
# fallback ladder (5.5) answers with the emergency brake, behind the slow car and behind the
# pedestrian's predicted path, without an NLP iteration. Boxes show the predicted footprints every 0.5 s
# (lighter = later), the dashed line the quintic reference, the thick line the plan.

# %%
demo = Scene(0.0, EgoView(20.0, 4.0, 0.0, 11.0), (
    Participant("vehicle", 1, 32.0, 4.0, 5.0, 2.0, 0.0, 6.0),
    Participant("vehicle", 2, 16.0, 0.0, 5.0, 2.0, 0.0, 11.0),
    Participant("pedestrian", 3, 48.0, 10.5, 0.6, 0.6, -math.pi / 2, 1.4)), **LANES)
opt = rho.RecedingHorizonOptimizer()
plan = opt.solve(demo, 14.0, 0.0)
print(f"status {plan.status} ({plan.solver_status}), {plan.iterations} iterations, {plan.solve_time_ms:.1f} ms")
print("binding constraints:", plan.active, f"| smallest gap {plan.min_clearance_m:.2f} m")
names = {1: "slow car", 2: "left car", 3: "pedestrian"}
for pid, m in zip(plan.obstacle_ids, plan.modes):
    if pid >= 0:
        print(f"  {names[int(pid)]:10s} rows per step:", "".join(rho.MODE_NAMES[int(c)][0] if c else "." for c in m))


def draw_plan(ax, scene, plan, every=5):
    road(ax, scene.ego.x - 10, scene.ego.x + 60)
    for s, pid in enumerate(plan.obstacle_ids):
        if pid < 0:
            continue
        for k in range(every - 1, len(plan.states) - 1, every):
            x0, x1, y0, y1 = plan.obstacle_boxes[s, k]
            ax.add_patch(Rectangle((x0 + scene.ego.x, y0), x1 - x0, y1 - y0, color="tab:red",
                                   alpha=0.15 + 0.6 * (1 - k / len(plan.states))))
    for p in scene.participants:
        bev.draw_box(ax, p.x, p.y, p.length, p.width, p.heading, fill=False, ec=COLORS[p.kind], lw=1.2)
    e = scene.ego
    bev.draw_box(ax, e.x, e.y, e.length, e.width, e.heading, fill=False, ec=COLORS["ego"])
    if plan.reference is not None:  # an emergency brake has no reference
        ax.plot(plan.reference.x, plan.reference.y, "--", color="0.4", label="quintic reference f_traj")
    ax.plot(plan.states[:, 0], plan.states[:, 1], "-", color=COLORS["ego"], lw=2.5, label="planned trajectory")
    xe, ye, pe = plan.states[-1]
    bev.draw_box(ax, xe, ye, e.length, e.width, pe, fill=False, ec=COLORS["ego"], ls=":")
    ax.legend(loc="lower right", fontsize=8)


fig, ax = plt.subplots(figsize=(12, 3.6))
draw_plan(ax, demo, plan)
ax.set_title("one RHO solve: predictions (red, every 0.5 s), reference and plan")
plt.show()

# %% [markdown]
# ## 5.5 When there is no safe plan: the fallback ladder
#
# The optimiser **never raises**. If the NLP for the requested target fails (infeasible, or IPOPT stops at
# its iteration cap, or the plan does not pass the clearance check), it tries, in order:
#
# 1. the same NLP with the **nearest lane centre** as the target (abort the manoeuvre) → `fallback_lane_keep`;
# 2. the **previous plan, shifted** by the elapsed steps, if it still keeps the clearances against the new
#    predictions → `fallback_shifted`;
# 3. a **lane-keeping emergency brake** (full deceleration, steer back to the nearest lane centre within the
#    steer-rate limit) → `fallback_brake`.
#
# A cheap necessary condition skips the solver when a "behind" row cannot be met by any admissible speed
# profile (`infeasible_precheck`). The result says what happened (`status`, `solver_status`, `success`,
# `fallback`, `safe`). Two examples: a box dropped 3 m in front of the bumper at 15 m/s, and a target
# that asks to accelerate into the left lane while we follow a car 1 m behind its bumper — the optimiser
# declines and keeps following.

# %%
wall = Scene(0.0, EgoView(20.0, 4.0, 0.0, 15.0), (Participant("obstacle", 1, 27.5, 4.0, 4.0, 2.0, 0.0, 0.0),), **LANES)
p_wall = opt.solve(wall, 15.0, 4.0)
opt.reset()
close = Scene(8.4, EgoView(184.3, 7.9, 0.0, 6.0), (Participant("vehicle", 1, 190.3, 8.0, 5, 2, 0.0, 6.0),), **LANES)
p_sq = opt.solve(close, 16.0, 3.56)
opt.reset()
for name, p in (("box 3 m ahead", p_wall), ("close behind", p_sq)):
    print(f"{name:14s} status={p.status:18s} success={p.success} fallback={p.fallback} safe={p.safe}  "
          f"solver: {p.solver_status[:90]}")
print("emergency-brake speeds (m/s):", np.round(p_wall.controls[:8, 0], 2))
print("never raises:", opt.solve(wall, float("nan"), None).status, "/", opt.solve(None, 1.0, 1.0).status)

# %% [markdown]
# ### 5.5b Between two decisions: the re-check, and the car two lanes over
#
# The SAC of chapter 3 decides every 0.5 s, and a decision runs five 0.1 s sim steps. Run **open loop**,
# the first five rows of one plan would drive the whole decision on constant-velocity predictions made at
# its start. Two things break that during a lane change, the manoeuvre that takes longest to undo:
#
# * a car starts to brake or to change lanes *inside* the 0.5 s, and the ego would notice only at the
#   next decision, when no plan and no emergency brake may avoid it any more;
# * a car **two lanes away**, level with the ego, moves into the middle lane at the moment the ego does.
#   MOBIL, highway-env's lane-change rule, checks the car behind it in the lane it enters, and the ego
#   counts as being in that lane only once its centre has crossed the lane line, so neither car yields.
#
# Two `RHOConfig` fields answer them, both on by default:
#
# * `recheck=True`: before each later sim step of a decision, the wrapper checks the rest of the current
#   plan against the scene of that moment (`RecedingHorizonOptimizer.plan_still_safe`: one rollout and
#   one clearance check, no solve). If the plan no longer keeps the clearances, the wrapper solves again
#   for the same target. `info["decision"].rho_replans` (a `mixing.Decision`) counts these re-solves. This is what "receding horizon"
#   means at the sim's 10 Hz, while the policy still decides at 2 Hz. How often it fires is in chapter 6's
#   table ("RHO re-solves between decisions"): for the shipped proposed and RL+RHO policies well under
#   once per decision, the rate at which a plan made 0.1–0.4 s earlier is no longer safe.
#   Switch it off (`recheck=False`) to measure what those re-solves prevent, or to time the optimiser
#   alone.
# * `merge_guard_mps`: a car two or more lanes from the ego and within 20 m along the road is
#   predicted as if it might start a lane change towards the ego at any moment. Its box grows towards the
#   ego at `merge_guard_mps`, so a plan does not enter the lane between them while the car is alongside.
#   How far the box may grow is `merge_guard_cap`. With `"centre"` it stops at the middle lane's centre
#   plus the car's half width (y = 5 m below): the plan may still put a wheel into the middle lane, and
#   an ego that leans in with sideways speed just as the far car starts its own lane change cannot take
#   it back. The default, `"boundary"` at 4 m/s, grows the box up to the edge of the ego's own lane
#   (y = 6 m): the ego stays in its lane while such a car is alongside. `merge_guard_mps=0` turns the
#   guard off, for a reader who wants to see the MOBIL conflict happen.
#
# Below, the ego in the right lane (y = 8 m) asks for the middle lane while a car in the left lane
# (y = 0 m) is level with it: without the guard the plan goes, with the guard capped at the centre it leans in, with
# the default it waits.

# %%
far = Scene(0.0, EgoView(20.0, 8.0, 0.0, 10.0), (Participant("vehicle", 1, 21.0, 0.0, 5.0, 2.0, 0.0, 9.0),), **LANES)
guards = (("off", dict(merge_guard_mps=0.0)), ("to the next centre", dict(merge_guard_mps=2.0, merge_guard_cap="centre")),
          ("default", {}))
fig, axs = plt.subplots(1, 3, figsize=(15, 3.2), sharey=True)
for ax, (name, kw) in zip(axs, guards):
    g_cfg = rho.RHOConfig(**kw)
    p_g = rho.RecedingHorizonOptimizer(g_cfg).solve(far, 10.0, 4.0)
    draw_plan(ax, far, p_g)
    label = f"guard {name} ({g_cfg.merge_guard_mps:g} m/s, cap {g_cfg.merge_guard_cap!r})"
    ax.set_title(f"{label}: {p_g.status}, y at 2 s = {p_g.states[-1, 1]:.2f} m", fontsize=8)
    print(f"{label}: {p_g.status}, lowest y of the plan {p_g.states[:, 1].min():.2f} m "
          f"(lowest edge of the ego {p_g.states[:, 1].min() - far.ego.width / 2:.2f} m; the middle lane ends at y = "
          f"{LANES['lane_centers'][1] + LANES['lane_width'] / 2:g} m)")
plt.tight_layout()
plt.show()

# %% [markdown]
# ### 5.5c A pedestrian who reaches the lane after the horizon
#
# The plan looks 2 s ahead. At 15 m/s the ego needs about 3.7 s (28 m) to stop at the safe-stop rows'
# b = 4 m/s². A pedestrian who is still walking towards the ego's lane and gets there only after 2 s is in
# no prediction step's path, so no row stops the plan. When it finally is, the ego is closer than its
# stopping distance, and the only plan left is an emergency brake that ends in the pedestrian's path.
#
# This section and the next use the **constant-velocity** prediction of pedestrians
# (`rho.CONSTANT_VELOCITY`, the RHO the shipped policies were trained with); 5.5e replaces it with
# reachable sets. `pedestrian_lookahead="stopping"` (the default) predicts a **walking pedestrian** to
# the ego's stopping time τ = v/b. Its box at step i covers its straight path from t_i to t_i + τ. A
# pedestrian who will be in the ego's lane before the ego could stop is then treated as ahead in the lane
# now: the plan gets behind rows and safe-stop rows for it and slows while it still can. As the ego slows,
# τ shrinks, and once the pedestrian has crossed the lane its box has moved on. `"horizon"` keeps each
# pedestrian at its position at t_i only, the paper's reading of a 2 s horizon; switch to it to see the
# late brake below. Cars are not swept: their lateral moves end at a
# lane centre, and the merge guard above covers the ones two lanes away. This is our addition; the paper
# says nothing about pedestrians beyond its horizon.
#
# Below, the ego at 14.8 m/s in the middle lane and a pedestrian 35 m ahead walking into the lane at
# 1.35 m/s. Its box reaches the ego's band after about 2.7 s. The ego's front would be level with it a
# fraction of a second earlier.

# %%
ped_sc = Scene(0.0, EgoView(20.0, 4.0, 0.0, 14.8), (Participant("pedestrian", 1, 55.0, 9.0, 0.6, 0.6, -np.pi / 2, 1.35),),
               **LANES)


def compare_lookaheads(sc, looks, v_f, d_f, detail):
    """Solve scene ``sc`` for target [v_f, d_f] once per pedestrian_lookahead in ``looks``; draw and print."""
    fig, axs = plt.subplots(1, len(looks), figsize=(12, 3.2), sharey=True)
    for ax, look in zip(axs, looks):
        plan = rho.RecedingHorizonOptimizer(rho.RHOConfig(pedestrian_lookahead=look, **rho.CONSTANT_VELOCITY)).solve(sc, v_f, d_f)
        draw_plan(ax, sc, plan)
        ax.set_title(f"pedestrian_lookahead={look!r}: {plan.status}, v at 2 s = {plan.controls[-1, 0]:.1f} m/s", fontsize=8)
        print(f"{look:9s}: {plan.status}, speed at 2 s {plan.controls[-1, 0]:.2f} m/s, {detail(plan)}")
    plt.tight_layout()
    plt.show()


compare_lookaheads(ped_sc, ("horizon", "stopping"), 14.8, 4.0,
                   lambda plan: f"behind rows for the pedestrian: {bool((plan.modes == rho.BEHIND).any())}")

# %% [markdown]
# ### 5.5d Passing in front of a pedestrian, or yielding
#
# The stopping-time sweep of 5.5c still lets the plan pass in front of a pedestrian whose path reaches
# the ego's lane later than the horizon plus the stopping time. That is sound while the ego is fast. But
# it slows for the pedestrian, and then τ shrinks while the time it needs to get past grows. The ego can
# then slow for a pedestrian walking towards its lane, move on to pass in front of it, find no plan any
# more and brake to a stop in the pedestrian's path; the pedestrian walks into it. (Our pedestrians walk
# on; they do not stop for a car standing in their way.) In the gated variant, where every touch counts,
# that is how an RHO policy collides with a pedestrian. The book's calibrated variant counts only the
# contacts the ego drives into (chapter 1), so there a stop in a pedestrian's path is no collision, but
# it is still a plan that a driving test would fail.
#
# `pedestrian_lookahead="yield"` keeps the sweep and adds one rule, the one a driving test
# asks for: a walking pedestrian the ego can still stop for also blocks **the rest of its path** to the
# road edge it walks towards, at every step. "Can still stop" means its near side is more than
# v²/(2b) + `margin_lon_m` ahead of the ego's front (b = 4 m/s², as in the safe-stop rows). The plan can
# no longer pass in front of it. It can stop before its path, or pass behind it where it has already
# walked. A nearer pedestrian keeps the plain sweep. A wall the ego cannot stop before would leave braking
# into the pedestrian's path as the only plan; it is the dilemma zone of a traffic light: stop if you
# can, else go on. A gated pedestrian starts only while every car could still stop for her (chapter 1),
# so the rule applies from the moment she starts; a close step-out of the calibrated variant starts
# inside the stopping distance of a fast ego, and the rule leaves her to the plain sweep.
#
# `"yield"` is an **option**, not the default. The RHO is part of the environment SAC learns in, and the
# shipped RHO policies were trained with `"stopping"`; they are evaluated with the RHO they were trained
# with, and for them the rule is an ablation (the lines below). The table's BC+RHO line, which the claims
# of chapter 6 compare against, drives with the same RHO as the shipped learned policies
# (`train_config.book_rho`).
#
# Below: the ego at 7.7 m/s and a pedestrian 13 m ahead, two lanes over, walking towards the ego's lane
# at 1.2 m/s.

# %%
yield_sc = Scene(0.0, EgoView(20.0, 0.0, 0.0, 7.7), (Participant("pedestrian", 1, 33.0, 7.0, 0.6, 0.6, -np.pi / 2, 1.2),),
                 **LANES)
compare_lookaheads(yield_sc, ("stopping", "yield"), 19.0, 0.0,
                   lambda plan: f"ego front at 2 s {plan.states[-1, 0] + 2.5 - 33.0:+.1f} m from the pedestrian's centre")

# %% [markdown]
# What the rule does to the same policies: `python -m selfevo_lite rho-ablation` drives the table's
# episodes of the shipped policies twice, once with the RHO they were trained with and once with the
# yield rule; neither the policies nor the episodes change between the two runs. Each pair of lines below
# is one such comparison:
#
# * `proposed_200k_*`, `rl_rho_200k_*`: the shipped proposed and RL+RHO policies (200k decisions each,
#   100 episodes per training seed), driven with the RHO they were trained with (`trained_rho`, the
#   table's numbers), with the yield rule (`ped_yield`) and with `standstill_cold_start` on
#   (`standstill_cold`: a standing plan no longer warm-starts the next solve; chapter 6's stalled runs).
# * `bc_rho_ped_stopping`, `bc_rho_ped_yield`: BC+RHO (100 episodes), which has nothing to train, with
#   the default RHO (the table's evaluation, `eval_bc_rho.json`) and with the yield rule.
# * `calibrated_bc_rho_nohistory` sits beside them: the table's BC+RHO on 300 episodes, which chapters
#   1, 2 and 6 use; it is not a comparison of the RHO.

# %%
abl = {f.stem: f for f in sorted((paths.RESULTS / "ablation").glob("*.json"))}
if abl and (paths.RESULTS / "eval_bc_rho.json").exists():
    abl["bc_rho_ped_stopping"] = paths.RESULTS / "eval_bc_rho.json"  # the default RHO: the table's BC+RHO
for name, f in sorted(abl.items()):
    r = json.loads(f.read_text())
    n = r["episodes_total"]
    print(f"{name:32s} {n} episodes: {round(r['collision_rate'] * n)} collisions, success {r['success_rate']:.1%}, "
          f"speed {r['avg_speed']['mean']:.2f} m/s, return {r['cumulative_reward']['mean']:.1f}, "
          + ("no RHO" if r["rho_fallback_rate"] is None else f"fallback rate {r['rho_fallback_rate']:.1%}"))
if not abl:
    print("no ablation results shipped (data/results/ablation/): run python -m selfevo_lite rho-ablation")

# %% [markdown]
# In the book's scenario the rule removes no collision. Every collision of the shipped policies there
# but one is a close step-out: a pedestrian who steps out when the ego, at its speed, can no longer stop
# before her path (the one: a car that cut into an RL+RHO ego as it stood braking, which no pedestrian
# rule touches). The rule acts only on pedestrians the ego can still stop for, so it cannot prevent
# those: the learned policies collide no less often with it than without (the `*_ped_yield` lines
# against the `*_trained_rho` ones: a few more with it, inside the Wilson intervals of both), and every
# collided episode of the table collides again with it (the `pedestrian_lookahead=yield` variant of
# `data/results/crash_rerun_<method>.json`, on the RHO the policies were trained with). BC+RHO, which never
# collides, only pays the rule's price, a little speed. That is why the runs of chapter 6 keep the
# default (`"stopping"`): in the scenario they are trained in, the rule has a price and no benefit.
# Avoiding a close step-out takes a lower speed near a kerb where someone waits, which is for the policy
# to learn.
#
# Every addition of this section has such a price, because each is
# conservative: the merge guard makes a lane change wait while a car two lanes over is alongside,
# although most such cars never move, and the stopping-time sweep slows the ego for pedestrians who
# would have cleared the lane in time.

# %% [markdown]
# ### 5.5e A safety layer that keeps the promise: what a pedestrian can reach
#
# Everything above predicts a pedestrian at constant velocity, and a pedestrian who stands at the kerb
# at velocity zero: she never enters a row until she walks. The RHO sees her the first 0.1 s after she
# starts, and at 15–20 m/s, 20–30 m away, no brake stops the car in time (chapter 6 replays the table's
# collisions). The paper states no prediction model at all; its promise that the RHO "ensures safety"
# can only hold for a prediction that covers what the pedestrians may do. So the RHO's default predicts
# each pedestrian by **what she can reach** (reachable occupancy, as in SPOT, Koschi et al. 2018, and the
# fail-safe planning of Pek et al. 2020), under a pedestrian model stated as an **assumption**, in the
# manner of RSS's "reasonable worst case" (Shalev-Shwartz et al. 2017):
#
# ```{admonition} Assumption (the pedestrian model of the RHO)
# **A1** A pedestrian walks at no more than $v_p$ = `pedestrian_speed_max_mps` = 2 m/s, in any direction,
# and may start, stop or turn at any moment. **A2** One who stands at the kerb does not step out while the
# ego's front is within $D$ = `pedestrian_no_step_out_m` = 15 m of her. Both are the scenario's own
# pedestrian model (chapter 1: walking speeds up to 2 m/s, no step-out closer than $d_{min}$ = 15 m), not
# values tuned on evaluation episodes. The RHO guarantees nothing about a pedestrian outside them.
# ```
#
# Under A1–A2 a pedestrian ahead of the ego's centre who walks, who is on the road, or who stands at the
# kerb with the ego's front more than D away, occupies at prediction step $i$ a box grown by
# $v_p t_i$ along the road and by $v_p (t_i + \tau)$ across it, $\tau = v/b$ the ego's time to stop: the
# plan gets behind rows and safe-stop rows for her as soon as she could be in its band before it could
# stop. The safe-stop rows add her walk while the ego brakes ($v_p v_i / b$). One who stands at the kerb
# with the ego's front within D is predicted standing (A2). `pedestrian_prediction="constant_velocity"`
# keeps the prediction above as a named option; `rho.CONSTANT_VELOCITY` is the whole RHO the shipped
# policies were trained with.
#
# **The safe approach speed.** While the gap $g$ from the ego's front to a kerb pedestrian's near side
# exceeds D she may step out now, so braking at $b$ from now must stop the ego before the point she can
# reach while it brakes (one 0.1 s re-planning step $T$ included), with the margin $m$:
#
# $$\frac{v^2}{2b} + v_p\left(\frac{v}{b} + T\right) + m \le g
# \quad\Longrightarrow\quad v_{safe}(g) = -v_p + \sqrt{v_p^2 + 2b\,(g - m - v_p T)} .$$
#
# At $g = D$ this is the speed at which the ego may pass her: within D, A2 says she stays, and the ego may
# speed up again. With b = 4 m/s², m = 1 m and D = 15 m it is about 8.7 m/s; a smaller D asks for less
# speed past every kerb pedestrian. `rho.pedestrian_model.safe_approach_speed` computes it; below, the
# bound for several D against the speed of the RHO driving towards a kerb pedestrian on an empty road
# (target 20 m/s), once per D.

# %%
def kerb_approach(cfg, steps=110, ego_y=0.0, x_ped=80.0):
    """The RHO alone (no env) at 20 m/s towards a pedestrian standing at the left kerb: (gap m, speed m/s)."""
    opt = rho.RecedingHorizonOptimizer(cfg)
    x, y, phi, v, d, rows = 0.0, ego_y, 0.0, 20.0, 0.0, []
    for k in range(steps):
        sc = Scene(0.1 * k, EgoView(x, y, phi, v, d), (Participant("pedestrian", 1, x_ped, -3.5, 0.6, 0.6, np.pi / 2, 0.0),),
                   **LANES)
        v, d = (float(u) for u in opt.solve(sc, 20.0, ego_y).controls[0])
        x, y, phi = rho.bicycle_step(np.array([x, y, phi]), np.array([v, d]))
        rows.append((x_ped - 0.3 - (x + 2.5), v))
    return np.array(rows)


fig, ax = plt.subplots(figsize=(9, 4))
gaps = np.linspace(0.0, 60.0, 241)
for k, D in enumerate((0.0, 5.0, 10.0, 15.0, 20.0)):
    cfg = rho.RHOConfig(pedestrian_no_step_out_m=D)
    bound = np.where(gaps > D, safe_approach_speed(np.maximum(gaps, D), cfg), np.nan)
    col = plt.cm.viridis(k / 4)
    ax.plot(gaps, bound, color=col, lw=1.2, label=f"D = {D:.0f} m: $v_{{safe}}(g)$, pass at {safe_approach_speed(D, cfg):.1f} m/s")
    run = kerb_approach(cfg, steps=paths.scale(110, 60))
    ax.plot(run[:, 0], run[:, 1], ".", ms=2.5, color=col)
    print(f"D = {D:4.1f} m: v_safe(D) = {safe_approach_speed(D, cfg):5.2f} m/s; the RHO at the first gap ≤ D + 1 m: "
          f"{run[run[:, 0] <= D + 1.0][0, 1] if (run[:, 0] <= D + 1.0).any() else float('nan'):5.2f} m/s")
cv = kerb_approach(rho.RHOConfig(**rho.CONSTANT_VELOCITY), steps=paths.scale(60, 30))
ax.plot(cv[:, 0], cv[:, 1], "x", ms=3, color="0.5", label="constant-velocity prediction (any D)")
ax.set_xlim(60, -10)
ax.set_xlabel("gap: ego front to her near side (m), the ego drives to the right")
ax.set_ylabel("speed (m/s)")
ax.set_title("The speed the RHO allows towards a pedestrian standing at the kerb next to its lane\n"
             "(lines: the stopping condition; dots: the RHO in closed loop, one run per D)", fontsize=9)
ax.legend(fontsize=7, loc="lower left")
plt.tight_layout()
plt.show()

# %% [markdown]
# The dots follow the bound: the plan slows just enough that at every gap beyond D a brake from now would
# stop it before where she could get, passes her at about $v_{safe}(D)$ and speeds up once the ego is
# within D. With D = 0 she may step out until the ego has passed: $v_{safe}(0) = 0$, and the ego stops
# short of every pedestrian who waits at the kerb (the sensitivity of "Outside the model" shows what
# that does to arrivals). The grey crosses are the constant-velocity prediction: 20 m/s past her.
#
# **The emergency brake, verified.** When no plan keeps the clearances, the fallback ladder ends in an
# emergency brake with one of three lateral targets: the nearest lane centre, the current y, the
# second-nearest centre. Each candidate is now re-simulated and checked against the same sets
# (`fallback_lateral="verified"`): the first that keeps every clearance is applied, and when none does the
# brake holds its lateral position. The previous rule (`"clearest"`) took the candidate with the largest
# gap, and in two of the table's collisions that steered the braking car towards a pedestrian walking out
# of the kerb. Below, an ego half-way through a lane change at 19 m/s and a pedestrian walking out of the
# left kerb 30 m ahead: no candidate keeps the clearances.

# %%
half_way = Scene(0.0, EgoView(20.0, 1.9, 0.12, 19.0, 0.02), (Participant("pedestrian", 1, 52.5, -1.2, 0.6, 0.6, np.pi / 2, 1.35),),
                 **LANES)
fig, axs = plt.subplots(1, 2, figsize=(12, 3.2), sharey=True)
for ax, lat in zip(axs, ("clearest", "verified")):
    opt = rho.RecedingHorizonOptimizer(rho.RHOConfig(fallback_lateral=lat))
    plan = opt._fallback(half_way, np.array([19.0, 4.0]), None, "no plan", False, 0.0, 0, 0.0, None)
    draw_plan(ax, half_way, plan)
    ax.set_title(f"fallback_lateral={lat!r}: {plan.status}, keeps the sets: {plan.safe}; "
                 f"y {half_way.ego.y:.1f} → {plan.states[-1, 1]:.1f} m", fontsize=8)
plt.tight_layout()
plt.show()

# %% [markdown]
# **The guarantee, tested.** Inside the model the layer should never hit a pedestrian, whatever the policy
# asks for. Three tests, all of them in `tests/test_rho_reachable.py`: property tests (`hypothesis`) over
# random scenes in the model (no plan the RHO applies enters a reachable set, and the RHO never raises);
# random target sequences in the `adversarial` env variant, in which **every** pedestrian waits at the kerb
# next to the ego's lane and steps out at the worst moment the model allows (the last 0.1 s step before
# the ego's front comes within D of her, at 2 m/s); and the four table episodes in which the previous
# emergency brake steered towards her, replayed. Then the shipped policies, not retrained, with the layer
# (files under `data/results/`, commands in `data/MANIFEST`): the table's collided episodes driven again
# (`crash-rerun`), the table's 300 episodes per method (`rho-ablation ... --tag reachable`, and BC+RHO's
# 300 with `evaluate --rho`), the adversarial env and fresh episodes.

# %%
def rate_line(name, f, train_seed=None, first=None):
    """Print the collisions (Wilson 95 % interval), arrivals, stalls (neither: the time limit) and mean speed
    of the episodes in result file ``f`` (only the first ``first`` of ``train_seed`` if given)."""
    recs = [e for e in json.loads(f.read_text())["episode_records"] if train_seed in (None, e["train_seed"])][:first]
    n, k = len(recs), sum(e["crashed"] for e in recs)
    arrived = sum(e["arrived"] for e in recs)
    lo, hi = stats.wilson(k, n)
    print(f"{name:44s} {n:3d} episodes: {k:2d} collisions ({100 * lo:.1f}–{100 * hi:.1f} %), "
          f"arrived {arrived / n:6.1%}, stalled {n - k - arrived:2d}, speed {np.mean([e['avg_speed'] for e in recs]):.2f} m/s")


for method in ("proposed", "rl_rho"):
    cr = json.loads((paths.RESULTS / f"crash_rerun_{method}.json").read_text())
    print(f"the {len(cr['episodes'])} collided table episodes of the shipped {method} policies, driven again:")
    for v in cr["variants"]:
        name = ("the RHO they were trained with" if v["rho"] is None else
                "the defaults (reachable sets, verified brake)" if v["rho"] == {} else
                " ".join(f"{a}={b}" for a, b in v["rho"].items()))
        print(f"  {name:96s} {v['crashed']:2d} collide, {v['arrived']:2d} arrive")
    print()
R = paths.RESULTS
for name, f in (("proposed, trained RHO (the table)", R / "ablation" / "proposed_200k_trained_rho.json"),
                ("proposed, reachable sets", R / "ablation" / "proposed_200k_reachable.json"),
                ("proposed, reachable sets, fresh seeds", R / "ablation" / "proposed_fresh_reachable.json"),
                ("RL+RHO, trained RHO (the table)", R / "ablation" / "rl_rho_200k_trained_rho.json"),
                ("RL+RHO, reachable sets", R / "ablation" / "rl_rho_200k_reachable.json"),
                ("BC+RHO, constant velocity (the table)", R / "ablation" / "calibrated_bc_rho_nohistory.json"),
                ("BC+RHO, reachable sets", R / "ablation" / "bc_rho_reachable.json"),
                ("adversarial: proposed, trained RHO", R / "adversarial" / "proposed_trained_rho.json"),
                ("adversarial: proposed, reachable sets", R / "adversarial" / "proposed_reachable.json"),
                ("adversarial: RL+RHO, reachable sets", R / "adversarial" / "rl_rho_reachable.json"),
                ("adversarial: BC+RHO, reachable sets", R / "adversarial" / "bc_rho_reachable.json")):
    rate_line(name, f)


def mean_speed(f):
    return np.mean([e["avg_speed"] for e in json.loads(f.read_text())["episode_records"]])


print()
for name, before, after in (("proposed", "proposed_200k_trained_rho", "proposed_200k_reachable"),
                            ("RL+RHO", "rl_rho_200k_trained_rho", "rl_rho_200k_reachable"),
                            ("BC+RHO", "calibrated_bc_rho_nohistory", "bc_rho_reachable")):
    v0, v1 = mean_speed(R / "ablation" / f"{before}.json"), mean_speed(R / "ablation" / f"{after}.json")
    print(f"the layer's price in speed, {name:8s}: {v0:5.2f} → {v1:5.2f} m/s ({100 * (v1 / v0 - 1):+.0f} %)")

# %% [markdown]
# **What the lines say.** With the layer no RHO method hits a pedestrian in the table's episodes, on the
# fresh ones or in the adversarial variant, where the RHO the policies were trained with does; every one
# of the table's collided episodes arrives when it is driven again. The layer is the only change: the
# policies, the pedestrians, the counting and the seeds are the table's. The price is speed. The policies
# were trained with the constant-velocity RHO and ask for the speeds they learned there; the layer holds
# them to $v_{safe}$ past every kerb pedestrian of the figure above, and a policy that was never trained
# with it does not know which lane or which moment keeps that price low. The proposed method stays
# faster than BC+RHO with the layer, as without it. A policy trained under the layer could learn that
# price (the paper's own argument for a learner above a safe basic model); the shipped policies have not
# been retrained, and the time limit's stalls are listed with the collisions above.
#
# **Outside the model.** The guarantee is exactly as good as A1–A2. A pedestrian who steps out closer than
# D, or walks faster than $v_p$, is outside it, and so are the cars (the RHO predicts them at constant
# velocity with the merge guard, 5.5b; a car that brakes harder than `obstacle_decel_mps2` or cuts in
# is not covered). The sensitivity below drives the shipped proposed policy of training seed 0 over the
# table's first episodes with other D and $v_p$ (`evaluate --policy data/runs/proposed/0/policy.pt --episodes
# 30 --rho pedestrian_no_step_out_m=... pedestrian_speed_max_mps=...`). That many episodes are enough to
# see the speed cost and whether collisions come back, not to separate small rates (the cell prints
# how far 0 collisions in them bound the rate). The first row is the same policy's same episodes out of
# the 300 above, with the defaults D = 15 m and $v_p$ = 2 m/s. A D above the scenario's 15 m assumes more
# than its pedestrians keep to; a smaller D or a larger $v_p$ costs speed.

# %%
def model_of(f):
    """(D m, v_p m/s) of the RHO an evaluation file drove with (its first policy's recorded RHOConfig)."""
    r = json.loads(f.read_text())["per_seed"][0]["rho"]
    return float(r["pedestrian_no_step_out_m"]), float(r["pedestrian_speed_max_mps"])


sens = sorted((R / "ablation" / "sensitivity").glob("proposed_s0_*.json"), key=model_of)
S0 = json.loads(sens[0].read_text())["episodes_total"]
print(f"{S0} episodes per row: 0 collisions in {S0} bound the rate below {100 * stats.wilson(0, S0)[1]:.1f} % (Wilson 95 %)")
rate_line("seed 0, D = 15 m, v_p = 2.0 m/s (the defaults)", R / "ablation" / "proposed_200k_reachable.json",
          train_seed=0, first=S0)
for f in sens:
    D, v_p = model_of(f)
    rate_line(f"seed 0, D = {D:.0f} m, v_p = {v_p:.1f} m/s", f)

# %% [markdown]
# ## 5.6 Closed loop: the RHO driving the chapter-1 environment
#
# `rho.drive(env, target_fn, steps, seed)` runs the loop: scene → target → (η snap) → plan → the env
# applies the first `decision_steps` controls (here 1, i.e. 10 decisions per second). Until the basic model
# and the SAC agent drive it (chapters 2–3: that is BC+RHO), the target comes from `gap_target`, a simple
# stand-in policy (cruise at 0.8·v_max, move to a neighbouring lane whose gap ahead is 15 m longer). The
# wrapper of chapter 3 calls the same `RecedingHorizonOptimizer.solve` every step.

# %%
STEPS = paths.scale(450, 120)
recorded = []


def recording_target(sc):
    v_f, d_f = rho.gap_target(sc)
    recorded.append((sc, v_f, d_f))
    return v_f, d_f


# the default (gated) env with one decision per 0.1 s step: the optimiser alone, not chapter 6's protocol
env = MixedTrafficEnv({"vehicles_count": 14, "pedestrians_count": 4, "pedestrian_start_window_s": (0.0, 15.0)})
loop_opt = rho.RecedingHorizonOptimizer()
log = rho.drive(env, recording_target, steps=STEPS, seed=11, optimizer=loop_opt, keep_plans=True)
print(f"{len(log['x'])} decisions, {log['episodes']} finished episodes, crashes {log['crashes']}, "
      f"arrivals {log['arrivals']}, {log['steps_per_s']:.0f} decisions/s (env + RHO, one thread)")
print("statuses:", {s: int(np.sum(log["status"] == s)) for s in np.unique(log["status"])})
print(f"RHO solve time: median {np.median(log['solve_ms']):.2f} ms, p99 {np.percentile(log['solve_ms'], 99):.2f} ms")

# %%
ep0 = log["episode"] == 0
fig, axs = plt.subplots(4, 1, figsize=(12, 10), sharex=True)
road(axs[0], float(log["x"][ep0].min()), float(log["x"][ep0].max()))
axs[0].scatter(log["x"][ep0], log["y"][ep0], c=log["speed"][ep0], s=4, cmap="viridis")
axs[0].plot(log["x"][ep0], log["d_target"][ep0], color="tab:orange", lw=0.8, label="target d_f")
axs[0].set_xlabel(""); axs[0].legend(fontsize=8)
axs[0].set_title("episode 0: path coloured by speed")
axs[1].plot(log["x"][ep0], log["speed"][ep0], label="speed"); axs[1].plot(log["x"][ep0], log["v_f"][ep0], "--", label="v_f")
axs[1].set_ylabel("m/s"); axs[1].legend(fontsize=8)
axs[2].plot(log["x"][ep0], log["active_obstacle"][ep0], label="binding obstacle rows")
axs[2].plot(log["x"][ep0], log["obstacle_rows"][ep0], color="0.6", lw=0.8, label="obstacle rows in use")
axs[2].plot(log["x"][ep0], log["active_rate"][ep0], label="binding Δu bounds")
axs[2].set_ylabel("count"); axs[2].legend(fontsize=8)
axs[2].set_title("constraint activity over the drive")
axs[3].plot(log["x"][ep0], log["solve_ms"][ep0], lw=0.8)
fb = ep0 & log["fallback"]
axs[3].plot(log["x"][fb], log["solve_ms"][fb], "rx", label="fallback")
axs[3].set_ylabel("solve (ms)"); axs[3].set_xlabel("x (m)"); axs[3].legend(fontsize=8)
plt.tight_layout()
plt.show()

# %% [markdown]
# ## 5.7 How fast? IPOPT against fatrop, built once against rebuilt
#
# The paper solves with IPOPT. CasADi also bundles **fatrop**, an interior-point solver that exploits the
# stage structure of optimal control problems (a Riccati recursion instead of a general sparse
# factorisation); our stage-wise formulation is what it needs (`structure_detection='auto'`). Below, the
# scenes of the closed loop above are solved again by both back-ends, in order, with warm starts.

# %%
def replay(cfg):
    o = rho.RecedingHorizonOptimizer(cfg)
    out, prev_t = [], None
    for sc, v_f, d_f in recorded:
        if prev_t is not None and sc.time_s < prev_t:
            o.reset()
        prev_t = sc.time_s
        out.append(o.solve(sc, v_f, d_f))
    return out


res_ipopt, res_fatrop = replay({}), replay({"solver": "fatrop"})
for name, rs in (("IPOPT", res_ipopt), ("fatrop", res_fatrop)):
    ms = np.array([r.solve_time_ms for r in rs])
    print(f"{name:7s} median {np.median(ms):5.2f} ms, p99 {np.percentile(ms, 99):6.2f} ms, "
          f"iterations median {np.median([r.iterations for r in rs]):.0f}, "
          f"optimal {np.mean([r.status == 'optimal' for r in rs]):.3f}")
same = [np.max(np.abs(a.controls - b.controls)) for a, b in zip(res_ipopt, res_fatrop)
        if a.status == b.status == "optimal"]
print(f"both optimal on {len(same)} scenes; max control difference median {np.median(same):.1e}")
fig, ax = plt.subplots(figsize=(8, 3.2))
bins = np.linspace(0, max(15, np.percentile([r.solve_time_ms for r in res_ipopt], 99)), 60)
ax.hist([r.solve_time_ms for r in res_ipopt], bins, alpha=0.6, label="IPOPT (paper's solver)")
ax.hist([r.solve_time_ms for r in res_fatrop], bins, alpha=0.6, label="fatrop")
ax.set_xlabel("solve time per decision (ms, wall clock, this machine)"); ax.set_ylabel("decisions"); ax.legend()
plt.tight_layout()
plt.show()

# %% [markdown]
# The benchmark `bench/rho_bench.py` (also `python -m selfevo_lite rho-bench`) does this on 1000 scenes
# recorded from the env with a randomised target policy, plus the naive variant that **rebuilds** the NLP
# and IPOPT at every step, a stress set of purely random targets, and a list of IPOPT options. Its shipped
# result (`data/results/rho_bench.json`, measured on the book's 2-core machine while other jobs ran, so
# we also report thread CPU time) is summarised here. Absolute times drift with the machine's load, so the
# measures are ratios within one run: the speed-up against rebuilding the NLP every step and against the
# same NLP written with CasADi's `Opti` and solved without `expand`, the tail (p99 over the median), the
# share of solver calls that converged, and the share of returned plans that break a clearance when
# their controls are re-simulated. Each is measured for the default RHO and for `rho.FAST`: the obstacle, safe-stop and
# road-edge rows made soft by one slack per step with an exact L1 penalty (the NLP is always feasible; a
# plan that keeps a slack is never applied, the fallback ladder runs), solved with IPOPT's adaptive barrier.

# %%
bench_path = paths.RESULTS / "rho_bench.json"
if bench_path.exists():
    B = json.loads(bench_path.read_text())
    print(f"{B['n_scenes']} scenes ({B['episodes']} episodes); load average during the run {B['load_average_1min']:.1f} "
          f"on {B['cpu_count']} cores")
    print(f"IPOPT  median {B['median_ms']:.2f} ms (CPU {B['median_cpu_ms']:.2f}), p99 {B['p99_ms']:.2f} ms "
          f"(CPU {B['p99_cpu_ms']:.2f}); converged {100 * B['converged_rate']:.1f} %, fallback {100 * B['fallback_rate']:.1f} %")
    print(f"rebuild every step: median {B['rebuild_median_ms']:.1f} ms → speed-up {B['speedup_vs_rebuild']:.1f}× "
          f"(CPU {B['speedup_vs_rebuild_cpu']:.1f}×); Opti without expand: median {B['opti_median_ms']:.1f} ms "
          f"→ speed-up {B['speedup_vs_opti']:.1f}×")
    for name, R in (("default", B), ("FAST", B["fast"])):
        print(f"{name:7s}: median {R['median_ms']:.2f} ms, p99/median {R['p99_over_median']:.1f} "
              f"(CPU {R['p99_over_median_cpu']:.1f}), solver calls converged {100 * R['solver_converged_rate']:.1f} %, "
              f"× rebuild {R['speedup_vs_rebuild']:.1f}, × Opti {R['speedup_vs_opti']:.1f}, "
              f"unsafe returned {R['unsafe_returned_rate']:.3f}")
    print(f"closed loop: {B['closed_loop_steps_per_s']:.0f} decisions/s; random-target stress set: converged "
          f"{100 * B['stress_random_targets']['converged_rate']:.1f} %")
    P = B["previous_default"]
    print(f"previous default (constant-velocity pedestrians, largest-gap brake) on the same scenes: median "
          f"{P['median_ms']:.2f} ms, p99 {P['p99_ms']:.2f} ms, converged {100 * P['converged_rate']:.1f} %; the default "
          f"takes {B['median_over_previous']:.2f}× its median")
    if "variants" in B:
        print(f"\n{'variant':24s} {'median ms':>9s} {'CPU ms':>7s} {'p99 ms':>7s} {'iters':>5s} {'conv %':>7s}")
        for k, v in sorted(B["variants"].items(), key=lambda kv: kv[1]["median_cpu_ms"]):
            print(f"{k:24s} {v['median_ms']:9.2f} {v['median_cpu_ms']:7.2f} {v['p99_ms']:7.2f} "
                  f"{v['iterations_median']:5.0f} {100 * v['converged_rate']:7.1f}")
    if "fatrop_wall_ms" in B["samples"]:
        fig, ax = plt.subplots(figsize=(8, 3.2))
        bins = np.linspace(0, 20, 80)
        ax.hist(B["samples"]["wall_ms"], bins, alpha=0.6, label="IPOPT")
        ax.hist(B["samples"]["fatrop_wall_ms"], bins, alpha=0.6, label="fatrop")
        ax.set_xlabel("solve time (ms), benchmark scenes"); ax.legend()
        plt.tight_layout()
        plt.show()
else:
    print("no shipped benchmark; run: python -m selfevo_lite rho-bench --variants")

# %% [markdown]
# :::{exercise} Add a constraint and see it bind
# :label: ch05-lateral-accel
#
# Comfort is not in the paper's cost. Add a **lateral acceleration limit**
# $|a_y| = |v^2 \tan\delta_f / L| \le 2$ m/s² at every step. `RecedingHorizonOptimizer` accepts
# `extra_constraint(state, control) -> (expression, lower, upper)`, called with the CasADi symbols of each
# prediction step (`control = [v, δ_f]`; use `ca.tan`; the wheelbase is $L = 2.5$ m).
# :::

# %%
import casadi as ca


def lateral_accel_constraint(state, control):
    """(expression, lower, upper): the lateral acceleration of this step and its bounds (m/s²)."""
    raise NotImplementedError("a_y from the control symbols, and the comfort bounds")


verdict_lat = None
try:
    verdict_lat = check("ch05.lateral_accel", lateral_accel_constraint)
except Exception as exc:  # the notebook keeps running whatever happens
    print("grader error:", exc)

# %% [markdown]
# Once your constraint passes, the cell below plugs it into the optimiser for the same lane change as in
# §5.2 — watch the limit bind:

# %%
def a_lat(ctrl):
    return ctrl[:, 0] ** 2 * np.tan(ctrl[:, 1]) / 2.5


def show_limit(constraint):
    """Solve §5.2's lane change without and with ``constraint``; plot a_y and the path."""
    free = rho.RecedingHorizonOptimizer().solve(sc_free, 12.0, 4.0)
    limited = rho.RecedingHorizonOptimizer(extra_constraint=constraint).solve(sc_free, 12.0, 4.0)
    print("binding rows with the limit:", limited.active.get("extra"), "| y at T_c:", round(free.states[-1, 1], 2),
          "→", round(limited.states[-1, 1], 2))
    fig, axs = plt.subplots(1, 2, figsize=(11, 3.2))
    tt = np.arange(1, 21) * 0.1
    axs[0].plot(tt, a_lat(free.controls), label="paper's cost only")
    axs[0].plot(tt, a_lat(limited.controls), label="with |a_y| ≤ 2 m/s²")
    axs[0].axhline(2, color="k", ls=":"); axs[0].axhline(-2, color="k", ls=":")
    axs[0].set_xlabel("t (s)"); axs[0].set_ylabel("a_y (m/s²)"); axs[0].legend(fontsize=8)
    axs[1].plot(free.states[:, 0], free.states[:, 1], label="paper's cost only")
    axs[1].plot(limited.states[:, 0], limited.states[:, 1], label="with the limit")
    axs[1].set_ylim(5, -1); axs[1].set_xlabel("x (m)"); axs[1].set_ylabel("y (m)"); axs[1].legend(fontsize=8)
    plt.tight_layout()
    plt.show()


if verdict_lat is not None and verdict_lat.passed:
    show_limit(lateral_accel_constraint)
else:
    print("the lateral-acceleration exercise does not pass yet: fix lateral_accel_constraint above, then run this cell again")

# %% [markdown] tags=["solution"]
# ```{solution-start} ch05-lateral-accel
# :class: dropdown
# ```
#
# The template returns $v\tan\delta_f$, the yaw rate times $L$, not the lateral acceleration
# $v \cdot \dot\varphi = v^2\tan\delta_f / L$ with the wheelbase $L = 2.5$ m. With it plugged in, the
# limit binds during the lane change (the binding rows printed below) and caps a_y at 2 m/s²:

# %% tags=["solution"]
def solution_lateral_accel_constraint(state, control):
    v, delta = control[0], control[1]
    return v**2 * ca.tan(delta) / 2.5, -2.0, 2.0  # a_y = v² tan(δ_f) / L, L = 2.5 m


assert check("ch05.lateral_accel", solution_lateral_accel_constraint).passed  # the solution scores full marks
show_limit(solution_lateral_accel_constraint)

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# ## Summary of deviations from the paper
#
# * Forward-Euler bicycle at the centre, exactly the env's model (the paper does not state its scheme).
# * Obstacle bands at every prediction step, for moving participants with constant-velocity predictions
#   (vehicles' lateral drift stops at the next lane centre), plus behind/ahead rows and safe-stop rows at
#   every step against the participant's worst-case stopping point; the side is chosen before the solve
#   from the quintic reference, consistently over time.
# * Input, heading and road-band bounds; Δu bounds −5…+3 m/s² and 0.6 rad/s; our weights; a light tracking
#   cost of the quintic's intermediate points; the quintic's lateral move capped at 4.5 m per horizon.
# * Rate-form NLP (Δu as variables), built once, warm-started; IPOPT tolerances tuned on the benchmark
#   (`tol` 1e-4, `mu_init` 1e-3); fatrop offered as a second back-end.
# * A fallback ladder instead of failure: lane keeping, the shifted previous plan, an emergency brake.
# * Ours: the re-check of the plan at every sim step between two decisions, and the merge guard for cars
#   two lanes away (5.5b). The paper re-plans at its own (unstated) rate and says nothing about such cars.
# * Ours: walking pedestrians predicted to the ego's stopping time (5.5c), and the optional yield rule
#   for crossing pedestrians (5.5d).
