# %% [markdown]
# # 0 · Introduction: evolving a safe driving policy from a basic model
#
# This book rebuilds, runs and questions one paper:
#
# > Shuo Yang, Caojun Wang, Zhenyu Ma, Yanjun Huang, Hong Chen. *A Safety-Oriented Self-Learning
# > Algorithm for Autonomous Driving: Evolution Starting from a Basic Model.*
#
# Every chapter imports the small Python package `selfevo_lite` that ships with the book, explains one
# piece of it next to the paper's equations, and shows what that piece does when we run it. Every number
# and figure you see is computed by committed code; where a result is partial or misses the paper's
# claim, the chapter says so.

# %%
%matplotlib inline
from selfevo_lite import paths, __version__

QUICK = paths.quick()
print(f"selfevo-lite {__version__}; quick mode: {QUICK}; data folder: {paths.DATA}")

# %% [markdown]
# ## What problem does the paper attack?
#
# Self-learning (reinforcement learning, RL) promises driving policies that keep improving from their
# own experience. Two things stand in the way:
#
# 1. **Learning efficiency.** An RL agent that starts from scratch spends hundreds of thousands of steps
#    driving badly before it drives well.
# 2. **Safety.** While it explores — and even after training — nothing stops an RL policy from choosing
#    an action that ends in a collision. On a real road, "the agent learns from the crash" is not an
#    option.
#
# Demonstrations are cheap (people drive anyway), so a natural first fix is *behaviour cloning* (BC):
# fit a policy to demonstrations, then fine-tune it with RL. The paper argues that this loses something:
# the data distribution of the BC phase and the RL phase differ, and fine-tuning can wash out what was
# cloned. Its answer has three parts:
#
# * a **basic model** — a transformer encoder trained by BC on a *small* set of demonstrations — that
#   proposes a target $\tilde a = [v_f, d_f]$: the speed and lateral position the car should have
#   $T_c$ seconds from now;
# * a **policy-mixing** SAC agent that keeps the basic model *frozen* and learns an additional action
#   $a$, a mixing weight $\lambda$ and a discretisation factor $\eta$; the target it sends on is
#   $a_{mix} = \tilde a(1-\lambda) + a\lambda$, with the lateral part snapped onto a grid whose
#   fineness $\eta$ chooses;
# * an **actor approximator based on receding-horizon optimisation (RHO)** that turns the target into
#   controls by solving a constrained nonlinear program (kinematic bicycle, input-rate limits,
#   obstacle constraints) at every step — so whatever the networks propose, the car executes a plan
#   that keeps clear of what the optimiser predicts over its 2 s horizon. It is not a guarantee: a
#   pedestrian who has not yet stepped out is predicted to keep standing, and chapter 6 shows the
#   collisions that follow.
#
# The reward is the paper's
#
# $$ r = \underbrace{c_d\,(x_{t+1}-x_t)}_{r_d} + \underbrace{c_v\,\frac{v_t}{v_{max}}}_{r_v}
#   + \underbrace{c_c\,[\text{crash}]}_{r_c} + \underbrace{c_s\,[\text{arrived}]}_{r_s},
#   \qquad c_d=1.5,\; c_v=0.5,\; c_c=-5,\; c_s=10 .$$

# %% [markdown]
# ## The architecture
#
# The figure below redraws the paper's Fig. 1 from code (`selfevo_lite.figures.diagram`). One decision step
# runs left to right: the environment gives the 259-dimensional state; the frozen basic model proposes
# $\tilde a$; the SAC actor outputs $a$, $\lambda$ and $\eta$; mixing and discretisation give the target
# $[v_f, \delta f_{closest}]$; the receding-horizon optimiser returns the controls $u=[v, \delta_f]$
# that the car applies until the next decision. For stable-baselines3's SAC, everything from the basic
# model to the optimiser is part of the *environment* (a `gymnasium.Wrapper`): the replay buffer stores
# the raw 4-d action and SAC never differentiates through the optimiser.

# %%
import matplotlib.pyplot as plt
from selfevo_lite.figures.diagram import draw_architecture

fig = draw_architecture()
plt.show()

# %% [markdown]
# ## Map of the book
#
# | chapter | topic | paper | package modules |
# |---|---|---|---|
# | 0 | introduction (this page) | I–II | `diagram` |
# | 1 | the driving MDP: mixed traffic with crossing pedestrians, the 259-d state, the reward | III.A–C | `env`, `env_config`, `road_users`, `traffic`, `state`, `reward`, `kinematics`, `rule_driver`, `scene` |
# | 2 | demonstrations and the transformer-encoder basic model | IV.B | `demos`, `expert`, `demo_recorder`, `basic_model` |
# | 3 | the λ-mixed SAC (policy mixing) | IV.A, IV.C | `mixing`, `agents` |
# | 4 | the η discretisation of the lateral target | IV.D | `discretise` |
# | 5 | the receding-horizon optimiser | V | `rho` (a package: `reference`, `config`, `predict`, `rows`, `nlp`, `optimizer`, `closed_loop`, `timing`) |
# | 6 | experiments as a reproduction report: the claims tested, the learning curves, the table, why the fast methods collide, η on the trained agents | VI.A | `train_config`, `training`, `train_status`, `sweep`, `raytasks`, `evaluation`, `stats`, `claims`, `metrics`, `mechanism`, `consistency`, `ablation`, `plots`, `plots_ch6`, `results_table`, `figures` |
# | 7 | the real-vehicle test scenario, in simulation | VI.B | `scenarios`, `episode_log`, `plots_ch7`, `bev`, `replay3d` |
# | 8 | open exercises: a kerb pedestrian's safe approach speed, caution rules and rewards, what the evaluation's counts can say | VI | `exercises` (graded by rubric and by the grader) |
# | 9 | appendix: engineering notes (the scenario's runs, presets, stalls, the cost of a decision, seeds) | – | `evaluation`, `results_table`, `rho.weighing` |
#
# Chapter 3 comes before chapters 4 and 5 because the paper explains the method in that order; in the
# package the dependency runs the other way (the SAC wrapper *uses* the discretisation and the
# optimiser), so chapter 3 uses those two before they are explained.

# %% [markdown]
# ## How to use this book
#
# **Readers** go through the chapters in order in Jupyter (`make lab`) or in the built HTML book
# (`make book`, then open `book/_build/html/index.html`). Each chapter loads the artefacts shipped in
# `data/` — demonstrations, the trained basic model, training logs and policies, evaluation results — so
# reading costs minutes, not hours.
#
# **Reproducers** rerun everything with the command line, `python -m selfevo_lite --help`. Every
# shipped artefact is listed in `data/MANIFEST` with its sha256 and the exact command that produced it;
# `python -m selfevo_lite verify-data` checks the files. Heavy runs are resumable from checkpoints.
#
# **Instructors** assign the exercises at the end of each chapter. A student calls, e.g.,
# `check("ch01.reward_terms", reward_terms)` and gets a practice verdict with points and messages that
# say what is wrong (a sign, a unit, an axis, off by one) without giving the expected value. The
# instructor edition of the book (`make book-instructor`) has every solution in a drop-down after its
# exercise, the answers to the open questions, the rubrics of chapter 8's open exercises, and an
# instructor guide (course plan, exercise table, grading with `python -m selfevo_lite grade`, the
# student pack and the Gradescope autograder: `student-pack`, `autograder`); the student edition and
# these notebooks have none. Reference solutions for the tests live in `chapters/solutions/`.
#
# **Quick mode.** `SELFEVO_QUICK=1` (set by `make test`) runs every notebook with fewer episodes, steps
# and epochs. It is the same code, only smaller: a quick-mode number is a smoke test, not a result.

# %% [markdown]
# ## What needs how much compute
#
# All timings are for the reference machine of this project: 2 CPU cores, no GPU.
#
# | task | command | cost |
# |---|---|---|
# | read the book with shipped artefacts | `make book` | about 5 min on idle cores (every chapter executes) |
# | run all tests, notebooks in quick mode | `make test` | 8–10 min on 2 idle cores |
# | regenerate demonstrations | `python -m selfevo_lite make-demos --force` | minutes |
# | train the basic model | `python -m selfevo_lite train-bc --force` | about 4 min (`train_time_s` in `data/models/basic_model.json`) |
# | one SAC training run, 200k decisions | `python -m selfevo_lite train --method proposed --steps 200000 --seed 0 --force` | 2.4–4.4 h on one core beside a second run (the shipped runs' `run.json`), for every method |
# | the paper's 800k-step runs, 3 methods × 3 seeds | `train ... --steps 800000 --resume` (chapter 6) | days on 2 cores; every run can be interrupted and resumed |
#
# Chapter 6 records the measured decisions per second and wall time of each run beside its results, and
# the book's page *Reproducing the results* says what to run in which order.

# %% [markdown]
# ## Where we deviate from the paper — plainly
#
# * **Simulator.** The paper trains in MetaDrive; we use [highway-env](https://github.com/Farama-Foundation/HighwayEnv)
#   with our own straight 3-lane, 430 m road, IDM+MOBIL traffic and crossing pedestrians written as
#   moving participants. The state keeps the paper's layout (ego 9 | navigation 10 | lidar 240) but the
#   features are computed by our code, not by MetaDrive's.
# * **Pedestrians.** Where a pedestrian steps out only when every driver could still stop (chapter 1's
#   `gated` variant), a driver that brakes for what it sees can always stop: the rule driver arrives
#   without a collision there, and no table can rank such drivers; the paper's baselines do collide. The book's scenario, chapter 1's `calibrated` variant, adds
#   close step-outs that surprise a driver faster than 8 m/s but never a cautious one, calibrated so that
#   the rule driver collides about as often as the paper's; every method is trained and evaluated there.
# * **The basic model's inputs.** Chapter 2 ships a second transformer that does not see the ego's own
#   last commands, and shows why: in closed loop a model that copies its last command stalls after a
#   stop. The proposed method mixes with that one, and BC+RHO drives with it; the first one sees every
#   feature of the paper's state.
# * **Ego kinematics.** The simulated ego car follows the paper's kinematic bicycle model (chapter 1
#   says exactly which variant), so the optimiser's model matches the simulator — a cleaner setting than
#   MetaDrive's physics engine or a real car.
# * **Demonstrations.** The paper records a human on a Logitech G29 driving simulator. We ship
#   demonstrations from a scripted expert (chapter 2 says how it works and how it varies); you can record
#   your own with a keyboard, joystick or G29 (`python -m selfevo_lite record-demos`).
# * **The real vehicle.** The paper's real-car test on Tongji University's 430 m test road, with a ROS
#   virtual-real platform, is rebuilt as the same scenario in simulation (chapter 7). We have no car, and
#   no sim-to-real claim is made.
# * **Our additions to the RHO.** Safe-stop rows at every step, a re-check of the plan at every 0.1 s sim
#   step between two decisions, a guard for cars two lanes away that may merge into the lane the ego
#   enters (chapter 5), walking pedestrians predicted to the ego's stopping time, not only over the
#   2 s horizon (chapter 5), and a detour that moves a lateral target off a lane a parked car blocks
#   (chapter 7). Every shipped run was trained with this RHO from step 0 (chapter 6). A yield rule for
#   crossing pedestrians (chapter 5) is an option no shipped run trained with; chapter 5 shows it on
#   their policies as an ablation.
# * **Scale.** The paper trains 800k steps; the book ships shorter runs on a 2-core CPU budget and says
#   how many steps and seeds each curve really has: the book's experiment is 3 seeds × 200k decisions
#   per method, a quarter of the paper's steps, and chapter 6's status line prints how many of those
#   runs are shipped. The missing details of the paper (network sizes, horizon lengths, weights, κ and
#   σ) are our choices, documented in each chapter.

# %% [markdown]
# ## Conventions used in every chapter
#
# * **Frame.** highway-env's road frame: $x$ along the road (m), $y$ lateral (m) growing to the *right*
#   of a car driving towards $+x$, heading $\varphi$ in rad. Lateral targets ($d_f$, $P_i$,
#   $\delta f_{closest}$, $l_{min}$, $l_{max}$) are road-frame $y$ values in metres.
# * **Time.** $T = 0.1$ s per simulation step and optimiser step; the basic model's label horizon
#   $T_c = N_p T$ equals the optimiser's horizon.
# * **Seeds.** Every entry point takes a seed; episode $i$ of an evaluation uses seed $+\,i$.

# %% [markdown]
# ## Exercise
#
# :::{exercise} Which part does what?
# :label: ch00-method-roles
#
# Answer each question with **one** of the method's parts: `"basic_model"`, `"sac_actor"`, `"mixing"`,
# `"discretisation"` or `"rho"` (the receding-horizon optimiser), or `"none"` if no part does it.
# Everything you need is on this page; the second question is what chapter 6 measures.
#
# * `enforces_constraints`: which part checks every target against the road and the predicted positions
#   of the vehicles and pedestrians over its horizon, and executes only a plan that meets them?
# * `guarantees_safety`: which part guarantees that the car never collides, whatever the pedestrians do?
# * `frozen_during_rl`: which part does SAC training never change?
# * `acts_at_lambda_0` and `acts_at_lambda_1`: whose target does $a_{mix}$ equal at $\lambda = 0$, and at
#   $\lambda = 1$?
# * `chooses_grid_fineness`: which part decides how fine the lateral grid is (the value of $\eta$)?
# :::

# %%
from selfevo_lite.exercises import check

answers = {
    "enforces_constraints": "",
    "guarantees_safety": "",
    "frozen_during_rl": "",
    "acts_at_lambda_0": "",
    "acts_at_lambda_1": "",
    "chooses_grid_fineness": "",
}

try:
    check("ch00.method_roles", answers)
except Exception as exc:  # the notebook keeps running whatever happens
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch00-method-roles
# :class: dropdown
# ```
#
# The optimiser enforces the constraints: the SAC actor and the basic model only propose a target, and
# the RHO executes what it found feasible. No part *guarantees* safety: the RHO is only safe against what
# its constant-velocity prediction sees within its horizon, and chapter 6 finds the proposed policy
# colliding in 12 of 300 table episodes, every one a pedestrian step-out that prediction did not see.
# The basic model stays frozen; the mixing equation
# $a_{mix} = \tilde a(1-\lambda) + a\lambda$ returns the basic model's $\tilde a$ at $\lambda = 0$ and the
# actor's $a$ at $\lambda = 1$. $\eta$ is the actor's third output; the discretisation only applies the
# grid it chose.

# %% tags=["solution"]
solution_answers = {
    "enforces_constraints": "rho",
    "guarantees_safety": "none",
    "frozen_during_rl": "basic_model",
    "acts_at_lambda_0": "basic_model",
    "acts_at_lambda_1": "sac_actor",
    "chooses_grid_fineness": "sac_actor",
}
assert check("ch00.method_roles", solution_answers).passed  # the solution scores full marks

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```
