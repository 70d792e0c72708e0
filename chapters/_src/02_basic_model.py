# %% [markdown]
# # 2 · Demonstrations and the transformer-encoder basic model
#
# The paper's method starts from a **basic model**: a network trained by behaviour cloning (BC) on a
# small set of demonstrations that maps the 259-dimensional state $s$ to an initial policy
#
# $$\tilde a = [v_f,\; d_f],$$
#
# the speed $v_f$ (m/s) and the lateral position $d_f$ (m, road frame) the car should have $T_c$ seconds
# from now (paper Sec. IV.B). Later chapters keep this model **frozen** and let the SAC agent learn how
# far to move away from it ($a_{mix} = \tilde a(1-\lambda) + a\lambda$, chapter 3).
#
# This chapter covers: the demonstration logs, how trajectories are sliced into labels, how the state
# becomes a token sequence, the encoder in the paper's exact form, training, validation error against a
# plain MLP, and what attention looks at when a pedestrian is ahead. Modules: `selfevo_lite.bc.demos`,
# `selfevo_lite.bc.basic_model`.

# %%
%matplotlib inline
from selfevo_lite import paths

QUICK = paths.quick()
print("quick mode:", QUICK)

# %%
import inspect
import json

import matplotlib.pyplot as plt
import numpy as np
import torch

from selfevo_lite.bc import basic_model, bc_training
from selfevo_lite.bc import demos
from selfevo_lite.exercises.grader import check
from selfevo_lite.sim import state

torch.set_num_threads(1)

# %% [markdown]
# ## 2.1 The demonstrations
#
# **Deviation from the paper.** The paper recorded a human driver on a Logitech G29 simulator. We have
# no human here, so the shipped log `data/demos/expert_demos.npz` comes from a *scripted expert*,
# `expert.CarefulExpert`: the chapter-1 rule driver (IDM car following that treats walking pedestrians as
# obstacles, MOBIL overtaking, pure-pursuit lane keeping) whose style is drawn anew in every episode
# (desired speed, headway, acceleration, politeness and lane-change threshold, look-ahead, a small
# Ornstein–Uhlenbeck steering noise), plus a privileged look-ahead guard that brakes when the true
# future positions of anyone would overlap the ego's. It does *not* use the chapter-5 optimiser.
# Episodes that do not reach the destination are discarded and counted in the data card
# (`data/demos/README.md`); the kept ones contain no collision.
#
# You can record yourself instead: `python -m selfevo_lite record-demos` opens a pygame window
# (keyboard, joystick, or a G29 wheel with configurable axes) and writes the same format; then
# `python -m selfevo_lite train-bc --demos <your file>`.

# %%
log = demos.load_demos()  # checks the file's sha256 against data/MANIFEST
summary = demos.summarise(log)
print(f"{summary['episodes']} episodes, {summary['records']} records of 0.1 s "
      f"({summary['duration_s_total'] / 60:.1f} min of driving), {summary['labelled_records']} labelled")
print(f"discarded attempts: {len(log.meta['discarded'])}; collisions in the kept episodes: {log.meta['collisions_kept']}")
print("speed: mean {mean:.2f} ± {std:.2f} m/s, p5 {p5:.2f}, p95 {p95:.2f}".format(**summary["speed_mps"]))
print("lane changes: {total} in total, {per_episode_mean:.2f} per episode".format(**summary["lane_changes"]))
print("per-episode desired speeds v0 (m/s):",
      np.round([e["params"]["target_speed_mps"] for e in log.meta["episodes"]][:10], 1), "...")

# %% [markdown]
# A few trajectories drawn on the road (x along the road, y to the right, so we flip the y axis to show
# the road as seen from above with the left edge $l_{min}$ at the top), coloured by speed:

# %%
L_MIN, L_MAX, LANE_W = -2.0, 10.0, 4.0
fig, ax = plt.subplots(figsize=(11, 3.2))
for e, sl in log.episode_slices()[:6]:
    sc = ax.scatter(log.x[sl], log.y[sl], c=log.speed[sl], s=2, cmap="viridis", vmin=0, vmax=15)
    ax.annotate(f"ep {e}", (log.x[sl][0], log.y[sl][0]), fontsize=7)
for yl in np.arange(L_MIN, L_MAX + 0.1, LANE_W):
    ax.axhline(yl, color="k", lw=1.5 if yl in (L_MIN, L_MAX) else 0.5, ls="-" if yl in (L_MIN, L_MAX) else "--")
ax.set_ylim(L_MAX + 0.5, L_MIN - 0.5)
ax.set_xlabel("x (m)"); ax.set_ylabel("y (m)")
ax.set_title("six expert episodes (lane changes = overtakes; slow stretches = queues or pedestrians)")
fig.colorbar(sc, ax=ax, label="speed (m/s)")
plt.show()

# %% [markdown]
# ## 2.2 Slicing trajectories into labels
#
# Each record holds the state $s_t$, the ego's position, speed, heading, a time stamp and an episode id.
# The paper defines the record at time $0$ as the start of a slice of length $T_c$; the *end point* of
# the slice gives the label: $\tilde a = [v_f, d_f]$ = speed and lateral position at time $T_c$.
#
# **Our default: $T_c = N_p T = 20 \times 0.1\,\mathrm{s} = 2\,\mathrm{s}$**, the receding-horizon
# length of chapter 5. The paper calls the target both "after $N_p$ steps" and "after time $T_c$"; making
# them equal means the basic model predicts exactly the terminal state the optimiser is asked to reach.
# $d_f$ is the road-frame $y$, the same coordinate as the chapter-4 grid $P_i = l_{min} + i\Delta x$.
# Records whose window runs past the end of their episode have no label and are dropped
# (`demos.make_labels`).

# %%
obs, labels, ep_of = demos.labels_for(log)
e0, sl0 = log.episode_slices()[1]
t, v, y = log.t[sl0], log.speed[sl0], log.y[sl0]
i0 = int(np.argmax(np.abs(np.diff(y)) > 0.02)) + 5 if np.any(np.abs(np.diff(y)) > 0.02) else 100
j0 = i0 + int(round(demos.DEFAULT_HORIZON_S / demos.DT_S))
fig, axs = plt.subplots(1, 2, figsize=(11, 3))
for ax, sig, name in ((axs[0], v, "speed (m/s)"), (axs[1], y, "y (m)")):
    ax.plot(t, sig, lw=1)
    ax.axvspan(t[i0], t[j0], color="orange", alpha=0.3, label=f"window T_c = {demos.DEFAULT_HORIZON_S:g} s")
    ax.plot(t[i0], sig[i0], "ko", label="record at time 0")
    ax.plot(t[j0], sig[j0], "r*", ms=12, label="its label")
    ax.set_xlabel("t (s)"); ax.set_ylabel(name)
axs[1].invert_yaxis()
axs[0].legend(fontsize=8)
axs[0].set_title(f"episode {e0}: label v_f = {v[j0]:.2f} m/s"); axs[1].set_title(f"label d_f = {y[j0]:.2f} m")
plt.tight_layout()
plt.show()

fig, axs = plt.subplots(1, 2, figsize=(11, 2.8))
axs[0].hist(labels[:, 0], bins=50); axs[0].set_xlabel("v_f (m/s)")
axs[1].hist(labels[:, 1], bins=60); axs[1].set_xlabel("d_f (m)")
for a in axs:
    a.set_ylabel("records")
axs[1].set_title("d_f piles up at the lane centres 0, 4, 8 m; between them: lane changes")
plt.tight_layout()
plt.show()

# %% [markdown]
# :::{exercise} Implement the label slicing
# :label: ch02-label-slicing
#
# Write `slice_labels(t_s, speed_mps, y_m, episode, horizon_s)` returning `(index, labels)`: the
# indices of the records that have a label (ascending) and the (M, 2) labels $[v_f, d_f]$. The records
# are evenly spaced in time and contiguous per episode, but do not assume the spacing: take the record
# period $\Delta t$ from the time stamps `t_s` (the grader also tries logs recorded at other rates), so
# that $T_c$ is `round(horizon_s / Δt)` records. Never cross an episode boundary.
# :::

# %%
def slice_labels(t_s, speed_mps, y_m, episode, horizon_s):
    k = int(round(horizon_s / 0.1))  # T_c in records
    idx = np.arange(len(t_s) - k)  # TODO: this crosses episode boundaries!
    return idx, np.stack([speed_mps[idx + k], y_m[idx + k]], axis=1)


try:
    check("ch02.label_slicing", slice_labels)
except Exception as exc:  # the notebook keeps running whatever happens
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch02-label-slicing
# :class: dropdown
# ```
#
# $\Delta t$ is the median step of `t_s` *inside* episodes (the step across a boundary is not a record
# period); record $i$ has a label when record $i + k$ exists and belongs to the same episode.

# %% tags=["solution"]
def solution_slice_labels(t_s, speed_mps, y_m, episode, horizon_s):
    t, ep = np.asarray(t_s, float), np.asarray(episode)
    dt = np.median(np.diff(t)[np.diff(ep) == 0])  # the record period, from the time stamps
    k = int(round(horizon_s / dt))  # T_c in records
    idx = np.flatnonzero(ep[k:] == ep[:len(ep) - k])  # i + k still in episode ep[i]
    return idx, np.stack([np.asarray(speed_mps, float)[idx + k], np.asarray(y_m, float)[idx + k]], axis=1)


assert check("ch02.label_slicing", solution_slice_labels).passed  # the solution scores full marks

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# ## 2.3 From a 259-d vector to a token sequence
#
# The paper writes the input as one vector $X = [S_{ego}^{1..M}, S_{navi}^{1..N}, S_{lidar}^{1..O}]$ with
# $M=9$, $N=10$, $O=240$ and says the transformer "receives a 1D sequence of token embeddings" — but
# not how the vector becomes tokens. **Our tokenisation** (`basic_model.Tokenizer`), $T = 28$ tokens of
# width $d$:
#
# | token | count | content | embedding |
# |---|---|---|---|
# | readout | 1 | a learned vector; the regression head reads its output | – |
# | ego | 1 | the 9 ego features | `Linear(9, d)` |
# | navigation | 2 | one per checkpoint, 5 features each | shared `Linear(5, d)` |
# | lidar sector | 24 | 10 neighbouring rays = a 15° sector | shared `Linear(10, d)` |
#
# plus a learned **type embedding** (readout / ego / navi / lidar) and a learned **position embedding**
# per token, so that sector $k$ knows which direction it looks in. The lidar starts straight ahead and
# runs clockwise (chapter 1), so sector 0 covers 0–15° to the right of ahead, sector 6 the right side,
# sector 12 behind, sector 18 the left.

# %%
model = basic_model.load_basic_model()  # data/models/basic_model.pt, sha256-checked, frozen
cfg = model.cfg
print(cfg)
print(f"{model.n_params():,} parameters; tokens: {model.tokenizer.token_names()[:5]} ... {model.tokenizer.token_names()[-1]}")

# the pedestrian state used below: a validation record with a pedestrian on the road 8-25 m ahead
# while the expert yields (its speed 2 s later is at least 2 m/s lower than now)
meta = basic_model.read_model_json()
idx_l, lab_l = demos.make_labels(log.t, log.speed, log.y, log.episode)
v_later = np.full(len(log), np.nan)
v_later[idx_l] = lab_l[:, 0]
yielding = (log.ped_gap_m > 8) & (log.ped_gap_m < 25) & (v_later < log.speed - 2.0)
cand = np.flatnonzero(yielding & np.isin(log.episode, meta["split"]["val"]))
if cand.size == 0:
    cand = np.flatnonzero(yielding) if yielding.any() else np.flatnonzero(log.ped_gap_m < 30)
k_ped = int(cand[np.argmin(np.abs(log.ped_gap_m[cand] - 15))]) if cand.size else 0
s_ped = log.obs[k_ped]
# the rays that see the pedestrian: within ±40° of ahead and at its distance (± 1.5 m)
ped_dist = log.ped_gap_m[k_ped] + 0.5 * 5.0  # gap is measured from the ego's front; the lidar from its centre
ahead = np.abs((state.ray_angles() + np.pi) % (2 * np.pi) - np.pi) < np.radians(40)
ped_rays = np.flatnonzero(ahead & (np.abs(s_ped[state.LIDAR] * state.LIDAR_RANGE_M - ped_dist) < 1.5))

fig = plt.figure(figsize=(12, 3.6))
ax = fig.add_subplot(1, 2, 1)
bounds = [0, 9, 14, 19] + list(range(29, 260, 10))
colors = ["tab:green"] + ["tab:purple"] * 2 + ["tab:blue", "tab:cyan"] * 12
for b0, b1, c in zip(bounds[:-1], bounds[1:], colors):
    ax.bar(np.arange(b0, b1), s_ped[b0:b1], color=c, width=1.0)
ax.set_xlabel("state index (ego 0-8 | navi 9-18 | lidar 19-258)"); ax.set_ylabel("value (normalised)")
ax.set_title("one state, coloured by token (alternating colours = lidar sectors)")
axp = fig.add_subplot(1, 2, 2, projection="polar")
ang = state.ray_angles()
axp.plot(ang, s_ped[state.LIDAR] * state.LIDAR_RANGE_M, lw=1)
for k in range(24):
    axp.plot([k * np.pi / 12] * 2, [0, 50], color="grey", lw=0.3)
axp.set_theta_zero_location("N"); axp.set_theta_direction(-1)  # ahead up, clockwise: the ray order
axp.set_title(f"its lidar (m): 24 sectors of 10 rays; record {k_ped}, pedestrian {log.ped_gap_m[k_ped]:.1f} m ahead",
              fontsize=9)
plt.tight_layout()
plt.show()

# %% [markdown]
# ## 2.4 The encoder block, equation next to code
#
# The paper's encoder is the *pre-LN* form (Eq. MSA), $\ell = 1 \dots L$:
#
# $$\mathbf z'_\ell = \mathrm{MSA}(\mathrm{LN}(\mathbf z_{\ell-1})) + \mathbf z_{\ell-1},\qquad
#   \mathbf z_\ell = \mathrm{MLP}(\mathrm{LN}(\mathbf z'_\ell)) + \mathbf z'_\ell,\qquad
#   \mathbf y = \mathrm{LN}(\mathbf z_L),$$
#
# with multi-head scaled dot-product attention (Eq. QKA)
# $\Theta = \mathrm{softmax}\!\left(QK^\top/\sqrt{d_k}\right) V$. Our code, written out rather than taken
# from `torch.nn.TransformerEncoder` (the attention function itself is the exercise {ref}`ch02-attention` below):

# %%
print(inspect.getsource(basic_model.EncoderBlock.forward))
print(inspect.getsource(basic_model.BasicModel.encode))

# %% [markdown]
# The regression head is one linear layer on $\mathbf y$ at the readout token; it outputs the
# *normalised* label, and the model stores the label mean and standard deviation (also in
# `basic_model.json`) to return $[v_f, d_f]$ in m/s and m. `model.predict(obs)` is what chapter 3 calls
# every decision step.

# %% [markdown]
# :::{exercise} Scaled dot-product attention
# :label: ch02-attention
#
# Implement `attention(q, k, v)` for tensors of shape `(..., T, d_k)` and compare it with
# `torch.nn.functional.scaled_dot_product_attention` (which the grader forbids you to call).
# :::

# %%
def attention(q, k, v):
    """softmax(q kᵀ / √d_k) v over the last two axes, for tensors of shape (..., T, d_k)."""
    raise NotImplementedError("the scores, their scaling, the softmax over the keys, the weighted values")


try:
    check("ch02.attention", attention)
except Exception as exc:
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch02-attention
# :class: dropdown
# ```
#
# The template forgets the $1/\sqrt{d_k}$: without it the scores grow with $d_k$, the softmax saturates
# and its gradients vanish. `torch.softmax` subtracts each row's maximum, so large scores do not
# overflow. The package's version, which also returns the attention weights the chapter plots:

# %% tags=["solution"]
def solution_attention(q, k, v):
    scores = q @ k.transpose(-2, -1) / q.shape[-1] ** 0.5  # (..., T, T)
    return torch.softmax(scores, dim=-1) @ v  # softmax over the keys


assert check("ch02.attention", solution_attention).passed  # the solution scores full marks
print(inspect.getsource(basic_model.scaled_dot_product_attention))

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# ## 2.5 Training
#
# `bc_training.train_bc` splits the log **by episode** (20 % of the episodes held out; a split by
# record would put near-identical neighbouring states on both sides and hide overfitting), minimises the
# MSE on normalised labels with AdamW (warm-up, cosine decay), evaluates every 100 steps, stops early
# after 8 evaluations without improvement and keeps the best weights. Everything is seeded. The shipped
# models were trained with
#
#     python -m selfevo_lite train-bc --force        # transformer → data/models/basic_model.pt
#     python -m selfevo_lite train-bc --model mlp --force  # MLP baseline → data/models/mlp_model.pt
#     python -m selfevo_lite train-bc --neutral-features action_history --out data/models/basic_model_nohistory.pt --force
#
# The third is the transformer with the four ego features that echo the driver's own commands hidden
# (`basic_model.ACTION_HISTORY`; section 2.7 says why it exists).
#
# Set `RETRAIN = True` to train here instead (minutes on 2 CPU cores; in quick mode a few steps).

# %%
RETRAIN = False
model_paths = {**basic_model.DEFAULT_PATHS, "no history": paths.MODELS / "basic_model_nohistory.pt"}
model_cfgs = {"transformer": {}, "mlp": {"kind": "mlp"}, "no history": {"neutral_features": basic_model.ACTION_HISTORY}}
models = {"transformer": model, **{k: basic_model.load_basic_model(p) for k, p in model_paths.items() if k != "transformer"}}
metas = {k: basic_model.read_model_json(p) for k, p in model_paths.items()}
if RETRAIN:
    for kind, mcfg in model_cfgs.items():
        res = bc_training.train_bc(log, basic_model.BasicModelConfig(**mcfg),
                          bc_training.BCTrainConfig(max_steps=paths.scale(2500, 40), eval_every=paths.scale(100, 10)))
        models[kind] = res.model
        metas[kind] = {**metas[kind], "history": res.history, "metrics": res.metrics,
                       "train_time_s": res.train_time_s}
for kind, m in metas.items():
    print(f"{kind:12s} {m['metrics']['n_params']:>7,} params, {m['metrics']['steps_run']} steps "
          f"(best {m['metrics']['best_step']}), {m['train_time_s']:.0f} s, command: {m['provenance']['command']}")

# %%
fig, axs = plt.subplots(1, 3, figsize=(13, 3))
for kind, m in metas.items():
    h = m["history"]
    axs[0].plot(h["step"], h["train_loss"], label=f"{kind} train")
    axs[0].plot(h["step"], h["val_loss"], "--", label=f"{kind} val")
    axs[1].plot(h["step"], h["val_mae_v"], label=kind)
    axs[2].plot(h["step"], h["val_mae_d"], label=kind)
axs[0].set_yscale("log"); axs[0].set_ylabel("MSE (normalised)")
axs[1].set_ylabel("val MAE v_f (m/s)"); axs[2].set_ylabel("val MAE d_f (m)")
for a in axs:
    a.set_xlabel("gradient step"); a.legend(fontsize=7)
plt.tight_layout()
plt.show()

# %% [markdown]
# ## 2.6 Validation error: what does attention buy?
#
# Both models see the same records, split and step budget. "Constant" predicts the training mean —
# the error you get for free. The table is computed here, on the validation episodes, from the loaded
# checkpoints.

# %%
val = np.isin(ep_of, metas["transformer"]["split"]["val"])
rows = []
const = labels[~val].mean(0)
rows.append(("constant (train mean)", *np.abs(labels[val] - const).mean(0), 0))
preds = {}
for kind, m in models.items():
    preds[kind] = m.predict(obs[val])
    rows.append((kind, *np.abs(preds[kind] - labels[val]).mean(0), m.n_params()))
print(f"{'model':24s} {'MAE v_f (m/s)':>14s} {'MAE d_f (m)':>12s} {'params':>8s}")
for name, ev, ed, n in rows:
    print(f"{name:24s} {ev:14.3f} {ed:12.3f} {n:8,d}")

# %%
fig, axs = plt.subplots(1, 2, figsize=(11, 4))
for c, (ax, name, unit) in enumerate(zip(axs, ("v_f", "d_f"), ("m/s", "m"))):
    for kind, mk in (("mlp", "x"), ("transformer", "."), ("no history", "+")):
        ax.scatter(labels[val, c], preds[kind][:, c], s=3, marker=mk, alpha=0.4, label=kind)
    lo, hi = labels[val, c].min(), labels[val, c].max()
    ax.plot([lo, hi], [lo, hi], "k-", lw=0.8)
    ax.set_xlabel(f"true {name} ({unit})"); ax.set_ylabel(f"predicted {name} ({unit})"); ax.legend()
axs[0].set_title("validation episodes: predicted vs true")
plt.tight_layout()
plt.show()

# %% [markdown]
# **Reading the numbers honestly.** The comparison is one seed, one split and one step budget on a small
# scripted data set. The MLP trains ~30× faster per step, so a comparison at equal *wall time* would
# give it more steps; in our runs a 20 000-step budget (early stopping on) did not close the gap — check
# with `python -m selfevo_lite train-bc --model mlp --steps 20000 --no-record --out runs_local/mlp_long.pt`.
# What the tokenised encoder has
# going for it here is structure: lidar sectors share one embedding, so "an object 12 m ahead" looks the
# same to the model whichever ray hits it. Neither model knows where a pedestrian will walk next — the
# biggest errors are around stops and lane changes, whose timing the expert chose with information
# (other drivers' intentions, its own random style) that is not in the state.

# %% [markdown]
# ## 2.7 Where does the readout token look when a pedestrian is ahead?
#
# Row 0 of each layer's attention matrix is how the readout token mixes the other tokens. Below: the
# map of the last layer (averaged over heads) for the pedestrian state of section 2.3, and the readout
# row per layer.

# %%
att = model.attention_maps(s_ped)  # (L, h, T, T)
names = model.tokenizer.token_names()
fig, axs = plt.subplots(1, 2, figsize=(13, 4.2), gridspec_kw={"width_ratios": [1, 1.6]})
im = axs[0].imshow(att[-1].mean(0), cmap="magma")
axs[0].set_xticks(range(len(names))[::3], names[::3], rotation=90, fontsize=7)
axs[0].set_yticks(range(len(names))[::3], names[::3], fontsize=7)
axs[0].set_title(f"layer {len(att)} attention (mean of {att.shape[1]} heads)")
fig.colorbar(im, ax=axs[0])
for layer in range(att.shape[0]):
    axs[1].plot(att[layer, :, 0, :].mean(0), "o-", ms=3, label=f"layer {layer + 1}")
axs[1].set_xticks(range(len(names)), names, rotation=90, fontsize=7)
for k in sorted(set((ped_rays // 10).tolist())):
    axs[1].axvspan(4 + k - 0.5, 4 + k + 0.5, color="orange", alpha=0.3)
axs[1].set_ylabel("attention weight of the readout token"); axs[1].legend(fontsize=8)
axs[1].set_title("readout row (orange: the sectors whose rays hit the pedestrian)")
plt.tight_layout()
plt.show()
print(f"record {k_ped}: speed now {log.speed[k_ped]:.2f} m/s, pedestrian {log.ped_gap_m[k_ped]:.1f} m ahead "
      f"(rays {ped_rays.tolist()}); expert's speed 2 s later {v_later[k_ped]:.2f} m/s, "
      f"y 2 s later {lab_l[np.searchsorted(idx_l, k_ped), 1] if k_ped in idx_l else float('nan'):.2f} m")
print("basic model's prediction [v_f, d_f]:", np.round(model.predict(s_ped), 2))

# %% [markdown]
# Attention weights are not explanations: they say how values are mixed, not which input the output
# depends on. A cheap counter-check is to erase the pedestrian from the lidar (its rays read "nothing
# hit") and see how much the predicted $v_f$ changes — for both models:

# %%
s_nop = s_ped.copy()
s_nop[state.LIDAR.start + ped_rays] = 1.0           # pedestrian erased from the lidar
s_calm = s_ped.copy()
for name in basic_model.ACTION_HISTORY:  # "the last action was: do nothing"
    s_calm[state.EGO_FEATURES.index(name)] = 0.5
s_both = s_calm.copy()
s_both[state.LIDAR.start + ped_rays] = 1.0
print(f"expert: speed 2 s later {v_later[k_ped]:.2f} m/s; the ego's last accel command "
      f"{2 * s_ped[state.EGO_FEATURES.index('last_accel')] - 1:+.2f} (of ±5 m/s²)")
for kind, m in models.items():
    print(f"{kind:12s} v_f as recorded {m.predict(s_ped)[0]:5.2f} | pedestrian erased {m.predict(s_nop)[0]:5.2f} | "
          f"last action neutral {m.predict(s_calm)[0]:5.2f} | both {m.predict(s_both)[0]:5.2f} m/s")

# %% [markdown]
# Look at which change moves $v_f$. In the two models that see all of $S_{ego}$ the pedestrian's one or
# two lidar rays matter little, while the ego's *own last command* (`last_accel`) matters a lot: the
# expert is already braking, and "keep doing what you were doing" predicts the next 2 s well. This is the
# *copycat* / causal-confusion problem of behaviour cloning (de Haan et al., 2019): the shortcut works on
# logged data, where the expert chose the last action, and fails in closed loop, where the last action
# was the model's (here: the optimiser's) own. The third model, `no history`, cannot take it: the four
# echoes of the driver's own commands (`basic_model.ACTION_HISTORY`: wheel angle, yaw rate, last
# acceleration, last steering) are held at their neutral value, so its "last action neutral" column is
# its "as recorded" one, and its validation error in section 2.6 is the price of not copying.
#
# The price is paid on logged data only. Below, BC+RHO drives the book's scenario, chapter 1's
# calibrated variant (its close step-outs make the car stop often), with each transformer, on the same
# 300 seeded episodes:

# %%
closed = {"transformer": paths.RESULTS / "calibration_bc_rho.json",
          "no history": paths.RESULTS / "ablation" / "calibrated_bc_rho_nohistory.json"}
for kind, f in closed.items():
    r = json.loads(f.read_text())
    timeouts = sum(not e["arrived"] and not e["crashed"] for e in r["episode_records"])
    print(f"BC+RHO with {kind:12s}: {r['collisions']}/{r['episodes_total']} collisions, "
          f"{100 * r['success_rate']:.1f} % arrived, {timeouts} ran out of time, "
          f"{r['avg_speed']['mean']:.2f} m/s  ({r['provenance']['command']})")

# %% [markdown]
# In closed loop the order flips. When the RHO has brought the car to a stop for a pedestrian, the last
# command is "hold", and a model that copies it asks for the speed the car already has, decision after
# decision, until the episode's time runs out; the model that never saw its own commands has no hold to
# copy and asks to drive on. It is not reading the pedestrian that makes the difference: in the
# counter-check above, erasing her rays changes neither model's $v_f$. The open-loop validation error rewards the shortcut that
# hurts in closed loop, so it cannot be the only criterion for choosing a basic model: a closed-loop
# evaluation is the test that counts, and this one chooses the book's: the proposed method of chapter 6
# mixes with `basic_model_nohistory.pt` (`configs/proposed.yaml`), and BC+RHO drives with the same
# model (`train_config.book_basic_model()`). A policy records the sha256 of the model it was trained
# with, and `evaluate` drives it with that one.
#
# :::{exercise} Open question: which echo is the shortcut?
# :label: ch02-copycat
#
# `no history` hides all four action-history features. Hide one at a time, retrain with the same budget
# and repeat the counter-check above. Which single feature carries the shortcut, and does hiding only
# that one keep the other three's information?
# :::

# %% [markdown] tags=["solution"]
# :::{solution} ch02-copycat
# :class: dropdown
#
# Train with `bc_training.train_bc(log, basic_model.BasicModelConfig(neutral_features=(name,)), cfg)`
# for each `name` of `basic_model.ACTION_HISTORY` (or `python -m selfevo_lite train-bc
# --neutral-features NAME --no-record --out runs_local/bm_NAME.pt`) and feed each model `s_ped` and
# `s_calm`. What to look for: the feature whose hiding closes the gap between the "as recorded" and
# "last action neutral" predictions of $v_f$ is the longitudinal shortcut, and its model's validation
# MAE of $v_f$ rises towards `no history`'s; the wheel angle, yaw rate and last steering echo the lateral
# command, so check $d_f$ for them the same way. Whether keeping the others is safe is again a
# closed-loop question: drive BC+RHO with the model
# (`python -m selfevo_lite evaluate --method bc_rho --basic-model PT ...`) and count the
# episodes that run out of time.
# :::

# %% [markdown]
# :::{exercise} Overfitting with fewer demonstrations
# :label: ch02-early-stopping
#
# The paper trains on "a small number" of demonstrations. How small is too small? Below, the same MLP is
# trained on 2 episodes and on all training episodes, with the same step budget and validation episodes.
# With 2 episodes the training loss keeps falling while the validation loss turns up: the model
# memorises its two drives.
#
# Implement `early_stopping(val_losses, patience)` returning `(best, stop)`: `best` is the index of the
# lowest validation loss seen before stopping, `stop` the index of the evaluation at which training stops —
# the first one that completes `patience` evaluations in a row without a *strict* improvement on the best
# so far (or the last index if that never happens).
# :::

# %%
few = {}
for n_ep in (2, 0):  # 0 = all training episodes
    r = bc_training.train_bc(log, {"kind": "mlp"}, {"max_steps": paths.scale(1500, 60), "eval_every": paths.scale(50, 10),
                                           "patience": 10_000, "max_train_episodes": n_ep}, progress=False)
    few["2 episodes" if n_ep else "all training episodes"] = r
fig, ax = plt.subplots(figsize=(7, 3.2))
for name, r in few.items():
    ax.plot(r.history["step"], r.history["train_loss"], label=f"{name}: train")
    ax.plot(r.history["step"], r.history["val_loss"], "--", label=f"{name}: val")
ax.set_yscale("log"); ax.set_xlabel("gradient step"); ax.set_ylabel("MSE (normalised)"); ax.legend(fontsize=8)
plt.show()
for name, r in few.items():
    print(f"{name:22s} train MAE v {r.metrics['train_mae_v_mps']:.3f} | val MAE v {r.metrics['val_mae_v_mps']:.3f} m/s, "
          f"d {r.metrics['val_mae_d_m']:.3f} m ({r.metrics['n_train_records']} training records)")


# %%
def early_stopping(val_losses, patience):
    """(best, stop): the index of the best validation loss seen, and the index where training stops."""
    raise NotImplementedError("walk the curve, count the evaluations without improvement")


try:
    check("ch02.early_stopping", early_stopping)
    curve = few["2 episodes"].history["val_loss"]
    print("on the 2-episode curve, your early stopping gives (best, stop) =", early_stopping(curve, 5))
except Exception as exc:
    print("grader error:", exc)

# %% [markdown] tags=["solution"]
# ```{solution-start} ch02-early-stopping
# :class: dropdown
# ```
#
# Keep the best loss and its index; count the evaluations since the last *strict* improvement (an equal
# loss is no improvement); stop at the evaluation that makes the count reach `patience`.

# %% tags=["solution"]
def solution_early_stopping(val_losses, patience):
    best, best_i, bad = float("inf"), -1, 0
    for i, loss in enumerate(val_losses):
        if loss < best:
            best, best_i, bad = loss, i, 0
        else:
            bad += 1
            if bad >= patience:
                return best_i, i
    return best_i, len(val_losses) - 1


assert check("ch02.early_stopping", solution_early_stopping).passed  # the solution scores full marks

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# :::{exercise} Open question: how many demonstrations?
# :label: ch02-how-many
#
# Early stopping picks the best validation point, but with 2 episodes even that point is far worse than
# training on all of them. How many episodes does it take before the validation MAE of $v_f$ stops
# improving? (Loop over `max_train_episodes` in 2, 4, 8, 16, 32.)
# :::

# %% [markdown] tags=["solution"]
# ```{solution-start} ch02-how-many
# :class: dropdown
# ```
#
# The loop, with the same MLP, step budget and validation episodes as above (early stopping on, so each
# run keeps its best weights). The MAE falls steeply over the first doublings and then flattens; where
# it flattens is the answer for this expert and road (read it off the printed table, it depends on the
# shipped log). More demonstrations of the *same* expert stop helping once the common situations are
# covered; what is still missing are rare ones, which is why the paper learns the rest with RL.

# %% tags=["solution"]
for n_ep in (2, 4, 8, 16, 32):
    r = bc_training.train_bc(log, {"kind": "mlp"}, {"max_steps": paths.scale(1500, 60), "eval_every": paths.scale(50, 10),
                                           "patience": 8, "max_train_episodes": n_ep}, progress=False)
    print(f"{n_ep:3d} episodes ({r.metrics['n_train_records']:6d} records): val MAE v "
          f"{r.metrics['val_mae_v_mps']:.3f} m/s, d {r.metrics['val_mae_d_m']:.3f} m")

# %% [markdown] tags=["solution"]
# ```{solution-end}
# ```

# %% [markdown]
# ## Summary and deviations
#
# * Demonstrations come from a scripted, privileged, stochastic expert instead of a human on a G29
#   (data card: `data/demos/README.md`); `record-demos` records a human in the same format.
# * $T_c = N_p T = 2$ s, labels in road-frame metres; states without a full window are dropped.
# * The tokenisation (1 readout + 1 ego + 2 navigation + 24 lidar-sector tokens, type and position
#   embeddings) is ours; the paper does not specify one. The encoder is the paper's pre-LN form.
# * The basic model is small (tens of thousands of parameters) so that it trains in minutes and runs in
#   under a millisecond on one CPU thread (`bench/basic_model_bench.py`).
