# %% [markdown]
# # 9 · Appendix: engineering notes — the scenario's runs, presets, stalls, the cost of a decision, seeds
#
# Chapter 6 reports whether the paper's claims hold. This page keeps the measurements behind it that are
# about the book's runs rather than the paper: every run the book ships in the calibrated scenario, the
# fast training preset against the default, the RL+RHO episodes that stall short of the destination, the
# proposed actor at step 0, what one decision of training costs and how close the SAC update runs to its
# floating-point floor, and how far apart two seeds of one method land. Every number is printed by the
# cells from the shipped files; the commands that made them are in `data/MANIFEST`.

# %%
%matplotlib inline
from selfevo_lite import paths

QUICK = paths.quick()
print("quick mode:", QUICK)

# %%
import itertools
import json
import time

import matplotlib.pyplot as plt
import numpy as np
import torch
from IPython.display import Markdown, display

from selfevo_lite import agents, mixing
from selfevo_lite.figures import figstyle, plots, results_table
from selfevo_lite.kinematics import DT_S, EGO_LENGTH_M
from selfevo_lite.rho import weigh_last_plan
from selfevo_lite.sim.state import STATE_DIM
from selfevo_lite.study.evaluation import evaluation_of_seeds, seed_parts, shipped_policy_env, timed_out, truncate_evaluation
from selfevo_lite.train_config import load_train_config

torch.set_num_threads(1)
runs = plots.load_runs()

# %% [markdown]
# ## The scenario, and every run in it
#
# The table is measured in the book's scenario, chapter 1's **calibrated** variant: pedestrians who
# step out inside the stopping distance of a driver faster than $v_c$ = 8 m/s but never inside a
# cautious driver's, their share calibrated so that the rule driver collides about as often as the
# paper's rule baseline. In the **gated** variant, where every pedestrian waits until the ego could
# stop, every method that brakes for what it sees arrives without collisions and no table can rank
# them (`--env gated` trains and evaluates there). Here is every evaluation this book ships in the
# calibrated scenario, on the same seeded episodes (seeds from 1000), next to the paper's Table I: the
# two drivers that calibrated it, BC+RHO with either basic model of chapter 2, and each learned
# method's runs with either preset, on all 300 episodes each run was evaluated on, as chapter 6's table
# takes them. The commands are in `data/MANIFEST` beside each file.

# %%
PAPER_COLLISION_PCT = {"rl": 10.0, "rl_rho": None, "proposed": 0.0}  # Table I; the paper has no RL+RHO row
# each learned method's evaluations per preset: {preset: {method: evaluation}}; the default preset's are
# the runs of data/runs/ (every seed's 300 episodes), the fast preset's those of data/runs_fast/
by_preset = {"default": {m: ev for m in agents.LEARNED if (ev := seed_parts(m)) is not None},
             "fast": {m: json.loads(f.read_text()) for m in agents.LEARNED
                      if (f := paths.RESULTS / f"eval_calibrated_{m}_fast.json").exists()}}
# the comparisons below: each preset's first seed, for every method (the section on cost sets further
# seeds against each other); `fast0` is the fast preset's
first_seed = {pr: {m: evaluation_of_seeds(ev, ev["train_seeds"][:1]) for m, ev in evs.items()}
              for pr, evs in by_preset.items()}
fast0 = first_seed["fast"]
calibration = json.loads((paths.RESULTS / "calibration.json").read_text())  # chapter 1's calibrate-env
CALIBRATED = [  # (label, evaluation, paper's collision rate %)
    ("rule driver, 12 m/s", calibration["variants"]["calibrated"]["rule"], 3.3),
    ("cautious rule driver, 8 m/s", calibration["variants"]["calibrated"]["rule_cautious"], None),
    ("BC+RHO, model sees its action history", json.loads((paths.RESULTS / "calibration_bc_rho.json").read_text()), None),
    ("BC+RHO, the book's model (no history)",
     json.loads((paths.RESULTS / "ablation/calibrated_bc_rho_nohistory.json").read_text()), 6.6),
]
if "gated" in calibration["variants"]:  # the same driver where every pedestrian waits for it
    CALIBRATED.insert(2, ("rule driver, 12 m/s, gated variant", calibration["variants"]["gated"]["rule"], None))
for pr, evs in by_preset.items():
    for m, ev in evs.items():
        CALIBRATED.append((f"{agents.LABELS[m]} (seed {', '.join(map(str, ev['train_seeds']))}, {pr})", ev,
                           PAPER_COLLISION_PCT[m]))
cc = json.loads((paths.RESULTS / "eval_calibrated_proposed_collision_cost_2000.json").read_text())
CALIBRATED.append(("Proposed with c_c = −2000 (seed 0, fast)", cc, None))  # the reward test below


def close_step_outs(crashes: list[dict]) -> int | None:
    """How many of these crash reports are close step-outs; None when a report predates the flag."""
    return sum(bool(c["close_step_out"]) for c in crashes) if all("close_step_out" in c for c in crashes) else None


print(f"{'':44s} {'collisions':>20s} {'close':>6s} {'arrived':>8s} {'timed out':>9s} {'speed':>7s}  paper")
for label, r, paper in CALIBRATED:
    recs = r.get("episode_records")
    lo, hi = r["collision_ci95"]
    crashes = [e["crash"] for e in recs if e.get("crashed")] if recs else r["crashes"]  # calibrate-env lists its own
    close = close_step_outs(crashes)
    n_out = sum(timed_out(e) for e in recs) if recs else None
    rate = f"{r['collisions']}/{r['episodes_total']} ({100 * lo:.1f}–{100 * hi:.1f} %)"
    print(f"{label:44s} {rate:>20s} "
          f"{'–' if close is None else close:>6} {100 * r['success_rate']:7.1f} % "
          f"{'–' if n_out is None else n_out:>9} {r['avg_speed']['mean']:5.2f} m/s  "
          + ("–" if paper is None else f"{paper:.1f} %"))

# %% [markdown]
# ("close": how many of the collisions were close step-outs, where the file records it; "timed out":
# episodes that ended at the 90 s limit without arriving or colliding; the interval is Wilson's.)
#
# What the rows say about the paper's claims, in this scenario:
#
# * The rule driver collides at a rate of the paper's order, and the same driver at $v_c$ does not hit a
#   pedestrian: the scenario is hard and fair, as chapter 1 set out.
# * BC+RHO never collides, where the paper's collides in 6.6 % of its runs. With the book's basic model,
#   which does not see its own last commands, it arrives in every episode; with the model that
#   sees them it stops for a pedestrian and then asks for the speed it already has until the time runs
#   out (chapter 2), its failure of another kind: no collision, but episodes that time out.
# * RL collides most, as in the paper, and more often than the paper's 10 %. It steers with the finer
#   range of the RL study below (±0.1 rad, 5.7°), which a direct-control baseline needs to stay on the
#   road; even so a share of its collisions are the road edge.
# * RL+RHO and the proposed method collide in a few per cent of the episodes, all but one of them close
#   step-outs (the one: a car that cut into RL+RHO's ego as it stood braking). The optimiser keeps them
#   on the road and clear of traffic, but no optimiser stops a car at 13 m/s for a pedestrian who steps
#   out inside its stopping distance, and both learnt to drive faster than the rule driver. RL+RHO's
#   default runs also time out now and then, nearly all of them its seed 2 (below).
#
# The learned rows are runs of 200k decisions, with the default preset (the table's runs, `data/runs/`)
# or the fast one (`data/runs_fast/`; the section on cost below compares the two): where a row names
# several seeds, their policies pooled, each on the same 300 episodes (the collisions column counts them
# over all of the row's seeds). The comparisons that follow take the run of seed 0 of each preset, then
# the default preset's seeds pooled. The learning curves of the fast runs (the default preset's are the
# chapter's first figure), and a line per run of either preset, on its periodic evaluations and its
# training episodes:

# %%
fast_runs = plots.load_runs(paths.DATA / "runs_fast")
preset_runs = {"fast": fast_runs, "default": runs}
fig = plots.fig_learning_curve(fast_runs, results={}, refs={})
fig.suptitle("Fast preset: " + "; ".join(f"{agents.LABELS[m]} seed {', '.join(map(str, sorted(s)))}"
                                         for m, s in fast_runs.items()), fontsize=8)
plt.show()
fig = plots.fig_curve_panels(fast_runs)
plt.show()
EDGE = 25_000  # decisions: the training episodes at the start and at the end of a run that the line compares
for pr, pruns in preset_runs.items():
    for m, seeds in pruns.items():
        for s, rec in seeds.items():
            fr = rec["run"]
            steer = fr["config"]["env"].get("direct_steer_max_rad")
            cv = rec["curve"]
            half = len(cv) // 2
            hits = [sum(float(r["collision_rate"]) > 0 for r in part) for part in (cv[:half], cv[half:])]
            end = [float(e["crashed"]) for e in rec["episodes"] if int(e["end_step"]) > fr["num_timesteps"] - EDGE]
            start = [float(e["crashed"]) for e in rec["episodes"] if int(e["end_step"]) <= EDGE]
            print(f"{agents.LABELS[m]} seed {s}, {pr} preset"
                  + (f", steering range ±{steer} rad" if steer else "")
                  + f": {fr['num_timesteps']} decisions, {fr['timing']['decisions_per_s']:.1f} decisions/s over "
                  f"{fr['timing']['wall_s'] / 3600:.1f} h of wall time; periodic evaluations with a collision: "
                  f"{hits[0]} of the first {half}, {hits[1]} of the last {len(cv) - half}; training episodes "
                  f"with a collision: {np.mean(start):.1%} in the first {EDGE:,} decisions, {np.mean(end):.1%} in the last")
    reach = plots.first_reach_step(pruns, "proposed", "rl_rho", plots.REACH_WINDOW)  # the return figure's dotted line
    if reach is not None:
        print(f"{pr} preset: proposed first reaches RL+RHO's final return at {reach:,} decisions")

# %% [markdown]
# The proposed run against each other method's run of the same preset and seed, on the same episodes: a
# metric *separates* when the two 95 % intervals do not overlap (`results_table.agreement`), and
# "higher"/"lower" is the first evaluation's side; then the two RHO methods with every default-preset
# seed pooled, as the table pools them, the episodes of each run that ran out of time (the first of each
# driven again), and the mean λ of every proposed policy per context.

# %%
def crash_kinds(ev: dict) -> str:
    crashes = [e["crash"] for e in ev["episode_records"] if e["crashed"]]
    edge = sum(c["cause"].startswith("road edge") for c in crashes)
    close = close_step_outs(crashes)
    return (f"{len(crashes)} collisions: {edge} road edge, "
            + ("close step-outs not recorded" if close is None else f"{close} close step-outs"))


def on_shared_episodes(a: dict, b: dict) -> tuple[dict, dict]:
    """``a`` and ``b`` reduced to the episodes both were evaluated on (the first of them, per training seed)."""
    n = min(a["episodes"], b["episodes"])
    return truncate_evaluation(a, n), truncate_evaluation(b, n)


def show_agreement(title: str, a: dict, b: dict) -> dict:
    """Print :func:`results_table.agreement` of ``a`` and ``b`` on the episodes both were evaluated on
    (:func:`on_shared_episodes`) under ``title``, with the collisions of each by kind; return it."""
    a, b = on_shared_episodes(a, b)
    print(f"{title} [{a['episodes']} episodes per policy; {crash_kinds(a)} vs {crash_kinds(b)}]")
    ag = results_table.agreement(a, b)
    print("\n".join(results_table.agreement_lines(ag)))
    return ag


for pr, evs in first_seed.items():  # the proposed run against each other method's, same preset and seed
    for m, ev in evs.items():
        if m != "proposed" and "proposed" in evs and ev["train_seeds"] == evs["proposed"]["train_seeds"]:
            show_agreement(f"Proposed vs {agents.LABELS[m]} ({pr} preset, seed "
                           f"{ev['train_seeds'][0]}):", evs["proposed"], ev)
default_evs = by_preset["default"]
if {"proposed", "rl_rho"} <= default_evs.keys():  # the table's pair of RHO methods, every default seed pooled
    show_agreement(f"Proposed vs RL+RHO (default preset, seeds {default_evs['proposed']['train_seeds']} pooled, "
                   "all 300 episodes of each):", default_evs["proposed"], default_evs["rl_rho"])
STALL_MPS = 1.0  # below this speed for the rest of an episode, the ego has stalled


def replay_stall(m: str, s: int, episode_seed: int, rho_changes: dict | None = None) -> tuple[bool, str]:
    """Drive one timed-out evaluation episode again with the shipped policy of ``m``, seed ``s`` (the
    evaluation is deterministic, so it is the same episode); (arrived, what happened): where the ego fell
    below STALL_MPS for good, how far from the destination it ended, the v_f that a_mix asked for from then
    on, and whether the optimiser's last plan is the best plan of its NLP that other starts find (:func:`weigh_last_plan`);
    ``rho_changes``: RHOConfig overrides on the RHO the policy was trained with."""
    env, agent = shipped_policy_env(m, s, rho_changes)
    planner = env.planner  # the RHO of the wrapper (chapter 3) that drives this episode
    obs, _ = env.reset(seed=episode_seed)
    x, v, v_f, side = [], [], [], []  # per decision, after it: the ego's x (m), speed (m/s), a_mix's v_f
    # (m/s) and how far to the side of the ego its snapped lateral target lies (m)
    while True:
        obs, _, term, trunc, info = env.step(agent.act(obs, env))
        ego = env.unwrapped.scene().ego
        x.append(ego.x)
        v.append(ego.speed)
        d = info[mixing.DECISION_KEY]
        v_f.append(d.a_mix[0])
        side.append(abs(d.d_closest - ego.y))
        if term or trunc:
            break
    e_cfg = env.unwrapped.env_cfg
    goal = e_cfg.road_length_m - EGO_LENGTH_M / 2  # the ego's x when its front arrives
    near = sum(abs(p.x - x[-1]) < 40 for p in env.unwrapped.scene().participants)
    if info["arrived"]:
        return True, f"episode {episode_seed}: arrived after {len(x) * e_cfg.decision_steps * DT_S:.1f} s"
    k = next((i for i in range(len(v)) if max(v[i:]) < STALL_MPS), None)
    if k is None:
        return False, f"episode {episode_seed}: it never stalled, and ended {goal - x[-1]:.1f} m before the destination"
    t_s = (k + 1) * e_cfg.decision_steps * DT_S
    scene = env.unwrapped.scene()
    return False, (f"episode {episode_seed}: below {STALL_MPS} m/s for good from t = {t_s:.1f} s, "
                   f"{goal - x[k]:.1f} m before the destination; ended {goal - x[-1]:.1f} m before it, heading "
                   f"{np.degrees(scene.ego.heading):.0f}°, a_mix asking for v_f = {np.mean(v_f[k:]):.2f} m/s meanwhile with a "
                   f"lateral target {np.mean(side[k:]):.1f} m to the side, {near} road users within 40 m at the end.\n"
                   f"      At the end: " + weigh_last_plan(planner, scene, float(d.a_mix[0]), float(d.d_closest)).summary())


for m, ev in default_evs.items():  # the episodes that ran out of time: neither a collision nor an arrival
    for s in ev["train_seeds"]:
        out = [r for r in ev["episode_records"] if r["train_seed"] == s and timed_out(r)]
        if out:
            done = [r["route_completion"] for r in out]
            print(f"{agents.LABELS[m]} seed {s}: {len(out)} of its episodes timed out, at a mean speed of "
                  f"{np.mean([r['avg_speed'] for r in out]):.1f} m/s and {min(done):.1%}–{max(done):.1%} of the route;"
                  f" the first, driven again: " + replay_stall(m, s, out[0]["seed"])[1])
            for r in out[:paths.scale(len(out), 1)]:  # with standstill_cold_start, until one stalls all the same
                arrived, text = replay_stall(m, s, r["seed"], {"standstill_cold_start": True})
                print("   with standstill_cold_start: " + text)
                if not arrived:
                    break
            train_eps = runs.get(m, {}).get(s, {}).get("episodes", [])  # the stochastic policy while it learned
            if train_eps:
                n_out = sum(timed_out(e) for e in train_eps)
                print(f"   its training episodes: {n_out} of {len(train_eps)} timed out")
for pr, evs in by_preset.items():  # chapter 3's λ per context, for every proposed policy
    for ps in evs.get("proposed", {}).get("per_seed", []):
        print(f"Proposed (seed {ps['train_seed']}, {pr}), mean λ per context: "
              + ", ".join(f"{c} {v['mean']:.2f} ({v['decisions']} decisions)" for c, v in ps["lambda_by_context"].items())
              + f"; mean n {ps['n_mean']:.1f}")

# %% [markdown]
# What the lines above say, one finding at a time:
#
# * **λ.** Two of the three default proposed seeds and the fast run keep a mean λ near 0.9 in every
#   context, pedestrians included: they lean on their own action, not on the basic model's (which, driven
#   alone as BC+RHO, never collides there). Seed 2 leans on the basic model more, most of all beside
#   traffic, and drives as fast and collides as often as seed 1 all the same.
# * **Five periodic episodes cannot see learning.** The default proposed run of seed 0 has no periodic
#   evaluation with a collision in the second half of the run, yet collides in 22 of the 300 held-out
#   episodes, all close step-outs, and its training episodes end in a collision more often in its last
#   25k decisions than in its first. RL+RHO's default run shows the same limit the other way round.
# * **Seeds of one method.** The proposed seeds collide in 22, 10 and 10 of the same 300 episodes at the
#   same speed, and no metric separates any two of them (the seed section below): 22 and 10 are draws of
#   one method. RL+RHO's seeds collide in 13, 11 and 18; the intervals of all six default runs with the
#   RHO overlap.
# * **Proposed against RL+RHO.** With the fast preset the two collide equally often (about half of the
#   collisions in the same episodes) and the proposed policy drives faster and arrives sooner; the
#   default preset's pair of the same seed does not repeat that lead. Over all three default seeds the
#   two collide equally often (42 of 900 episodes each): the optimiser alone gives a SAC policy the same
#   safety. Pooled, the proposed method drives faster and arrives sooner, but that difference is RL+RHO's
#   seed 2's, which drives slower and runs out of time in 14 episodes a few metres short of the line.
# * **The first-reach mark.** Proposed first reaches RL+RHO's final return (both averaged over
#   `plots.REACH_WINDOW` evaluations) at the same early step with either preset (printed above): both
#   curves start at the return of an arrival, so the mark says nothing of learning efficiency here,
#   and chapter 6's learning curve leaves it out.
# * **RL**, with the finer steering, still collides most, and about a third of its collisions are the
#   road edge. One seed of each preset is one sample of each method: the intervals say what 300 episodes
#   of one policy separate, not how far another seed would land (the seed section below measures that).
#
# **The runs that time out.** RL+RHO's timed-out episodes all end with 97–99.9 % of the route behind
# them (the lines above), and the first of each run, driven again, shows how: on an empty road within 20
# m of the destination the ego falls below 1 m/s and stays there until the 90 s run out. Seed 2's policy
# asks for a crawl (v_f ≈ 0.3 m/s) and creeps to within a few decimetres of the line; seed 1's asks for
# 1.9 m/s, but towards a lateral target two lanes over, and from a standstill the optimiser's plans
# barely move the car. Both are fixed points of a deterministic policy: near the end of the road nothing
# in the scene changes, so neither does the action. While they learned, the stochastic policies ran out
# of time in 2 % (seed 1) and 0.5 % (seed 2) of their episodes; seed 2's deterministic policy does in 5
# % of the held-out ones. No proposed episode times out.
#
# Seed 1's stall is the optimiser's doing. Each solve is warm-started from the previous plan, shifted by
# a decision; once the ego stands, that plan stands too, and at v = 0 the bicycle's motion does not
# depend on its steering, so standing still is a stationary point of the NLP, which IPOPT reports as
# solved (no fallback, no cold retry). Each stalled replay ends by weighing the optimiser's last plan
# against other plans for the same scene and target (`rho.weigh_last_plan`): its objective J, that of
# a cold-started solve, and those of the plan's NLP and of the cold start's with every speed from step
# 10 on bounded below by 0.5 to 3 m/s (the lines print the cold start's; the NLP is not convex, so these
# find plans, not the best one; chapter 6's last exercise has you write this test with
# `RecedingHorizonOptimizer.last_objective` and `objective_with_min_speed`). In episode 1020 the
# standing plan costs J ≈ 160 and the
# cold-started plan, which drives off, ≈ 127 (the lines above): a better plan exists, and the warm start
# keeps the solver away from it. `RHOConfig.standstill_cold_start` starts such a solve cold (a rollout
# towards the reference speed) instead; driven with it, the same policy leaves episode 1020 at once and
# arrives. Over the table's episodes it rescues only that one (chapter 5's `standstill_cold` ablation
# lines: RL+RHO arrives in 93.3 % of them instead of 93.0 %, with the same 15 collisions; the proposed
# method's evaluation does not change). The other five stall with it too, and the two the cell drives
# (each run's first that still stalls) for another reason: no plan found costs less than the one the
# optimiser returns. Seed 1's second timed-out episode ends half a metre before the line, the car turned
# 27° away from the lateral target the policy keeps asking for, 2.2 m to its side; within the 2 s
# horizon every plan that moves takes it further from that target before it can turn back, and the
# faster it moves the more it costs, so standing is what the cost asks for. Seed 2's asks for a crawl,
# and the crawl is what its NLP asks for. The terminal cost of a 2 s horizon knows nothing about the
# destination, and a deterministic policy that keeps asking for the same target keeps getting the same
# plan: these stalls are the policy's, with an optimiser that does what it is asked. The book's runs keep
# the RHO they were trained with.
#
# ### The first evaluation: the proposed method at step 0
#
# Chapter 3 initialises the actor so that its deterministic action is λ ≈ 0.02 with the η that gives
# BC+RHO's n: at step 0 the proposed method should drive like the basic model through the optimiser,
# and the paper's claim that it *starts* from the basic model's performance rests on that. The 5-episode
# point at step 0 of the curve is too small a sample to test it, so the actor as initialised was exported
# and driven on the first 100 of the episodes of the rows above. `train --steps 1` exports it: the run
# stops at the end of its first training episode, which lies inside the random warm-up of chapter 3, so
# no gradient step has been made (`train --method proposed --seed 0 --steps 1 --run-dir
# data/runs/step0/proposed/0`). Against BC+RHO with the same basic model:

# %%
step0 = json.loads((paths.RESULTS / "eval_calibrated_proposed_step0.json").read_text())
safe = json.loads((paths.RESULTS / "ablation/calibrated_bc_rho_nohistory.json").read_text())
show_agreement(f"Proposed at step 0 (λ = {step0['lambda_mean']:.2f}, n = {step0['n_mean']:.1f}) vs BC+RHO "
               f"(n = {safe['n_mean']:.1f}), the same basic model:", step0, safe)
print("the same basic model:", step0["basic_model_sha256"] == safe["basic_model_sha256"])

# %% [markdown]
# No metric separates the two: at step 0 the proposed method is BC+RHO, within what 100 episodes can
# tell, and its first evaluation is not below BC+RHO's on any metric, as the paper's method requires.
# %% [markdown]
# ## What a decision costs, and the fast preset
#
# `bench/train_bench.py` trains each learned method through the book's own loop (`Trainer`, the book's
# config) with each preset of `selfevo_lite.train_config.PRESETS`, on one CPU core with one torch thread,
# and times its learning decisions part by part; it times plain SB3 SAC with the same SAC settings on
# highway-env's `highway-fast-v0` (a 240-cell lidar, continuous [accel, steer], one decision per 0.5 s)
# as a reference. The configurations take turns in rounds, and the clock is the process's CPU time, so
# other work on the machine slows the wall clock but not the comparison. It writes
# `data/results/train_bench.json` only when asked:
#
# ```bash
# python bench/train_bench.py --out data/results/train_bench.json --force
# ```
#
# Each bar is one decision of training, split into the parts that the bench times: the SAC update, the
# traffic's IDM + MOBIL decisions (their neighbour queries), the rest of the simulation step (sim steps,
# collisions, reward, the 259-d observation), the basic model's ã, the RHO, the wrapper's mixing, and
# the rest of SB3's rollout step. For the reference, highway-env's simulation and lidar are in "other".

# %%
bench = json.loads((paths.RESULTS / "train_bench.json").read_text())
rho_bench = json.loads((paths.RESULTS / "rho_bench.json").read_text())
parts = ["sac_update", "traffic", "sim", "bc", "rho", "wrapper", "other"]
bars = [(f"{m}\n{p}", bench[m][p]["split_ms"]) for m in agents.LEARNED for p in ("default", "fast")]
bars.append(("reference\nhighway-fast", bench["reference"]["split_ms"]))
fig, ax = plt.subplots(figsize=(9, 4))
bottom = np.zeros(len(bars))
for part in parts:
    vals = np.array([split[part] for _, split in bars])
    ax.bar(range(len(bars)), vals, bottom=bottom, label=part.replace("_", " "))
    bottom += vals
ax.set_xticks(range(len(bars)), [name for name, _ in bars], fontsize=8)
ax.set_ylabel("CPU ms per learning decision")
ax.set_title("Where a decision of training goes (one core, one torch thread)")
ax.set_ylim(0, 1.35 * bottom.max())
ax.legend(ncol=4, fontsize=8, loc="upper left")
plt.show()

# %% [markdown]
# What made it fast, and what did not. The traffic's neighbour queries are answered from per-lane orders
# built once per simulation step (`fast_neighbours=True`, the env's default; `False` uses highway-env's
# own scan, with the same answers). The RHO's soft constraints with IPOPT's adaptive barrier
# (`rho.FAST`, timed on recorded scenes by `bench/rho_bench.py`) shorten the tail of slow solves; the
# bench times it inside the training loop too. The SAC update is where the time is, and only fewer or
# smaller updates shrink it — that is the `fast` preset.

# %%
p, pf = bench["proposed"]["default"], bench["proposed"]["fast"]
scan = bench["proposed"]["default_scan"]
lines = [
    f"* **proposed, default preset:** {p['ms_per_decision']:.1f} ms per decision ({p['decisions_per_s']:.1f} "
    f"decisions/s); SAC updates {p['split_ms']['sac_update']:.1f} ms of it (share {bench['sac_bound_fraction']:.2f}), "
    f"everything else {bench['outside_sac_ms']:.1f} ms, of which the RHO {p['split_ms']['rho']:.1f} ms and the "
    f"traffic {p['split_ms']['traffic']:.1f} ms.",
    f"* **traffic queries:** with highway-env's scan the traffic takes {scan['split_ms']['traffic']:.1f} ms per "
    f"decision, with the per-lane orders {p['split_ms']['traffic']:.1f} ms; training runs "
    f"{bench['fast_neighbours_speedup']:.2f}× as many decisions per second.",
    f"* **RHO on recorded scenes** (`rho_bench.json`, CPU time): median solve {rho_bench['median_cpu_ms']:.1f} ms "
    f"with the default, {rho_bench['fast']['median_cpu_ms']:.1f} ms with `rho.FAST`; p99 "
    f"{rho_bench['p99_cpu_ms']:.1f} → {rho_bench['fast']['p99_cpu_ms']:.1f} ms.",
    f"* **RHO in the training loop** (proposed, fast preset): {bench['rho_fast_ms']['default']:.1f} ms per "
    f"decision with the default RHO, {bench['rho_fast_ms']['fast']:.1f} ms with `rho.FAST` "
    f"({bench['rho_fast_speedup']:.2f}× the decisions per second) — "
    + ("so the preset keeps the book's RHO." if bench["rho_fast_speedup"] < 1.0 else
       "faster here, but the fast preset keeps the book's RHO so that its policies plan like the shipped ones."),
    f"* **fast preset:** {pf['decisions_per_s']:.1f} decisions/s, {bench['fast_preset_speedup']:.2f}× the default "
    f"preset; if SAC updates cost nothing, proposed could reach at most "
    f"{p['ms_per_decision'] / bench['outside_sac_ms']:.2f}× (the {bench['outside_sac_ms']:.1f} ms outside SAC stay).",
    f"* **against the reference:** proposed learns at {bench['ratio']:.2f}× the decisions per second of SB3 SAC on "
    f"highway-fast ({bench['ours_decisions_per_s']:.1f} vs {bench['reference_decisions_per_s']:.1f}/s), while "
    f"running a basic model and an RHO per decision that the reference does not have.",
]
display(Markdown("\n".join(lines)))

# %% [markdown]
# ### How close the SAC update runs to its floor
#
# One SAC update (SB3's, batch $B$, two critics and their targets, nets of two hidden layers of $h$
# units) is a fixed count of multiply-adds: the critic step runs the actor forward on the next states,
# both target critics forward, and both critics forward and backward; the actor step runs the actor
# forward and backward and both critics forward and backward (a backward pass costs about two
# forwards). A forward pass through a layer of $i$ inputs and $o$ outputs costs $2Bio$ floating-point
# operations. Divided by the rate at which this CPU multiplies matrices of those shapes on one thread
# (measured here), that count is the update's floor; the bench's measured update against it:

# %%
cfg = load_train_config("proposed")
B, h = cfg.batch_size, 256
act = 4  # the proposed method's raw action: a (2), λ, η


def mlp_flops(i: int, o: int) -> float:
    """Floating-point operations of one forward pass of a 2-hidden-layer MLP (i → h → h → o) on B rows."""
    return 2.0 * B * (i * h + h * h + h * o)


f_critic, f_actor = mlp_flops(STATE_DIM + act, 1), mlp_flops(STATE_DIM, 2 * act)
update_flops = 4 * f_actor + 14 * f_critic  # critic step: F_a + 2 F_c + 6 F_c; actor step: 3 F_a + 6 F_c
a_, w_ = torch.randn(B, STATE_DIM + act), torch.randn(STATE_DIM + act, h)
w2 = torch.randn(h, h)
for _ in range(20):  # warm-up
    (a_ @ w_) @ w2
reps = paths.scale(400, 40)
t0 = time.process_time()
for _ in range(reps):
    (a_ @ w_) @ w2
gemm_rate = reps * 2.0 * B * ((STATE_DIM + act) * h + h * h) / (time.process_time() - t0)  # FLOP/s
floor_ms = 1e3 * update_flops / gemm_rate
sac_ms = bench["proposed"]["default"]["split_ms"]["sac_update"]
display(Markdown(
    f"One update: {update_flops / 1e9:.2f} GFLOP (B = {B}, h = {h}, state {STATE_DIM}, action {act}); this CPU "
    f"multiplies such matrices at {gemm_rate / 1e9:.0f} GFLOP/s on one thread, so the floor is {floor_ms:.1f} ms. "
    f"The bench measured {sac_ms:.1f} ms per update: **{sac_ms / floor_ms:.1f}× the floor**. What is left above it "
    "is the optimiser steps, the target networks' Polyak update and Python; a faster update needs fewer "
    "operations (smaller nets, fewer updates per decision: the fast preset), not a better kernel."))

# %% [markdown]
# The presets, per method: decisions per second with SAC learning on, on one core.

# %%
rows = ["| method | preset | batch | updates per decision | decisions/s | × default |", "|---|---|---|---|---|---|"]
for m in agents.LEARNED:
    for pr in ("default", "fast"):
        c = load_train_config(m, preset=pr)
        r = bench[m][pr]
        rows.append(f"| {m} | {pr} | {c.batch_size} | {c.gradient_steps / c.train_freq:g} | {r['decisions_per_s']:.1f} "
                    f"| {r['decisions_per_s'] / bench[m]['default']['decisions_per_s']:.2f} |")
est = bench["estimates"]
display(Markdown("\n".join(rows) + "\n\n" + " ".join(
    f"With the **{pr}** preset the full experiment (3 methods × 3 seeds × 200k decisions, two runs at a time on "
    f"2 cores) takes ≈ {est[pr]['book_sweep_2_cores_h']:.0f} h and one 800k proposed run on one core "
    f"≈ {est[pr]['proposed_800k_1_core_h']:.0f} h." for pr in ("default", "fast"))
    + " (CPU time of training alone, at the rates above; the periodic evaluations and checkpoints add to it.)"))

# the shipped runs, trained two at a time on the 2 cores: their wall-clock rate per preset
# (data/runs/ with the default preset, data/runs_fast/ with the fast one). A wall-clock rate says something
# against the bench only on the machine the bench ran on (platform strings equal): machines differ by more
# than the runs' overheads do, so a run timed elsewhere is named, not compared.
bench_platform = bench["provenance"]["platform"]
for pr, pruns in preset_runs.items():
    timed = [(m, s, rec["run"]) for m, seeds in pruns.items() for s, rec in seeds.items()]
    real = [(m, s, run["timing"]["decisions_per_s"], bench[m][pr]["decisions_per_s"]) for m, s, run in timed
            if run["provenance"]["platform"] == bench_platform]
    elsewhere = sorted({run["provenance"]["platform"] for _, _, run in timed} - {bench_platform})
    if elsewhere:
        display(Markdown(f"{len(timed) - len(real)} of the {len(timed)} {pr}-preset runs were trained on another "
                         f"machine than the bench ran on ({', '.join(elsewhere)}; the bench: {bench_platform}), so "
                         "their wall-clock rates are not set against its rates; each run's own rate is in the "
                         "lines above."))
    if not real:
        continue
    share = float(np.mean([r / b for _, _, r, b in real]))
    display(Markdown(f"Measured in wall time, the {pr}-preset runs: " + "; ".join(
        f"{agents.LABELS[m]} seed {s} {r:.1f} decisions/s against the bench's {b:.1f}" for m, s, r, b in real)
        + f". A real run reaches {share:.0%} of the bench's rate (it shares the machine with another run, "
        f"evaluates every 2,500 decisions and writes checkpoints), so the {pr} sweep takes ≈ "
        f"{est[pr]['book_sweep_2_cores_h'] / share:.0f} h of wall time on 2 cores, not "
        f"{est[pr]['book_sweep_2_cores_h']:.0f}."))

# %% [markdown]
# Choose it with `--preset fast` on `train`, `train-all` or `sweep`; every run records its full config in
# `run.json`. The shipped runs are the default preset's. Half as many gradient steps per decision, each
# on half the minibatch, is a different learner: whether a fast run reaches the default run's final
# evaluation at the same number of decisions takes full-length runs of both presets on the same seed, in
# the same scenario, evaluated on the same episodes. The cell compares every pair the book ships
# (`eval_calibrated_<method>_fast.json` against the same seed's `parts/eval_<method>_s<seed>.json`)
# with `results_table.agreement`: a metric "separates" when the two 95 % intervals do not overlap.

# %%
pairs = [(m, s, evaluation_of_seeds(ev, [s]), evaluation_of_seeds(by_preset["default"][m], [s]))
         for m, ev in by_preset["fast"].items() for s in ev["train_seeds"]  # (method, seed, fast, default)
         if s in by_preset["default"].get(m, {}).get("train_seeds", [])]
for m, s, fast_ev, default_ev in pairs:
    ag = show_agreement(f"{agents.LABELS[m]}, seed {s}: fast vs default preset:", fast_ev, default_ev)
    print("   " + ("no metric separates" if ag["same"] else "the presets differ"))

# %% [markdown]
# The evaluations say where each pair ends; the training episodes say how it got there. Each run logs
# every training episode (`train_episodes.csv`, the stochastic policy SAC explores with), thousands per
# run, so a moving mean over `plots.PAIR_WINDOW` of them shows the learner's path with far less noise
# than the 5-episode evaluations. Pairs shipped with both presets (`data/runs_fast/` dashed,
# `data/runs/` solid):

# %%
fig = plots.fig_run_pairs(fast_runs, preset_runs["default"])
plt.show()

# %% [markdown]
# A pair is one run of each preset, and two runs that differ in any setting part ways at the first
# gradient step. How far apart two runs land with *the same* settings is what the other seeds of the
# default preset measure, on the same episodes (every pair of them below): a preset's difference means
# something only where it exceeds this spread.

# %%
seed_spread = {}  # (method, seed a, seed b) -> agreement of two of its default-preset seeds
SEED_STYLES = ("-", "--", ":", "-.")  # the figure's line style per seed
for m, ev in by_preset["default"].items():
    for a, b in itertools.combinations(ev["train_seeds"], 2):  # every pair of seeds
        seed_spread[m, a, b] = show_agreement(
            f"{agents.LABELS[m]}, default preset: seed {a} vs seed {b}:",
            evaluation_of_seeds(ev, [a]), evaluation_of_seeds(ev, [b]))
        print("   " + ("no metric separates" if seed_spread[m, a, b]["same"] else "the seeds differ"))
# where each fast run lies against every default seed: beyond all of them on the same side, or among them
for m in dict.fromkeys(m for m, _, _ in seed_spread):
    if m not in by_preset["fast"]:
        continue
    default_ev = by_preset["default"][m]
    for fs in by_preset["fast"][m]["train_seeds"]:
        fast_ev = evaluation_of_seeds(by_preset["fast"][m], [fs])
        vs_seeds = [results_table.agreement(*on_shared_episodes(fast_ev, evaluation_of_seeds(default_ev, [s])))["rows"]
                    for s in default_ev["train_seeds"]]
        beyond = [r["label"] for i, r in enumerate(vs_seeds[0])
                  if r["separation"] != 0 and all(rows[i]["separation"] == r["separation"] for rows in vs_seeds)]
        among = [r["label"] for r in vs_seeds[0] if r["label"] not in beyond]
        display(Markdown(f"{agents.LABELS[m]}, the fast run of seed {fs} against each default seed "
                         f"({', '.join(map(str, default_ev['train_seeds']))}): beyond all of them, on the same side, "
                         f"in **{', '.join(beyond) or 'no metric'}**; among them in {', '.join(among) or 'no metric'}."))
    # the same runs' training episodes: the fast runs grey, the default ones in the method's colour, a line
    # style per seed
    lines = [(f"seed {s}, {pr} preset", preset_runs[pr][m][s]["episodes"], SEED_STYLES[i % len(SEED_STYLES)], colour)
             for pr, colour in (("fast", "0.45"), ("default", figstyle.COLORS[m]))
             for i, s in enumerate(sorted(preset_runs[pr].get(m, {})))]
    fig = plots.fig_training_paths(lines, title=f"{agents.LABELS[m]}: its runs of each preset, one line per seed")
    plt.show()

# %% [markdown]
# For RL the two presets are not the same learner, but the two pairs do not part the same way. Seed 0's
# fast run collides more often and arrives less often than its default run, and drives faster; seed 1's
# fast run collides no more often than its default run but drives far slower and takes half as long
# again to arrive. Only the return, which an arrival fixes and a collision barely moves, separates in
# neither pair. RL's three default seeds lie far apart themselves: seed 2 collides in 96 of the 300
# episodes, 43 of them the road edge, against 47 and 42 for seeds 0 and 1, and every two of them differ
# on some metric (the lines above). Against that spread seed 0's fast run lies among the default seeds
# on every metric, and seed 1's lies beyond all three in speed and time to destination (7.4 m/s against
# 10.0–11.5). The training episodes show the one difference both pairs share: the default runs speed up
# from about 75k decisions on (seed 2 with a dip between 125k and 175k), while both fast runs stay
# slower throughout, and the collision shares of all five overlap. With half the gradient steps per
# decision, each on half the minibatch, RL learns to drive fast later; where its deterministic driver
# ends (fast and colliding, or slow and safe) varies from seed to seed with either preset. This settles
# the question this section asked, whether the fast preset has been shown to reach the default's final
# evaluation: it has not, so the runs of the book's table are trained with SB3's defaults, and `fast` is
# for watching the method learn on a laptop.
#
# The proposed method's pair (seed 0) separates on no metric: the default run collides in 22 of the 300
# episodes and the fast run in 15, every one a close step-out (7 of the episodes are the same), and both
# drive at about 13 m/s with the same λ per context (the section on the scenario above prints it); what
# differs is η, whose grid the default run keeps coarser (a mean n of 3.5 against 8.9). Their training
# episodes (the figure of pairs) keep close in speed and collisions all the way. One pair that agrees does
# not make the presets equivalent, though: RL's first pair parted on collisions and its second on speed,
# so a single seed can agree by chance where the next parts. The proposed method's three default seeds
# do not separate from each other either (22, 10 and 10 collisions, the same speed and time), and the
# fast run lies among them on every metric: for this method the preset's difference is within the
# spread from seed to seed.
#
# RL+RHO's pair (seed 0) separates on speed alone: its fast run drives slower than its default run, with
# as many collisions (15 and 13 of the 300 episodes, all close step-outs) and arrivals, and a time to
# destination inside the intervals. Their training episodes keep within a metre per second of each other
# and at the same collision share all the way (the figure of pairs), so the difference is in where the
# deterministic policy ends, not in how it got there. It is the second pair, after RL's seed 1, whose
# fast run ends slower; RL's seed 0 ends faster. RL+RHO's three default seeds differ from each other in
# speed too (13.2, 12.4 and 10.5 m/s), seed 2 the slowest, arriving later than both others and less
# often than seed 0 (it runs out of time in 14 episodes), and the fast run lies among them on every
# metric: as for the proposed method, the preset's difference is within the spread from seed to seed. Of
# the four fast runs, three lie among their method's default seeds on every metric and one, RL's seed 1,
# beyond all of them in speed and time, which is the verdict above: the fast preset has not been shown
# to reach the default's final evaluation.

