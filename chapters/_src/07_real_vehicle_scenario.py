# %% [markdown]
# # 7 · The real-vehicle test, in simulation
#
# Paper section VI.B. After the simulation study, the authors put the algorithm on a real autonomous
# car (integrated navigation, lidar, radar, camera; an i9-9900K + RTX 3080 Ti industrial computer) on a
# *virtual-real* platform built on ROS: the real car drives the 430 m standardised road of Tongji
# University's closed test field while virtual traffic is injected around it. The course holds
# **continuous events** — "a stationary obstacle diagonally intruding into the current lane, a suddenly
# crossing pedestrian, and a dynamic vehicle cutting into the current lane" — and the paper shows a
# bird's-eye view of the run and six sensor traces (heading, steering angle, velocity, yaw rate,
# longitudinal and lateral acceleration).
#
# **What we can and cannot reproduce.** We have no car, no test field and no ROS platform. What we can
# do is rebuild *the same course* in the chapter-1 environment, drive it with the same policies the
# other chapters trained, and draw the same three figures from the simulated state. That tests the
# *decision and planning* stack on the paper's scenario; it says nothing about perception, actuation,
# latency or localisation, which are exactly where a real car differs (the end of this chapter lists the
# gaps). The sensor traces below are therefore **simulated** signals computed from the logged states,
# not measurements.

# %%
%matplotlib inline
from selfevo_lite import paths

QUICK = paths.quick()
print("quick mode:", QUICK)

# %%
import collections
import json
import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch
from IPython.display import HTML, Markdown, display

from selfevo_lite import agents, rho
from selfevo_lite.config import from_dict
from selfevo_lite.figures import plots_ch7, replay3d
from selfevo_lite.kinematics import EGO_LENGTH_M
from selfevo_lite.method_setup import MethodSetup
from selfevo_lite.sim import scenarios
from selfevo_lite.study.episode_log import (EpisodeLog, diagnose, episode_path, method_status, min_distance_to,
                                      record_episode, sensor_traces)
from selfevo_lite.study.evaluation import timed_out

torch.set_num_threads(1)

# %% [markdown]
# ## The course
#
# `selfevo_lite.sim.scenarios.real_vehicle_test(seed)` returns the env config of the course: 3 lanes of 4 m
# (lane $i$ centred at $y = 4i$ m, road $y \in [-2, 10]$ m, $y$ growing to the ego's *right*), 430 m,
# no random traffic. The ego starts at $x = 20$ m in the middle lane at ≈ 8 m/s. The seed moves each
# placement a little (the numbers below are the nominal ones; `jitter=False` gives exactly them):
#
# | # | event | placement | seed jitter |
# |---|---|---|---|
# | 1 | a parked car (4.6 m × 1.9 m), **diagonal**: heading −0.35 rad, nose into the ego's lane | centre $x = 100$ m, its front corner 1.4 m inside the middle lane | $x$ ± 5 m, heading ± 0.05, depth ± 0.2 m |
# | 2 | a **sudden pedestrian** from the left kerb, 1.4 m/s | $x = 200$ m | $x$ ± 5 m, speed ± 0.2 m/s |
# | 3 | a **cut-in vehicle** appears 15 m behind the ego in the lane to its right, 4.5 m/s faster, and changes into the ego's lane once its rear is 6 m ahead of the ego's front, then slows to 7 m/s | when the ego passes $x = 250$ m | $x$ ± 5 m, Δv ± 0.5 m/s |
#
# *Sudden* is a rule, not a random draw: the pedestrian waits until the ego's front is
# $d = \max(v\,t_{reach},\; v\,t_r + v^2/(2b) + m)$ from her crossing ($t_{reach}$: her time to the
# centre of the ego's lane; reaction time $t_r = 0.5$ s, one decision period; $b = 4$ m/s², $m = 5$ m).
# The first term puts her in the middle of the ego's lane exactly when an ego that does not react would
# arrive; the second leaves a reaction and braking distance (the env allows 5 m/s²), so the event is
# hard but fair. The cut-in vehicle appears out of nowhere, like the virtual traffic of the paper's
# platform ("suddenly appearing traffic vehicles"); it is an IDM vehicle with a scripted lane change.
#
# `ScenarioEnv` (a subclass of the chapter-1 `MixedTrafficEnv`) places these objects, records every
# 0.1 s frame and logs the events. `reset(seed=s)` rebuilds the course from seed $s$, so evaluation
# episode $i$ (seed $S+i$) is variant $i$, and a seed always gives the same episode.

# %%
cfg0 = scenarios.real_vehicle_test(0)
print(json.dumps({k: cfg0[k] for k in ("obstacles", "scripted", "ego_lane", "ego_initial_speed_range_mps")},
                 indent=1, default=str))

# %% [markdown]
# Do the events really happen? Drive a *ghost* ego — collisions off, constant speed, no steering —
# through the course and print the event log; then the same ego with collisions on.

# %%
env = agents.make_env("rule", scenario="real_vehicle_test", seed=0)  # the bare scenario env
env.reset(seed=0)
env.vehicle.collidable = False
while True:
    _, _, term, trunc, info = env.step_controls([[8.0, 0.0]])
    if term or trunc:
        break
for e in env.events:
    print(f"t = {e['t']:5.1f} s  {e['kind']:24s} x = {e['x']:6.1f} m  {e['note']}")

for lane in (1, 0):
    env2 = scenarios.ScenarioEnv({"ego_lane": lane}, scenario="real_vehicle_test")
    env2.reset(seed=0)
    while True:
        _, _, term, trunc, info = env2.step_controls([[8.0, 0.0]])
        if term or trunc:
            break
    print(f"non-reacting ego starting in lane {lane}: collided with {info['collided_with']} at x = {info['x']:.0f} m, "
          f"t = {info['time_s']:.1f} s")

# %% [markdown]
# A driver that does nothing hits the obstacle; one that avoids the obstacle by luck (starting in the
# left lane) hits the pedestrian. The course tests something.
#
# ## The drivers
#
# We drive the course with the **proposed** method (the trained SAC actor with the frozen basic model,
# policy mixing, the η grid and the RHO) and two baselines beside it: **BC+RHO** (the basic model
# alone through the RHO, fixed η) and the **rule-based** IDM+MOBIL driver of chapter 1. The cell says
# exactly what is available and how long the shipped proposed policy was trained.

# %%
for m in ("proposed", "bc_rho", "rule"):
    ok, why, pol = method_status(m)
    print(f"{m:9s} {'available' if ok else 'NOT available'}: {why}")

# %% [markdown]
# The episodes are shipped in `data/episodes/` (gzip JSON, one frame per 0.1 s: the ego's state, every
# participant, each RHO plan, the events), recorded with
#
#     python -m selfevo_lite record-episodes --scenario real_vehicle_test --methods proposed bc_rho rule --seed 0 --force
#     python -m selfevo_lite record-episodes --scenario mixed_traffic --methods proposed bc_rho rule --seed 0 --force
#
# Set `RECORD = True` to drive them again here (a few seconds each); a missing shipped episode of an
# available method is recorded on the fly.

# %%
RECORD = False


def get_log(scenario, method, seed=0):
    path = episode_path(scenario, method, seed)
    if path.exists() and not RECORD:
        return EpisodeLog.load(path)
    ok, why, pol = method_status(method)
    if not ok:
        return None
    print(f"recording {method} on {scenario} (seed {seed}) ...")
    return record_episode(method, scenario, seed, policy=pol)


def pick_logs(scenario):
    return [lg for lg in (get_log(scenario, m) for m in ("proposed", "bc_rho", "rule")) if lg is not None]


rv_logs = pick_logs("real_vehicle_test")
for lg in rv_logs:
    o = lg.outcome
    pol_parts = Path(lg.meta["policy"]).parts if lg.meta.get("policy") else ()
    pol_rel = "/".join(pol_parts[pol_parts.index("data"):]) if "data" in pol_parts else "/".join(pol_parts[-4:])
    pol = f", policy {pol_rel} ({lg.meta['policy_steps']} training steps)" if pol_parts else ""
    print(f"{lg.label:12s} {o['sim_time_s']:5.1f} s, mean speed {o['avg_speed_mps']:.2f} m/s, "
          f"{'COLLISION with ' + str(o['collided_with']) if o['crashed'] else ('arrived' if o['arrived'] else 'time limit')}"
          f"{pol}")

# %% [markdown]
# What happened in each run, read off the log by `episode_log.diagnose` (where a run crashed after RHO
# plans, it compares the last plan the optimiser called optimal with the distance a stop from its end
# would need):

# %%
for lg in rv_logs:
    for line in diagnose(lg):
        print(line)

# %% [markdown]
# Two ways a method can fail this course — the diagnosis above says whether a run did. Both are
# failures of the method, not of the scenario: the sudden events always leave a reaction and braking
# distance, and the parked car leaves the left lane free.
#
# * **Safe within the horizon is not safe.** The RHO guarantees a collision-free *plan* over
#   $N_p T = 2$ s. At 16 m/s a stop takes $v^2/(2\cdot 5) \approx 26$ m and 3.2 s — longer than the
#   horizon. A plan that ends just short of the parked car at speed is "optimal" and feasible, and the
#   next one is infeasible: the emergency brake comes too late. Nothing in the paper's constraints
#   (terminal target, input-rate limits, obstacle half-planes) asks the plan to *end* in a state from
#   which the car can still stop (recursive feasibility); a fast policy finds that hole. Our RHO adds
#   **safe-stop rows** for exactly this reason (chapter 5, `RHOConfig.terminal_brake_mps2`: at every step
#   the plan stays behind a participant, $x_i + v_i^2/(2b) \le$ its worst-case stopping point $-$
#   margins, also for participants beyond the 2 s reach). The next cell switches them off and prints
#   whether each seed still arrives: on this course the shipped policies arrive either way, so the
#   course does not expose the hole; chapter 5's closed loop with `safe_stop='terminal'` does.
# * **Safe but stuck.** A policy that asks for the parked car's lane gets no plan into the car: the
#   RHO stops the ego behind it. BC+RHO never saw a parked car in its demonstrations and keeps asking
#   for the middle lane (with its fixed coarse η grid the only lateral targets are the lane centres). A
#   policy trained only in the chapter-1 env has not seen parked cars either: none of the book's
#   training scenes contains a static obstacle or a scripted cut-in, so this course is out of its
#   training distribution too. Once the ego stands still 1 m behind the car, the forward-only kinematic
#   bicycle cannot steer out any more, and it waits until the time limit. Safe, and useless. The
#   evaluation without the detour below shows how often BC+RHO and the shipped proposed policies end
#   that way.
#
#   The RHO therefore has a **static detour** (`RHOConfig.static_detour`, our addition, not in
#   the paper): when the requested lateral target's band is blocked by a *static* obstacle ahead (within
#   max(15 m, 4 s · v)), the target moves to the nearest y whose band is clear
#   (`RecedingHorizonOptimizer.static_detour`). The policy's action is unchanged; `info["decision"].rho_detour_m`
#   says how far the target moved. It acts only on static obstacles, and the training env has none, so
#   it changes nothing in the environment the policies learned in (a test checks this). The evaluation
#   below shows every policy with it, and without it (`--rho static_detour=false --rho-on-trained`).
#
# **The safe-stop rows, on and off.** The same policy on seeded variants of the course, with
# the chapter-5 RHO as shipped and with `terminal_brake_mps2 = 0` (the paper's constraint set). Episodes
# are capped at 45 s here (the course takes about 25–55 s). `MethodSetup.of_policy_file` reads how the
# policy is driven from its JSON (env, wrapper, RHO and basic model, as every evaluation drives it), and
# `with_rho` drives the same setup with another RHO.

# %%
ok, why, pol = method_status("proposed")
if not ok:
    print("no proposed policy shipped:", why)
else:
    short = lambda s: {**scenarios.real_vehicle_test(s), "duration_s": 45.0}
    print("proposed:", why)
    setup = MethodSetup.of_policy_file("proposed", pol)
    for tb in (4.0, 0.0):
        res = []
        for seed in range(paths.scale(4, 2)):
            lg = record_episode(setup.with_rho(rho.RHOConfig(terminal_brake_mps2=tb)), short, seed)
            res.append("collision (" + str(lg.outcome["collided_with"]) + ")" if lg.outcome["crashed"]
                       else ("arrived" if lg.outcome["arrived"] else "no collision, not arrived"))
        print(f"terminal_brake_mps2 = {tb}: " + "; ".join(f"seed {i}: {r}" for i, r in enumerate(res)))

# %% [markdown]
# ## Bird's-eye view
#
# The paper's Fig. "Experimental results of real vehicle test under bird's eye view" (the paper shows
# only its method). One row per method, one panel per event the run reached: the ego's path, its footprint every second (later = darker, with the
# time), and the obstacle, the pedestrian and the cut-in vehicle at the same instants. As everywhere in
# this book the $y$ axis points *down* (the ego's right), and it is stretched: lanes are 4 m wide.

# %%
fig = plots_ch7.figure_real_vehicle_bev(rv_logs)
plt.show()

# %%
rows = []
for lg in rv_logs:
    s = sensor_traces(lg)
    rows.append(f"| {lg.label} | {lg.outcome['sim_time_s']:.1f} | {lg.outcome['avg_speed_mps']:.2f} | "
                f"{min_distance_to(lg, 'obstacle'):.1f} | {min_distance_to(lg, 'pedestrian'):.1f} | "
                f"{min_distance_to(lg, 'vehicle'):.1f} | {s['accel_lon_mps2'].min():.1f} | "
                f"{np.abs(s['accel_lat_mps2']).max():.1f} | {len(lg.plans)} |")
display(Markdown("| method | time (s) | mean speed (m/s) | closest obstacle (m) | closest pedestrian (m) | "
                 "closest vehicle (m) | hardest braking (m/s²) | max \\|a_y\\| (m/s²) | RHO plans |\n"
                 "|---|---|---|---|---|---|---|---|---|\n" + "\n".join(rows)))

# %% [markdown]
# Distances are centre to centre (a 5 m car next to a 4.6 m car touches at about 4.8 m end to end, at
# 2 m side by side).
#
# ## The six sensor traces
#
# The paper's Fig. "Sensor recording results" shows what the car's integrated navigation system
# logged. Our stand-ins come from the logged states at $T = 0.1$ s (`episode_log.sensor_traces`):
#
# $$ r_k = \frac{\varphi_k-\varphi_{k-1}}{T}, \qquad a_{x,k} = \frac{v_k - v_{k-1}}{T}, \qquad
#    a_{y,k} = v_k\, r_k , $$
#
# the last one the centripetal acceleration of the kinematic bicycle (no slip). Because the RHO drives
# the env with $u = [v, \delta_f]$ and the env integrates exactly the bicycle, $r_k = v_k\tan\delta_{f,k}/L$
# holds to machine precision (tested). The dashed lines mark the pedestrian stepping out and the cut-in.

# %%
fig = plots_ch7.figure_sensor_traces(rv_logs)
plt.show()

# %% [markdown]
# Two things a real log would not show. The steering angle is **piecewise constant** over each 0.1 s
# step and can jump between steps as fast as the RHO's rate limit allows — a real steering column has
# its own dynamics and the yaw rate lags it. And longitudinal acceleration is the RHO's chosen speed
# change per step, bounded by its Δu limits, not a measured quantity with pitch, road grade and noise.
#
# ## The response to mixed dynamic traffic
#
# The paper's Fig. "Response results of the proposed algorithm for mixed dynamic traffic flow" comes
# from its *simulation* section: dense IDM+MOBIL traffic with pedestrians crossing at random. Our
# `mixed_traffic` scenario is the chapter-1 env with 16–22 vehicles and five pedestrians (gated by the
# stopping-distance rule of chapter 1). Top: the ego's speed (grey: the gap to the vehicle ahead in its
# lane); middle: its lateral position (lane centres dotted); bottom: the events — pedestrian crossings
# (thick: within 60 m ahead of the ego) and changes of the lead vehicle (a car cutting in, the ego
# changing lanes or overtaking).

# %%
mt_logs = pick_logs("mixed_traffic")
fig = plots_ch7.figure_mixed_traffic_response(mt_logs)
plt.show()
for lg in mt_logs:
    for line in diagnose(lg):
        print(line)

# %% [markdown]
# ## Evaluation on the course
#
# One run shows behaviour; a rate needs many. The chapter-6 `evaluate` command runs a method over
# seeded variants of a scenario with the same statistics as the table of chapter 6:
#
#     python -m selfevo_lite evaluate --method proposed --scenario real_vehicle_test --episodes 30 --seed 0 \
#         --out data/results/real_vehicle_test_proposed.json
#
# The shipped results, where they exist:

# %%
rows = []
for m in ("proposed", "proposed_no_detour", "bc_rho", "bc_rho_no_detour", "rule", "rl_rho", "rl"):
    p = paths.RESULTS / f"real_vehicle_test_{m}.json"
    if not p.exists():
        continue
    r = json.loads(p.read_text())
    steps = r.get("policy_steps")
    rows.append(f"| {m} | {r['episodes_total']} | {r['cumulative_reward']['mean']:.1f} ± {r['cumulative_reward']['std']:.1f} | "
                f"{r['avg_speed']['mean']:.2f} ± {r['avg_speed']['std']:.2f} | {r['collision_rate']:.1%} "
                f"[{r['collision_ci95'][0]:.0%}, {r['collision_ci95'][1]:.0%}] | {r['success_rate']:.1%} | {steps} |")
display(Markdown("| method | episodes | return | speed (m/s) | collision rate [95 % CI] | arrival | policy steps |\n"
                 "|---|---|---|---|---|---|---|\n" + "\n".join(rows)))


def load_result(name):
    f = paths.RESULTS / f"{name}.json"
    return json.loads(f.read_text()) if f.exists() else None


rvt = load_result("real_vehicle_test_proposed")
rvt_nd = load_result("real_vehicle_test_proposed_no_detour")
for label, res in (("with the static detour", rvt), ("without it", rvt_nd)):
    if res is None:
        print(f"proposed {label}: not shipped (the command in book/reproduce.md, section 3, writes it)")
        continue
    for s in res["per_seed"]:  # a learned method's rate is a mix of its training seeds: each seed on its own
        print(f"proposed {label:22s} training seed {s['train_seed']} ({s['policy_steps']} decisions): "
              f"{s['episodes_total']} episodes, {s['collisions']} collisions, arrival {s['success_rate']:.0%}, "
              f"mean speed {s['avg_speed']['mean']:.2f} m/s, detour decisions {s.get('rho_detour_decisions')}")
        for e in res["episode_records"]:  # what each collision was, read from its final scene
            if e["train_seed"] == s["train_seed"] and e["crashed"]:
                c = e["crash"]
                print(f"    variant {e['seed']}: {c['cause']}, ego at {c['ego_speed_mps']:.1f} m/s, "
                      f"the other at {c['other_speed_mps']:.1f} m/s")

# %% [markdown]
# A collision at an ego speed of 0 is a pedestrian who walked into the side of the standing car: the
# course keeps the gated variant's pedestrian rules (`scenarios.PEDESTRIAN_RULES`), which count every
# touch of a pedestrian, where the calibrated scenario the policies trained in counts only a touch the
# ego drives into (`pedestrian_at_fault_only`), so a policy learned there was never penalised for
# stopping where a pedestrian still has to cross.
#
# ### Why a policy stops short (without the detour)
#
# Where a training seed's policy did not arrive on some variant without the detour, the next cell drives
# that variant again with that policy and the same RHO (the evaluation's first such episode; the
# evaluation is deterministic, so it is the same episode) and prints its last decisions: the ego's state, the basic model's
# $\tilde a = [v_f, d_f]$, the SAC's $a$, λ, the mixed $a_{mix}$, the grid size $n$ with the lateral
# target it snaps to, and the RHO's status.
# Look for a **fixed point**: once the ego stands still behind the parked car, nothing in its
# observation changes, so a deterministic policy repeats the same action, the RHO repeats the same
# plan, and the episode ends at the time limit. Then read the lateral target the action snaps to and
# the solver's status of the last plan. If the target lies in a lane the parked car blocks and the plan
# is `optimal`, the RHO plans what it is asked (stay behind the car in that lane): the policy asks for
# the wrong lane. If the plan is `fallback_lane_keep`, the requested target's NLP failed (the status in
# brackets says how), and the next rung of the fallback ladder keeps the nearest lane centre at no more
# than the current speed, which from a standstill is a plan to stand, whatever the policy asks for: a
# fixed point of the optimiser's fallback. Chapter 6 found a third kind, a standing previous plan that
# warm-starts the next solve at a stationary point of the NLP; the cell drives the variant again with
# `standstill_cold_start`, which removes that one. Last, the cell drives the same variant with the
# detour on, and then every variant of the seed that did not arrive, and counts how each one ends.
#
# The variant the cell prints in full is the rarer kind: the policy asks for the free lane (y = 0; the
# parked car spans y ≈ 4.5–7.9 m, so with the ego's half width and the lateral margin both other
# lanes are blocked), the NLP for that target runs to the iteration cap from 3 m behind the car, and the
# lane-keep plan stands; the warm-start option changes nothing, and the detour, which moves the target
# before the NLP is written, gets the car round. In the other eleven the policy asks for y = 8 m, the
# lane the car's large-y end blocks, and the RHO keeps it behind the car as it should. Either way the
# RHO never plans into the obstacle. In those eleven the lane is the policy's choice, made (or not)
# early enough, and a policy that never saw a parked car in training has no reason to make it; in the
# twelfth the choice is right but comes too late for the optimiser's fallback ladder, and only the
# detour gets the car round.

# %%
stuck_runs = []
for res in (rvt_nd, rvt):  # without the detour first; a policy stuck even with it would show up second
    for s in (res or {}).get("per_seed", []):
        miss = [e for e in res["episode_records"]
                if e["train_seed"] == s["train_seed"] and timed_out(e)]
        if miss and s["train_seed"] not in {r[0]["train_seed"] for r in stuck_runs}:
            stuck_runs.append((s, miss))
for s, misses in stuck_runs:
    e, n_miss = misses[0], len(misses)
    pol_s = paths.ROOT / s["policy"]
    setup_s = MethodSetup.of_policy_file("proposed", pol_s)  # with the RHO this evaluation recorded
    setup_s = setup_s.with_rho(from_dict(rho.RHOConfig, s["rho"])) if s.get("rho") else setup_s
    r_used = setup_s.rho
    lg = record_episode(setup_s, "real_vehicle_test", e["seed"], max_decisions=paths.scale(120, 40))
    print(f"RHO of this run: static_detour = {r_used.static_detour}")
    ego = lg.ego()
    print(f"training seed {s['train_seed']} ({s['policy_steps']} decisions): {n_miss} of {s['episodes_total']} "
          f"variants not arrived; variant {e['seed']} driven again for {len(lg.decisions)} decisions: "
          f"x = {ego['x'][-1]:.1f} m, y = {ego['y'][-1]:.1f} m, v = {ego['speed'][-1]:.1f} m/s")
    for d in lg.decisions[-4:]:
        print(f"  t = {d['t']:5.1f} s  ã = [{d['a_tilde'][0]:5.2f}, {d['a_tilde'][1]:5.2f}]  "
              f"a = [{d['a'][0]:5.2f}, {d['a'][1]:5.2f}]  λ = {d['lam']:.2f}  "
              f"a_mix = [{d['a_mix'][0]:5.2f}, {d['a_mix'][1]:5.2f}]  n = {d['n']} → {d['d_closest']:.2f} m  RHO: {d['rho_status']}")
    if lg.plans:
        reach = np.ptp(np.asarray(lg.plans[-1]["states"])[:, :2], axis=0)
        print(f"  the last RHO plan (target {np.round(lg.plans[-1]['target'], 2).tolist()}) moves the ego "
              f"{reach[0]:.2f} m along and {reach[1]:.2f} m across the road over its horizon; "
              f"the solver's status: {lg.plans[-1]['solver_status']}")
    last = lg.frames[-1]
    ahead = [p for p in last["parts"] if p[1] == "obstacle" and p[2] > ego["x"][-1]]
    if ahead:  # bumper to the parked car's bounding box (its rotated footprint's x extent), as the RHO sees it
        p = min(ahead, key=lambda q: q[2])
        ex = 0.5 * (abs(math.cos(p[6])) * p[4] + abs(math.sin(p[6])) * p[5])
        ey = 0.5 * (abs(math.sin(p[6])) * p[4] + abs(math.cos(p[6])) * p[5])
        print(f"  the ego's front is {p[2] - ex - (ego['x'][-1] + EGO_LENGTH_M / 2):.2f} m from the parked car's bounding box "
              f"(the RHO keeps at least margin_lon_m = {rho.RHOConfig().margin_lon_m} m), which spans "
              f"y = {p[3] - ey:.1f} to {p[3] + ey:.1f} m")
    spread = np.ptp(np.array([d["a_mix"] for d in lg.decisions[-10:]]), axis=0)
    moved = float(np.hypot(np.ptp(ego["x"][-50:]), np.ptp(ego["y"][-50:])))
    print(f"  over the last 10 decisions a_mix varies by [{spread[0]:.3f}, {spread[1]:.3f}] and over the last "
          f"5 s the ego moved {moved:.2f} m: " + ("a fixed point" if spread.max() < 0.05 and moved < 0.1
                                                    else "not a fixed point"))
    lg3 = record_episode(setup_s.with_rho(standstill_cold_start=True), "real_vehicle_test", e["seed"],
                         max_decisions=paths.scale(120, 40))
    o3, ego3 = lg3.outcome, lg3.ego()
    print(f"  with standstill_cold_start (chapter 6's warm-start trap ruled out): "
          f"{'COLLISION' if o3['crashed'] else ('arrived' if o3['arrived'] else 'not arrived')} after "
          f"{o3['sim_time_s']:.1f} s, x = {ego3['x'][-1]:.1f} m, v = {ego3['speed'][-1]:.1f} m/s")
    if not r_used.static_detour:  # the same variant with the detour on
        lg2 = record_episode(setup_s.with_rho(static_detour=True), "real_vehicle_test", e["seed"])
        o2 = lg2.outcome
        print(f"  with the static detour: "
              f"{'COLLISION' if o2['crashed'] else ('arrived' if o2['arrived'] else 'time limit')} after "
              f"{o2['sim_time_s']:.1f} s")
    ends = collections.Counter()  # every variant of this seed that did not arrive: what it asks for at the end
    for m_ in misses:  # the first is the one recorded above
        lg_m = lg if m_ is e else record_episode(setup_s, "real_vehicle_test", m_["seed"],
                                                 max_decisions=paths.scale(120, 40))
        ends[(round(lg_m.decisions[-1]["d_closest"], 1), lg_m.plans[-1]["status"])] += 1
    print(f"  at the end of its {n_miss} variants not arrived, (lateral target it snaps to in m, the RHO's plan): "
          + ", ".join(f"{d_c:.1f} m, {st}: {k}" for (d_c, st), k in sorted(ends.items())))

# %% [markdown]
# ## 3D replay
#
# The same episode in 3D with [meshcat](https://github.com/meshcat-dev/meshcat-python): the road and
# its lines, vehicles as boxes (ego blue, other traffic grey, the cut-in vehicle cyan, the obstacle brown), the pedestrian
# as a red cylinder and the ego's current RHO plan as a yellow line (for the RHO methods). The
# viewer follows the ego; drag to rotate, scroll to zoom, and use *Open Controls → Animations* to
# play, pause or scrub.
#
# The page below is **self-contained**: `replay3d.OfflineWindow` keeps meshcat's scene tree in this
# process (no server), and `vis.static_html()` inlines meshcat's three.js bundle and every scene
# command, so it works offline and inside the built book. Set `LIVE_VIEWER = True` to start meshcat's
# own local server instead and get a live viewer in Jupyter (it opens a ZeroMQ socket and a local web
# server; not used when the book is built).

# %%
LIVE_VIEWER = False

replay_log = rv_logs[0]
print(f"replaying: {replay_log.label}, {len(replay_log.frames)} frames, {len(replay_log.plans)} RHO plans")
if LIVE_VIEWER:
    vis = replay3d.replay(replay_log, live=True)
    display(vis.jupyter_cell(height=480))
else:
    page = replay3d.static_replay_html(replay_log, stride=2)
    print(f"static page: {len(page) / 1e6:.2f} MB, external URLs: {replay3d.external_urls(page)}")
    display(HTML(replay3d.iframe_html(page, height_px=480)))

# %% [markdown]
# `python -m selfevo_lite replay3d data/episodes/<episode>.json.gz --out replay.html` writes the same
# page to a file you can open in any browser.
#
# ## The sim-to-real gap
#
# Passing this course in simulation is necessary, not sufficient. What the simulation leaves out:
#
# * **Perception.** The planner reads exact positions, sizes, headings and speeds of every
#   participant (`Scene`). A real car gets them from lidar/camera/radar fusion: noisy, late, sometimes
#   missing (a pedestrian stepping out from behind the parked car is *occluded* — in our scene she is
#   seen through it). The constant-velocity prediction of the RHO is only as good as the tracker's
#   velocity estimate.
# * **Vehicle dynamics.** Our ego *is* the kinematic bicycle the RHO predicts with: no slip, no steering
#   actuator lag, no tyre saturation, speed set exactly each step. A real car has a steering column,
#   brake and engine dynamics and a low-level controller that tracks $[v, \delta_f]$ imperfectly; the
#   RHO then plans with a model that is wrong.
# * **Timing.** Everything here is synchronous at 0.1 s. On ROS, sensing, planning (IPOPT) and
#   actuation run asynchronously with jitter; a plan is applied to a state that has moved on.
# * **Localisation and measurement.** The paper's traces come from an integrated navigation system
#   (GNSS + IMU) whose gyros measure yaw rate directly. Differentiating a noisy heading is a poor
#   substitute, as the next cell shows.
# * **The scenario itself** is scripted and injected (as the paper's virtual traffic is): the cut-in
#   vehicle and the pedestrian follow rules, not intentions; the road is straight and flat.

# %%
rng = np.random.default_rng(0)
e = rv_logs[0].ego()
clean = sensor_traces(rv_logs[0])["yaw_rate_dps"]
sigma_deg = 0.1  # a good INS heading: ~0.1 deg noise
noisy_heading = e["heading"] + np.radians(sigma_deg) * rng.standard_normal(len(e["heading"]))
noisy = np.degrees(np.diff(noisy_heading) / 0.1)
print(f"yaw rate from the clean heading: std {clean.std():.2f} deg/s; from a heading with {sigma_deg} deg noise: "
      f"error std {np.std(noisy - clean):.2f} deg/s (theory: sqrt(2)·σ/T = {np.sqrt(2) * sigma_deg / 0.1:.2f})")

# %% [markdown]
# ## Exercises
#
# :::{exercise} Yaw rate and lateral acceleration from the log
# :label: ch07-sensor-signals
#
# Given the logged time stamps $t_k$ (s),
# headings $\varphi_k$ (rad) and speeds $v_k$ (m/s), $k = 0..K-1$, return the yaw rate
# $r_k = (\varphi_k - \varphi_{k-1})/(t_k - t_{k-1})$ in rad/s and $a_{y,k} = v_k r_k$ in m/s², both
# for $k = 1..K-1$ (arrays of $K-1$ values). The grader checks straight driving, a steady turn, an
# S-bend while braking, a different sampling interval, a heading that wraps through ±π, and a recorded
# episode against `episode_log.sensor_traces`.
# :::

# %%
from selfevo_lite.exercises import check


def sensor_signals(t, heading, speed):
    """Return (yaw_rate in rad/s, a_lat in m/s²), arrays of K − 1 values."""
    yaw_rate = np.diff(heading) / 0.1  # TODO: is Δt always 0.1 s? what if the heading wraps through ±π?
    a_lat = np.asarray(speed)[:-1] * yaw_rate  # TODO: which speed belongs to the interval k-1 → k?
    return yaw_rate, a_lat


try:
    check("ch07.sensor_signals", sensor_signals)
except Exception as exc:  # the notebook keeps running whatever happens
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch07-sensor-signals
# :class: dropdown
# ```
#
# Divide by each interval's own $t_k - t_{k-1}$ (logs need not be sampled at 0.1 s), unwrap the heading
# before differencing (a jump from $+\pi$ to $-\pi$ is a small turn, not $-2\pi$), and pair $r_k$ with
# $v_k$, the speed at the end of the interval, as `episode_log.sensor_traces` does.

# %% tags=["solution"]
def solution_sensor_signals(t, heading, speed):
    t, phi, v = (np.asarray(a, dtype=float) for a in (t, heading, speed))
    yaw_rate = np.diff(np.unwrap(phi)) / np.diff(t)  # rad/s, k = 1..K-1
    return yaw_rate, v[1:] * yaw_rate  # a_y,k = v_k r_k (m/s²)


assert check("ch07.sensor_signals", solution_sensor_signals).passed  # the solution scores full marks

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# :::{exercise} A course of your own: two pedestrians
# :label: ch07-two-pedestrians
#
# Write `two_pedestrians(seed)` returning a `ScenarioEnv` config with **two** sudden pedestrians
# (`cfg["scripted"]["pedestrians"]`, a list of dicts with `x_m`, `side` 'left'/'right', `speed_mps`), at
# least 30 m apart, seeded by `np.random.default_rng(seed)`. Start from `scenarios.real_vehicle_test(seed)`.
# The grader checks the **config alone**, on two seeds: that `ScenarioEnv` accepts it, with both
# crossings between 40 m ahead of the ego's start and 20 m before the road's end; that it is
# deterministic in the seed and that the seed moves it; that both pedestrians step into the lane of an
# ego that drives straight on without reacting; and that each step-out leaves an attentive driver
# (0.5 s reaction, braking at 5 m/s²) room to stop — a course nobody could drive without a collision
# tests nothing. Whether a policy then drives your course without a collision is a question about the
# policy: evaluate it as in *Evaluation on the course* above.
# :::

# %%
def two_pedestrians(seed):
    """A ScenarioEnv config (from scenarios.real_vehicle_test(seed)) with two sudden pedestrians."""
    raise NotImplementedError("two pedestrians in cfg['scripted']['pedestrians'], drawn from the seed")


try:
    check("ch07.two_pedestrians", two_pedestrians)
except Exception as exc:
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch07-two-pedestrians
# :class: dropdown
# ```
#
# Drop the course's other events (the obstacle and the cut-in vehicle), so each pedestrian is the only
# event in its stretch, and place one from each kerb far enough apart; the seed moves each crossing by
# ±5 m. Walking speeds of 1.2–1.4 m/s with the step-out rule's defaults leave an attentive driver room
# to stop.

# %% tags=["solution"]
def solution_two_pedestrians(seed):
    rng = np.random.default_rng(seed)
    cfg = scenarios.real_vehicle_test(seed)
    cfg["obstacles"] = []
    cfg["scripted"] = {
        "pedestrians": [
            {"x_m": 160.0 + float(rng.uniform(-5, 5)), "side": "left", "speed_mps": 1.4},
            {"x_m": 280.0 + float(rng.uniform(-5, 5)), "side": "right", "speed_mps": 1.2},
        ],
        "cut_in": None,
    }
    return cfg


assert check("ch07.two_pedestrians", solution_two_pedestrians).passed  # the solution scores full marks

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# ## What we changed, and what is ours
#
# * **No car, no ROS, no test field**: the course is rebuilt in the chapter-1 highway-env environment
#   on a straight 3-lane, 430 m road; the paper does not give the placements, so the numbers in the
#   table above are **ours**.
# * The "sudden" pedestrian's step-out rule, the cut-in vehicle's three-phase script and its
#   appearance 15 m behind the ego are our design, chosen so that every event forces a reaction
#   (tested: a non-reacting ego collides) yet leaves a braking distance.
# * The sensor traces are finite differences of simulated states, not measurements.
# * The mixed-traffic figure is drawn from our chapter-1 env (not MetaDrive), with our traffic density
#   and pedestrian rules.
# * The shipped proposed policies were trained for 200k decisions, a quarter of the paper's 800k steps
#   (the `method_status` line above prints each one's count).
