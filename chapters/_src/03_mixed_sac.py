# %% [markdown]
# # 3 · The λ-mixed SAC: evolving from a basic model
#
# Paper section IV.C (and the actor approximator of V.A). Chapter 2 gave us a frozen basic model that
# maps the state $s$ to an initial policy $\tilde a = [v_f, d_f]$ — a target speed and a lateral target
# two seconds ahead. This chapter lets soft actor-critic (SAC) *improve on it without touching it*:
#
# * the SAC actor outputs an **additional policy** $a = [v_f, d_f]$, a **mixing proportion** $\lambda$
#   and a **discretisation factor** $\eta$;
# * the executed target is the mix $a_{mix} = \tilde a(1-\lambda) + a\lambda$;
# * $\eta$ snaps the lateral target onto a grid (chapter 4) and the receding horizon optimiser
#   (chapter 5) turns it into safe controls.
#
# The chapter uses chapters 4 and 5 before explaining them; here they are a black box that takes
# $[v_f, \delta f_{closest}]$ and returns 20 controls $u = [v, \delta_f]$, of which the first 5 (0.5 s)
# are applied (re-checked every 0.1 s, and re-planned if they stop being safe: chapter 5, 5.5b).

# %%
%matplotlib inline
from selfevo_lite import paths

QUICK = paths.quick()
print("quick mode:", QUICK)

# %%
import inspect
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch

from selfevo_lite import agents, mixing
from selfevo_lite.bc.basic_model import load_basic_model
from selfevo_lite.figures import plots
from selfevo_lite.kinematics import DT_S
from selfevo_lite.train.training import Trainer
from selfevo_lite.train_config import (TrainConfig, book_basic_model, book_env_config, load_train_config,
                                       quick_overrides)

torch.set_num_threads(1)

# %% [markdown]
# ## Why mix instead of "pre-train with BC, then fine-tune with RL"?
#
# The usual recipe initialises the RL actor with the behaviour-cloned network and fine-tunes it. The
# paper points at the weak spot: **the two phases see different data distributions.** BC fits the
# expert's state distribution; the moment RL starts changing the weights, the policy visits states the
# expert never visited, the cloned knowledge is overwritten by noisy early gradients (the critic is
# still random), and performance first *drops* before it improves — the "early low-return phase".
#
# Mixing keeps the basic model **frozen** and learns *around* it. The SAC learns three things per state:
# what to add ($a$), how much to trust it ($\lambda$) and how coarse the lateral grid should be
# ($\eta$). Where the basic model is good, the best $\lambda$ is near 0 and the agent keeps it; where it
# is poor (situations the demonstrations did not cover) the return pushes $\lambda$ towards 1 and the
# SAC's own action takes over. Nothing the basic model knows is ever destroyed.
#
# ## The mixing equation
#
# $$ a_{mix} = \tilde a\,(1-\lambda) + a\,\lambda, \qquad \lambda \in [0, 1] $$
#
# `selfevo_lite.mixing.mix` computes it for one action or a batch (writing it is the exercise
# {ref}`ch03-mix` at the end of the chapter):

# %%
print("mix([10, 4], [20, 0], 0.25) =", mixing.mix([10.0, 4.0], [20.0, 0.0], 0.25))

# %% [markdown]
# ## From the SAC's raw action to $(a, \lambda, \eta)$
#
# SB3's SAC acts in a box $[-1, 1]^4$ (a tanh-squashed Gaussian). `selfevo_lite.mixing.map_action`
# maps each component affinely:
#
# | raw component | meaning | range |
# |---|---|---|
# | $r_0$ | $v_f$ of $a$ | $[0, v_{max}] = [0, 20]$ m/s |
# | $r_1$ | $d_f$ of $a$ | the η grid's span: the outer lane centres, $[0, 8]$ m on 3 lanes |
# | $r_2$ | $\lambda = (r_2+1)/2$ | $[0, 1]$ |
# | $r_3$ | $\eta$ | $[\eta_{min}, \eta_{max}] = [1, 12]$ (chapter 4's documented defaults, $n = \lfloor\eta\rfloor$) |
#
# The baselines are the same wrapper with parts switched off: `rl_rho` has no basic model and
# $\lambda \equiv 1$, and we **drop** the λ dimension (a 3-d action $[v_f, d_f, \eta]$) rather than carry a
# dead one that would only add entropy noise; `bc_rho` has $\lambda \equiv 0$ and a fixed $\eta = 2$
# ($n = 2$: the three lane centres) and learns nothing.

# %%
amap = mixing.ActionMap(v_max=20.0, d_lo=0.0, d_hi=8.0, eta_min=1.0, eta_max=12.0)
for raw in ([-1, -1, -1, -1], [0, 0, 0, 0], [1, 1, 1, 1], [0.3, -0.5, -0.96, -0.727]):
    a, lam, eta = mixing.map_action(raw, amap)
    print(f"raw {raw!s:28s} -> a = [{a[0]:5.2f} m/s, {a[1]:5.2f} m]  λ = {lam:.3f}  η = {eta:5.2f}")

# %% [markdown]
# ## The actor approximator as a `gymnasium.Wrapper`
#
# SB3 sees `MixedPolicyWrapper` as its environment. One `step(raw)` is one decision of 0.5 s:
#
# 1. $a, \lambda, \eta$ = `map_action(raw)`; $\tilde a$ = `basic_model.predict(s)` (frozen);
# 2. $a_{mix} = \tilde a(1-\lambda) + a\lambda$;
# 3. $n = \lfloor\kappa\eta + \sigma\rfloor$, $\delta f_{closest}$ = the grid point nearest to $d_f$;
# 4. the RHO plans 20 steps towards $[v_f, \delta f_{closest}]$; the first 5 controls drive the env
#    (before each of the later four, the rest of the plan is re-checked and, if unsafe, re-planned).
#
# `info` carries every intermediate value, which is what the figures below plot.

# %%
bm = load_basic_model(book_basic_model())  # the one configs/proposed.yaml names (chapter 2's choice)
print("basic model:", book_basic_model().relative_to(paths.ROOT), "— frozen:",
      not any(p.requires_grad for p in bm.parameters()))

env_cfg = book_env_config()
env = agents.make_env("proposed", env_cfg, basic_model=bm)
obs, _ = env.reset(seed=1000)
for raw in ([0.0, 0.0, -0.96, -0.727], [0.4, 1.0, 0.9, 0.5]):
    obs, r, term, trunc, info = env.step(np.array(raw, dtype=np.float32))
    d = info[mixing.DECISION_KEY]
    print(f"raw {raw}: ã = {np.round(d.a_tilde, 2)}, a = {np.round(d.a, 2)}, λ = {d.lam:.2f}, "
          f"a_mix = {np.round(d.a_mix, 2)}, η = {d.eta:.2f} → n = {d.n}, "
          f"δf_closest = {d.d_closest:.2f} m, RHO {d.rho_status} in {d.rho_solve_ms:.1f} ms, r = {r:.2f}")

# %% [markdown]
# ## What SAC optimises, and the settings we train it with
#
# The paper states the objective in two equations (its eqs. 1 and 2, in its notation; the expectation
# sign $\mathbb{E}_\pi$ and the limits of the sum, garbled in its source, are restored). The action value
# of a policy $\pi$ is the expected discounted return after taking $a$ in $s$:
#
# $$ q_\pi(s,a) \doteq \mathbb{E}_\pi\left[G_t \mid S_t = s, A_t = a\right]
#    = \mathbb{E}_\pi\left[\sum_{k=0}^{\infty} \gamma^k R_{t+k+1} \mid S_t = s, A_t = a\right], $$
#
# and SAC looks for the policy that maximises the return *plus* the entropy of its action distribution,
# weighted by the temperature $\alpha$ (with $\alpha \to 0$ it becomes the conventional objective):
#
# $$ \pi^* = \arg\max_\pi\ \mathbb{E}_{(s_t, a_t)\sim\rho_\pi}\left[\sum_t r(s_t, a_t)
#    + \alpha\,\mathcal{H}\left(\pi(\cdot \mid s_t)\right)\right]. $$
#
# Here the "action" is the SAC's raw 4-vector $(a, \lambda, \eta)$ of the table above, one per decision
# of 0.5 s. The paper gives none of SAC's settings; ours are those of `TrainConfig` (Stable-Baselines3's
# SAC defaults, printed here from the code rather than typed): the discount $\gamma$ per decision; a
# *learned* temperature (`ent_coef = 'auto'`: $\alpha$ is adjusted so that the policy's entropy stays
# near the target $-\dim A$, printed below for the proposed method and rl_rho); the Polyak factor $\tau$
# of the target critics; the minibatch; gradient steps per decision; and `learning_starts`, the
# decisions taken before the first update.

# %%
tc, tp = TrainConfig(), load_train_config("proposed")
for f in ("gamma", "ent_coef", "tau", "batch_size", "train_freq", "gradient_steps", "learning_starts",
          "learning_rate", "buffer_size", "net_arch"):
    print(f"{f:16s} {getattr(tc, f)!s:12s} (proposed: {getattr(tp, f)})")
dims = {m: agents.make_env(m, book_env_config(), basic_model=bm if m == "proposed" else None).action_space.shape[0]
        for m in ("proposed", "rl_rho")}
print("target entropy −dim A:", {m: -d for m, d in dims.items()})
print(f"effective horizon 1/(1 − γ) = {1 / (1 - tc.gamma):.0f} decisions = "
      f"{book_env_config()['decision_steps'] * DT_S / (1 - tc.gamma):.0f} s of driving")

# %% [markdown]
# **Where the proposed actor starts.** We initialise the actor so that its deterministic output is
# $\lambda \approx 0.02$ and $\eta = 2.5$ (so $n = \lfloor\eta\rfloor = 2$, the bc_rho grid; $\eta = 2$ itself sits on
# the edge between $n = 1$ and $n = 2$) in every state: the last layer's λ and η rows
# are scaled by 0.01 and their biases set to the matching pre-tanh values
# (`selfevo_lite.agents.init_actor_towards`). The paper does not say how its actor is initialised; this
# is our reading of "evolution starting from a basic model".
#
# ## The start of training: what "starts from the basic model" means here
#
# At step 0 the *deterministic* actor is near BC+RHO (λ ≈ 0.02), and that is what the periodic
# evaluation at step 0 measures. The training itself does **not** start there: for the first
# `learning_starts` decisions SB3's SAC ignores the actor and draws every raw action uniformly from
# $[-1, 1]^4$, so λ is uniform on $[0, 1]$ (mean 0.5), and $a$ and η are uniform over their ranges. Those
# random decisions fill the replay buffer before the first gradient step; only then does the actor
# act (stochastically, with SAC's noise, so λ still spreads over $[0, 1]$). What protects the early
# returns is therefore the RHO, which keeps even random targets safe, not the basic model. The cell
# measures it on the shipped runs: the training episodes that ended inside the random warm-up against
# the first periodic evaluation.

# %%
shipped_runs = plots.load_runs()
for sd, rec in sorted(shipped_runs.get("proposed", {}).items()):
    ls = int(rec["run"].get("config", {}).get("learning_starts", tp.learning_starts))
    warm = [r for r in rec["episodes"] if int(r["end_step"]) <= ls]
    ev0 = rec["curve"][0]
    if warm:
        print(f"seed {sd}: {len(warm)} training episodes inside the {ls} random decisions: mean λ "
              f"{np.mean([r['lambda_mean'] for r in warm]):.3f}, return {np.mean([r['return'] for r in warm]):.1f}, "
              f"{sum(int(r['crashed']) for r in warm)} collisions, speed {np.mean([r['avg_speed'] for r in warm]):.2f} m/s"
              f" | first evaluation (step {int(ev0['step'])}, {int(ev0['eval_episodes'])} episodes, deterministic): "
              f"λ {ev0['lambda_mean']:.3f}, return {ev0['eval_return_mean']:.1f}, speed {ev0['avg_speed']:.2f} m/s")

# %% [markdown]
# The random warm-up decisions have λ ≈ 0.5, the evaluation at step 0 λ ≈ 0.02: the two agree on the
# return (every arrival scores ≈ 640, chapter 6) because the RHO lets neither collide, not because the
# warm-up drove like the basic model.
#
# ## A short live training run
#
# The same `Trainer` as the book's runs, with tiny sizes (quick mode: a few dozen decisions; full mode:
# a few hundred), into a temporary folder. It demonstrates the machinery, not learning: the shipped runs
# below took hours.

# %%
steps = paths.scale(400, 60)
over = dict(quick_overrides(), total_steps=steps, eval_every=max(steps // 2, 1), checkpoint_every=max(steps // 2, 1),
            learning_starts=min(50, steps // 2),
            env=dict(book_env_config(), duration_s=float(paths.scale(90, 15))))  # quick: 15 s episodes
cfg = load_train_config("proposed", **over)
tmp = Path(tempfile.mkdtemp(prefix="ch03_"))


def factory(c):
    return agents.make_env(c.method, c.env, c.wrapper, basic_model=bm, rho=agents.rho_config(c.method, c.rho))


tr = Trainer(cfg, seed=0, run_dir=tmp / "run", ckpt_dir=tmp / "ckpt", env_factory=factory, progress=False)
info = tr.run()
print(f"{info['num_timesteps']} decisions, {info['episodes']} training episodes, "
      f"{info['timing']['decisions_per_s']:.1f} decisions/s (evaluations included)")
print(open(tmp / "run" / "learning_curve.csv").read())

# %% [markdown]
# ## From the shipped runs: λ over training
#
# Each training episode's mean λ (stochastic policy, smoothed) and the periodic deterministic
# evaluations (dots). The title says how many seeds and decisions the shipped runs have.

# %%
runs = plots.load_runs()
results = plots.load_results()
print(plots.status_line(plots.run_status(runs)))
fig = plots.fig_lambda_training(runs)
plt.show()

# %% [markdown]
# ## λ per scenario type
#
# The paper's reading: $\lambda \to 0$ where the basic model is good, $\lambda \to 1$ where it is not.
# We label each decision of the evaluation episodes by its situation — a pedestrian within 40 m ahead,
# a vehicle within 30 m ahead in the ego's band, or a free road (`mixing.scene_context`) — and average
# λ per label and training seed (numbers on the bars: decisions). The cell below says, from the numbers,
# whether the shipped policies show such a pattern.

# %%
fig = plots.fig_lambda_context(results)
plt.show()
if "proposed" in results:
    within, means = [], []
    for ps in results["proposed"]["per_seed"]:
        lc = {c: v["mean"] for c, v in ps["lambda_by_context"].items()}
        print(f"seed {ps['train_seed']} ({ps['policy_steps']} decisions):", {c: round(v, 3) for c, v in lc.items()})
        within.append(max(lc.values()) - min(lc.values()))
        means.append(sum(lc.values()) / len(lc))
    print(f"λ varies across situations by at most {max(within):.2f} within a seed, and by {max(means) - min(means):.2f} "
          "between seeds' means.")
    between = max(means) - min(means)
    big = sum(w >= 0.5 * between for w in within)
    print(f"=> in {big} of {len(within)} seeds the situation moves λ by at least half as much as the training seed "
          f"does (within-seed spreads: {', '.join(f'{w:.2f}' for w in within)}).")

# %% [markdown]
# **What the shipped numbers show, and why.** The paper expects λ → 0 where the basic model is good.
# Ours stays far from 0 everywhere (the cell above prints it per seed and situation; over all evaluation
# episodes the mean is in the chapter-6 table, ≈ 0.85), lowest with a vehicle ahead: two of the three
# seeds keep it near 0.9 in every situation, the third lets it fall to about a half behind a vehicle and
# to about 0.7 near a pedestrian. Two readings are possible: λ ≈ 1 could be harmless, if the SAC's $a$
# were close to $\tilde a$ (then any λ gives the same $a_{mix}$ and the SAC has no reason to prefer a
# small one), or it could mean the SAC really drives its own way. The recorded decision traces of the
# evaluation (`eval_proposed.json`, `traces`) decide between them: the cell below compares $a_{mix}$
# with $\tilde a$ decision by decision.

# %%
tr_rows = [r for t in results.get("proposed", {}).get("traces", []) for r in t["rows"]]
if tr_rows:
    def mean_abs(k1, k2):
        return np.mean([abs(r[k1] - r[k2]) for r in tr_rows])

    print(f"{len(tr_rows)} traced decisions: mean λ {np.mean([r['lam'] for r in tr_rows]):.3f}")
    print(f"  |a − ã|:     v_f {mean_abs('a_v', 'a_tilde_v'):.2f} m/s, d_f {mean_abs('a_d', 'a_tilde_d'):.2f} m")
    print(f"  |a_mix − ã|: v_f {mean_abs('a_mix_v', 'a_tilde_v'):.2f} m/s, d_f {mean_abs('a_mix_d', 'a_tilde_d'):.2f} m")
    print(f"  mean v_f: ã {np.mean([r['a_tilde_v'] for r in tr_rows]):.2f}, a {np.mean([r['a_v'] for r in tr_rows]):.2f}, "
          f"a_mix {np.mean([r['a_mix_v'] for r in tr_rows]):.2f} m/s")
    # the discounted value of an arrival worth G, paid evenly over N decisions: G/N · (1 − γ^N)/(1 − γ)
    g = TrainConfig().gamma
    for m in ("bc_rho", "proposed"):
        arr = [r for r in results.get(m, {}).get("episode_records", []) if r["arrived"]]
        if arr:
            n_dec, ret = np.mean([r["decisions"] for r in arr]), np.mean([r["return"] for r in arr])
            print(f"  {m:9s} arrives in {n_dec:.0f} decisions on average: its {ret:.0f} points are worth "
                  f"{ret / n_dec * (1 - g ** n_dec) / (1 - g):.0f} discounted (γ = {g})")

# %% [markdown]
# The traces answer it: $a$ asks for a much higher speed than $\tilde a$, and with λ near 0.9 the
# executed $a_{mix}$ is far from $\tilde a$ — the high λ is not an equivalent action, the SAC overrides
# the basic model's speed. The reason is in the objective: the reward pays per metre, so every arrival
# is worth about the same *undiscounted* return (chapter 6), but SAC maximises the *discounted* return,
# and reaching the destination in fewer decisions collects the same metres earlier (the last lines
# above: a faster arrival is worth more once discounted). The RHO keeps the faster targets
# collision-free within its horizon, so driving faster than the basic model costs little: now and then a
# collision with a pedestrian who steps out inside the stopping distance, which the paper's $c_c = -5$
# barely charges (chapter 6 prices it). Nothing in the reward penalises λ itself. Where a vehicle ahead
# caps the speed anyway, overriding gains little, and that is where λ is lowest. λ → 0 would need a
# reason to prefer $\tilde a$: a reward that the basic model's slower driving earns (comfort, or a
# penalty on λ), or a basic model that already drives at the speed the discounted return prefers.

# %% [markdown]
# ## ã, a and a_mix over one episode; η and n
#
# One evaluation episode of a shipped proposed policy. The top two panels show the two components of
# the basic model's $\tilde a$, the SAC's $a$ and their mix; the lateral panel adds the snapped target
# $\delta f_{closest}$ and the ego's actual $y$ (road frame: $+y$ is to the right, drawn downwards). The
# line under the figure says how the episode ends, how often it uses the coarsest grid (n = 1, the
# targets {0, 8 m} of chapter 4) and its mean λ.

# %%
fig = plots.fig_mixing_trace(results)
plt.show()
tr = results["proposed"]["traces"][0]  # the episode drawn
rec = next(r for r in results["proposed"]["episode_records"]
           if r["seed"] == tr["seed"] and r["train_seed"] == tr["train_seed"])
end = (f"ends in a collision with a {rec['collision_type']}" if rec["crashed"] else
       "arrives" if rec["arrived"] else "runs out of time")
n1 = sum(row["n"] == 1 for row in tr["rows"]) / len(tr["rows"])
print(f"episode {tr['seed']} (training seed {tr['train_seed']}) {end}; n = 1 in {n1:.0%} of its decisions, "
      f"mean λ {np.mean([row['lam'] for row in tr['rows']]):.2f}")

# %% [markdown]
# ## Exercises
#
# :::{exercise} The mixing equation
# :label: ch03-mix
#
# Implement `mix(a_tilde, a, lam)`; λ is a scalar or one value per row of a batch.
# :::

# %%
from selfevo_lite.exercises.grader import check


def mix(a_tilde, a, lam):
    """The mixed action of the paper's equation, for one action or a batch (λ a scalar or one per row)."""
    raise NotImplementedError("the paper's mixing equation, broadcast over a batch of λ")


try:
    check("ch03.mix", mix)
except Exception as exc:  # the notebook keeps running whatever happens
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch03-mix
# :class: dropdown
# ```
#
# The template swaps the weights ($\tilde a$ gets $1-\lambda$). For a batch, λ of shape `(B,)` must
# broadcast over the action's last axis: give it a trailing axis. The package's numpy branch:

# %% tags=["solution"]
def solution_mix(a_tilde, a, lam):
    a_tilde, a, lam = np.asarray(a_tilde, float), np.asarray(a, float), np.asarray(lam, float)
    if lam.ndim == a.ndim - 1 and lam.ndim > 0:  # one λ per row of a batch
        lam = lam[..., None]
    return a_tilde * (1.0 - lam) + a * lam


assert check("ch03.mix", solution_mix).passed  # the solution scores full marks
src = inspect.getsource(mixing.mix)
print(src[src.index("    a_t = np.asarray"):])  # the numpy branch (a torch branch above it does the same on tensors)

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# :::{exercise} The action map
# :label: ch03-action-map
#
# Map a raw SAC action $r \in [-1, 1]^4$ to $(a, \lambda, \eta)$ as in the table above (clip $r$ to
# $[-1, 1]$ first).
# :::

# %%
def map_action(raw, v_max, d_lo, d_hi, eta_min, eta_max):
    r = np.asarray(raw, float)
    a = np.array([r[0] * v_max, d_lo + r[1] * (d_hi - d_lo)])  # TODO: r is in [-1, 1], not [0, 1]
    raise NotImplementedError("λ and η")


try:
    check("ch03.action_map", map_action)
except Exception as exc:
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch03-action-map
# :class: dropdown
# ```
#
# Every component maps affinely from $[-1, 1]$: $u = (r + 1)/2 \in [0, 1]$, then $lo + u\,(hi - lo)$.

# %% tags=["solution"]
def solution_map_action(raw, v_max, d_lo, d_hi, eta_min, eta_max):
    u = (np.clip(np.asarray(raw, float), -1.0, 1.0) + 1.0) / 2.0
    a = np.array([u[0] * v_max, d_lo + u[1] * (d_hi - d_lo)])
    return a, float(u[2]), float(eta_min + u[3] * (eta_max - eta_min))


assert check("ch03.action_map", solution_map_action).passed  # the solution scores full marks

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# :::{exercise} Predict λ's trend
# :label: ch03-lambda-trend
#
# Take a toy reward $r(\lambda) = -\lVert a_{mix}(\lambda) - a^*\rVert^2$ with a
# fixed $\tilde a$, $a$ and a best action $a^*$. *Before running anything*: if $a^* = \tilde a$ (the basic
# model is right), where does gradient ascent take λ? And if $a^* = a$? Then write one projected
# gradient-ascent step `lambda_step(a_tilde, a, a_star, lam, lr)` ($\lambda \leftarrow \mathrm{clip}(\lambda +
# \mathrm{lr}\cdot dr/d\lambda, 0, 1)$); the grader iterates your step to check your prediction.
# :::

# %%
def lambda_step(a_tilde, a, a_star, lam, lr):
    a_tilde, a, a_star = (np.asarray(x, float) for x in (a_tilde, a, a_star))
    a_mix = a_tilde * (1 - lam) + a * lam
    grad = 0.0  # TODO: dr/dλ
    return lam + lr * grad  # TODO: keep λ in [0, 1]


try:
    check("ch03.lambda_trend", lambda_step)
except Exception as exc:
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch03-lambda-trend
# :class: dropdown
# ```
#
# $da_{mix}/d\lambda = a - \tilde a$, so $dr/d\lambda = -2\,(a_{mix} - a^*)\cdot(a - \tilde a)$. If
# $a^* = \tilde a$, then $a_{mix} - a^* = \lambda(a - \tilde a)$ and $dr/d\lambda = -2\lambda\lVert a -
# \tilde a\rVert^2 \le 0$: λ falls to 0 (trust the basic model). If $a^* = a$, then $a_{mix} - a^* =
# (1-\lambda)(\tilde a - a)$ and $dr/d\lambda = 2(1-\lambda)\lVert a - \tilde a\rVert^2 \ge 0$: λ rises to 1.
# This is the trend the paper describes per scenario: λ small where the demonstrations cover the
# situation, large where they do not.

# %% tags=["solution"]
def solution_lambda_step(a_tilde, a, a_star, lam, lr):
    a_tilde, a, a_star = (np.asarray(x, float) for x in (a_tilde, a, a_star))
    a_mix = a_tilde * (1 - lam) + a * lam
    grad = -2.0 * float(np.dot(a_mix - a_star, a - a_tilde))  # dr/dλ
    return float(np.clip(lam + lr * grad, 0.0, 1.0))


assert check("ch03.lambda_trend", solution_lambda_step).passed  # the solution scores full marks

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# ## What is ours, not the paper's
#
# * The actor's initialisation at λ ≈ 0.02, η = 2.5 (the paper does not say).
# * The action ranges (v_f ∈ [0, 20] m/s, d_f over the outer lane centres, η ∈ [1, 12]); the paper gives
#   none.
# * `rl_rho` uses a 3-d action (no λ) instead of a 4-d one with λ fixed.
# * The decision period of 0.5 s (5 simulation steps; the RHO plans 2 s) for every method — see chapter 6.
# * The scenario labels for "λ per scenario type" are ours (the paper describes the trend in words only).
# * SAC's settings (γ, the learned temperature, τ, batch, updates per decision, `learning_starts`): the
#   paper gives none; ours are printed above from `TrainConfig`.
