"""Every figure of chapters 3 and 6, drawn from the shipped logs (``data/runs``, ``data/results``), and
the loaders the table (:mod:`selfevo_lite.figures.results_table`) shares.

``python -m selfevo_lite figures`` (:mod:`selfevo_lite.figures.regenerate`) regenerates them all (PNG in
``data/results/figures/``, the table as ``data/results/results.md`` + ``results.json``) in seconds; the
notebooks call the same functions. The results table is :mod:`selfevo_lite.figures.results_table`, chapter 7's figures are in :mod:`selfevo_lite.figures.plots_ch7`, the colours
in :mod:`selfevo_lite.figures.figstyle`.

Nothing here trains or evaluates: it only reads CSV/JSON written by ``train`` / ``evaluate``. Where the
runs are shorter or fewer than the book asks for (3 seeds × 200k decisions), every figure says so in its
title with the real numbers, and the table's header states the steps and seeds behind each column.

| function | shows | reads |
|---|---|---|
| :func:`fig_learning_curve` | paper Fig. "average return": mean evaluation return vs decisions, band over seeds, bc_rho / rule lines | learning_curve.csv, eval_*.json |
| :func:`fig_training_paths` | several runs' training-episode collision share and speed vs decisions (seeds of one config, say) | train_episodes.csv |
| :func:`fig_run_pairs` | one method and seed trained two ways (two presets, two rewards): :func:`fig_training_paths` of each pair | train_episodes.csv of both runs |
| :func:`fig_lambda_training` | λ (and η) over training | train_episodes.csv, learning_curve.csv |
| :func:`fig_lambda_context` | λ per scenario type | eval_proposed.json |
| :func:`fig_mixing_trace` | ã vs a vs a_mix, η and n over one episode | eval_proposed.json traces |
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from selfevo_lite import manifest, paths
from selfevo_lite.agents import LABELS, LEARNED, METHODS
from selfevo_lite.figures.figstyle import COLORS
from selfevo_lite.train.training import read_csv


#: The book's training target: seeds per learned method and decisions per run.
TARGET_SEEDS = 3
TARGET_STEPS = 200_000


# --------------------------------------------------------------------------------------------------
# loading
# --------------------------------------------------------------------------------------------------
def load_runs(runs_root: Path | None = None) -> dict[str, dict[int, dict]]:
    """``{method: {seed: {"curve": rows, "episodes": rows, "run": run.json}}}`` of the shipped runs."""
    root = Path(runs_root or paths.RUNS)
    out: dict[str, dict[int, dict]] = {}
    for m in LEARNED:
        d = root / m
        if not d.exists():
            continue
        for sd in sorted(d.iterdir()):
            if not (sd.is_dir() and sd.name.isdigit() and (sd / "learning_curve.csv").exists()):
                continue
            rec = {"curve": read_csv(sd / "learning_curve.csv")}
            rec["episodes"] = read_csv(sd / "train_episodes.csv") if (sd / "train_episodes.csv").exists() else []
            rec["run"] = manifest.read_json(sd / "run.json", "run JSON") if (sd / "run.json").exists() else {}
            out.setdefault(m, {})[int(sd.name)] = rec
    return out


def load_results(results_dir: Path | None = None) -> dict[str, dict]:
    """``{method: eval JSON}`` from ``data/results/eval_<method>.json``."""
    d = Path(results_dir or paths.RESULTS)
    out = {}
    for m in METHODS:
        p = d / f"eval_{m}.json"
        if p.exists():
            out[m] = manifest.read_json(p, "evaluation JSON")
    return out


def load_curve_refs(results_dir: Path | None = None) -> dict[str, dict]:
    """``{method: eval JSON}`` of bc_rho / rule on the periodic-evaluation episodes (``curve_ref_<m>.json``)."""
    d = Path(results_dir or paths.RESULTS)
    out = {}
    for m in ("bc_rho", "rule"):
        p = d / f"curve_ref_{m}.json"
        if p.exists():
            out[m] = manifest.read_json(p, "evaluation JSON")
    return out


def table_refs(results_dir: Path | None = None) -> dict[str, dict]:
    """``{method: evaluation JSON}`` of bc_rho and the rule driver on the results table's episodes (the
    300 from seed 1000 of :func:`selfevo_lite.study.claims.load_evaluations`): the learning curve's reference
    lines."""
    from selfevo_lite.study.claims import load_evaluations

    evs = load_evaluations(results_dir)
    return {m: evs[m][0] for m in ("bc_rho", "rule") if m in evs}


def reference_return(results: dict, refs: dict | None, m: str) -> tuple[float, str] | None:
    """The horizontal reference of ``m``: its mean return over the table's episodes (``refs``, else
    ``results``), with the legend's note of how many."""
    r = (refs or {}).get(m) or results.get(m)
    if r is None:
        return None
    return r["cumulative_reward"]["mean"], f"mean of the table's {r['episodes_total']} episodes"


def run_status(runs: dict) -> dict[str, dict]:
    """Per learned method: seeds present and their decision counts (the 'how partial' numbers)."""
    st = {}
    for m in LEARNED:
        seeds = runs.get(m, {})
        steps = {s: int(r["run"].get("num_timesteps") or (r["curve"][-1]["step"] if r["curve"] else 0))
                 for s, r in seeds.items()}
        st[m] = {"seeds": sorted(steps), "steps": steps,
                 "min_steps": min(steps.values()) if steps else 0,
                 "complete": len(steps) >= TARGET_SEEDS and all(v >= TARGET_STEPS for v in steps.values())}
    return st


def status_line(st: dict) -> str:
    """One line such as 'PARTIAL — rl: 3 seeds × ≥10,000 decisions; … (book target 3 × 200,000)'."""
    parts = []
    for m in LEARNED:
        s = st.get(m, {"seeds": [], "min_steps": 0})
        if not s["seeds"]:
            parts.append(f"{m}: no run")
        else:
            parts.append(f"{m}: {len(s['seeds'])} seed(s) × ≥{s['min_steps']:,} decisions")
    done = all(st.get(m, {}).get("complete") for m in LEARNED)
    head = "" if done else "PARTIAL — "
    return head + "; ".join(parts) + ("" if done else f" (book target {TARGET_SEEDS} × {TARGET_STEPS:,})")


def _in_thousands(x: float, _pos=None) -> str:
    """A tick label of decisions in thousands (``25k``), for every axis of decisions."""
    return f"{x / 1000:.0f}k"


def _wrap(text: str, width: int = 110) -> str:
    return "\n".join(textwrap.wrap(text, width))


# --------------------------------------------------------------------------------------------------
# chapter 6: learning curve
# --------------------------------------------------------------------------------------------------
def curve_stats(runs: dict, method: str, key: str = "eval_return_mean") -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """(steps, mean, low, high, n_seeds) over the seeds of ``method``, on the steps all seeds reached."""
    seeds = runs.get(method, {})
    if not seeds:
        return np.array([]), np.array([]), np.array([]), np.array([]), 0
    tables = [{int(r["step"]): r[key] for r in rec["curve"]} for rec in seeds.values()]
    common = sorted(set.intersection(*(set(t) for t in tables)))
    vals = np.array([[t[s] for s in common] for t in tables], dtype=float)
    return (np.array(common, dtype=float), np.nanmean(vals, 0), np.nanmin(vals, 0), np.nanmax(vals, 0), len(tables))


#: Periodic evaluations averaged on each side by the learning curve's first-reach mark (8 × 2,500 decisions):
#: one evaluation is 5 episodes, and a single collision moves its mean return by ≈ 10 %.
REACH_WINDOW = 8


def first_reach_step(runs: dict, method: str, reference: str, window: int = 1) -> int | None:
    """The first periodic-evaluation step (decisions) at which ``method``'s seed-mean evaluation return,
    averaged over its last ``window`` evaluations, is ≥ ``reference``'s final return: its seed-mean return
    averaged over its last ``window`` common steps (:func:`curve_stats` of each).

    ``runs`` as :func:`load_runs` returns it; ``window`` is cut to the shorter curve's length (1: single
    evaluations). None when ``method`` never reaches it, or when either method has no runs (or no
    evaluation step common to all its seeds). A plain comparison of means: the table's claims check
    (:func:`claims`) asks the same with 95 % intervals.
    """
    x, mu, _, _, n = curve_stats(runs, method)
    xr, mur, _, _, nr = curve_stats(runs, reference)
    if not n or not nr or not len(x) or not len(xr):
        return None
    w = max(1, min(int(window), len(mu), len(mur)))
    final = float(np.mean(mur[-w:]))
    trailing = _smooth(mu, w)  # trailing[k]: the mean of mu[k : k + w] (w ≤ len(mu))
    hit = np.flatnonzero(trailing >= final)  # False wherever a mean is NaN
    return int(x[hit[0] + w - 1]) if len(hit) else None


def fig_learning_curve(runs: dict | None = None, results: dict | None = None, ax=None, refs: dict | None = None,
                       reach_window: int | None = None):
    """Mean evaluation return vs decisions (band: min–max over seeds), bc_rho and rule as lines.

    Left: the whole range; right: a zoom on the RHO methods (every arrival scores ≈ 640, so their
    differences are small). The lines are bc_rho's and the rule driver's mean return over the table's
    episodes (``refs``, default :func:`table_refs`; else ``results``), as the legend says. With
    ``reach_window``, a dotted vertical line marks :func:`first_reach_step` of proposed against rl_rho
    (``reach_window`` evaluations averaged on each side), labelled as what it is here: a mark that both
    curves start at an arrival's return passes at once.
    """
    runs = load_runs() if runs is None else runs
    results = load_results() if results is None else results
    refs = table_refs() if refs is None else refs
    st = run_status(runs)
    if ax is None:
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.6), gridspec_kw={"width_ratios": [1.3, 1]})
    else:
        fig, axes = ax.figure, [ax]
    zoom_vals = []
    reach = first_reach_step(runs, "proposed", "rl_rho", reach_window) if reach_window else None
    for k, a in enumerate(axes):
        for m in LEARNED:
            if k == 1 and m == "rl":
                continue
            x, mu, lo, hi, n = curve_stats(runs, m)
            if n == 0:
                continue
            a.plot(x, mu, color=COLORS[m], lw=2, marker="o", ms=3, label=f"{LABELS[m]} ({n} seed{'s' * (n > 1)})")
            if n > 1:
                a.fill_between(x, lo, hi, color=COLORS[m], alpha=0.18)
            if m != "rl":
                zoom_vals += list(lo) + list(hi)
        for m in ("bc_rho", "rule"):
            ref = reference_return(results, refs, m)
            if ref is not None:
                a.axhline(ref[0], color=COLORS[m], ls="--", lw=1.5, label=f"{LABELS[m]} ({ref[1]})")
                zoom_vals.append(ref[0])
        if reach is not None:
            a.axvline(reach, color=COLORS["proposed"], ls=":", lw=1.5,
                      label=f"{LABELS['proposed']} reaches {LABELS['rl_rho']}'s final return at {reach:,} decisions "
                      f"(means over up to {reach_window} evaluations; both start at an arrival's return, so this "
                      "says nothing of learning efficiency here)")
        a.set_xlabel("environment steps (SAC decisions of 0.5 s)")
        a.xaxis.set_major_formatter(_in_thousands)
        a.grid(alpha=0.3)
    axes[0].set_ylabel("evaluation return (deterministic policy)")
    if len(axes) == 1:
        axes[0].legend(fontsize=8, loc="lower right")
    else:  # one legend for both panels, below them, where it hides no curve (the zoom leaves RL out)
        fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", ncol=3, fontsize=8)
        zv = [v for v in zoom_vals if v == v]
        if zv:
            lo_, hi_ = min(zv), max(zv)
            pad = max(2.0, 0.1 * (hi_ - lo_))
            axes[1].set_ylim(lo_ - pad, hi_ + pad)
        axes[1].set_title("zoom: the RHO methods", fontsize=8)
    fig.suptitle("Average return vs training steps — " + _wrap(status_line(st), 150), fontsize=8)
    fig.tight_layout(rect=(0, 0.0 if len(axes) == 1 else 0.1, 1, 1))
    return fig


def fig_curve_panels(runs: dict | None = None):
    """Collision rate and average speed of the periodic evaluations vs decisions."""
    runs = load_runs() if runs is None else runs
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, key, lab in ((axes[0], "collision_rate", "evaluation collision rate"),
                         (axes[1], "avg_speed", "evaluation average speed (m/s)")):
        for m in LEARNED:
            x, mu, lo, hi, n = curve_stats(runs, m, key)
            if n:
                ax.plot(x, mu, color=COLORS[m], marker="o", ms=3, label=LABELS[m])
                if n > 1:
                    ax.fill_between(x, lo, hi, color=COLORS[m], alpha=0.15)
        ax.set_xlabel("decisions")
        ax.xaxis.set_major_formatter(_in_thousands)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(_wrap(status_line(run_status(runs)), 140), fontsize=8)
    fig.tight_layout()
    return fig


#: Training episodes per point of :func:`fig_training_paths` (a moving window).
PAIR_WINDOW = 100


def rolling_episodes(episodes: list[dict], key: str, window: int = PAIR_WINDOW) -> tuple[np.ndarray, np.ndarray]:
    """Moving mean of ``key`` over ``window`` consecutive training episodes (``train_episodes.csv`` rows).

    Returns ``(x, y)``: the decision count at the end of each window's last episode and the window's mean;
    both of length ``len(episodes) − window + 1`` (empty when there are fewer episodes than ``window``).
    """
    if len(episodes) < window:
        return np.zeros(0), np.zeros(0)
    x = np.array([float(r["end_step"]) for r in episodes])
    y = np.array([float(r[key]) for r in episodes])
    return x[window - 1:], _smooth(y, window)


def fig_training_paths(lines: list[tuple[str, list[dict], str, str]], window: int = PAIR_WINDOW, title: str = "",
                       empty: str = "no runs to draw"):
    """Training-episode paths of several runs side by side: the share of training episodes that ended in a
    collision and their mean speed, each a moving mean over ``window`` episodes (:func:`rolling_episodes`),
    vs decisions.

    ``lines``: ``(label, episodes, linestyle, colour)`` per run, ``episodes`` the rows of its
    ``train_episodes.csv`` (``load_runs(...)[method][seed]["episodes"]``); ``empty`` is written on the
    figure when ``lines`` is empty. Training episodes run the stochastic policy, so they are many and show
    the learner's path; the deterministic evaluations of the table say where it ends.
    """
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for label, eps, style, colour in lines:
        for ax, key in ((axes[0], "crashed"), (axes[1], "avg_speed")):
            x, y = rolling_episodes(eps, key, window)
            ax.plot(x, y, style, color=colour, lw=1.2, label=label)
    for ax, lab in ((axes[0], f"collision share of the last {window} training episodes"),
                    (axes[1], f"mean speed of the last {window} training episodes (m/s)")):
        ax.set_xlabel("decisions")
        ax.xaxis.set_major_formatter(_in_thousands)
        ax.set_ylabel(lab, fontsize=8)
        ax.grid(alpha=0.3)
    if lines:
        axes[0].legend(fontsize=7)
    else:
        axes[0].text(0.5, 0.5, empty, ha="center", transform=axes[0].transAxes)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig


def fig_run_pairs(runs_a: dict, runs_b: dict, labels: tuple[str, str] = ("fast preset", "default preset"),
                  window: int = PAIR_WINDOW):
    """The same method and seed trained two ways (two presets, say, or two rewards): :func:`fig_training_paths`
    of each pair.

    ``runs_a``, ``runs_b``: :func:`load_runs` of the two roots (``a`` dashed, ``b`` solid, in the method's
    colour), named by ``labels`` in the legend and title; only the (method, seed) pairs present in both
    are drawn.
    """
    lines = [(f"{LABELS[m]} seed {s}, {lab}", runs[m][s]["episodes"], style, COLORS[m])
             for m in LEARNED for s in sorted(set(runs_a.get(m, {})) & set(runs_b.get(m, {})))
             for runs, style, lab in ((runs_a, "--", labels[0]), (runs_b, "-", labels[1]))]
    return fig_training_paths(lines, window, title=f"The same method and seed: {labels[0]} (dashed), {labels[1]} "
                              "(solid)", empty=f"no method and seed trained both ways ({labels[0]}, {labels[1]})")


# --------------------------------------------------------------------------------------------------
# chapter 3: λ, η, traces
# --------------------------------------------------------------------------------------------------
def _smooth(y: np.ndarray, w: int) -> np.ndarray:
    """Moving mean of ``y`` over ``w`` consecutive values (length ``len(y) − w + 1``); ``y`` itself when it
    is shorter than ``w`` or ``w`` ≤ 1."""
    if len(y) < w or w <= 1:
        return y
    k = np.ones(w) / w
    return np.convolve(y, k, mode="valid")


def fig_lambda_training(runs: dict | None = None):
    """λ and η over training: training episodes (stochastic policy, smoothed) and periodic evaluations."""
    runs = load_runs() if runs is None else runs
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    seeds = runs.get("proposed", {})
    for s, rec in sorted(seeds.items()):
        ep = rec["episodes"]
        if ep:
            x = np.array([r["end_step"] for r in ep])
            for ax, key in ((axes[0], "lambda_mean"), (axes[1], "eta_mean")):
                y = np.array([r[key] for r in ep], dtype=float)
                w = max(1, min(20, len(y) // 5))
                ax.plot(x[w - 1:] if w > 1 and len(y) >= w else x, _smooth(y, w), alpha=0.6, label=f"training, seed {s}")
        cv = rec["curve"]
        if cv:
            axes[0].plot([r["step"] for r in cv], [r["lambda_mean"] for r in cv], "k.", ms=6)
            axes[1].plot([r["step"] for r in cv], [r["eta_mean"] for r in cv], "k.", ms=6)
    axes[0].plot([], [], "k.", label="evaluations (deterministic)")
    axes[0].set_ylabel("mean λ per episode")
    axes[1].set_ylabel("mean η per episode")
    for ax in axes:
        ax.set_xlabel("decisions")
        ax.grid(alpha=0.3)
    axes[0].set_ylim(-0.02, 1.02)
    axes[0].legend(fontsize=7)
    st = run_status(runs)["proposed"]
    fig.suptitle(f"Proposed method: λ and η over training — {len(st['seeds'])} seed(s), ≥{st['min_steps']:,} decisions"
                 + ("" if st["complete"] else f" (PARTIAL; target {TARGET_SEEDS} × {TARGET_STEPS:,})"), fontsize=9)
    fig.tight_layout()
    return fig


def fig_lambda_context(results: dict | None = None):
    """Mean λ per scenario type (pedestrian ahead / vehicle ahead / free road), per training seed."""
    results = load_results() if results is None else results
    fig, ax = plt.subplots(figsize=(6, 3.4))
    res = results.get("proposed")
    if not res:
        ax.text(0.5, 0.5, "no eval_proposed.json yet", ha="center")
        return fig
    ctxs = ("pedestrian", "vehicle", "free")
    per = res.get("per_seed", [])
    w = 0.8 / max(1, len(per))
    for j, ps in enumerate(per):
        lc = ps.get("lambda_by_context", {})
        vals = [lc.get(c, {}).get("mean", np.nan) for c in ctxs]
        cnt = [lc.get(c, {}).get("decisions", 0) for c in ctxs]
        bars = ax.bar(np.arange(3) + j * w - 0.4 + w / 2, vals, w, label=f"seed {ps.get('train_seed')} "
                      f"({ps.get('policy_steps')} decisions)")
        for b, c in zip(bars, cnt):
            ax.text(b.get_x() + b.get_width() / 2, b.get_height(), f"{c}", ha="center", va="bottom", fontsize=6)
    ax.set_xticks(range(3), ["pedestrian ahead", "vehicle ahead", "free road"])
    ax.set_ylabel("mean λ (0 = basic model, 1 = SAC)")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=7)
    ax.set_title(f"λ per scenario type over {res['episodes_total']} evaluation episodes (numbers: decisions)", fontsize=9)
    fig.tight_layout()
    return fig


def fig_mixing_trace(results: dict | None = None, index: int = 0):
    """One evaluation episode of the proposed method: v_f and d_f of ã, a, a_mix (and δf_closest), λ, η, n."""
    results = load_results() if results is None else results
    res = results.get("proposed")
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    if not res or not res.get("traces"):
        axes[0].text(0.5, 0.5, "no trace in eval_proposed.json (evaluate --trace K)", ha="center")
        return fig
    tr = res["traces"][min(index, len(res["traces"]) - 1)]
    rows = tr["rows"]
    t = np.array([r["time_s"] for r in rows])

    def col(k):
        return np.array([r.get(k, np.nan) for r in rows], dtype=float)

    for ax, comp, unit in ((axes[0], "v", "v_f (m/s)"), (axes[1], "d", "d_f (road y, m)")):
        ax.plot(t, col(f"a_tilde_{comp}"), label="ã (basic model)", color="tab:green")
        ax.plot(t, col(f"a_{comp}"), label="a (SAC)", color="tab:orange", alpha=0.7)
        ax.plot(t, col(f"a_mix_{comp}"), label="a_mix", color="k", lw=2)
        if comp == "d":
            ax.step(t, col("d_closest"), where="post", label="δf_closest (snapped)", color="tab:blue", ls="--")
            ax.plot(t, col("y"), label="ego y", color="tab:gray", lw=1)
            ax.invert_yaxis()
        ax.set_ylabel(unit)
        ax.legend(fontsize=7, ncol=3)
        ax.grid(alpha=0.3)
    axes[2].plot(t, col("lam"), color="tab:red")
    axes[2].set_ylabel("λ")
    axes[2].set_ylim(-0.02, 1.02)
    axes[2].grid(alpha=0.3)
    axes[3].plot(t, col("eta"), label="η", color="tab:purple")
    axes[3].step(t, col("n"), where="post", label="n = ⌊κη+σ⌋", color="k")
    axes[3].set_ylabel("η, n")
    axes[3].set_xlabel("time (s)")
    axes[3].legend(fontsize=7)
    axes[3].grid(alpha=0.3)
    ctx = [r.get("context", "") for r in rows]
    for i, c in enumerate(ctx):
        if c == "pedestrian":
            for ax in axes:
                ax.axvspan(t[i] - 0.5, t[i], color="gold", alpha=0.15, lw=0)
    steps = next((ps.get("policy_steps") for ps in res.get("per_seed", []) if ps.get("train_seed") == tr["train_seed"]),
                 None)
    fig.suptitle(f"Proposed method, evaluation episode seed {tr['seed']} (training seed {tr['train_seed']}, "
                 f"{steps} decisions of training); shaded: pedestrian ahead", fontsize=9)
    fig.tight_layout()
    return fig


#: file name in data/results/figures/ -> drawer(runs, results) of the chapter-3/6 figures.
FIGURES = {
    "learning_curve.png": lambda runs, res: fig_learning_curve(runs, res),
    "curve_panels.png": lambda runs, res: fig_curve_panels(runs),
    "lambda_training.png": lambda runs, res: fig_lambda_training(runs),
    "lambda_context.png": lambda runs, res: fig_lambda_context(res),
    "mixing_trace.png": lambda runs, res: fig_mixing_trace(res),
}
