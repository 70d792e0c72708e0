# %% [markdown]
# # 6 · Experiments: the learning curve and the table, reproduced honestly
#
# Paper section VI.A. The paper compares five methods in a mixed-traffic scenario with crossing
# pedestrians:
#
# | method | what acts | learning |
# |---|---|---|
# | **RL** | SAC on direct control [acceleration, steering] | SAC |
# | **Rule based** | IDM + MOBIL (chapter 1) | none |
# | **BC+RHO** | the basic model's $\tilde a$ through the RHO, fixed η | none |
# | **RL+RHO** | SAC through the RHO, no basic model ($\lambda \equiv 1$), from scratch | SAC |
# | **Proposed** | the full method (chapter 3) | SAC |
#
# and reports (i) the average return against training steps (800k steps) and (ii) a table of
# cumulative reward, average speed and collision rate over 30 runs. This chapter loads **our** shipped
# runs and evaluations and draws both — with the numbers of seeds and steps we actually have, the
# paper's numbers beside ours, and a verdict per claim that says whether our 95 % intervals separate the
# methods the way the paper claims, separate them the other way, or cannot tell at this sample size.

# %%
%matplotlib inline
from selfevo_lite import paths

QUICK = paths.quick()
print("quick mode:", QUICK)

# %%
import itertools
import json
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch
from IPython.display import Markdown, display

from selfevo_lite import agents, figstyle, manifest, mixing, plots, results_table, stats
from selfevo_lite.rho import RecedingHorizonOptimizer, weigh_last_plan
from selfevo_lite.evaluation import (evaluate, evaluation_of_seeds, seed_parts, shipped_policies,
                                     shipped_policy_env, timed_out, truncate_evaluation)
from selfevo_lite.train_config import book_env_config, load_train_config, quick_overrides
from selfevo_lite.env import EGO_LENGTH_M
from selfevo_lite.kinematics import DT_S, bicycle_rollout
from selfevo_lite.reward import discounted_return_estimate
from selfevo_lite.training import Trainer, read_csv, run_decisions

torch.set_num_threads(1)

# %% [markdown]
# ## The protocol
#
# * **One scenario** for every method, in training and in evaluation: chapter 1's calibrated variant,
#   where a share of the pedestrians steps out inside the stopping distance of a driver faster than
#   8 m/s (the section on the scenario below shows every method there, and why the gated variant
#   cannot rank them).
# * **One decision = 0.5 s** (5 simulation steps of 0.1 s) for *every* method: RL holds its
#   [accel, steer] for 0.5 s; the RHO methods apply the first 5 of their 20 planned controls (re-checked
#   at every 0.1 s step, and re-planned for the same target when they stop being safe); the rule
#   driver decides every 0.5 s too. The env pays its reward per decision, so returns are comparable only
#   at a common period. 0.5 s makes 200k decisions (≈ 28 h of simulated driving) affordable and gives
#   $\gamma = 0.99$ an effective horizon of ≈ 100 decisions ≈ one episode.
# * **Steps** on the x axis are SAC decisions (replay-buffer transitions).
# * SB3 SAC, default hyperparameters (`selfevo_lite/configs/*.yaml`, documented in `common.md`), one
#   gradient step per decision, torch on one CPU thread.
# * **Seeds.** Training run $S$ resets episode $i$ with seed $10^7(S+1) + i$; the periodic evaluation
#   (every 2500 decisions, deterministic policy) uses the 5 fixed episodes 500000–500004; the table uses
#   episodes 1000 + i — the three sets never overlap.
# * Checkpoints every 2500 decisions (at the next episode end) make every run resumable exactly: an
#   interrupted run continues with `train ... --resume` and takes the same updates it would have taken.

# %%
runs = plots.load_runs()
results = plots.load_results()
st = plots.run_status(runs)
print(plots.status_line(st))
for m in agents.LEARNED:
    print(f"  {m:9s} seeds {st[m]['seeds']}  decisions {st[m]['steps']}")
print("evaluations shipped:", sorted(results))

# %% [markdown]
# ## The learning curve
#
# Mean evaluation return over the training seeds (band: min–max over seeds) for RL, RL+RHO and the
# proposed method; BC+RHO and the rule driver, which do not learn, are horizontal lines (their mean
# over the table's evaluation episodes). The title states how much training is behind each curve.
# A band covers only the evaluations every seed of the method has. The trainer evaluates every 2500
# decisions, at the next episode end, and adds no evaluation when a run stops (so a run trained in stages
# has the curve of one trained in a single go); a run that stops right on an episode end at its target
# therefore has its last evaluation one interval earlier. The cell prints where each band ends.

# %%
fig = plots.fig_learning_curve(runs, results)
plt.show()
for m in agents.LEARNED:
    x, _, _, _, n = plots.curve_stats(runs, m)
    if n:
        last = {sd: int(rec["curve"][-1]["step"]) for sd, rec in sorted(runs[m].items()) if rec["curve"]}
        print(f"{m:9s} band over {n} seed(s): {len(x)} evaluations, steps {int(x[0]):,} to {int(x[-1]):,}; "
              f"last evaluation per seed {last}")
fig = plots.fig_curve_panels(runs)
plt.show()

# %% [markdown]
# **Reading the return.** With $c_d = 1.5$ per metre, the driving term alone is worth
# $1.5 \times 410 \approx 615$ for a completed 430 m run, plus $\approx 20$ of speed reward (nearly
# independent of how fast one drives: exercise 1 at the end of the chapter asks why) and 10 for
# arriving. So **every arrival scores ≈ 640-645**,
# a collision at $x$ m scores $\approx 1.5x - 5$, and a policy that stops scores only its speed reward.
# The return therefore separates safe from unsafe and moving from stopped, not fast from slow — the
# paper's own numbers (337–415) suggest a shorter road or other scaling in MetaDrive; we keep the
# paper's coefficients and say so.
#
# ## The table
#
# All five methods, every evaluation episode (100 per training seed when complete), with 95 % intervals:
# a t-interval for the mean return and a Wilson interval for the collision rate. The paper used 30 runs;
# the first view reproduces that size (the first 30 episodes of the first training seed). The rows in
# italics are the paper's Table I (no RL+RHO column there, and no interval of the reward). Our returns
# are on another scale (every arrival scores ≈ 640 here, see above), so compare the rankings, not the
# values.
#
# Return, speed and collisions are the paper's columns, and the return barely separates methods that
# arrive. The rows below them measure *how* each method drives (definitions and units in the
# `selfevo_lite.evaluation` docstring): route completion and time to destination; collisions per
# 1,000 km driven, by what was hit; the smallest time to collision with the lead vehicle in the ego's
# lane and with pedestrians crossing its path (the median of the episodes' minima, with the share of
# episodes that had one: in an episode where a gap barely closes the minimum is minutes, and a mean
# would report those), and the smallest clearance to a pedestrian; comfort as the peak jerk, the peak
# lateral acceleration and the share of 0.1 s steps within nuPlan's comfort limits; and, for the RHO
# methods, how far the executed speed and lateral position end from $a_{mix}$ after each decision. They
# are computed in every evaluation from the scene of every simulation step; an evaluation JSON written
# before they existed shows "–" until it is evaluated again.
#
# **The claims.** A claim "holds" only when the 95 % intervals separate the methods in the claimed
# direction (return and speed: the t-interval of each method's mean; collision rates: Wilson; points of
# the learning curve: the t-interval of the seeds' periodic-evaluation episodes pooled), "does not hold"
# only when they separate the other way, and is otherwise "not separable at this sample size". The last
# one, reaching rl_rho's final return in a quarter of the steps, is our own target, not the paper's.

# %%
md_path = paths.RESULTS / "results.md"
if md_path.exists():
    display(Markdown(md_path.read_text()))
else:
    print("no data/results/results.md yet: run `python -m selfevo_lite figures`")

# %% [markdown]
# The same numbers, recomputed here from the evaluation JSON (not read from the markdown):

# %%
if results:
    md, data = results_table.results_table(results, runs)
    for c in data["claims"]:
        print(f"{c['verdict'].upper()} ({c['source']}) — {c['claim']}")
        print("    " + c["evidence"])
    full = data["views"].get("full", {})
    for m, row in full.items():
        cr = row["cumulative_reward"]
        print(f"{agents.LABELS[m]:12s} n={row['episodes_total']:4d}  return {cr['mean']:7.2f} ± {cr['std']:6.2f}  "
              f"collisions {row['collisions']:3d}  speed {row['avg_speed']['mean']:.2f} m/s")

# %% [markdown]
# **Reading the table.** The methods part where the paper's Table I has them part, though not always in
# its direction. RL collides most, more often than the paper's 10 %, and about a third of its collisions
# are the road edge during a lane change (the section on the RL baseline below). The rule driver
# collides at the paper's order (chapter 1 measured it on 300 episodes: 2.3 %, against 3.3 %). BC+RHO
# never collides, where the paper's does in 6.6 % of its runs: with the book's basic model it drives at
# about 7.8 m/s on average, under the cautious speed $v_c$ = 8 m/s at which every close step-out leaves
# room to stop (chapter 1). RL+RHO and the proposed method collide in about one episode in twenty,
# almost every time with a pedestrian who stepped out inside their stopping distance (once, for RL+RHO,
# a car that cut into the ego's front as it stood braking), and they drive fastest: the proposed method
# arrives in about 34 s and RL+RHO in 37 s, against the rule driver's 44 s and BC+RHO's 54 s. Against
# the paper's claims:
#
# * **The proposed method does not reach the paper's 0 %.** Its collision rate does not separate from
#   RL+RHO's, the rule driver's or even BC+RHO's at this sample size, and lies below RL's.
# * **Its return is not the highest.** BC+RHO's is, because every arrival scores about the same
#   (exercise 1) and BC+RHO always arrives: the return ranks safety here, not driving.
# * **RL is not the fastest** here: the two methods whose speed the optimiser keeps collision-free
#   within its horizon drive faster, and RL, fastest in the paper, is also the one that collides most.
# * **Time to destination.** The proposed method arrives sooner than every method that collides no more
#   often than it (the rule driver and BC+RHO): the lead the paper claims over those baselines holds.
#   With every seed pooled it also arrives sooner than RL+RHO, which the paper does not have, at the
#   same collision rate (the section on the scenario below sets the two against each other), but that
#   lead is one run's: RL+RHO's third seed drives slower than its first two and runs out of time in 14
#   of its episodes a few metres short of the destination, and its first two arrive as soon as the
#   proposed method's.
#
# ## Looking at a failure
#
# Where the proposed method does collide, the evaluation records say which episode; replaying it with the
# shipped policy shows the last decisions: the ego's speed and lateral position, ã, a, λ, a_mix, the grid
# size n, the snapped target and the RHO's status, and the nearest participants (kind, Δx, Δy, speed).

# %%
crashes = [r for r in results.get("proposed", {}).get("episode_records", []) if r["crashed"]]
print(f"proposed: {len(crashes)} collision(s) in {len(results.get('proposed', {}).get('episode_records', []))} "
      "evaluation episodes")
if crashes:
    ep = crashes[0]
    pol = agents.default_policy_path("proposed", ep["train_seed"])
    env, agent = shipped_policy_env("proposed", ep["train_seed"])  # its basic model and RHO, as evaluated
    obs, _ = env.reset(seed=ep["seed"])
    rows = []
    while True:
        sc = env.unwrapped.scene()
        obs, r, term, trunc, info = env.step(agent.act(obs, env))
        d = info[mixing.DECISION_KEY]
        near = sorted(((p.kind, round(p.x - sc.ego.x, 1), round(p.y - sc.ego.y, 1), round(p.speed, 1))
                       for p in sc.participants if -10 < p.x - sc.ego.x < 40), key=lambda t: abs(t[1]))[:2]
        rows.append(f"t={sc.time_s:5.1f}s v={sc.ego.speed:4.1f} y={sc.ego.y:4.1f} ã={np.round(d.a_tilde, 1)} "
                    f"a={np.round(d.a, 1)} λ={d.lam:.2f} a_mix={np.round(d.a_mix, 1)} n={d.n} "
                    f"δf={d.d_closest:.1f} {d.rho_status} {near}")
        if term or trunc:
            break
    print(f"episode seed {ep['seed']}, training seed {ep['train_seed']}: crashed={info['crashed']} "
          f"(with {info.get('collided_with')}) after {len(rows)} decisions")
    print("\n".join(rows[-6:]))
    # the same episode and policy, its own RHO with the yield rule of chapter 5 (5.5d) added
    again = evaluate("proposed", 1, seed=ep["seed"], policies=[(ep["train_seed"], pol)],
                       rho={"pedestrian_lookahead": "yield"}, rho_on_trained=True, progress=False)["episode_records"][0]
    print(f"the same episode with pedestrian_lookahead='yield': crashed={again['crashed']}, "
          f"arrived={again['arrived']}, average speed {again['avg_speed']:.1f} m/s")

# %% [markdown]
# The replay shows the kind of collision the table counts for both RHO methods: the ego at the top of
# its speed range with λ near 1, so the SAC's own speed, not the basic model's lower one, and a
# pedestrian who steps out inside the distance the ego needs to stop from there. The optimiser's plans
# are optimal until she steps out and its fallback brakes from then on, too late. The yield rule of
# chapter 5 does not change the outcome: she was never a pedestrian the ego could still stop for.
#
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
# method's runs with either preset, on all 300 episodes each run was evaluated on (the table takes the
# first 100). The commands are in `data/MANIFEST` beside each file.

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
fig.suptitle("Fast preset — " + fig.get_suptitle(), fontsize=8)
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
    for r in ag["rows"]:
        side = {1: "higher", -1: "lower", 0: "overlap"}[r["separation"]]
        print(f"   {r['label']:20s} {r['a']:7.2f} [{r['a_ci95'][0]:6.2f}, {r['a_ci95'][1]:6.2f}]  vs "
              f"{r['b']:7.2f} [{r['b_ci95'][0]:6.2f}, {r['b_ci95'][1]:6.2f}] {r['unit']:4s} {side}")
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
            for r in out:  # with standstill_cold_start, until one stalls all the same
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
# Trained where the close step-outs are, the proposed method does not reach the paper's 0 %: its
# collisions are close step-outs, at a speed above the rule driver's. Two of its three default seeds and
# the fast run keep a mean λ near 0.9 in every context, pedestrians included, so they lean on their own
# action, not on the basic model's (which, driven alone as BC+RHO, never collides there); the third
# (seed 2) leans on the basic model more, most of all beside traffic (the lines above), and drives as
# fast and collides as often as seed 1 all the same. In none of them does the paper's λ → 0 where the
# basic model is good happen, even where the basic model is the safer driver. Its periodic evaluations
# have collisions in the second half of the run as in the first: over 200k decisions it did not learn to
# slow down for what it cannot see. The default-preset run of the same seed shows that five fixed
# episodes cannot tell whether it did: none of its periodic evaluations in the second half of the run
# has a collision, yet it collides in 22 of the 300 held-out episodes (its row above), all close
# step-outs, and its training episodes end in a collision more often in its last 25k decisions than in
# its first. Its seeds 1 and 2 collide in 10 each of the same 300 episodes, at the same speed, and no
# metric separates any two of the three seeds (the section on cost below): 22 and 10 are draws of one
# method. With the fast preset, RL+RHO, trained the same way without a basic model, collides exactly as
# often, all of them close step-outs too (about half of them in the same episodes), and arrives as
# often; the proposed policy drives faster and arrives sooner, and on 300 episodes those two intervals
# separate. The default preset's runs of the same seed do not repeat that lead: there RL+RHO collides in
# 13 of the 300 episodes against the proposed run's 22, drives as fast and arrives as soon, and no
# metric separates the two. Over all three default seeds the two collide equally often (42 of 900
# episodes each, the scenario's table above). So in this scenario the paper's claim of fewer collisions
# for the basic model is not borne out: the optimiser alone gives a SAC policy the same safety. The
# speed that the basic model seemed to add at the same collision rate shows in one preset's pair and not
# in the other's. With the three default seeds pooled, as the table pools them, the proposed method
# drives faster and arrives sooner (the comparison above), but the difference is one RL+RHO run's: its
# seed 2 drives slower than its seeds 0 and 1 and arrives later (the section on cost below), and 14 of
# its episodes run out of time a few metres short of the destination, where seeds 0 and 1 arrive as soon
# as the proposed runs do. The three proposed seeds agree with each other on every metric and RL+RHO's
# do not; whether the basic model keeps SAC out of such a slow driver, three seeds cannot say. The
# dotted line of each return figure marks where proposed first reaches RL+RHO's final return (both
# averaged over `plots.REACH_WINDOW` evaluations, since one evaluation of 5 episodes moves by a tenth
# with a single collision); it falls at the same early step with either preset (printed below the
# figures), because both curves start at the return of an arrival, so that mark says little about
# learning efficiency here. RL+RHO's default run shows the same limit of the periodic evaluations as the
# proposed one, the other way round: more of them have a collision in the second half of the run than in
# the first (its line above), yet on the 300 held-out episodes it collides in 13, and its seeds 1 and 2
# in 11 and 18, against the proposed seeds' 22, 10 and 10 (the intervals of all six default runs with
# the RHO overlap). RL, with the finer steering, is still the method that collides most, as in the
# paper, and about a third of its collisions are the road edge. One seed of each preset is one sample of
# each method: the intervals say what 300 episodes of one policy separate, not how far another seed
# would land (the section on cost below measures that for every method).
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
# find plans, not the best one; the chapter's last exercise has you write this test with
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
# What it learns from there comes from the replay buffer, whose first 1,000 decisions are the random
# warm-up of chapter 3; after 200k decisions it is the faster driver of the rows above, with their
# collisions.
#
# ### What the objective prefers here
#
# SAC maximises the *discounted* return (chapter 3), and the exercise below shows that the undiscounted
# return of an arrival does not depend on its speed. Discounted, it does: the same metres collected in
# fewer decisions are worth more. The cell estimates the discounted return of every episode of the
# evaluations above on the same 100 episodes (`reward.discounted_return_estimate`: the terminal
# reward at the last decision, the rest paid evenly over the episode), and how much more a collision
# would have to cost for the basic model's safe driving to be worth as much as each fast run of seed 0.

# %%
gamma = load_train_config("proposed").gamma
objective_rows = [("BC+RHO (model without the action history)", safe)] + [
    (f"{agents.LABELS[m]} (seed 0, fast)", ev) for m, ev in fast0.items()]
v_safe = None
for label, ev in objective_rows:
    recs = [r for r in ev["episode_records"] if ev["seed"] <= r["seed"] < ev["seed"] + 100]
    disc = [discounted_return_estimate(r["return"], r["decisions"], r["arrived"], r["crashed"], gamma) for r in recs]
    crash_weight = float(np.mean([r["crashed"] * gamma ** (r["decisions"] - 1) for r in recs]))
    ci = stats.mean_ci(disc)
    v_safe = ci["mean"] if v_safe is None else v_safe  # the first row: the safe driver
    line = (f"{label:44s} return {np.mean([r['return'] for r in recs]):6.1f}, discounted ≈ {ci['mean']:6.1f} "
            f"[{ci['ci95'][0]:.1f}, {ci['ci95'][1]:.1f}], {sum(r['crashed'] for r in recs):2d} collisions")
    if crash_weight > 0 and ci["mean"] > v_safe:
        line += f"; break-even: a collision costing {(ci['mean'] - v_safe) / crash_weight:,.0f} more"
    print(line)
print(f"(γ = {gamma} per decision of 0.5 s; the paper's collision penalty is c_c = −5)")

# %% [markdown]
# The policies that drive fast and collide in about one episode in twenty are worth far more to the
# objective than the basic model's slower driving, which never collides: a collision would have to cost
# tens (RL) to hundreds (the methods with the optimiser) of times the paper's $c_c = -5$ before the safe
# driving pays. Slowing down only for the
# pedestrians who may step out would win back a few points, the collisions' share, against the tens
# that speed brings, so over 200k decisions SAC found the speed and not the caution. This is a
# property of the paper's reward at γ = 0.99 in a scenario where speed itself is the risk, not of our
# learner; the paper does not say whether its scenario posed that trade-off. A run with a larger
# penalty of the break-even's order tests it (the next section).
#
# To see what the same objective learns where nobody is surprised, train in the gated variant, whose
# keys `--env gated` lays over the book's env block (the same as `--set 'env={pedestrian_close_share:
# 0, pedestrian_at_fault_only: false}'`):
#
#     python -m selfevo_lite train --method proposed --seed 0 --env gated --run-dir runs_local/gated/proposed/0

# %% [markdown]
# ### A collision priced at the break-even
#
# The break-even above says what a collision would have to cost before the basic model's safe driving
# pays. One run tests it: the fast proposed run above with one change, a collision penalty of
# 2000 instead of 5, of the order the cell printed for the proposed policy, trained for 150k decisions
# (`train --method proposed --seed 0 --preset fast --steps 150000 --run-dir
# data/runs_fast/collision_cost_2000/proposed/0 --set 'env={pedestrian_close_share: 0.3,
# pedestrian_at_fault_only: true, reward: {c_c: -2000}}' basic_model=data/models/basic_model_nohistory.pt`).
# Same seed, same scenario, same basic model, same RHO, so the two runs differ by the reward and by the
# last 50k decisions of the other run. `evaluate` scores every policy with the paper's reward
# whatever it was trained with (`evaluation.scoring_env_config`), so the returns below compare; the run's
# own learning curve is under its own reward. Both on the same 300 episodes:

# %%
cc_runs = plots.load_runs(paths.DATA / "runs_fast" / "collision_cost_2000")
cc = json.loads((paths.RESULTS / "eval_calibrated_proposed_collision_cost_2000.json").read_text())
print("trained with", cc["per_seed"][0]["trained_reward"], "| scored with the paper's reward")
show_agreement("Proposed with c_c = -2000 vs the paper's c_c = -5, both seed 0, fast preset:", cc, fast0["proposed"])
show_agreement("Proposed with c_c = -2000 vs BC+RHO, the same basic model:", cc, safe)
hit = [{r["seed"] for r in ev["episode_records"] if r["crashed"]} for ev in (cc, fast0["proposed"])]
print(f"collided episodes: {len(hit[0])} with c_c = -2000, {len(hit[1])} with c_c = -5, {len(hit[0] & hit[1])} in both")
for label, ev in (("c_c = -2000", cc), ("c_c = -5", fast0["proposed"])):
    lc = ev["per_seed"][0]["lambda_by_context"]
    print(f"mean λ per context, {label}: " + ", ".join(f"{c} {v['mean']:.2f}" for c, v in lc.items()))
fig = plots.fig_run_pairs(fast_runs, cc_runs, labels=("c_c = −5", "c_c = −2000"))
plt.show()

# %% [markdown]
# Priced at the break-even, a collision did not become rarer. The run with the larger penalty collides
# as often as the run with the paper's, every collision again a close step-out, although mostly in other
# episodes; what changed is the speed: it drives slower and takes longer to arrive, and its λ near
# pedestrians is lower, so there it leans more on the basic model. It is still faster than BC+RHO and
# still collides where BC+RHO does not. The training episodes tell the same story from the start: under
# both rewards the stochastic policy collides about as often all the way, and the run with the larger
# penalty drives slower from about 50k decisions on. So SAC answered the penalty by driving slower
# overall, not by slowing for the pedestrians who may step out, and within its 150k decisions the
# slower driving did not buy fewer collisions. One seed and three quarters of the other run's
# decisions cannot say that no penalty would work: a longer run, more seeds, or a reward that charges
# speed near a pedestrian might. What the run shows is that this penalty alone does not turn the
# proposed method into the paper's 0 % here.

# %% [markdown]
# ## The RL baseline: why it steers with a finer range
#
# RL is the only method that steers directly: its action $a_1 \in [-1, 1]$ sets the front-wheel angle
# at once, and the angle is held for the whole 0.5 s decision. With the car's whole range,
# $a_1 \cdot 30°$, a small error of the policy is a large error of heading. The kinematic bicycle says
# how large. One decision at a steering angle $\delta$ turns the car by
# $\Delta\varphi = v \tan\delta / L \cdot 0.5\,$s, and the next decision starts from that heading:

# %%
for v in (6.6, 13.0):
    for delta in (np.radians(30.0), np.radians(10.0), 0.1):
        z = bicycle_rollout([0.0, 0.0, 0.0], [[v, delta]] * 5)  # one decision = 5 sim steps of 0.1 s
        print(f"v = {v:4.1f} m/s, δ = {np.degrees(delta):4.1f}°: heading after one decision {np.degrees(z[-1, 2]):5.1f}°, "
              f"lateral move {z[-1, 1]:.2f} m, and {v * np.sin(z[-1, 2]):.1f} m/s towards the road edge from then on")
rl_eval = results.get("rl", {})
print("RL of the table (the finer range):", rl_eval.get("collisions"), "collisions in",
      rl_eval.get("episodes_total"), "episodes:", rl_eval.get("crash_causes"))

# %% [markdown]
# A 4 m lane leaves no room for a heading error of tens of degrees: a lane change needs a few degrees
# held for a second or two, which a policy that can only pick a whole 0.5 s of wheel angle in $[-30°,
# 30°]$ must hit with a precision of a few per cent of its range, every decision. Two changes keep the
# reward and the decision period and give direct control a steering a driver would recognise:
#
# * a steering actuator (`env.steer_rate_max_radps = 0.6`, the RHO's own rate limit): the wheel follows
#   the command at 0.6 rad/s, so one decision changes it by at most 17°;
# * a finer range (`env.direct_steer_max_rad = 0.1`): $a_1 = \pm 1$ means $\pm 5.7°$.
#
# Below, `steer_range` is the second, trained with seed 0 for 25k decisions in the gated variant, and
# its 25k policy evaluated on the first 100 episodes from seed 1000 there. The actuator makes the
# steering angle a state the policy has to steer back from (a command of 0 no longer straightens the
# wheels), a harder problem for SAC; to try it, run the `steer_range` command of `data/MANIFEST` with
# `--set 'env={steer_rate_max_radps: 0.6}'` and another `--run-dir`.
#
# `baseline` is the same 25k decisions without either change (the car's whole ±30° range), trained the
# same way as the two variants. The commands are in `data/MANIFEST` beside each file of
# `data/results/rl_variants/`. 25k decisions is an eighth of a table run and one seed: these lines can
# show a change that breaks the baseline, not a small gain.

# %%
variants_dir = paths.RESULTS / "rl_variants"
for vdir in sorted(p for p in variants_dir.glob("*") if p.is_dir()) if variants_dir.exists() else []:
    run = json.loads((vdir / "run.json").read_text())
    eps = [e for e in read_csv(vdir / "train_episodes.csv") if int(e["end_step"]) > run["num_timesteps"] // 2]
    share = {k: sum(float(e[k]) for e in eps) / len(eps) for k in ("crashed", "arrived")}
    line = (f"{vdir.name:12s} env {({k: v for k, v in run['config']['env'].items() if k != 'decision_steps'})}: "
            f"training episodes of the second half: {100 * share['crashed']:.0f} % crashed, "
            f"{100 * share['arrived']:.0f} % arrived")
    if (vdir / "eval.json").exists():
        ev = json.loads((vdir / "eval.json").read_text())
        line += (f"; evaluation of the {ev['policy_steps'][0]}-decision policy: {ev['collisions']}/{ev['episodes_total']} "
                 f"collisions {ev['crash_causes']}, {100 * ev['success_rate']:.0f} % arrived, "
                 f"{ev['avg_speed']['mean']:.1f} m/s")
    print(line)
if not variants_dir.exists():
    print("no RL variants shipped (data/results/rl_variants/)")

# %% [markdown]
# With the finer range the policy stays on the road, drives and arrives; the baseline of the same length
# has learnt mostly to crawl. It meets more pedestrians because it drives past more of them, which is
# the comparison the RL column of the table is for. One seed and 25k decisions cannot rank the two
# finely, but they can say which steering a direct-control baseline needs, and the table's RL runs
# steer with the finer range (`configs/rl.yaml`).

# %% [markdown]
# ## Quick end-to-end: train a tiny proposed agent and evaluate it
#
# The same commands as the book's, with tiny sizes (quick mode: ~60 decisions), into a temporary
# folder. The shipped results above are *not* touched.

# %%
tmp = Path(tempfile.mkdtemp(prefix="ch06_"))
steps = paths.scale(300, 60)
over = dict(quick_overrides(), total_steps=steps, eval_every=max(steps // 2, 1), checkpoint_every=max(steps // 2, 1),
            learning_starts=min(50, steps // 2),
            env=dict(book_env_config(), duration_s=float(paths.scale(90, 15))))  # quick: 15 s episodes
method = "proposed"
cfg = load_train_config(method, **over)
tr = Trainer(cfg, seed=0, run_dir=tmp / "run", ckpt_dir=tmp / "ckpt", progress=False)
info = tr.run()
print(f"trained {method} for {info['num_timesteps']} decisions at {info['timing']['decisions_per_s']:.1f} decisions/s")
res = evaluate(method, paths.scale(3, 1), seed=1000, policies=[(0, tmp / "run" / "policy.pt")], progress=False)
print(json.dumps({k: res[k] for k in ("method", "episodes", "seed", "cumulative_reward", "avg_speed",
                                      "collision_rate", "success_rate", "rho_fallback_rate", "lambda_mean",
                                      "eta_mean")}, indent=1))
print("the episode metrics of this evaluation:")
for k, v in res["metrics"].items():
    print(f"  {k:28s} {v['mean'] if isinstance(v, dict) and 'mean' in v else v}")

# %% [markdown]
# ## Full mode: the exact commands
#
# Everything shipped in `data/runs/` and `data/results/` was produced by these commands (each file's
# command is also in `data/MANIFEST`); the book's page *Reproducing the results* (`book/reproduce.md`)
# says in which order to run them, where the checkpoints go and how to resume:
#
# ```bash
# # one training run, per method M ∈ {rl, rl_rho, proposed} and seed S ∈ {0, 1, 2}, resumable:
# python -m selfevo_lite train --method M --steps 200000 --seed S --resume
# # ... or all nine as Ray tasks on every core (or a Ray cluster: --address auto), and where each one stands:
# python -m selfevo_lite sweep --methods proposed rl_rho rl --seeds 0 1 2 --steps 200000
# python -m selfevo_lite train-status
# # the table (100 episodes per training seed), then the figures and results.md
# python -m selfevo_lite evaluate-all
# python -m selfevo_lite figures
# # the paper's length:
# python -m selfevo_lite train --method M --steps 800000 --seed S --resume --set buffer_size=1000000
# ```
#
# Expected wall time, from the measured rates in the table's "Training cost" section (one CPU core):

# %%
for r in results_table.timing_rows(runs):
    rate = r["decisions_per_s"]
    print(f"{r['method']:9s} seed {r['seed']}: {r['decisions']:,} decisions so far at {rate:.1f}/s → "
          f"200k ≈ {200_000 / rate / 3600:.1f} h, 800k ≈ {800_000 / rate / 3600:.1f} h")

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
# python bench/train_bench.py --out data/results/train_bench.json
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
ref = bench["reference"]
need = ref["ms_per_decision"] / bench["goals"]["ratio"]["goal"]  # ms per decision for the ratio goal
limits = [
    f"* **what limits the ratio:** {bench['goals']['ratio']['goal']}× the reference's rate means {need:.1f} ms per "
    f"decision; proposed's SAC update alone takes {p['split_ms']['sac_update']:.1f} ms (the reference's, with the same "
    f"nets and batch on its 480-d lidar input, {ref['split_ms']['sac_update']:.1f} ms), "
    + ("more than that budget." if p["split_ms"]["sac_update"] >= need else
       f"leaving {need - p['split_ms']['sac_update']:.1f} ms for everything else, against the "
       f"{bench['outside_sac_ms']:.1f} ms it takes now."),
    f"* **what limits the SAC share:** {bench['outside_sac_ms']:.1f} ms outside SAC, the RHO "
    f"{p['split_ms']['rho']:.1f} ms of it ({p['split_ms']['rho'] / bench['outside_sac_ms']:.0%}); a share of "
    f"{bench['goals']['sac_bound_fraction']['goal']} would need at most "
    f"{p['split_ms']['sac_update'] * (1 / bench['goals']['sac_bound_fraction']['goal'] - 1):.1f} ms outside SAC.",
    f"* **what limits the fast preset:** halving the updates and the batch cut proposed's SAC time from "
    f"{p['split_ms']['sac_update']:.1f} to {pf['split_ms']['sac_update']:.1f} ms per decision; the "
    f"{pf['ms_per_decision'] - pf['split_ms']['sac_update']:.1f} ms outside SAC are now "
    f"{1 - pf['split_ms']['sac_update'] / pf['ms_per_decision']:.0%} of a decision.",
]
goals = "; ".join(f"{k} {g['value']:.2f} (goal ≥ {g['goal']}: {'met' if g['met'] else 'not met'})"
                  for k, g in bench["goals"].items())
display(Markdown("\n".join(lines) + f"\n\nThe bench's goals: {goals}.\n\n" + "\n".join(limits)))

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
# (data/runs/ with the default preset, data/runs_fast/ with the fast one)
for pr, pruns in preset_runs.items():
    real = [(m, s, rec["run"]["timing"]["decisions_per_s"], bench[m][pr]["decisions_per_s"])
            for m, seeds in pruns.items() for s, rec in seeds.items()]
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
if not pairs:
    print("no method has both a fast and a default run evaluated on the same seed: until one has, "
          "`fast` is the way to watch the method learn on a laptop, not a way to reproduce the table")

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
if not seed_spread:
    print("no method has two default-preset seeds evaluated yet")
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

# %% [markdown]
# ## Exercises
#
# :::{exercise} Why every arrival scores the same
# :label: ch06-arrival-return
#
# Episodes end on arrival. Show that the return of an arriving episode does not depend on its speed
# profile: sum $r_d = c_d(x_{t+1} - x_t)$ over the episode, then $r_v = c_v v_t / v_{max}$ — assume each
# decision of $\Delta t$ seconds moves the ego $v_t\,\Delta t$ — and add what the last decision pays.
# Write `arrival_return(route_m, v_max, dt, cfg)`: the return of an episode that arrives after
# `route_m` metres, with the coefficients of `cfg` (a `RewardConfig`). The grader sums the paper's reward
# over synthetic episodes with very different speed profiles (steady, slow, stop-and-go, random) and
# compares; the cell then holds your formula against the shipped evaluations' arriving episodes.
# :::

# %%
from selfevo_lite.env import EGO_LENGTH_M, EnvConfig
from selfevo_lite.exercises import check
from selfevo_lite.kinematics import DT_S
from selfevo_lite.reward import RewardConfig


def arrival_return(route_m, v_max, dt, cfg=RewardConfig()):
    """The return (sum of r_d + r_v + r_c + r_s) of an episode that arrives after route_m metres."""
    return cfg.c_d * route_m + cfg.c_s  # TODO: the speed term does not vanish


try:
    check("ch06.arrival_return", arrival_return)
    env_cfg = EnvConfig(**book_env_config())
    route = env_cfg.road_length_m - env_cfg.ego_start_x_m - EGO_LENGTH_M / 2  # the front reaches the end
    formula = arrival_return(route, env_cfg.v_max_mps, env_cfg.decision_steps * DT_S)
    for m, res in sorted(results.items()):
        got = [r["return"] for r in res.get("episode_records", []) if r["arrived"]]
        if got:
            print(f"{m:9s} {len(got):4d} arrivals: return {min(got):.1f} … {max(got):.1f} "
                  f"(your formula for {route:g} m: {formula:.1f})")
except Exception as exc:  # the notebook keeps running whatever happens
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch06-arrival-return
# :class: dropdown
# ```
#
# $\sum_t r_d = c_d\sum_t (x_{t+1} - x_t) = c_d\,(x_T - x_0) = c_d L$: the sum telescopes. With
# $x_{t+1} - x_t = v_t\,\Delta t$, $\sum_t r_v = \frac{c_v}{v_{max}}\sum_t v_t =
# \frac{c_v}{v_{max}\,\Delta t}\sum_t (x_{t+1} - x_t) = \frac{c_v L}{v_{max}\,\Delta t}$: it telescopes
# too — a slow driver earns less per decision but drives more decisions. The arriving decision adds
# $c_s$, and an arriving episode never collides: $G = c_d L + c_v L/(v_{max}\Delta t) + c_s$. With the
# book's road ($L \approx 407.5$ m, $v_{max} = 20$ m/s, $\Delta t = 0.5$ s) that is
# $611 + 20 + 10 \approx 641.6$. The shipped arrivals (printed above) lie within a few points of it,
# mostly above: in the env $v_t$ is the speed at the *end* of a decision, not its mean over the
# decision, and the last decision overshoots the line.
# So the return separates arriving from crashing (a crash at $x$ scores $\approx c_d x + c_c$) and from
# stopping, but it cannot rank two safe policies by speed; the table's average speed does that.

# %% tags=["solution"]
def solution_arrival_return(route_m, v_max, dt, cfg=RewardConfig()):
    return cfg.c_d * route_m + cfg.c_v * route_m / (v_max * dt) + cfg.c_s


assert check("ch06.arrival_return", solution_arrival_return).passed  # the solution scores full marks
print(f"the book's road: {solution_arrival_return(route, env_cfg.v_max_mps, env_cfg.decision_steps * DT_S):.1f}")

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# :::{exercise} How sure is "0 collisions"?
# :label: ch06-wilson
#
# The table gives each collision rate a Wilson 95 % interval. Write `wilson_interval(k, n)` returning
# `(lo, hi)` for $k$ collisions in $n$ episodes, with $z = 1.96$ (the 97.5 % normal quantile):
#
# $$\hat p = \frac{k}{n},\qquad \text{centre} = \frac{\hat p + z^2/2n}{1 + z^2/n},\qquad
#   \text{half-width} = \frac{z}{1 + z^2/n}\sqrt{\frac{\hat p(1-\hat p)}{n} + \frac{z^2}{4n^2}} .$$
#
# Then answer: the paper reports 0 collisions in 30 runs for its method. What collision rates are
# still compatible with that? How many collision-free episodes would it take to claim "below 1 %"?
# :::

# %%
def wilson_interval(k, n):
    p = k / n
    h = 1.96 * (p * (1 - p) / n) ** 0.5  # TODO: this is the Wald interval — zero width at k = 0
    return p - h, p + h


try:
    check("ch06.wilson", wilson_interval)
    print("0 collisions in 30 runs:", wilson_interval(0, 30))
except Exception as exc:
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch06-wilson
# :class: dropdown
# ```
#
# The formula as written, clipped to $[0, 1]$. At $k = 0$ the upper bound is $z^2/(n + z^2)$: for
# $n = 30$ about 11 %, so "0 collisions in 30 runs" is compatible with a collision rate of one episode
# in ten. The bound falls below 1 % only for $n \ge 381$ collision-free episodes ($z^2/(n+z^2) < 0.01$);
# the printout below finds that $n$ with your function. This is why the book evaluates 100 episodes per
# training seed and gives every rate its interval.

# %% tags=["solution"]
def solution_wilson_interval(k, n):
    z = 1.959963984540054
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * (p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5 / den
    return max(0.0, centre - half), min(1.0, centre + half)


assert check("ch06.wilson", solution_wilson_interval).passed  # the solution scores full marks
print("0 collisions in 30 runs:", solution_wilson_interval(0, 30))
print("fewest collision-free episodes for an upper bound below 1 %:",
      next(n for n in range(1, 10_000) if solution_wilson_interval(0, n)[1] < 0.01))

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# :::{exercise} Is standing what the cost asks for?
# :label: ch06-standing-plan
#
# The section on the runs that time out weighed a standing plan against other plans for the same scene
# and target. Write `standing_is_optimal(planner, scene, v_f, d_f)`: `planner` (a
# `RecedingHorizonOptimizer`) has just solved `scene` for the target `[v_f, d_f]` and returned a plan
# that stands or crawls. Return `True` when no plan you can find costs less (its objective
# `planner.last_objective` is the lowest you find), `False` when one does (the solver stopped at a
# stationary point). Tools: `planner.objective_with_min_speed(v_min, from_step)` solves the last NLP
# again with the speeds from `from_step` on bounded below; `planner.reset()` followed by
# `planner.solve(scene, v_f, d_f)` solves it from a cold start. The grader builds six standing egos on an
# empty road whose answers it knows. Then answer: why can one bounded solve at 1 m/s miss a cheaper plan
# that a bound at 2 m/s finds?
# :::

# %%
def standing_is_optimal(planner, scene, v_f, d_f):
    """True when no plan you can find costs less than the standing plan's planner.last_objective."""
    raise NotImplementedError("try other plans (bounded speeds, a cold start) and compare their objectives")


try:
    check("ch06.standing_plan", standing_is_optimal)
except Exception as exc:
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch06-standing-plan
# :class: dropdown
# ```
#
# Record $J$ of the plan first (every solve replaces `last_objective`), then collect the objectives of
# other plans: the last NLP with several speed bounds, a cold start, and the cold start's NLP with the
# same bounds; the plan is the best found when none of them is lower (within a small tolerance: a bound
# the plan already meets gives its own $J$ back). One bound is not enough because the NLP is not convex:
# IPOPT starts from the standing plan pushed onto the bound, and at 0.5–1 m/s the nearest stationary
# point is a plan that creeps where it stands, costlier than standing (the warm-started cases: $J \approx$
# 163–167 against 160); at 2 m/s the start lies in the basin of the plan that drives off ($J \approx$
# 127). A cold start alone misses the last case, where the rollout towards the reference speed
# converges to standing too and only a bound finds the cheaper plan. None of this proves optimality —
# it finds plans, and a plan that beats the standing one proves that standing is *not* optimal.

# %% tags=["solution"]
def solution_standing_is_optimal(planner, scene, v_f, d_f, tol=1e-3):
    j_plan = planner.last_objective  # before another solve replaces it
    found = [planner.objective_with_min_speed(v, 10)[0] for v in (0.5, 1.0, 2.0, 3.0)]
    planner.reset()  # forget the warm start
    planner.solve(scene, v_f, d_f)  # the cold start
    found.append(planner.last_objective)
    found += [planner.objective_with_min_speed(v, 10)[0] for v in (0.5, 1.0, 2.0, 3.0)]
    return all(f >= j_plan - tol for f in found if np.isfinite(f))


assert check("ch06.standing_plan", solution_standing_is_optimal).passed  # the solution scores full marks

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# ## What differs from the paper
#
# * highway-env instead of MetaDrive; our road, traffic and pedestrian rules (chapter 1). Every run is
#   trained and evaluated in the calibrated variant, calibrated on the rule driver so that its collision
#   rate is of the paper's rule baseline's order; the paper's scenario is not published, so how close
#   its difficulty is to ours beyond that one rate is unknown.
# * A 0.5 s decision period for every method (the paper does not give its period).
# * 3 seeds × 200k decisions per method, a quarter of the paper's 800k steps; the status line at the top
#   of the chapter prints what the shipped runs have, and **this chapter always shows what is there**.
#   No 800k run is shipped: at the shipped runs' rates (the cell under "Full mode") one costs about four
#   times a 200k run's hours of a core, and a run is one sequential loop that more cores do not shorten.
#   Whether the curve still climbs after 200k is the question such a run would answer.
# * The table adds 95 % intervals, a success rate, the RHO fallback rate, the mean λ, η, and the episode
#   metrics (route completion, time to destination, collisions per 1,000 km, time to collision,
#   pedestrian clearance, comfort, the RHO's departure from $a_{mix}$); the paper reports none of them.
# * **One RHO from step 0.** The RHO is part of the environment SAC learns in: it decides which actions
#   are feasible, how a target becomes controls, and so which transitions fill the replay buffer. A run
#   whose RHO changed midway would learn from two environments at once, and its curve would measure
#   neither. So every shipped run was trained with one RHO from step 0, the `RHOConfig` defaults of
#   chapter 5: safe-stop rows at every step, the re-check between decisions, the merge guard up to the
#   edge of the ego's lane at 4 m/s, and walking pedestrians predicted to the ego's stopping time
#   (5.4b–5.5c). Each `run.json` names the git revision it was trained at; the env, the RHO and the
#   default preset's loop are the same at all of them. Evaluation uses the RHO in each policy's JSON,
#   and `train --resume` refuses a checkpoint made with another RHO. The cell below prints each shipped
#   policy's RHO. It also re-drives the crashed episodes of the evaluation with the trained RHO, the defaults and
#   the yield rule (`python -m selfevo_lite crash-rerun`).
# * The yield rule of chapter 5 (5.5d, a crossing pedestrian ahead blocks the rest of its path) is an
#   option, not the default: no run trained with it. For the shipped policies and for BC+RHO it is an
#   ablation (chapter 5, the `*_200k_*` and `bc_rho_ped_*` lines).
# * **Wall time is not a property of the method.** The decision rates of the shipped runs (printed under
#   "Full mode" above) vary between runs of the same method because the runs shared the 2 cores with
#   other processes; compare the methods by decisions, as the curve does, not by hours.

# %%
for m in ("rl_rho", "proposed"):
    for sd, pol in shipped_policies(m):
        policy, r = agents.load_policy(pol)
        print(f"{m:9s} seed {sd}: {policy.meta.get('num_timesteps')} decisions; RHO: safe_stop = "
              f"{r.safe_stop!r}, recheck = {r.recheck}, merge_guard_mps = "
              f"{r.merge_guard_mps}, merge_guard_cap = {r.merge_guard_cap!r}")
for m in ("proposed", "rl_rho"):
    f = paths.RESULTS / f"crash_rerun_{m}.json"
    if not f.exists():
        continue
    cr = json.loads(f.read_text())
    ev = cr.get("evaluation", {})
    same = ev.get("sha256") == manifest.sha256_of(paths.ROOT / ev["file"]) if ev.get("file") else False
    which = f"{'the shipped' if same else 'an earlier'} evaluation (sha256 {ev.get('sha256', '?')[:12]})"
    if not cr["episodes"]:
        print(f"\n{m}: {which} has no crashed episode to drive again")
        continue
    steps = sorted({p["steps"] for p in cr.get("policies", {}).values()})
    print(f"\n{m}: the {len(cr['episodes'])} crashed episodes of {which}, policies at {steps} decisions, driven again:")
    for v in cr["variants"]:
        name = "the RHO it was trained with" if v["rho"] is None else ("the RHOConfig defaults" if v["rho"] == {} else str(v["rho"]))
        print(f"  {name:28s} {v['crashed']:2d} crash, {v['arrived']:2d} arrive")
