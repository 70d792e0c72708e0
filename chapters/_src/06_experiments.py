# %% [markdown]
# # 6 · Experiments: a reproduction report
#
# Paper section VI.A compares five methods in a mixed-traffic scenario with crossing pedestrians:
#
# | method | what acts | learning |
# |---|---|---|
# | **RL** | SAC on direct control [acceleration, steering] | SAC |
# | **Rule based** | IDM + MOBIL (chapter 1) | none |
# | **BC+RHO** | the basic model's $\tilde a$ through the RHO, fixed η | none |
# | **RL+RHO** | SAC through the RHO, no basic model ($\lambda \equiv 1$), from scratch | SAC |
# | **Proposed** | the full method (chapter 3) | SAC |
#
# It reports the average return against training steps (Fig. 6, 800k steps) and a table of cumulative
# reward, average speed and collision rate over 30 runs (Table I). This chapter is written as a
# reproducibility report: a summary, the paper's claims numbered and each tested, then the evidence for
# the verdicts: the learning curves, why the fast methods collide, and what the η grid does on the
# trained agents. The measurements about the book's own runs (presets, stalled episodes, the cost of a
# decision, how far two seeds land apart) are in the appendix, {doc}`09_engineering_notes`.

# %%
%matplotlib inline
from selfevo_lite import paths

QUICK = paths.quick()
print("quick mode:", QUICK)

# %%
import json
import tempfile
from collections import Counter
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch
from IPython.display import Markdown, display

from selfevo_lite import agents, manifest, mixing
from selfevo_lite.figures import plots, plots_ch6, results_table
from selfevo_lite.kinematics import DT_S, bicycle_rollout
from selfevo_lite.method_setup import SetupChanges
from selfevo_lite.rho import RHOConfig
from selfevo_lite.sim.env_config import EnvConfig
from selfevo_lite.sim.reward import discounted_return_estimate
from selfevo_lite.study import claims, consistency, stats
from selfevo_lite.study.evaluation import evaluate, evaluation_of_seeds, shipped_policies, shipped_policy_env, truncate_evaluation
from selfevo_lite.study.mechanism import braking_speed_mps, split_at_speed
from selfevo_lite.train.training import Trainer, read_csv
from selfevo_lite.train_config import book_env_config, load_train_config, quick_overrides

torch.set_num_threads(1)

# %% [markdown]
# ## Reproducibility summary
#
# * **Scope.** The claims of Sec. VI.A (Table I and Fig. 6) and the contributions the abstract and
#   Sec. I state, numbered in the claims table below; chapter 7 takes up the real-vehicle course.
# * **Methodology.** Our own implementation of the method from the paper's equations (chapters 1–5; the
#   paper publishes no code), in highway-env instead of MetaDrive, in a scenario calibrated so that the
#   rule driver collides as often as the paper's. Three training seeds × 200k decisions per learned
#   method, a quarter of the paper's 800k steps; every method evaluated on the same 300 episodes, the
#   learned ones with each seed's policy; CPU only.
# * **Results.** The cell below counts the verdicts.
# * **What was easy.** The architecture: every equation of the paper has its code and test (chapters
#   2–5), and the five methods are one loop with parts switched off.
# * **What was difficult.** What the paper leaves open: its scenario (ours is calibrated on one of its
#   numbers), its decision period, its number of seeds, and a return that cannot rank two methods that
#   arrive.
# * **Communication with the original authors.** None is recorded for this reproduction.

# %%
runs = plots.load_runs()
results = plots.load_results()
st = plots.run_status(runs)
print(plots.status_line(st))
cl = results_table.report_claims(runs)
tally = Counter(c.verdict for c in cl)
print("; ".join(f"{v}: {tally[v]} ({', '.join(c.number for c in cl if c.verdict == v)})" for v in claims.VERDICTS
                if tally[v]))
cpu_h = sum(r["wall_h"] for r in results_table.timing_rows(runs))
print(f"compute: {cpu_h:.0f} core-hours of wall time for the {len(results_table.timing_rows(runs))} training runs "
      "(one core each, shared); the evaluations are in data/MANIFEST")

# %% [markdown]
# ## The protocol
#
# * **One scenario** for every method, in training and in evaluation: chapter 1's calibrated variant,
#   where a share of the pedestrians steps out inside the stopping distance of a driver faster than
#   $v_c$ = 8 m/s.
# * **One decision = 0.5 s** (5 simulation steps of 0.1 s) for *every* method: RL holds its
#   [accel, steer] for 0.5 s; the RHO methods apply the first 5 of their 20 planned controls, re-checked
#   at every 0.1 s step; the rule driver decides every 0.5 s too. The env pays its reward per decision,
#   so returns compare only at a common period.
# * **Steps** on the x axis are SAC decisions (replay-buffer transitions). SB3 SAC with its default
#   hyperparameters (`selfevo_lite/configs/*.yaml`), one gradient step per decision, one CPU thread.
# * **Seeds.** Training run $S$ resets episode $i$ with seed $10^7(S+1) + i$; the periodic evaluation
#   (every 2500 decisions, deterministic policy) uses the 5 episodes 500000–500004; the table uses
#   episodes 1000–1299. The three sets never overlap. Checkpoints make every run resumable exactly.
#
# ## The claims, tested
#
# Each claim is quoted as the paper states it, with its section; compound claims are split. A comparison
# is tested twice. On the **policies** we ship: every training seed's episodes pooled, rates with
# Fisher's exact test and Newcombe's interval of the difference, means with Welch's t. On the
# **methods**: a method is a distribution over training seeds, so between two learned methods the seed
# is the unit (Welch's t on the per-seed values), and against a method without training seeds every
# seed's policy must separate on its own. A claim *holds* when both separate in its direction at p < 0.05
# (two-sided), *does not hold* when both separate the other way, and is *not separable at this sample*
# otherwise, with the number of seeds a separation would need. *Untestable here* says what the setup
# cannot test and why (`selfevo_lite.study.claims`).

# %%
display(Markdown("\n".join(claims.claims_markdown(cl))))

# %% [markdown]
# **Reading the verdicts.**
#
# * **Collisions (1).** The proposed method does not collide least. Against BC+RHO, which never
#   collides, every one of its seeds collides more: the claim does not hold. Against RL+RHO it collides
#   exactly as often; against the rule driver the difference is within the noise. Against RL the pooled
#   episodes separate in the paper's direction, but RL's seeds spread so widely that three seeds do not.
# * **Safety (2).** The RHO does not make the method safe: every seed collides. The paper's own 0/30 is
#   compatible with our rate (its Wilson interval reaches 11.4 %), so what fails is the guarantee, not
#   the paper's measurement. The paper's own rows (the second table) separate none of its rankings.
# * **Return (3), curves (6, 7).** Every arrival scores about the same here, so the return cannot rank
#   two methods that arrive, and the RHO methods start at that value.
# * **Speed (4, 5).** RL is not faster than the proposed method here (the episodes separate the other
#   way, the seeds do not), but it does pay for its speed in safety against both baselines without
#   learning.
# * **The start (8) and λ (9).** Before its first gradient step the proposed actor drives as BC+RHO
#   does; after 200k decisions it leans on its own action where the basic model is the safer driver.
#
# ## The table
#
# Our version of Table I with 95 % intervals (a t-interval for the mean return, Wilson for the rates),
# the paper's rows in italics, and the metrics that say *how* each method drives (defined in
# `selfevo_lite.study.evaluation`). The first view has the paper's size, the first 30 episodes of the first
# training seed; the full view has every method on the same 300 episodes.

# %%
md, data = results_table.results_table(results, runs, results_dir=paths.RESULTS)
display(Markdown(md.split("## The paper's claims, tested")[0].split("\n", 2)[2]))
for m, row in data["views"]["full"].items():
    cr = row["cumulative_reward"]
    print(f"{agents.LABELS[m]:12s} n={row['episodes_total']:4d}  return {cr['mean']:7.2f} ± {cr['std']:6.2f}  "
          f"collisions {row['collisions']:3d}  speed {row['avg_speed']['mean']:.2f} m/s")

# %% [markdown]
# **Reading the return.** With $c_d = 1.5$ per metre the driving term alone is worth
# $1.5 \times 410 \approx 615$ for a completed 430 m run, plus $\approx 20$ of speed reward (nearly
# independent of how fast one drives: the exercise {ref}`ch06-arrival-return` asks why) and 10 for
# arriving. So **every arrival scores ≈ 640-645**, a collision at $x$ m scores $\approx 1.5x - 5$, and a
# policy that stops scores only its speed reward: the return separates safe from unsafe and moving from
# stopped, not fast from slow.
#
# **Reading the table.** RL collides most, about a third of the time with the road edge during a lane
# change (the RL section below). BC+RHO never collides: with the book's basic model it drives below the
# cautious speed $v_c$ at which every close step-out leaves room to stop. RL+RHO and the proposed method
# collide in about one episode in twenty, nearly always with a pedestrian who stepped out inside their
# stopping distance, and they drive fastest and arrive soonest. The step-out is timed on the ego's speed,
# so in this scenario "fast" and "collides" are one axis; the paper does not say whether its scenario
# posed that trade-off.
#
# ## The learning curve
#
# Mean evaluation return over the training seeds (band: min–max over seeds) for RL, RL+RHO and the
# proposed method, on the 5 periodic-evaluation episodes; BC+RHO and the rule driver, which do not learn,
# are lines at their mean return over the table's 300 episodes.

# %%
fig = plots.fig_learning_curve(runs, results)
plt.show()

# %% [markdown]
# The RHO methods sit at the return of an arrival from the first evaluation on, and each dip is one
# collision in 5 episodes: this figure cannot show learning. The training episodes can. Each run logs
# every one of them (the stochastic policy SAC explores with, thousands per run); a moving window over
# them gives the share that ended in a collision and their mean speed, with the table's values of BC+RHO
# and the rule driver as dashed lines:

# %%
fig = plots_ch6.fig_training_curves(runs)
plt.show()
fig = plots.fig_curve_panels(runs)
plt.show()

# %% [markdown]
# Both RHO methods collide in a few per cent of their training episodes from the start to the end of
# their 200k decisions, while their speed stays well above BC+RHO's: they did not learn to trade speed
# for safety. RL first learns not to crash by crawling, and learns speed only after about 75k decisions,
# at a collision share that stays far above the others'. The second figure shows the same on the
# periodic evaluations, too few episodes to read much from.
#
# ## Why the fast methods collide
#
# The evaluation records say which episodes collided; replaying the first of the proposed method's shows
# its last decisions: the ego's speed and lateral position, ã, a, λ, a_mix, the grid size n, the snapped
# target and the RHO's status, and the nearest participants (kind, Δx, Δy, speed). The first line is the
# first decision at which a waiting pedestrian stood within 50 m ahead.

# %%
crashes = [r for r in results.get("proposed", {}).get("episode_records", []) if r["crashed"]]
print(f"proposed: {len(crashes)} collision(s) in {len(results.get('proposed', {}).get('episode_records', []))} "
      "evaluation episodes")
if crashes:
    ep = crashes[0]
    pol = agents.default_policy_path("proposed", ep["train_seed"])
    env, agent = shipped_policy_env("proposed", ep["train_seed"])  # its basic model and RHO, as evaluated
    obs, _ = env.reset(seed=ep["seed"])
    rows, first_seen = [], None
    while True:
        sc = env.unwrapped.scene()
        obs, r, term, trunc, info = env.step(agent.act(obs, env))
        d = info[mixing.DECISION_KEY]
        near = sorted(((p.kind, round(p.x - sc.ego.x, 1), round(p.y - sc.ego.y, 1), round(p.speed, 1))
                       for p in sc.participants if -10 < p.x - sc.ego.x < 40), key=lambda t: abs(t[1]))[:2]
        waiting = [p for p in sc.participants if p.kind == "pedestrian" and p.speed == 0.0 and 0 < p.x - sc.ego.x < 50]
        if waiting and first_seen is None:
            first_seen = len(rows)
        rows.append(f"t={sc.time_s:5.1f}s v={sc.ego.speed:4.1f} y={sc.ego.y:4.1f} ã={np.round(d.a_tilde, 1)} "
                    f"a={np.round(d.a, 1)} λ={d.lam:.2f} a_mix={np.round(d.a_mix, 1)} n={d.n} "
                    f"δf={d.d_closest:.1f} {d.rho_status} {near}")
        if term or trunc:
            break
    print(f"episode seed {ep['seed']}, training seed {ep['train_seed']}: crashed={info['crashed']} "
          f"(with {info.get('collided_with')}) after {len(rows)} decisions")
    if first_seen is not None and first_seen < len(rows) - 6:
        print(rows[first_seen], "\n   ...")
    print("\n".join(rows[-6:]))
    # the same episode and policy, its own RHO with the yield rule of chapter 5 (5.5d) added
    again = evaluate("proposed", 1, seed=ep["seed"], policies=[(ep["train_seed"], pol)],
                     changes=SetupChanges(rho={"pedestrian_lookahead": "yield"}, rho_on_trained=True),
                     progress=False)["episode_records"][0]
    print(f"the same episode with pedestrian_lookahead='yield': crashed={again['crashed']}, "
          f"arrived={again['arrived']}, average speed {again['avg_speed']:.1f} m/s")


# %% [markdown]
# Read the lines from the top. While the pedestrian still waits at the kerb, visible ahead and standing,
# the ego drives near the top of its speed range with λ near 1: the SAC's own speed, not the basic
# model's, though the basic model's ã asks for a speed well above $v_c$ too. She steps out inside the
# distance the ego needs to stop from there; the optimiser's plans were optimal until then, because it
# predicts a standing pedestrian as standing, and its fallback brakes from then on, too late. The yield
# rule of chapter 5 does not change the outcome: she was never a pedestrian the ego could still stop for.
#
# One episode is an anecdote. Every close step-out is recorded with the ego's speed at the moment she
# stepped out, so the share of them that ended in a collision can be read per band of speed and per
# method (`mechanism.collision_by_speed`, from the traced evaluations of `data/results/traced/`: 100
# episodes per training seed, 300 for the methods without seeds). The dashed line is $v_c$; the dotted
# one is the fastest speed from which the RHO's emergency brake (5 m/s² after one 0.1 s re-check) stops
# within $d_{min}$, the closest a close step-out comes:

# %%
traced = plots_ch6.load_traced()
fig = plots_ch6.fig_step_outs(traced)
plt.show()
env_cfg = EnvConfig(**book_env_config())
v_brake = braking_speed_mps(env_cfg.close_step_out_min_m, RHOConfig().decel_max_mps2)
print(f"d_min = {env_cfg.close_step_out_min_m:.1f} m, v_c = {env_cfg.pedestrian_cautious_speed_mps:.1f} m/s, "
      f"braking speed {v_brake:.1f} m/s")


def print_split(label: str, ev: dict) -> None:
    """One line: ``ev``'s close step-outs and collisions below and at or above the braking speed."""
    method, phase = plots_ch6.split_label(label)
    name = agents.LABELS.get(method, method) + (f", {plots_ch6.PHASES[phase]}" if phase else "")
    sp = split_at_speed(ev, v_brake)
    print(f"{name:44s} close step-outs {sp.step_outs:4d}: below {v_brake:.1f} m/s {sp.below_hits}/{sp.below} hit, "
          f"at or above {sp.above_hits}/{sp.above} hit")


for label, ev in traced.items():
    print_split(label, ev)

# %% [markdown]
# The proposed method meets most of its close step-outs above the braking speed, and all its collisions
# are among them. That is the mechanism behind
# claim 1: the learned methods drive fast past waiting pedestrians, the basic model alone does not. The
# rule driver, without the RHO's brake, collides at 10–12 m/s.
#
# ### After the safety layer
#
# Chapter 5 (5.5e) predicts every pedestrian by what she can reach and verifies the emergency brake. The
# shipped policies, not retrained, drive the same episodes through that layer; the proposed method also
# drives the adversarial variant (every pedestrian steps out at the worst moment the model allows).
# The figure sets each RHO method's close step-outs before the layer (filled) beside after (open); the
# table tests the claims again, claim 2 with the adversarial episodes:

# %%
layered = plots_ch6.load_before_after()
fig = plots_ch6.fig_step_outs(layered)
plt.show()
for label, ev in layered.items():
    print_split(label, ev)
display(Markdown("\n".join(claims.claims_markdown(claims.safety_layer_claims(), paper=False))))

# %% [markdown]
# ### What the objective prefers here
#
# SAC maximises the *discounted* return (chapter 3). Undiscounted, an arrival is worth the same at any
# speed; discounted, the same metres collected in fewer decisions are worth more. The cell estimates the
# discounted return of every episode on the same 100 episodes (`reward.discounted_return_estimate`)
# and how much more a collision would have to cost for the basic model's safe driving to be worth as
# much as each fast run of seed 0 (the fast-preset runs of the appendix).

# %%
safe = json.loads((paths.RESULTS / "ablation/calibrated_bc_rho_nohistory.json").read_text())
fast_ev = {m: json.loads(f.read_text()) for m in agents.LEARNED
           if (f := paths.RESULTS / f"eval_calibrated_{m}_fast.json").exists()}
fast0 = {m: evaluation_of_seeds(ev, ev["train_seeds"][:1]) for m, ev in fast_ev.items()}


def show_agreement(title: str, a: dict, b: dict) -> dict:
    """Print :func:`results_table.agreement` of ``a`` and ``b`` on the episodes both were evaluated on."""
    n = min(a["episodes"], b["episodes"])
    a, b = truncate_evaluation(a, n), truncate_evaluation(b, n)
    print(f"{title} [{a['episodes']} episodes per policy; {a['collisions']} vs {b['collisions']} collisions]")
    ag = results_table.agreement(a, b)
    print("\n".join(results_table.agreement_lines(ag)))
    return ag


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
# objective than the basic model's slower driving: a collision would have to cost tens (RL) to hundreds
# (the methods with the optimiser) of times the paper's $c_c = -5$ before safe driving pays. This is a property of the paper's reward at γ = 0.99 in a scenario where speed itself
# is the risk, not of our learner.
#
# ### A collision priced at the break-even
#
# One run tests the price: the fast proposed run with a collision penalty of 2000 instead of 5, of the
# order the cell printed, trained for 150k decisions (its command is in `data/MANIFEST` beside
# `data/runs_fast/collision_cost_2000/`). Same seed, scenario, basic model and RHO. `evaluate` scores every
# policy with the paper's reward, so the returns below compare. Both on the same 300 episodes:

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
fig = plots.fig_run_pairs(plots.load_runs(paths.DATA / "runs_fast"), cc_runs, labels=("c_c = −5", "c_c = −2000"))
plt.show()


# %% [markdown]
# Priced at the break-even, a collision did not become rarer. The run with the larger penalty collides as
# often as the run with the paper's, every collision again a close step-out, mostly in other episodes;
# it drives slower overall, and its λ near pedestrians is lower. SAC answered the penalty by driving
# slower everywhere, not by slowing for the pedestrians who may step out. One seed cannot say that no
# penalty would work; a reward that charges speed near a waiting pedestrian might.
#
# ## η on the trained agents
#
# The paper's second contribution is the η discretisation (chapter 4): a grid of n lateral targets that
# should make the planned trajectories *consistent*. Chapter 4 showed that odd n, n = 1 above all, leaves
# the middle lane between grid points. The traced evaluations (per-decision traces of the first 10
# episodes of every seed, 20 of BC+RHO's) show which n the trained agents pick, how often their snapped
# lateral target switches per 100 m, and how comfortably they drive (every episode of the traced
# evaluation: the share of 0.1 s steps within nuPlan's comfort limits and the peak lateral acceleration).

# %%
K = env_cfg.decision_steps
eta_rows = ["| method | traced episodes | n chosen (share of decisions), per context | target switches per 100 m "
            "| within comfort limits | peak \\|a_y\\| (m/s²) |", "|---|---|---|---|---|---|"]
teeth = {}
for m in ("bc_rho", "rl_rho", "proposed", "rule"):
    ev = traced.get(m)
    if ev is None:
        continue
    tr = ev["traces"]
    per = consistency.n_by_context(tr)
    ctx = "; ".join(f"{c}: " + ", ".join(f"n={n} {k / sum(cnt.values()):.0%}" for n, k in sorted(cnt.items()))
                    for c, cnt in sorted(per.items())) or "–"
    sw = [v for v in (consistency.target_switches_per_100m(t) for t in tr) if v is not None]
    sws = stats.mean_ci(sw)
    cf = consistency.comfort_summary(ev)
    eta_rows.append(f"| {agents.LABELS[m]} | {len(tr)} | {ctx} | "
                    + ("–" if not sw else f"{sws['mean']:.2f} [{sws['ci95'][0]:.2f}, {sws['ci95'][1]:.2f}]")
                    + f" | {100 * cf['comfortable_share']['mean']:.0f} % | {cf['peak_abs_lat_accel_mps2']['mean']:.2f} |")
    teeth[m] = consistency.saw_tooth(tr, K)
display(Markdown("\n".join(eta_rows)))
for m, s in teeth.items():
    print(f"{agents.LABELS[m]:9s} acceleration by sim step in its decision (m/s²): "
          + " ".join(f"{a:+.2f}" for a in s.by_phase)
          + f"; |jerk| across a decision boundary {s.jump_mps3:.1f} m/s³, inside a decision {s.within_mps3:.1f}; "
          f"share of the variance of a tied to the 0.5 s period {s.phase_share:.2f}")

# %% [markdown]
# The learned methods switch their lateral target a few times per 100 m, where BC+RHO, whose n is fixed
# and whose basic model keeps its lane, never switches, and they drive within nuPlan's comfort limits far
# less often, with peak lateral accelerations over a hundred times BC+RHO's: the learned η buys no
# consistency here. Every RHO method of the book discretises, so the paper's comparison, a grid against a continuous
# target, is not in these numbers (claim 10 is untestable here); they say what the grid does with a
# learned η.
#
# **The 0.5 s saw-tooth** of the RHO methods' speed and acceleration (chapter 7's figures) is the
# receding horizon itself: every 0.5 s a new plan starts from the state the last one left, and its first
# control differs from the last one applied. The printout measures it: the jerk across a decision
# boundary against the jerk inside one, and the mean acceleration at each of a decision's five sim steps.
# For the proposed method the boundary jerk is several times the inner one and the mean acceleration
# falls through each decision: every plan speeds up first, so the comfort rows count re-plans too.
#
# ## The RL baseline: why it steers with a finer range
#
# RL is the only method that steers directly: its action $a_1 \in [-1, 1]$ sets the front-wheel angle at
# once, held for the whole 0.5 s decision. With the car's whole range, $a_1 \cdot 30°$, a small error of
# the policy is a large error of heading. One decision at a steering angle $\delta$ turns the car by
# $\Delta\varphi = v \tan\delta / L \cdot 0.5\,$s:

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
# A 4 m lane leaves no room for a heading error of tens of degrees. The table's RL steers with a finer
# range (`env.direct_steer_max_rad = 0.1`: $a_1 = \pm 1$ means $\pm 5.7°$, `configs/rl.yaml`). The cell
# below sets 25k-decision runs of seed 0 in the gated variant against each other: the car's whole range
# (`baseline`) and the finer one (`steer_range`), each evaluated on 100 episodes. 25k decisions and one
# seed can show a change that breaks the baseline, not a small gain.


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
# With the finer range the policy stays on the road and arrives; the baseline of the same length has
# learnt mostly to crawl. One seed cannot rank the two finely, but it says which steering a
# direct-control baseline needs.

# %% [markdown]
# ## Quick end-to-end: train a tiny proposed agent and evaluate it
#
# The book's commands with tiny sizes, into a temporary folder; the shipped results stay untouched.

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
# python -m selfevo_lite train --method M --steps 200000 --seed S --resume --force
# # ... or all nine as Ray tasks on every core (or a Ray cluster: --address auto), and where each one stands:
# python -m selfevo_lite sweep --methods proposed rl_rho rl --seeds 0 1 2 --steps 200000 --force
# python -m selfevo_lite train-status
# # the table (100 episodes per training seed), then the figures and results.md
# python -m selfevo_lite evaluate-all --force
# python -m selfevo_lite figures --force
# # the paper's length:
# python -m selfevo_lite train --method M --steps 800000 --seed S --resume --set buffer_size=1000000 --force
# ```
#
# Expected wall time, from the measured rates in the table's "Training cost" section (one CPU core):

# %%
for r in results_table.timing_rows(runs):
    rate = r["decisions_per_s"]
    print(f"{r['method']:9s} seed {r['seed']}: {r['decisions']:,} decisions so far at {rate:.1f}/s → "
          f"200k ≈ {200_000 / rate / 3600:.1f} h, 800k ≈ {800_000 / rate / 3600:.1f} h")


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
from selfevo_lite.exercises import check
from selfevo_lite.kinematics import EGO_LENGTH_M
from selfevo_lite.kinematics import DT_S
from selfevo_lite.sim.env_config import EnvConfig
from selfevo_lite.sim.reward import RewardConfig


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
# The appendix's section on the runs that time out ({doc}`09_engineering_notes`) weighed a standing
# plan against other plans for the same scene and target. Write `standing_is_optimal(planner, scene, v_f, d_f)`: `planner` (a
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
# * highway-env instead of MetaDrive; our road, traffic and pedestrian rules (chapter 1), in the
#   calibrated variant, calibrated on the rule driver's collision rate. The paper's scenario is not
#   published, so how close its difficulty is to ours beyond that one rate is unknown.
# * A 0.5 s decision period for every method (the paper does not give its period).
# * 3 seeds × 200k decisions per method, a quarter of the paper's 800k steps. No 800k run is shipped: at
#   the shipped runs' rates (the cell under "Full mode") one costs about four times a 200k run's hours of
#   a core, in one sequential loop that more cores do not shorten. Whether the curve still climbs after
#   200k is the question such a run would answer.
# * The table adds intervals, exact tests and the episode metrics; the paper reports none of them.
# * **One RHO from step 0.** The RHO is part of the environment SAC learns in, so every shipped run was
#   trained with one RHO from step 0, the `RHOConfig` defaults of chapter 5; evaluation uses the RHO in
#   each policy's JSON, and `train --resume` refuses a checkpoint made with another. The cell below
#   prints each policy's RHO, and the crashed episodes driven again with the trained RHO, the defaults and
#   the yield rule of chapter 5 (`python -m selfevo_lite crash-rerun`).
# * **Wall time is not a property of the method**: the runs shared the 2 cores with other processes;
#   compare the methods by decisions, as the curve does.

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
    if not same:
        raise RuntimeError(f"{f.name} re-drove another evaluation than the shipped {ev.get('file')}: "
                           "run `python -m selfevo_lite crash-rerun` again")
    which = "the shipped evaluation"
    if not cr["episodes"]:
        print(f"\n{m}: {which} has no crashed episode to drive again")
        continue
    steps = sorted({p["steps"] for p in cr.get("policies", {}).values()})
    print(f"\n{m}: the {len(cr['episodes'])} crashed episodes of {which}, policies at {steps} decisions, driven again:")
    for v in cr["variants"]:
        name = "the RHO it was trained with" if v["rho"] is None else ("the RHOConfig defaults" if v["rho"] == {} else str(v["rho"]))
        print(f"  {name:28s} {v['crashed']:2d} crash, {v['arrived']:2d} arrive")
