# %% [markdown]
# # 4 · The discretisation factor η: consistency against optimality
#
# The mixed policy of chapter 3 says where the car should be $T_c = 2$ s from now: a speed $v_f$ and a
# lateral position $d_f$ (road-frame $y$, metres). Before the receding horizon optimiser of chapter 5
# turns that into steering and speed, the paper (Sec. IV.D) **snaps $d_f$ to a grid** whose coarseness
# the SAC agent chooses itself through a *discretisation factor* $\eta$.
#
# Why snap at all? The paper gives two reasons:
#
# * **human-like consistency** — in simple scenes a good driver does as few things as possible: stay in
#   the lane, change lanes once, not drift by 30 cm every second;
# * **trajectory consistency** — a target that jumps a little at every decision gives a planned
#   trajectory that jumps too: uncomfortable, and hard for the motion controller downstream.
#
# Against that, a coarse grid throws information away: the best continuous target (for instance "squeeze
# past the pedestrian by keeping 40 cm to the right of the lane centre") may fall between two grid points.
# The RL agent trades the two off per scene by choosing $\eta$. Module: `selfevo_lite.discretise`.

# %%
%matplotlib inline
from selfevo_lite import paths

QUICK = paths.quick()
print("quick mode:", QUICK)

# %%
import inspect

import matplotlib.pyplot as plt
import numpy as np

from selfevo_lite import discretise
from selfevo_lite.exercises.grader import check
from selfevo_lite.scene import EgoView, Scene

# %% [markdown]
# ## 4.1 The equations and the code
#
# The factor is first turned into a **layer count** (paper eq. for $n$):
#
# $$n = \lfloor \kappa\,\eta + \sigma \rfloor ,$$
#
# with a proportionality coefficient $\kappa$ and an offset $\sigma$. Then the span
# $[l_{min}, l_{max}]$ is cut into $n$ intervals and the target is replaced by the closest grid point:
#
# $$\Delta x = \frac{l_{max}-l_{min}}{n},\qquad P_i = l_{min} + i\,\Delta x\quad (i = 0,1,\dots,n),\qquad
#   \delta f_{closest} = \arg\min_{P_i} |P_i - d_f| .$$
#
# The mixed action that goes on to the optimiser is $a_{mix} = [v_f,\ \delta f_{closest}]$.
#
# The paper gives no numbers for $\kappa$, $\sigma$ or the range of $\eta$. **Our choice:**
# $\kappa = 1$, $\sigma = 0$, so $n = \lfloor\eta\rfloor$, and the SAC's $\eta$ output is mapped to
# $[\eta_{min}, \eta_{max}] = [1, 12]$: from two points ($n = 1$) to 13 points (under 0.7 m apart on the
# lane-centre span of a three-lane road). The layer count in code (the grid and the snapping,
# `lateral_grid` and `snap_lateral`, are the exercise of this chapter):

# %%
print(f"KAPPA = {discretise.KAPPA}, SIGMA = {discretise.SIGMA}, eta in [{discretise.ETA_MIN}, {discretise.ETA_MAX}], bc_rho's fixed eta = {discretise.ETA_DEFAULT}")
for fn in (discretise.layer_count,):
    src = inspect.getsource(fn)
    body = src[src.index('"""', src.index('"""') + 3) + 3:]  # drop the docstring
    print(src.split("\n")[0], body.rstrip(), sep="", end="\n\n")

# %%
print("n for eta = 1, 1.9, 2, 3.5, 12:", [discretise.layer_count(e) for e in (1, 1.9, 2, 3.5, 12)])
print("grid on the road edges, n = 4:", discretise.lateral_grid(-2.0, 10.0, 4))
print("snap 5.3 m with n = 4:", discretise.snap_lateral(5.3, -2.0, 10.0, 4), "| with n = 12:", discretise.snap_lateral(5.3, -2.0, 10.0, 12))
try:
    discretise.lateral_grid(10.0, -2.0, 4)
except ValueError as exc:
    print("bad input is refused:", exc)

# %% [markdown]
# ## 4.2 Where the paper's prose and its equations part ways
#
# The paper says: "when $\eta\to\infty$ the parameter search of the lateral trajectory planning is
# performed in continuous space. However, when $\eta \to 1$, the lateral planning degenerates into
# following the global path." The first half follows from the equations ($\Delta x \to 0$). The second
# does not: with $n = \lfloor\kappa\eta+\sigma\rfloor \ge 1$ the grid always has $n + 1 \ge 2$ points, and
# for $n = 1$ they are $\{l_{min}, l_{max}\}$ — **the two ends of the span**, not one path. And the paper
# defines $l_{min}$, $l_{max}$ as the distances to the **road edges**, so with $n=1$ the only allowed
# targets are the two kerbs, where no car can drive (the optimiser clips them to $l_{min} + w/2$ and
# $l_{max} - w/2$).
#
# We follow the equations and make the span a choice (`span=`):
#
# * `'edges'` — the paper's literal $l_{min}, l_{max}$ (road edges);
# * `'lane_centres'` (**our default**) — the outermost lane centres, i.e. the edges moved in by half a
#   lane. Then $n=1$ means "leftmost or rightmost lane", and $n = \text{lanes}-1$ puts the grid exactly on
#   the lane centres: the nearest the equations get to "following the global path" (the lane centre
#   lines of the route).
#
# The figure shows both spans on our three-lane road ($l_{min} = -2$ m, $l_{max} = 10$ m, lane centres
# 0, 4, 8 m) for several $\eta$. The $y$ axis points down the page, as in every road plot of the book
# (y grows to the right of a car driving towards +x).

# %%
scene = Scene(0.0, EgoView(0.0, 4.0, 0.0, 10.0), (), -2.0, 10.0, (0.0, 4.0, 8.0), 4.0)
etas = [1, 2, 3, 4, 6, 12]
fig, axs = plt.subplots(1, 2, figsize=(11, 3.6), sharey=True)
for ax, span in zip(axs, discretise.SPANS):
    lo, hi = discretise.grid_span(scene, span)
    for k, eta in enumerate(etas):
        g = discretise.lateral_grid(lo, hi, discretise.layer_count(eta))
        ax.plot(np.full_like(g, k), g, "o", ms=6, label=None)
        ax.text(k, hi + 1.2, f"n={discretise.layer_count(eta)}", ha="center", fontsize=8)
    for yl in (-2.0, 10.0):
        ax.axhline(yl, color="k", lw=2)
    for yl in (2.0, 6.0):
        ax.axhline(yl, color="k", lw=0.6, ls="--")
    for yc in scene.lane_centers:
        ax.axhline(yc, color="tab:green", lw=0.8, alpha=0.5)
    ax.set_xticks(range(len(etas)), [f"η={e}" for e in etas])
    ax.set_title(f"span = '{span}'  [{lo:g}, {hi:g}] m")
axs[0].set_ylabel("lateral target y (m)")
axs[0].set_ylim(11.8, -2.8)
fig.suptitle("the η grid: road edges (black), lane lines (dashed), lane centres (green)")
plt.tight_layout()
plt.show()

# %% [markdown]
# ## 4.3 Try it: the grid as η changes
#
# Move the sliders (in a live notebook): the continuous target $d_f$ (black cross) and the snapped
# $\delta f_{closest}$ (red). The built book shows a static copy below the sliders.

# %%
def draw_snap(eta=3.0, d_f=5.3, span="lane_centres", ax=None):
    lo, hi = discretise.grid_span(scene, span)
    n = discretise.layer_count(eta)
    g = discretise.lateral_grid(lo, hi, n)
    snapped = discretise.snap_lateral(d_f, lo, hi, n)
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(9, 1.9))
    ax.axvspan(-2.0, 10.0, color="0.93")
    ax.plot(g, np.zeros_like(g), "o", color="tab:blue", label=f"P_i (n = {n})")
    ax.plot([d_f], [0], "kx", ms=10, mew=2, label=f"d_f = {d_f:.2f}")
    ax.plot([snapped], [0], "o", mfc="none", mec="red", ms=14, mew=2, label=f"δf_closest = {snapped:.2f}")
    ax.set_xlim(-2.5, 10.5)
    ax.set_yticks([])
    ax.set_xlabel("y (m)")
    ax.legend(loc="upper center", ncol=3, fontsize=8, bbox_to_anchor=(0.5, 1.45))
    if own:
        plt.show()


try:
    import ipywidgets as widgets

    widgets.interact(draw_snap, eta=widgets.FloatSlider(value=3.0, min=discretise.ETA_MIN, max=discretise.ETA_MAX, step=0.1),
                     d_f=widgets.FloatSlider(value=5.3, min=-2.0, max=10.0, step=0.05),
                     span=widgets.Dropdown(options=list(discretise.SPANS), value="lane_centres"), ax=widgets.fixed(None))
except ImportError:
    print("ipywidgets is not installed: the static figure below shows the same thing")

# %% [markdown]
# The static version for the built book: one target, $d_f = 5.3$ m, snapped for four values of $\eta$.

# %%
fig, axs = plt.subplots(4, 1, figsize=(9, 6.5))
for ax, eta in zip(axs, (1.0, 2.0, 3.0, 12.0)):
    draw_snap(eta, 5.3, "lane_centres", ax=ax)
    ax.set_title(f"η = {eta:g}", fontsize=9, loc="left")
plt.tight_layout()
plt.show()

# %% [markdown]
# :::{exercise} Implement `snap_lateral`
# :label: ch04-snap-lateral
#
# Write `snap_lateral(d_f, l_min, l_max, n)` returning the grid point $\delta f_{closest}$ (a float, m).
# Build the $n+1$ points $P_i$, then pick the one closest to $d_f$. Targets outside $[l_{min}, l_{max}]$
# snap to the nearest end; on an exact tie take the lower index (what `argmin` does).
# :::

# %%
def snap_lateral(d_f, l_min, l_max, n):
    """The grid point P_i (m) of the n + 1 points from l_min to l_max that is closest to d_f."""
    raise NotImplementedError("build the n + 1 points, then pick the closest one")


try:
    check("ch04.snap_lateral", snap_lateral)
except Exception as exc:  # the notebook keeps running whatever happens
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch04-snap-lateral
# :class: dropdown
# ```
#
# The template's rounding leaves the span for targets outside it (and can land off the grid by a
# rounding error). Building the $n+1$ points and taking the `argmin` handles both, and ties go to the
# lower index. The package's grid and snapping, next to it:

# %% tags=["solution"]
def solution_snap_lateral(d_f, l_min, l_max, n):
    grid = l_min + (l_max - l_min) / n * np.arange(n + 1)  # P_0 .. P_n
    return float(grid[np.argmin(np.abs(grid - d_f))])


assert check("ch04.snap_lateral", solution_snap_lateral).passed  # the solution scores full marks
for fn in (discretise.lateral_grid, discretise.snap_lateral):
    src = inspect.getsource(fn)
    print(src.split("\n")[0], src[src.index('"""', src.index('"""') + 3) + 3:].rstrip(), sep="", end="\n\n")

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# ## 4.4 Measured: how often does the target change, and what does it cost?
#
# To see the trade-off we need a policy whose continuous output wanders a little, as a stochastic SAC
# actor does. Our stand-in: the chapter-5 `gap_target` (cruise, move to a freer neighbouring lane) plus
# Gaussian noise of 0.6 m on $d_f$ at every decision. We drive the chapter-1 environment with the full
# receding horizon optimiser in the loop, once per **fixed** $\eta$ (and once without snapping), with the
# same seeds, and count
#
# * **target changes per 100 m** — how often $\delta f_{closest}$ differs from the previous decision's
#   (consistency; lower is calmer), and
# * **the snapping error** $|\delta f_{closest} - d_f|$ — how far the executed target is from what the
#   policy asked for (the price in optimality), and the lateral jerk of the driven path.
#
# In quick mode the runs are short; the full book drives 500 decisions per setting.

# %%
from selfevo_lite import rho
from selfevo_lite.sim.env import MixedTrafficEnv

STEPS = paths.scale(500, 80)
SETTINGS = [1.0, 2.0, 3.0, 4.0, 6.0, 12.0, None]  # None: no snapping (continuous d_f)


def noisy_gap_target(seed):
    rng = np.random.default_rng(seed)

    def target(sc):
        v_f, d_f = rho.gap_target(sc)
        return v_f, d_f + float(rng.normal(0.0, 0.6))

    return target


opt = rho.RecedingHorizonOptimizer()
rows = []
for eta in SETTINGS:  # the default (gated) env, one decision per 0.1 s step: not chapter 6's protocol
    env = MixedTrafficEnv({"vehicles_count": 12, "pedestrians_count": 2})
    log = rho.drive(env, noisy_gap_target(7), steps=STEPS, seed=40, optimizer=opt, eta=eta)
    d = log["d_target"]
    same_ep = np.diff(log["episode"]) == 0  # pairs of consecutive decisions in one episode
    changes = np.sum((np.abs(np.diff(d)) > 1e-6) & same_ep)
    dist = np.sum(np.where(same_ep, np.diff(log["x"]), 0.0))
    ay = (np.diff(log["y"], 2) / 0.1**2)[same_ep[1:] & same_ep[:-1]]  # lateral acceleration, within episodes
    rows.append({"eta": eta, "changes_per_100m": 100 * changes / max(dist, 1e-9),
                 "snap_err": float(np.mean(np.abs(d - log["d_f"]))), "lat_acc_rms": float(np.sqrt(np.mean(ay**2))),
                 "speed": float(np.mean(log["speed"])), "crashes": int(log["crashes"]),
                 "fallback": float(np.mean(log["fallback"]))})
    env.close()
for r in rows:
    print(f"eta={str(r['eta']):>5}: {r['changes_per_100m']:6.1f} target changes/100 m, snap error {r['snap_err']:.2f} m, "
          f"lateral acc. rms {r['lat_acc_rms']:.2f} m/s², mean speed {r['speed']:.1f} m/s, crashes {r['crashes']}, "
          f"fallbacks {100 * r['fallback']:.1f} %")

# %%
labels = [f"{r['eta']:g}" if r["eta"] is not None else "∞ (none)" for r in rows]
fig, axs = plt.subplots(1, 3, figsize=(12, 3.4))
axs[0].bar(labels, [r["changes_per_100m"] for r in rows], color="tab:blue")
axs[0].set_title("consistency: target changes per 100 m")
axs[1].bar(labels, [r["snap_err"] for r in rows], color="tab:orange")
axs[1].set_title("optimality loss: mean |δf_closest − d_f| (m)")
axs[2].bar(labels, [r["lat_acc_rms"] for r in rows], color="tab:green")
axs[2].set_title("comfort: lateral acceleration rms (m/s²)")
for ax in axs:
    ax.set_xlabel("fixed η")
plt.tight_layout()
plt.show()

# %% [markdown]
# Reading the figure. Two effects show up, and only the first is the one the paper describes:
#
# * **Coarseness.** The finer the grid, the more of the policy's noise reaches the optimiser: without
#   snapping the target changes at almost every decision, with $\eta = 12$ (0.67 m steps) still often.
#   The snapping error falls as the grid gets finer — the price of consistency is paid in optimality.
# * **Where the grid points lie.** With the lane-centre span, an *even* $n$ puts a point on the middle lane
#   centre (4 m); an *odd* $n$ ($\eta = 1$: points 0 and 8 m; $\eta = 3$: 0, 2.67, 5.33, 8 m) puts the
#   middle lane centre exactly half-way between two points. A policy that wants the middle lane then
#   dithers between the two neighbours with every bit of noise — many changes *and* large errors (and at
#   $\eta = 1$ the car is thrown between the outer lanes, with fallbacks of the optimiser when the
#   lane change it is asked for is not safe). So "coarse" is not automatically "consistent": the grid
#   must contain the targets the policy really wants. This is one reason to let the agent pick $\eta$
#   per scene rather than fixing it.
#
# The receding horizon optimiser smooths much of the remaining jitter (its rate cost $R_{du}$ and the
# quintic reference), which is why the lateral-acceleration column moves less than the change count.
# In quick mode the runs are short and the numbers noisy; the full book drives 500 decisions per setting.
#
# **What we changed or chose (deviations):** κ, σ and the η range are ours (the paper gives none); the
# default span is the lane centres, not the road edges of the paper's definition; the consistency
# experiment uses a stand-in noisy policy, not a trained SAC actor.
