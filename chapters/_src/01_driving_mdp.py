# %% [markdown]
# # 1 · The driving MDP: mixed traffic, crossing pedestrians, a 259-d state and a four-term reward
#
# Paper sections III.A–III.C. Before any learning, we need the *problem*: a Markov decision process
# $(S, A, P, R)$ for driving down a road shared with cars that follow their own rules and
# pedestrians who cross when they please. This chapter builds it with highway-env and shows every
# piece running:
#
# * the simulator (`selfevo_lite.sim.env`), the ego's kinematic bicycle (`selfevo_lite.kinematics`),
# * the 259-dimensional state (`selfevo_lite.sim.state`) with its clockwise 240-ray lidar,
# * the paper's reward (`selfevo_lite.sim.reward`),
# * the rule-based IDM + MOBIL driver (`selfevo_lite.sim.rule_driver`) — the paper's "Rule Based" baseline
#   and the expert behind chapter 2's demonstrations.

# %%
%matplotlib inline
from selfevo_lite import paths

QUICK = paths.quick()
print("quick mode:", QUICK)

# %%
import json
import math

import gymnasium as gym
import matplotlib.pyplot as plt
import numpy as np

from selfevo_lite import kinematics
from selfevo_lite.figures import bev
from selfevo_lite.sim import state
from selfevo_lite.sim.env_config import EnvConfig, env_variant  # (any import of selfevo_lite registers selfevo_lite/MixedTraffic-v0)
from selfevo_lite.sim.rule_driver import RuleDriver, drive_rule_episode
from selfevo_lite.train_config import book_env_config

# %% [markdown]
# ## The MDP quadruple
#
# | | the paper | here (code) |
# |---|---|---|
# | $S$ | $s = [S_{ego}, S_{navi}, S_{lidar}]$, normalised | 259 floats in $[0, 1]$: `selfevo_lite.sim.state.build_state` (9 + 10 + 240) |
# | $A$ | low-level control for the RL baseline; $u = [v, \delta_f]$ for the RHO | `env.step([accel, steer])` in $[-1,1]^2$; `env.unwrapped.step_controls(u)` with rows $[v, \delta_f]$ |
# | $P$ | MetaDrive with IDM/MOBIL traffic and crossing pedestrians | highway-env: IDM/MOBIL `IDMVehicle`s, our `Pedestrian`s, the ego's Euler bicycle, 0.1 s per step |
# | $R$ | $r = r_d + r_v + r_c + r_s$ | `selfevo_lite.sim.reward.reward_terms`, summed per decision step |
#
# **Deviation from the paper.** The paper trains in MetaDrive; we use highway-env (lighter, pure
# Python, the same IDM/MOBIL traffic models) and rebuild MetaDrive's state layout on top of it.
#
# ## The road and who is on it
#
# A straight road of 3 lanes × 4 m, 430 m long — the length of the paper's real test road. The
# destination is the road's end. Traffic: 8–14 highway-env `IDMVehicle`s (IDM car following, MOBIL
# lane changes) with target speeds of 5–12 m/s, all drawn from the seed. Three pedestrians per
# episode wait at a kerb at random places and cross at 0.5–2 m/s after a random start time.

# %%
env = gym.make("selfevo_lite/MixedTraffic-v0")
base = env.unwrapped
obs, info = env.reset(seed=1)
for k, v in sorted(EnvConfig().__dict__.items()):
    print(f"{k:30s} {v}")

# %%
fig, ax = plt.subplots(figsize=(14, 2.4))
bev.draw_scene(ax, base.scene(), behind_m=25, ahead_m=300, title="seed 1 at reset: ego (blue), traffic (grey), pedestrians (red, waiting at the kerbs)")
ax.legend(loc="upper right", fontsize=7, ncol=4)
plt.show()

# %% [markdown]
# **Pedestrians that a careful driver can always avoid.** A pedestrian is a highway-env `Vehicle`
# subclass living in `road.vehicles` — highway-env never steps `road.objects`, so a moving pedestrian
# has to be a vehicle. That also means IDM traffic brakes for it (highway-env's
# `Road.neighbour_vehicles` returns it as the leader when it stands in the lane), the lidar sees it and
# touching it is a collision. It steps onto the road only while every approaching vehicle, the ego
# included, is farther away than a comfortable stopping distance,
#
# $$ d_{gap} > \frac{v^2}{2b} + m, \qquad b = 3\ \mathrm{m/s^2},\; m = 10\ \mathrm{m}, $$
#
# so a driver that brakes for what it sees can always stop for her. Once on the road it walks on to the far kerb.
# `sudden_pedestrians=True` removes the gate (a pedestrian steps out when the ego is 10–35 m away) for
# stress tests. The paper does not describe its pedestrians' rules; this gate is our choice. It is the
# **gated** variant of the scenario; the end of this chapter adds the harder **calibrated** variant,
# the book's, in which every shipped policy is trained and evaluated.
#
# ## The ego: the paper's kinematic bicycle, exactly
#
# $$ \dot x = v\cos\varphi,\quad \dot y = v\sin\varphi,\quad \dot\varphi = v\,\frac{\tan\delta_f}{L},
# \qquad \zeta_{i+1} = f(\zeta_i, u_i),\ u = [v, \delta_f],\ T = 0.1\ \mathrm{s}. $$
#
# The env integrates this with forward Euler at the ego's centre (`kinematics.bicycle_step`), the very
# model chapter 5's RHO predicts with — no model mismatch between planner and plant. highway-env's own
# `Vehicle` uses a slip angle $\beta = \arctan(\tfrac12\tan\delta_f)$ instead. Below both turn at a
# constant 10 m/s with $\delta_f = 0.2$ rad. The radii differ by about a factor of two: ours is
# $L/\tan\delta_f$ with $L$ = 2.5 m, highway-env's is $(\ell/2)/\sin\beta$ with the car length
# $\ell$ = 5 m — its axles sit at the car's ends, an effective wheelbase of 5 m. So a steering angle
# means something different in the two models; everything in this book uses ours.

# %%
def highway_env_bicycle(z, v, delta, dt, length=5.0):
    """highway-env's Vehicle.step (slip angle β at the centre), copied for comparison."""
    beta = math.atan(0.5 * math.tan(delta))
    x, y, phi = z
    return np.array([x + v * math.cos(phi + beta) * dt, y + v * math.sin(phi + beta) * dt,
                     phi + v * math.sin(beta) / (length / 2) * dt])

z_ours = kinematics.bicycle_rollout([0, 0, 0], np.tile([10.0, 0.2], (80, 1)), kinematics.DT_S, kinematics.WHEELBASE_M)
z_he = [np.zeros(3)]
for _ in range(80):
    z_he.append(highway_env_bicycle(z_he[-1], 10.0, 0.2, kinematics.DT_S))
z_he = np.array(z_he)
fig, ax = plt.subplots(figsize=(5, 5))
ax.plot(z_ours[:, 0], z_ours[:, 1], label=f"paper / ours: R = L/tan δ = {kinematics.WHEELBASE_M / math.tan(0.2):.2f} m")
ax.plot(z_he[:, 0], z_he[:, 1], "--", label=f"highway-env (slip β): R = {2.5 / math.sin(math.atan(0.5 * math.tan(0.2))):.2f} m")
ax.set_aspect("equal"); ax.invert_yaxis(); ax.legend(fontsize=8)
ax.set_xlabel("x (m)"); ax.set_ylabel("y (m, +y = right)"); ax.set_title("8 s at v = 10 m/s, δ_f = 0.2 rad (turns right)")
plt.show()
print("constants:", dict(WHEELBASE_M=kinematics.WHEELBASE_M, ACCEL_MAX_MPS2=kinematics.ACCEL_MAX_MPS2,
                         STEER_MAX_RAD=round(kinematics.STEER_MAX_RAD, 4), DT_S=kinematics.DT_S))

# %% [markdown]
# In `env.step([a₀, a₁])` the action maps to $a = 5a_0$ m/s² and $\delta_f = a_1\pi/6$ rad, and the
# speed integrates as $v \leftarrow v + aT$ (clipped to $[0, v_{max}]$, no reversing). In
# `step_controls`, each row $[v, \delta_f]$ is applied for one 0.1 s step exactly as the bicycle says.
#
# ## The state: $s = [S_{ego}, S_{navi}, S_{lidar}]$, 259 numbers in [0, 1]
#
# The paper follows MetaDrive; so do we (MetaDrive's `LidarStateObservation`):

# %%
print("EGO  ", state.EGO, state.EGO_FEATURES)
print("NAVI ", state.NAVI, state.NAVI_FEATURES)
print("LIDAR", state.LIDAR, f"{state.LIDAR_DIM} rays, {state.LIDAR_RANGE_M:.0f} m range, distance / range (1 = nothing)")

# %% [markdown]
# The ego features are distances to the left and right road edges over the road width, the heading
# error to the lane, speed $v/v_{max}$, steering, the last action, yaw rate and the lateral offset in
# the lane, all mapped to [0, 1] (0.5 = "centred / zero" for the signed ones). Navigation gives two
# checkpoints ahead on the ego's lane (every 50 m, capped at the destination) as their ego-frame
# position plus MetaDrive's three curvature features — constants on our straight road, kept so the
# layout matches. Deviation: MetaDrive's steering has dynamics, ours acts instantly, so `steering` and
# `last_steer` carry the same information here.
#
# The lidar: 240 rays of 1.5°, **ray 0 straight ahead and clockwise** as the paper says. In
# highway-env's frame (x along the road, y growing to the right of a car heading +x) clockwise means
# towards +y: ray 60 looks right, 120 behind, 180 left. Each ray's range is the exact ray–rectangle
# intersection with every footprint (a vectorised slab test over all participants at once). Let us
# drive the rule-based driver until a pedestrian is on the road ahead and look at the scan next to the
# bird's-eye view of the same moment.

# %%
obs, _ = env.reset(seed=1)
drv = RuleDriver()
snap = None
log = {k: [] for k in ("t", "x", "v", "ped_y", "ped_dx", "front_lidar_m", "r_d", "r_v", "r_c", "r_s")}
while True:
    sc = base.scene()
    peds = [p for p in sc.participants if p.kind == "pedestrian" and p.x > sc.ego.x]
    near = min(peds, key=lambda p: p.x - sc.ego.x) if peds else None
    if snap is None and near is not None and near.speed > 0 and sc.l_min < near.y < sc.l_max and near.x - sc.ego.x < 45:
        snap = (sc, obs.copy())
    obs, r, term, trunc, info = env.step(drv.act(sc))
    log["t"].append(info["time_s"]); log["x"].append(info["x"]); log["v"].append(info["speed"])
    log["ped_y"].append(near.y if near is not None else np.nan)
    log["ped_dx"].append(near.x - sc.ego.x if near is not None else np.nan)
    lid = obs[state.LIDAR] * state.LIDAR_RANGE_M
    log["front_lidar_m"].append(min(lid[:11].min(), lid[-10:].min()))  # rays within ±15° of ahead
    for k in ("r_d", "r_v", "r_c", "r_s"):
        log[k].append(info["rewards"][k])
    if term or trunc:
        break
print(f"episode: {len(log['t'])} steps, arrived={info['arrived']}, crashed={info['crashed']}, "
      f"return={sum(log['r_d']) + sum(log['r_v']) + sum(log['r_c']) + sum(log['r_s']):.1f}")

# %%
sc, o = snap
fig = plt.figure(figsize=(13, 4.2))
ax = fig.add_subplot(1, 2, 1)
bev.draw_scene(ax, sc, behind_m=20, ahead_m=55, lidar=o[state.LIDAR], title=f"t = {sc.time_s:.1f} s: bird's-eye view with the lidar hits")
ax.legend(loc="lower right", fontsize=7)
axp = fig.add_subplot(1, 2, 2, projection="polar")
bev.draw_lidar_polar(axp, o[state.LIDAR], title="the same scan: ray 0 up (ahead), clockwise")
plt.tight_layout(); plt.show()
for k, v in state.describe(o).items():
    if k in state.EGO_FEATURES:
        print(f"{k:16s} {v:.3f}")

# %% [markdown]
# The geometry is tested (`tests/test_state.py`): a box straight ahead, right, behind and left of the
# ego appears in rays 0, 60, 120 and 180 at its exact distance. Here is that test drawn:

# %%
boxes = [dict(x=35.0, y=4.0, length=2.0, width=2.0), dict(x=20.0, y=14.0, length=2.0, width=2.0),
         dict(x=0.0, y=4.0, length=2.0, width=2.0), dict(x=20.0, y=-8.0, length=2.0, width=2.0)]
genv = gym.make("selfevo_lite/MixedTraffic-v0", config=dict(vehicles_count=0, pedestrians_count=0, ego_lane=1, obstacles=boxes))
gobs, _ = genv.reset(seed=0)
lid = gobs[state.LIDAR] * state.LIDAR_RANGE_M
for ray, where in ((0, "ahead"), (60, "right (+y)"), (120, "behind"), (180, "left (-y)")):
    print(f"ray {ray:3d} ({where:10s}): {lid[ray]:.3f} m")
fig = plt.figure(figsize=(11, 3.5))
bev.draw_scene(fig.add_subplot(1, 2, 1), genv.unwrapped.scene(), behind_m=25, ahead_m=25, lidar=gobs[state.LIDAR])
bev.draw_lidar_polar(fig.add_subplot(1, 2, 2, projection="polar"), gobs[state.LIDAR])
plt.tight_layout(); plt.show()

# %% [markdown]
# ## The reward along an episode
#
# $$ r_d = c_d (x_{t+1}-x_t),\quad r_v = c_v \frac{v_t}{v_{max}},\quad r_c = c_c\ \text{on collision},
# \quad r_s = c_s\ \text{on arrival},\qquad c_d=1.5,\ c_v=0.5,\ c_c=-5,\ c_s=10. $$
#
# One "time step" is one decision period (here 0.1 s). We count leaving the road as a collision
# (the paper does not say). With $v_{max}$ = 20 m/s, a car at 10 m/s earns $1.5 \cdot 1 + 0.5 \cdot 0.5 = 1.75$
# per step, so an episode's return is dominated by $r_d$, i.e. by the 410 m of progress
# (≈ 615) plus $r_v$ summed over its duration — which, for an episode that arrives, does not depend on
# the speed at all: it telescopes like $r_d$ (chapter 6's exercise {ref}`ch06-arrival-return`), so the
# return cannot rank two drivers that arrive, a property of the paper's reward worth keeping in mind.

# %%
t = np.array(log["t"])
fig, axs = plt.subplots(3, 1, figsize=(11, 7), sharex=True)
for k in ("r_d", "r_v", "r_c", "r_s"):
    axs[0].plot(t, log[k], label=k)
axs[0].set_ylabel("term per step"); axs[0].legend(ncol=4, fontsize=8); axs[0].set_title("the four reward terms along a rule-based episode (seed 1)")
axs[1].plot(t, np.cumsum(np.sum([log[k] for k in ("r_d", "r_v", "r_c", "r_s")], axis=0)), color="k")
axs[1].set_ylabel("return so far")
axs[2].plot(t, log["v"], label="ego speed (m/s)")
axs[2].plot(t, np.clip(log["ped_dx"], 0, 60) / 3, label="nearest pedestrian ahead: Δx / 3 (m)")
axs[2].set_xlabel("t (s)"); axs[2].legend(fontsize=8)
plt.show()

# %% [markdown]
# ## What a pedestrian crossing looks like in the data
#
# The same episode around the first crossing the ego had to wait for: the pedestrian's lateral
# position $y$ walks from one kerb to the other across $[l_{min}, l_{max}]$ (grey band); the ego brakes
# to a stop (IDM treats the walking pedestrian as a standing leader), and the forward lidar rays (±15°)
# report the pedestrian's distance until it has left the ego's lane.

# %%
ped_y = np.array(log["ped_y"]); front = np.array(log["front_lidar_m"]); v = np.array(log["v"])
i_stop = int(np.argmin(v + 1e3 * (t < 1)))
w = (t > t[i_stop] - 8) & (t < t[i_stop] + 12)
fig, axs = plt.subplots(3, 1, figsize=(10, 6.5), sharex=True)
axs[0].axhspan(base.l_min, base.l_max, color="#e8e8e8"); axs[0].plot(t[w], ped_y[w], color="tab:red")
axs[0].invert_yaxis(); axs[0].set_ylabel("pedestrian y (m)")
axs[1].plot(t[w], v[w]); axs[1].set_ylabel("ego speed (m/s)")
axs[2].plot(t[w], front[w], color="orange"); axs[2].set_ylabel("forward lidar (m)"); axs[2].set_xlabel("t (s)")
axs[0].set_title("a crossing, seen in the data")
plt.show()

# %% [markdown]
# A bird's-eye rollout of the whole episode: the ego's path (blue) along the 430 m road, with
# snapshots of the scene every few seconds.

# %%
sc0 = base.scene()
env.reset(seed=1)
drv = RuleDriver()
frames = []
xs, ys = [], []
while True:
    sc = base.scene()
    if len(xs) % 60 == 0:
        frames.append(sc)
    xs.append(sc.ego.x); ys.append(sc.ego.y)
    _, _, term, trunc, _ = env.step(drv.act(sc))
    if term or trunc:
        break
n = min(len(frames), 6)
fig, axs = plt.subplots(n + 1, 1, figsize=(12, 1.6 * (n + 1)))
axs[0].axhspan(sc0.l_min, sc0.l_max, color="#e8e8e8")
bev.draw_trajectory(axs[0], xs, ys)
axs[0].set_xlim(0, sc0.road_length + 5); axs[0].set_ylim(sc0.l_max + 1, sc0.l_min - 1)
axs[0].axvline(sc0.road_length, color="green", ls="--"); axs[0].set_title("the ego's path, seed 1 (y grows downwards)")
for a, f in zip(axs[1:], frames[::max(1, len(frames) // n)][:n]):
    bev.draw_scene(a, f, behind_m=20, ahead_m=80, label_kinds=False)
    a.set_title(f"t = {f.time_s:.1f} s", fontsize=8); a.set_xlabel("")
plt.tight_layout(); plt.show()

# %% [markdown]
# ## The rule-based baseline, measured
#
# `RuleDriver` reads only the scene view (`env.unwrapped.scene()`): IDM for speed, MOBIL for lane
# changes, pure pursuit to track the lane, pedestrians that walk in or towards the ego's lane treated as
# standing obstacles. Measured in the book's protocol (the calibrated variant of the end of this chapter,
# one decision per 0.5 s, episodes from seed 1000 as in chapter 6; the command line equivalent is
# `python -m selfevo_lite evaluate --method rule --episodes 30 --seed 1000 --out FILE`):

# %%
n_eval = 3 if QUICK else 30
book_env = gym.make("selfevo_lite/MixedTraffic-v0", config=book_env_config())  # calibrated, 0.5 s decisions
rows = [drive_rule_episode(book_env, seed=1000 + i) for i in range(n_eval)]
crash = np.mean([r["crashed"] for r in rows]); arrive = np.mean([r["arrived"] for r in rows])
print(f"{n_eval} episodes: collision rate {crash:.1%}, arrival rate {arrive:.1%}, "
      f"mean return {np.mean([r['return'] for r in rows]):.1f}, mean speed {np.mean([r['mean_speed'] for r in rows]):.2f} m/s")
print("paper, rule based (30 runs): cumulative reward 378.91, speed 7.07 ± 0.98 m/s, collision rate 3.3 %")

# %% [markdown]
# Our numbers are not the paper's: the road, traffic and reward scaling differ (MetaDrive vs
# highway-env, our own pedestrian rules), so the returns are not comparable in absolute terms; what
# carries over is the *role* of this driver — a safe but conservative baseline.
#
# ## Two variants of the scenario: a forgiving one, and one as hard as the paper's
#
# The gate above makes the scenario forgiving: every pedestrian steps out beyond the stopping
# distance of *every* driver, so a driver that brakes for what it sees can always stop: the rule driver
# arrives without a collision there (the calibration below prints its 300 episodes). No evaluation of
# the RHO methods in this variant is shipped, and chapter 5 shows how an RHO policy can still touch a
# pedestrian in it. The paper's
# baselines do collide (Table I: rule based 3.3 %, BC+RHO 6.6 %, RL 10 %; the proposed method 0 %), so
# in this **gated** variant (`env_variant("gated")`, the `EnvConfig` defaults) the comparison of
# chapter 6 cannot show what the paper claims.
#
# The **calibrated** variant (`env_variant("calibrated")`) is the book's scenario: the training
# configs' env block carries its keys, so `train_config.book_env_config()`, every training run and every
# evaluation of chapter 6 have them. It keeps everything else and adds **close step-outs**: a share
# `pedestrian_close_share` of the pedestrians (drawn per pedestrian from the seed) ignores the ego's
# stopping distance and steps out to enter the ego's path just when an ego that does not brake gets
# there — when the ego's front is $\max(v\,t_{enter},\ d_{min})$ from the crossing, $t_{enter}$ her walk
# into the path of an ego in the middle of its lane. She never comes closer than
#
# $$ d_{min} = v_c\,t_r + \frac{v_c^2}{2 b_c} + m_c , $$
#
# the stopping distance of a *cautious* driver at $v_c$ = `pedestrian_cautious_speed_mps` who reacts
# within $t_r$ (one decision period) and brakes at $b_c$. That is the fairness guarantee: a driver no
# faster than $v_c$ can always stop. A faster one, like the rule driver at its 12 m/s, sometimes cannot.
# Traffic keeps the gate, so the surprise is for the ego alone.
#
# Our pedestrians walk straight on and never look, so without a rule a pedestrian walks into the side
# or the back of a car that has already stopped for her, and that would count as the driver's
# collision: a careful driver would be punished for stopping. The calibrated variant therefore counts
# only the contacts the ego drives into (`pedestrian_at_fault_only`), by nuPlan's at-fault collision
# classes: the ego moves (faster than nuPlan's stopped threshold of 0.05 m/s) and she is ahead of the
# car's centre. Every other touch is a pedestrian stepping round the car (`tests/test_env.py` drives
# each case). The gated variant keeps the strict rule.
#
# The share was calibrated so that the rule driver collides about as often as the paper's rule
# baseline. `python -m selfevo_lite calibrate-env` measures it in both variants: the rule driver,
# and the same driver with its target speed at $v_c$ (*cautious*), on the same seeded evaluation
# episodes, in the book's env config (a 0.5 s decision period, as in chapter 6's table). Each collision
# is listed with what was hit and the ego's speed, and a pedestrian with whether she was a close
# step-out (the env's info says so: `collided_close_step_out`): a pedestrian hit by the cautious driver
# would break the guarantee, and a gated one hit by the fast driver would be a pedestrian that even the
# gated variant has. A vehicle collision is the rule driver's own lane-change conflict with MOBIL
# traffic, which the guarantee does not cover (traffic is drawn before the pedestrians, so both variants
# have the same traffic, seed for seed). Below them, BC+RHO (chapter 5) in the calibrated variant with
# each basic model of chapter 2 (`evaluate --method bc_rho --basic-model ...`): the one that sees its
# own last commands, and the book's, which does not.

# %%
print({k: v for k, v in env_variant("calibrated").items()},
      f"-> d_min = {EnvConfig(**env_variant('calibrated')).close_step_out_min_m:.1f} m")
cal_path = paths.RESULTS / "calibration.json"
cal = json.loads(cal_path.read_text())
print(f"{cal['episodes']} episodes per driver and variant, seeds {cal['seed']}–{cal['seed'] + cal['episodes'] - 1}:",
      cal["provenance"]["command"])


def rate_line(label, r):
    lo, hi = r["collision_ci95"]
    return (f"  {label:26s} collisions {r['collisions']:2d}/{r['episodes_total']} ({100 * r['collision_rate']:.1f} %, "
            f"95 % CI {100 * lo:.1f}–{100 * hi:.1f} %), arrived {100 * r['success_rate']:.0f} %, "
            f"speed {r['avg_speed']['mean']:.1f} m/s")


for name, entry in cal["variants"].items():
    for drv in ("rule", "rule_cautious"):
        r = entry[drv]
        print(rate_line(f"{name} {drv} ({r['target_speed_mps']:.0f} m/s)", r))
        for c in r["crashes"]:
            print(f"      seed {c['seed']}: {c['collided_with']} at {c['ego_speed_mps']:.1f} m/s"
                  + (" (a close step-out)" if c.get("close_step_out") else ""))
for label, name in (("bc_rho, action history", "calibration_bc_rho.json"),
                    ("bc_rho, the book's model", "ablation/calibrated_bc_rho_nohistory.json")):
    bc = json.loads((paths.RESULTS / name).read_text())
    timed_out = sum(not e["arrived"] and not e["crashed"] for e in bc["episode_records"])
    print(rate_line(f"{bc['env_variant']} {label}", bc), bc["crash_causes"], f"{timed_out} timed out")
print("paper, Table I (30 runs): rule based 3.3 %, BC+RHO 6.6 %, RL 10 %, proposed 0 %")

# %% [markdown]
# Every method of chapter 6 is trained and evaluated in the calibrated variant. The gated one stays a
# named variant for comparison: `--env gated` on `train` or `evaluate` lays its keys over the book's
# env block (`python -m selfevo_lite evaluate --method rule --env gated ...`).
#
# ## Exercises
#
# :::{exercise} The reward
# :label: ch01-reward-terms
#
# Write the paper's four terms. The grader compares with `selfevo_lite.sim.reward` on fixed and random
# steps and tells you which term is wrong.
# :::

# %%
from selfevo_lite.exercises import check
from selfevo_lite.sim.reward import RewardConfig


def reward_terms(x_prev, x_next, speed, v_max, crashed, arrived, cfg=RewardConfig()):
    """Return {"r_d", "r_v", "r_c", "r_s", "total"} (paper section III.C); every coefficient is in cfg."""
    raise NotImplementedError("the four terms and their total")


try:
    check("ch01.reward_terms", reward_terms)
except Exception as exc:  # the notebook keeps running whatever happens
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch01-reward-terms
# :class: dropdown
# ```
#
# Every coefficient comes from `cfg`; the collision penalty is `c_c` itself (a negative number).

# %% tags=["solution"]
def solution_reward_terms(x_prev, x_next, speed, v_max, crashed, arrived, cfg=RewardConfig()):
    r_d = cfg.c_d * (x_next - x_prev)          # progress along x
    r_v = cfg.c_v * speed / v_max              # speed at the end of the decision
    r_c = cfg.c_c if crashed else 0.0          # c_c < 0
    r_s = cfg.c_s if arrived else 0.0
    return {"r_d": r_d, "r_v": r_v, "r_c": r_c, "r_s": r_s, "total": r_d + r_v + r_c + r_s}


assert check("ch01.reward_terms", solution_reward_terms).passed  # the solution scores full marks

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# :::{exercise} Which ray sees it?
# :label: ch01-lidar-ray
#
# Return the index (0…239) of the lidar ray closest in direction to the point $(p_x, p_y)$, seen from
# the ego at $(x, y)$ with heading $\varphi$. Remember: ray 0 is ahead, rays run clockwise, and in this
# frame $+y$ is the ego's right.
# :::

# %%
def ray_index(ego_x, ego_y, ego_heading, px, py):
    """The index 0…239 of the ray closest in direction to (px, py)."""
    raise NotImplementedError("the angle relative to the heading, then the nearest ray")


try:
    check("ch01.lidar_ray", ray_index)
except Exception as exc:
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch01-lidar-ray
# :class: dropdown
# ```
#
# With $+y$ to the right, `atan2(dy, dx)` already grows clockwise; subtract the heading, wrap, and
# round to the nearest multiple of the ray spacing $2\pi/240$.

# %% tags=["solution"]
def solution_ray_index(ego_x, ego_y, ego_heading, px, py):
    rel = (math.atan2(py - ego_y, px - ego_x) - ego_heading) % (2 * math.pi)
    return int(round(rel / (2 * math.pi / 240))) % 240


assert check("ch01.lidar_ray", solution_ray_index).passed  # the solution scores full marks

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# :::{exercise} Open question: is the pedestrian gate enough?
# :label: ch01-gate
#
# The pedestrian gate guarantees a stopping distance $v^2/(2b) + m$ to *every* vehicle when a
# pedestrian steps out. Is that enough for the ego to be always able to avoid a collision? Think of a
# pedestrian that starts at the far kerb while the ego is in the near lane, a car that changes lanes in
# front of the ego, and the 0.5 m/s slowest walkers (how long do they block the road?). What would you
# change in the env to make the paper's "0 % collisions" a claim about the *policy* rather than about
# the scenario? (Try `sudden_pedestrians=True` with the rule driver:
# `python -m selfevo_lite rule-eval --sudden`.)
# :::

# %% [markdown] tags=["solution"]
# :::{solution} ch01-gate
# :class: dropdown
#
# **Not always.** The gate is checked once, at the moment of stepping out, against the distance the
# vehicles have *then*:
#
# * A pedestrian starting at the far kerb needs several seconds to reach the ego's lane (12 m of road at
#   0.5–2 m/s). The gate said nothing about the ego's speed when the pedestrian *arrives* in its lane:
#   an ego that accelerates meanwhile can lose the margin.
# * A car that changes lanes in front of the ego hides the pedestrian from the lidar (occlusion); IDM
#   traffic brakes for pedestrians, so the car then brakes hard right in front of the ego and takes away
#   the gap the gate measured to the pedestrian.
# * The slowest walkers block the 12 m road for up to 24 s: the ego may have to stop and wait, and a
#   policy that learnt to pass "just behind" faster walkers meets a pedestrian still in its lane.
#
# So with the gate, "0 % collisions" partly measures the scenario: it was built to leave room to stop.
# To make it a claim about the policy: step pedestrians out *without* the gate, at distances that leave
# an attentive driver (reaction time, comfortable deceleration) just enough room (that is what
# `sudden_pedestrians=True` and the chapter-7 course do), and label every collision as *avoidable* or not
# by checking, at the step-out, whether a braking ego could still have stopped; then report the avoidable
# collisions with their Wilson interval (chapter 6). Compare the rule driver's collision rate with and
# without `--sudden`: the difference is what the gate, not the driver, contributed.
# :::
#
# ## What we changed, and what is ours
#
# * Simulator: highway-env instead of MetaDrive (same IDM/MOBIL traffic models); the road is straight.
# * The ego integrates the paper's Euler bicycle at its centre, not highway-env's slip-angle model.
# * Pedestrian behaviour (kerbs, random start, stopping-distance gate, constant walking speed, and the
#   calibrated variant's close step-outs bounded by a cautious driver's stopping distance) is ours; the
#   paper only says "random initial locations and speeds". Traffic–pedestrian and traffic–traffic
#   contacts are not simulated (as in `highway-fast-v0`, only the ego checks collisions), and IDM
#   vehicles never reverse (highway-env's IDM can roll backwards behind a stopped leader; we clamp).
# * Leaving the road (the ego's centre outside $[l_{min}, l_{max}]$, or heading more than 90° off)
#   ends the episode with the collision penalty.
# * Navigation features on a straight road reduce to two checkpoint positions; the lidar sees
#   participants, not road edges (those are in $S_{ego}$).
