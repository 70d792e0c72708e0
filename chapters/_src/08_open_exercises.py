# %% [markdown]
# # 8 · Open exercises: questions the package does not answer
#
# The exercises of chapters 1–7 rebuild parts of the method; the package holds their answers. The six
# below ask what the book leaves open — how fast may the ego approach a pedestrian waiting at the kerb,
# what a rule or a reward that asks for that caution costs, what the learned η does to the lateral
# target, and how much the evaluation's collision counts can say. Each has a part with one right number
# (checked by `check(...)` and by the grader) and an open part (a design, a measurement, an argument)
# that the instructor grades with the rubric of the instructor edition.
#
# The practice checks of the student edition run only the cases that need no answer key; the others say
# "checked when graded". Every exercise here runs in a few seconds.
#
# Units: distances in m, speeds in m/s, times in s, decelerations in m/s² (positive), rates as fractions.

# %%
%matplotlib inline
import json
import math

import matplotlib.pyplot as plt
import numpy as np

from selfevo_lite import paths
from selfevo_lite.exercises import check

QUICK = paths.quick()
print("quick mode:", QUICK)

# %% [markdown]
# ## 8.1 The safe approach speed to a kerb pedestrian
#
# A pedestrian waits at the kerb $d$ metres ahead and may step into the lane at any moment. An attentive
# driver notices the step-out, reacts after $t_r$ and then brakes at $b$. Chapter 7 calls a course
# fair when such a driver (0.5 s, 5 m/s²) can stop; chapter 6 finds that the proposed method's
# collisions are step-outs the optimiser's prediction did not see.
#
# :::{exercise} The safe approach speed
# :label: ch08-safe-speed
#
# Write `safe_approach_speed(distance_m, reaction_s, decel_mps2)`: the highest speed $v$ (m/s) from
# which the driver stops within `distance_m` (0 when there is no room). Derive it; do not search for it
# numerically. Then answer, for the rubric: what does the formula assume about the pedestrian, and where
# is it too cautious or not cautious enough?
# :::

# %%
def safe_approach_speed(distance_m, reaction_s, decel_mps2):
    """The highest speed (m/s) from which the driver stops within distance_m."""
    raise NotImplementedError("the distance covered while reacting, plus the braking distance, equals d")


try:
    check("ch08.safe_speed", safe_approach_speed)
except Exception as exc:  # the notebook keeps running whatever happens
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch08-safe-speed
# :class: dropdown
# ```
#
# The stopping distance is $v t_r + v^2/2b$; setting it to $d$ and taking the positive root gives
# $v = b\left(-t_r + \sqrt{t_r^2 + 2d/b}\right)$, and $v = \sqrt{2bd}$ when $t_r = 0$.
#
# **Rubric (6 points).** Numeric part, from the grader: 4 points. Open part: 1 point for the assumption
# that the pedestrian is in the crossing point the moment the step-out is seen (a pedestrian needs time
# to walk from the kerb into the ego's path, which the formula ignores: too cautious for a wide lane),
# 1 point for what it leaves out that makes it not cautious enough (a pedestrian hidden until closer, a
# wet road with a lower $b$, a pedestrian who steps out behind a parked vehicle).

# %% tags=["solution"]
def solution_safe_approach_speed(distance_m, reaction_s, decel_mps2):
    if distance_m <= 0:
        return 0.0
    return decel_mps2 * (-reaction_s + math.sqrt(reaction_s ** 2 + 2 * distance_m / decel_mps2))


assert check("ch08.safe_speed", solution_safe_approach_speed).passed  # the solution scores full marks
for d in (10, 25, 50):
    print(f"{d:3d} m ahead: {solution_safe_approach_speed(d, 0.5, 5.0):5.2f} m/s for the attentive driver")

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# ## 8.2 A kerb-caution rule for the safety layer
#
# A rule in front of the optimiser could cap the target speed whenever a pedestrian waits at the kerb.
# The cell after the exercise measures a rule on short approaches: the ego drives towards a kerb
# pedestrian at its target speed (tracking the cap at up to 5 m/s²); in half the approaches the
# pedestrian steps out when the ego is a random distance away and the attentive driver brakes; in the
# other half the pedestrian stays, and we record the time the ego needs to pass.
#
# :::{exercise} Design and measure a kerb-caution rule
# :label: ch08-kerb-rule
#
# Write `kerb_cap(v_target, dx_m, dy_m)`: the target speed your rule lets through for a pedestrian
# `dx_m` ahead of the ego and `dy_m` beside its lane centre. The grader checks that the cap never
# raises the target and is never negative; that a pedestrian behind the ego or more than 6 m off the
# lane centre changes nothing; that for a pedestrian ahead within 3.5 m of the lane centre the attentive
# driver (0.5 s, 5 m/s²) stops 2 m short of the crossing point from the cap while the pedestrian is at
# least 10 m ahead, and that closer the cap stays at the speed it allows at 10 m (a rule that can always
# stop would stop for ever beside every waiting pedestrian); and that the cap gives away at most a fifth
# of the speed that is safe there. Then run the measurement and answer, for the
# rubric: how many collisions does your rule remove, what time does it cost, and why is a rule like
# this no substitute for a prediction of the pedestrian?
# :::

# %%
def kerb_cap(v_target, dx_m, dy_m):
    """The capped target speed (m/s) for a pedestrian dx_m ahead and dy_m beside the lane centre."""
    raise NotImplementedError("when does the pedestrian ask for caution, and how much?")


try:
    check("ch08.kerb_rule", kerb_cap)
except Exception as exc:
    print("grader error:", exc)


# %%
def approach_runs(cap_rule, n=paths.scale(400, 120), seed=8, dt=0.1):
    """Short approaches to a kerb pedestrian 60 m ahead, with the speed target capped by ``cap_rule``
    (None: no cap). Returns per run: stepped out (bool), collided (bool), time to pass (s, NaN when the
    pedestrian stepped out) and the (speed, dx, dy) of every step."""
    rng = np.random.default_rng(seed)
    runs = []
    for i in range(n):
        v_target, dy = float(rng.uniform(8, 16)), float(rng.uniform(-3.5, 3.5))
        steps_out = i % 2 == 0
        trigger = float(rng.uniform(4, 45))  # the ego's distance to the crossing point at the step-out
        x, v, t, seen, crashed, trace = -60.0, v_target, 0.0, None, False, []
        while t < 60:
            dx = -x
            if steps_out and seen is None and dx <= trigger:
                seen = t
            if seen is not None and t - seen >= 0.5:
                target = 0.0  # the attentive driver brakes
            else:
                target = v_target if cap_rule is None else cap_rule(v_target, dx, dy)
            v = max(0.0, v + float(np.clip(target - v, -5.0 * dt, 2.0 * dt)))
            trace.append((v, dx, dy))
            x += v * dt
            t += dt
            if steps_out and x >= 0:
                crashed = v > 0
                break
            if (steps_out and v == 0.0) or (not steps_out and x >= 0):
                break
        runs.append({"stepped_out": steps_out, "collided": crashed,
                     "time_s": t if not steps_out else float("nan"), "trace": trace})
    return runs


def summary(runs):
    out = [r for r in runs if r["stepped_out"]]
    stay = [r["time_s"] for r in runs if not r["stepped_out"]]
    return {"collisions": sum(r["collided"] for r in out), "step_outs": len(out),
            "mean_pass_time_s": round(float(np.mean(stay)), 2)}


def draw_approaches(rules, k=6):
    """Speed against the distance to the crossing point of the first ``k`` approaches under each rule."""
    fig, axs = plt.subplots(1, len(rules), figsize=(5.5 * len(rules), 3.2), squeeze=False)
    for ax, (name, rule) in zip(axs[0], rules.items()):
        for r in approach_runs(rule)[:k]:
            v, dx, _ = np.array(r["trace"]).T
            ax.plot(dx, v, "r-" if r["collided"] else ("b-" if r["stepped_out"] else "g--"), lw=1)
        ax.set_xlim(62, -2); ax.set_xlabel("distance to the crossing point (m)"); ax.set_ylabel("speed (m/s)")
        ax.set_title(f"{name}: red collided, blue stopped, green passed", fontsize=9)
    plt.tight_layout()
    plt.show()


print("no rule:", summary(approach_runs(None)))
try:
    print("your rule:", summary(approach_runs(kerb_cap)))
    draw_approaches({"no rule": None, "your rule": kerb_cap})
except NotImplementedError:
    print("your rule: implement kerb_cap above first")
    draw_approaches({"no rule": None})

# %% [markdown] tags=["solution"]
# ```{solution-start} ch08-kerb-rule
# :class: dropdown
# ```
#
# The tightest rule that passes is the safe approach speed of 8.1 at $\max(d_x, 10) - 2$ m, applied
# inside the 3.5 m band; a rule can be gentler far ahead (it only has to be below the safe speed) but not slower
# than four fifths of it.
#
# **Rubric (8 points).** Numeric part, from the grader: 5 points. Open part: 1 point for the collisions
# the rule removes and the time it costs, read from the measurement (not typed in); 1 point for the
# argument that the cap makes the ego slow for every waiting pedestrian, the ones that never step out
# included — the time cost is paid on every approach, while a prediction that tells a waiting pedestrian
# from one about to cross would pay it only where it is needed; 1 point for a limit of the measurement
# (a point-mass ego, a pedestrian who teleports into the crossing point, no other traffic), and that
# the step-outs closer than 10 m are the collisions no such rule removes.

# %% tags=["solution"]
def solution_kerb_cap(v_target, dx_m, dy_m):
    if dx_m <= 0 or abs(dy_m) > 3.5:
        return v_target
    return min(v_target, solution_safe_approach_speed(max(dx_m, 10.0) - 2.0, 0.5, 5.0))


assert check("ch08.kerb_rule", solution_kerb_cap).passed  # the solution scores full marks
print("no rule:      ", summary(approach_runs(None)))
print("the kerb rule:", summary(approach_runs(solution_kerb_cap)))
draw_approaches({"no rule": None, "the kerb rule": solution_kerb_cap})

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# ## 8.3 What the learned η does to lateral consistency
#
# Chapter 4's η trades consistency (few switches of the snapped lateral target) against optimality (a
# snapped target close to the mixed one). The evaluation traces ship the mixed lateral target
# `a_mix_d` and the snapped one `d_closest` of every decision, for the proposed method (η learned) and
# for BC+RHO (η fixed).
#
# :::{exercise} Measure lateral consistency
# :label: ch08-eta-consistency
#
# Write `lateral_consistency(d_mix, d_closest)` returning `{"switch_rate", "mean_offset_m"}`: the share
# of decision-to-decision steps on which the snapped target changes by more than 1 mm, and the mean of
# $|d_{closest} - d_{mix}|$ (m). Then run it on the shipped traces and answer, for the rubric: what does
# the learned η buy and cost against the fixed one, and what can two or three traces not tell?
# :::

# %%
def lateral_consistency(d_mix, d_closest):
    """{"switch_rate": share of steps whose snapped target changes, "mean_offset_m": mean |d_closest − d_mix|}."""
    raise NotImplementedError("count the steps that change the snapped target; average the offset")


try:
    check("ch08.eta_consistency", lateral_consistency)
except Exception as exc:
    print("grader error:", exc)


# %%
def shipped_traces(method):
    """The evaluation traces of ``method``: one (a_mix_d, d_closest, eta) triple of arrays per trace."""
    data = json.loads((paths.RESULTS / f"eval_{method}.json").read_text())
    return [tuple(np.array([row[k] for row in tr["rows"]], float) for k in ("a_mix_d", "d_closest", "eta"))
            for tr in data["traces"]]


def consistency_table(measure):
    for method in ("proposed", "bc_rho"):
        for i, (d_mix, d_closest, eta) in enumerate(shipped_traces(method)):
            m = measure(d_mix, d_closest)
            print(f"{method:9s} trace {i}: {len(eta):3d} decisions, mean η {eta.mean():5.2f}, "
                  f"switch rate {m['switch_rate']:.3f}, mean offset {m['mean_offset_m']:.3f} m")


try:
    consistency_table(lateral_consistency)
except NotImplementedError:
    print("implement lateral_consistency above first")

# %% [markdown] tags=["solution"]
# ```{solution-start} ch08-eta-consistency
# :class: dropdown
# ```
#
# **Rubric (7 points).** Numeric part, from the grader: 4 points. Open part: 1 point for reading the
# table (which method switches its lateral target more often, which keeps closer to its mixed target),
# 1 point for tying it to chapter 4 (a larger η means a finer grid: closer to the mixed target, more
# switches), 1 point for what the traces cannot tell: two or three episodes per method, different
# scenes and different mixed targets (BC+RHO's λ is 0), so a difference in switch rate is not yet an
# effect of η; a fair test replays the same mixed targets under both η.

# %% tags=["solution"]
def solution_lateral_consistency(d_mix, d_closest):
    d_mix, d_closest = np.asarray(d_mix, float), np.asarray(d_closest, float)
    switches = np.abs(np.diff(d_closest)) > 1e-3
    return {"switch_rate": float(switches.mean()) if switches.size else 0.0,
            "mean_offset_m": float(np.mean(np.abs(d_closest - d_mix)))}


assert check("ch08.eta_consistency", solution_lateral_consistency).passed  # the solution scores full marks
consistency_table(solution_lateral_consistency)

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# ## 8.4 A reward that teaches targeted caution
#
# The collision penalty $r_c$ of chapter 1 arrives only after a crash: it does not say that the ego was
# too fast for a pedestrian at the kerb seconds before. A shaping term could.
#
# :::{exercise} A caution term, tested on short runs
# :label: ch08-caution-reward
#
# Write `caution_term(speed_mps, dx_m, dy_m, weight)`, a reward term (≤ 0) for one decision. The grader
# checks that it is 0 for a pedestrian behind the ego or more than 6 m off the lane centre and for a
# speed the kerb rule of 8.2 allows (within 3.5 m of the lane centre: the attentive driver stops 2 m
# short of the crossing point, with the speed held from 10 m on); that it is negative above that speed, falls as the excess grows, and is proportional to
# `weight`. Then sum it over the approach runs of 8.2 with and without your rule, and answer, for the
# rubric: would the term teach the policy to slow down for waiting pedestrians, and what would you need
# to see in a training run to believe it?
# :::

# %%
def caution_term(speed_mps, dx_m, dy_m, weight):
    """A reward term (≤ 0): how much too fast the ego is for a kerb pedestrian, times weight."""
    raise NotImplementedError("0 unless the speed is above the safe approach speed of a kerb pedestrian")


try:
    check("ch08.caution_reward", caution_term)
except Exception as exc:
    print("grader error:", exc)


# %%
def caution_per_run(term, cap_rule, weight=0.1):
    """The mean over the approach runs of the term summed over each run's decisions (every 0.1 s)."""
    runs = approach_runs(cap_rule)
    return float(np.mean([sum(term(v, dx, dy, weight) for v, dx, dy in r["trace"]) for r in runs]))


try:
    print(f"caution term per run: no rule {caution_per_run(caution_term, None):.2f}")
except NotImplementedError:
    print("implement caution_term above first")

# %% [markdown] tags=["solution"]
# ```{solution-start} ch08-caution-reward
# :class: dropdown
# ```
#
# A quadratic penalty on the excess over the speed the kerb rule of 8.2 allows, inside the 3.5 m band.
#
# **Rubric (10 points).** Numeric part, from the grader: 6 points (4 of them for caution only where it
# is needed). Open part: 1 point for the runs:
# the term is 0 on the runs the kerb rule drives and negative without it (read from the printout);
# 1 point for the argument that the term is dense (every decision near a kerb pedestrian), where $r_c$
# is sparse, so SAC can learn from it before it ever crashes; 1 point for its risk: it also penalises
# slowing late for a pedestrian who never steps out, so its weight against $r_v$ decides whether the
# policy becomes slow everywhere; 1 point for what a training run must show — the collision rate and
# the average speed with their intervals (chapter 6), over several seeds, against the same run without
# the term (`python -m selfevo_lite train` and `evaluate`, as in chapter 6).

# %% tags=["solution"]
def solution_caution_term(speed_mps, dx_m, dy_m, weight):
    if dx_m <= 0 or abs(dy_m) > 3.5:
        return 0.0
    excess = speed_mps - solution_safe_approach_speed(max(dx_m, 10.0) - 2.0, 0.5, 5.0)
    return -weight * excess ** 2 if excess > 0 else 0.0


assert check("ch08.caution_reward", solution_caution_term).passed  # the solution scores full marks
print(f"caution term per run: no rule {caution_per_run(solution_caution_term, None):.2f}, "
      f"the kerb rule {caution_per_run(solution_caution_term, solution_kerb_cap):.2f}")

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# ## 8.5 How many episodes does a claim of 0 % need?
#
# The paper reports 0 collisions in 30 runs for its method. With 0 collisions in $n$ episodes, the
# one-sided Clopper–Pearson upper bound of the collision rate at confidence $1 - \alpha$ is the rate
# $p$ at which 0 collisions would happen with probability $\alpha$: $(1 - p)^n = \alpha$.
#
# :::{exercise} Episodes for a claim of 0 %
# :label: ch08-zero-claim
#
# Write `episodes_for_zero_claim(rate, confidence)`: the fewest collision-free episodes after which the
# upper bound is at most `rate`. Compare it with the rule of three ($n \approx 3/p$ at 95 %) and answer,
# for the rubric: what collision rate does the paper's 0 in 30 rule out, and what do the shipped BC+RHO
# evaluations (0 collisions) support?
# :::

# %%
def episodes_for_zero_claim(rate, confidence):
    """The fewest collision-free episodes n whose upper confidence bound is at most rate."""
    raise NotImplementedError("solve (1 − rate)^n ≤ 1 − confidence for the smallest whole n")


try:
    check("ch08.zero_claim", episodes_for_zero_claim)
except Exception as exc:
    print("grader error:", exc)

# %%
bc_rho = json.loads((paths.RESULTS / "eval_bc_rho.json").read_text())
for n in (30, bc_rho["episodes_total"]):
    print(f"0 collisions in {n:3d} episodes: one-sided 95 % upper bound {1 - 0.05 ** (1 / n):.4f}")
print("shipped BC+RHO:", bc_rho["collisions"], "collisions in", bc_rho["episodes_total"], "episodes")

# %% [markdown] tags=["solution"]
# ```{solution-start} ch08-zero-claim
# :class: dropdown
# ```
#
# $n = \lceil \ln(1-c) / \ln(1-p) \rceil$; for small $p$, $\ln(1-p) \approx -p$ and $-\ln 0.05 \approx 3$,
# hence the rule of three.
#
# **Rubric (6 points).** Numeric part, from the grader: 4 points. Open part: 1 point for the paper's
# claim: 0 in 30 leaves every rate up to the printed bound compatible (about one collision in ten
# episodes), so "0 %" is not shown; 1 point for the shipped BC+RHO evaluation: its printed bound, and
# the episodes a claim below 1 % would need (the printout of the solution).

# %% tags=["solution"]
def solution_episodes_for_zero_claim(rate, confidence):
    n = 1
    while (1 - rate) ** n > 1 - confidence:
        n += 1
    return n


assert check("ch08.zero_claim", solution_episodes_for_zero_claim).passed  # the solution scores full marks
for p in (0.1, 0.01):
    print(f"a claim below {p:.0%} at 95 %: {solution_episodes_for_zero_claim(p, 0.95)} collision-free episodes "
          f"(rule of three: {3 / p:.0f})")

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# ## 8.6 Do two collision counts differ?
#
# Chapter 6 compares methods by their intervals. For counts as small as these an exact test asks the
# question directly: if both methods had the same collision rate, how likely would it be that at least
# this many of all the collisions fall to the first one?
#
# :::{exercise} The one-sided Fisher exact test
# :label: ch08-fisher
#
# Write `fisher_one_sided(k1, n1, k2, n2)`: given $k = k_1 + k_2$ collisions in $n_1 + n_2$ episodes,
# the probability that at least $k_1$ of them fall into the $n_1$ episodes of the first method (the
# hypergeometric upper tail). Then apply it to the shipped evaluations of the proposed method and of
# BC+RHO, and answer, for the rubric: is the proposed method's collision rate higher, and what does the
# test not say about why?
# :::

# %%
def fisher_one_sided(k1, n1, k2, n2):
    """P(at least k1 of the k1 + k2 collisions in the n1 episodes of group 1) under one shared rate."""
    raise NotImplementedError("sum the hypergeometric probabilities of the tables from k1 up")


try:
    check("ch08.fisher", fisher_one_sided)
except Exception as exc:
    print("grader error:", exc)

# %%
proposed = json.loads((paths.RESULTS / "eval_proposed.json").read_text())
counts = (proposed["collisions"], proposed["episodes_total"], bc_rho["collisions"], bc_rho["episodes_total"])
print("proposed: {} of {} episodes; BC+RHO: {} of {}".format(*counts))
try:
    print(f"one-sided p-value: {fisher_one_sided(*counts):.4f}")
except NotImplementedError:
    print("implement fisher_one_sided above first")

# %% [markdown] tags=["solution"]
# ```{solution-start} ch08-fisher
# :class: dropdown
# ```
#
# **Rubric (7 points).** Numeric part, from the grader: 4 points. Open part: 1 point for reading the
# printed p-value against 0.05 (a one-sided test chosen before looking at the data); 1 point for what
# it does not say: the two methods were evaluated under different training seeds and drive at different
# speeds, so a difference in rate is not yet a cause — chapter 6's crash causes (step-outs the
# prediction did not see) are; 1 point for the multiple-comparison caveat when all five methods are
# tested pairwise.

# %% tags=["solution"]
def solution_fisher_one_sided(k1, n1, k2, n2):
    k = k1 + k2
    return sum(math.comb(n1, i) * math.comb(n2, k - i) for i in range(k1, min(k, n1) + 1)) / math.comb(n1 + n2, k)


assert check("ch08.fisher", solution_fisher_one_sided).passed  # the solution scores full marks
print(f"one-sided p-value, proposed against BC+RHO: {solution_fisher_one_sided(*counts):.4f}")

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```
