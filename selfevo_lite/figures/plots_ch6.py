"""Chapter 6's figures of the mechanism: what the training episodes learn, and P(collision | speed at step-out).

| function | shows | reads |
|---|---|---|
| :func:`fig_training_curves` | training-episode collision share and speed per method (moving window, seeds pooled), with the table's values of BC+RHO and the rule driver as lines | train_episodes.csv, the table's evaluations |
| :func:`fig_step_outs` | P(collision \\| ego speed at a close step-out) per evaluation, v_c and the braking speed marked | evaluation JSONs whose episodes record their step-outs |
| :func:`load_traced` | the evaluations with traces and step-outs (``data/results/traced/``), or any list of files | evaluation JSONs |
| :func:`load_before_after` | the RHO methods' traced evaluations beside the same episodes with the safety layer (``<method>_before``, ``<method>_after``) | evaluation JSONs (:data:`~selfevo_lite.study.claims.SAFETY_LAYER_FILES`) |
| :func:`split_label` | a label's method and its phase of the safety layer | – |
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from selfevo_lite import paths
from selfevo_lite.agents import LABELS, LEARNED, METHODS
from selfevo_lite.figures.figstyle import COLORS
from selfevo_lite.figures.plots import PAIR_WINDOW, load_runs, rolling_episodes, table_refs
from selfevo_lite.rho import RHOConfig
from selfevo_lite.sim.env_config import EnvConfig
from selfevo_lite.study.claims import SAFETY_LAYER_FILES
from selfevo_lite.study.mechanism import braking_speed_mps, close_step_outs, collision_by_speed
from selfevo_lite.train_config import book_env_config

#: where the evaluations with per-decision traces and step-out records live
TRACED_DIR = "traced"
#: the phases of a safety layer a label of :func:`fig_step_outs` may end in (``proposed_before``,
#: ``proposed_after``), with what each drove with
PHASES = {"before": "constant-velocity pedestrians", "after": "with the safety layer"}
#: the RHO methods whose step-outs are drawn before and after the safety layer
LAYERED = ("bc_rho", "rl_rho", "proposed")


def load_traced(files: list[str | Path] | None = None) -> dict[str, dict]:
    """``{label: evaluation JSON}``: the given files (label: the file's stem), or every method's
    ``data/results/traced/eval_<method>.json`` (label: the method) that exists."""
    if files is not None:
        return {Path(f).stem: json.loads(Path(f).read_text()) for f in files}
    d = paths.RESULTS / TRACED_DIR
    return {m: json.loads((d / f"eval_{m}.json").read_text()) for m in METHODS if (d / f"eval_{m}.json").exists()}


def split_label(label: str) -> tuple[str, str | None]:
    """``(method, phase)`` of a label: ``"proposed_after"`` → ``("proposed", "after")``; a label without a
    phase of :data:`PHASES` → ``(label, None)``."""
    for ph in PHASES:
        if label.endswith(f"_{ph}"):
            return label[: -len(ph) - 1], ph
    return label, None


def load_before_after(results_dir: str | Path | None = None, methods: tuple = LAYERED) -> dict[str, dict]:
    """``{"<method>_before": ..., "<method>_after": ...}`` for each of ``methods``: its traced evaluation
    (``traced/eval_<method>.json``, the RHO it was trained with) and the same episodes with the safety layer
    (:data:`~selfevo_lite.study.claims.SAFETY_LAYER_FILES`), both under ``results_dir`` (default data/results).
    FileNotFoundError naming the first file that is missing."""
    root = Path(results_dir or paths.RESULTS)
    out = {}
    for m in methods:
        for ph, rel in (("before", f"{TRACED_DIR}/eval_{m}.json"), ("after", SAFETY_LAYER_FILES[m])):
            f = root / rel
            if not f.exists():
                raise FileNotFoundError(f"{f}: no such evaluation ({LABELS.get(m, m)}, {PHASES[ph]})")
            out[f"{m}_{ph}"] = json.loads(f.read_text())
    return out


def _pooled_path(episodes_by_seed: list[list[dict]], key: str, window: int, grid: np.ndarray):
    ys = []
    for eps in episodes_by_seed:
        x, y = rolling_episodes(eps, key, window)
        if len(x):
            ys.append(np.interp(grid, x, y, left=np.nan, right=np.nan))
    return np.array(ys)


def fig_training_curves(runs: dict | None = None, refs: dict | None = None, window: int = PAIR_WINDOW):
    """Per learned method, the share of training episodes that ended in a collision and their mean speed,
    each a moving mean over ``window`` episodes (:func:`~selfevo_lite.figures.plots.rolling_episodes`), averaged
    over the seeds (band: min–max over seeds) on a common grid of decisions; BC+RHO's and the rule
    driver's collision rate and mean speed over the table's episodes (``refs``, default
    :func:`~selfevo_lite.figures.plots.table_refs`) as dashed lines. Training episodes run the stochastic policy;
    the lines are deterministic drivers."""
    runs = load_runs() if runs is None else runs
    refs = table_refs() if refs is None else refs
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for m in LEARNED:
        seeds = runs.get(m, {})
        eps = [rec["episodes"] for rec in seeds.values() if rec["episodes"]]
        if not eps:
            continue
        top = min(float(e[-1]["end_step"]) for e in eps)
        grid = np.linspace(0, top, 200)
        for ax, key in ((axes[0], "crashed"), (axes[1], "avg_speed")):
            ys = _pooled_path(eps, key, window, grid)
            if not len(ys):
                continue
            with warnings.catch_warnings():  # grid points before a seed's first window fills are NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                mu, lo, hi = np.nanmean(ys, 0), np.nanmin(ys, 0), np.nanmax(ys, 0)
            ax.plot(grid, mu, color=COLORS[m], lw=1.8, label=f"{LABELS[m]} ({len(ys)} seeds)")
            if len(ys) > 1:
                ax.fill_between(grid, lo, hi, color=COLORS[m], alpha=0.15)
    for m, r in refs.items():
        n = r["episodes_total"]
        axes[0].axhline(r["collision_rate"], color=COLORS[m], ls="--", lw=1.3, label=f"{LABELS[m]} (table, {n} episodes)")
        axes[1].axhline(r["avg_speed"]["mean"], color=COLORS[m], ls="--", lw=1.3)
    for ax, lab in ((axes[0], f"collision share, last {window} training episodes"),
                    (axes[1], f"mean speed, last {window} training episodes (m/s)")):
        ax.set_xlabel("decisions")
        ax.xaxis.set_major_formatter(lambda x, _p=None: f"{x / 1000:.0f}k")
        ax.set_ylabel(lab, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("What the training episodes learn (stochastic policy; band: min–max over seeds)", fontsize=9)
    fig.tight_layout()
    return fig


def fig_step_outs(evaluations: dict[str, dict] | None = None, env_config: dict | None = None,
                  rho: RHOConfig | None = None):
    """P(collision | ego speed at a close step-out) per evaluation (:func:`~selfevo_lite.study.mechanism.collision_by_speed`,
    Wilson 95 % bars), with the number of step-outs per band below; v_c (the env's cautious speed) and
    :func:`~selfevo_lite.study.mechanism.braking_speed_mps` of the RHO's emergency brake marked.

    ``evaluations``: ``{label: evaluation JSON}`` (default :func:`load_traced`): a label that is a method
    takes its colour; ``<method>_before`` and ``<method>_after`` (:func:`split_label`,
    :func:`load_before_after`) take the method's colour, the second with open markers and a dashed line
    (any list of result files: ``load_traced([...])``)."""
    evaluations = load_traced() if evaluations is None else evaluations
    cfg = EnvConfig(**(env_config or book_env_config()))
    rho = rho or RHOConfig()
    v_brake = braking_speed_mps(cfg.close_step_out_min_m, rho.decel_max_mps2)
    fig, (ax, axn) = plt.subplots(2, 1, figsize=(8, 5.4), sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    k = len(evaluations)
    for i, (label, ev) in enumerate(evaluations.items()):
        bins = collision_by_speed(close_step_outs(ev))
        mid = np.array([(b.lo_mps + b.hi_mps) / 2 for b in bins])
        w = np.array([b.hi_mps - b.lo_mps for b in bins])
        off = (i - (k - 1) / 2) * 0.18 * w
        method, phase = split_label(label)
        colour = COLORS.get(method, f"C{i}")
        has = np.array([b.step_outs > 0 for b in bins])
        sh = np.array([b.share for b in bins])
        lo = np.array([b.ci95[0] if b.step_outs else np.nan for b in bins])
        hi = np.array([b.ci95[1] if b.step_outs else np.nan for b in bins])
        name = LABELS.get(method, method) + (f", {PHASES[phase]}" if phase else "")
        after = phase == "after"
        # the Wilson bounds of 0/n and n/n sit at the share up to rounding
        yerr = np.maximum(0.0, [sh[has] - lo[has], hi[has] - sh[has]])
        ax.errorbar(mid[has] + off[has], sh[has], yerr=yerr,
                    fmt="s--" if after else "o-", ms=4, mfc="white" if after else colour, capsize=2, color=colour,
                    label=f"{name} ({sum(b.hits for b in bins)}/{sum(b.step_outs for b in bins)})")
        axn.bar(mid + off, [b.step_outs for b in bins], width=0.18 * w, color=colour, alpha=0.45 if after else 1.0,
                edgecolor=colour)
    for a in (ax, axn):
        a.axvline(cfg.pedestrian_cautious_speed_mps, color="0.3", ls="--", lw=1)
        a.axvline(v_brake, color="0.3", ls=":", lw=1)
    ax.text(cfg.pedestrian_cautious_speed_mps, 1.02, " v_c", transform=ax.get_xaxis_transform(), fontsize=8)
    ax.text(v_brake, 1.02, f" {v_brake:.1f} m/s: the RHO's brake stops within d_min", transform=ax.get_xaxis_transform(),
            fontsize=8)
    ax.set_ylabel("P(collision | close step-out)")
    ax.set_ylim(-0.02, 1.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, title="method (collisions / close step-outs)", title_fontsize=7, loc="upper left")
    axn.set_ylabel("close step-outs")
    axn.set_xlabel("ego speed when she stepped out (m/s)")
    axn.grid(alpha=0.3)
    fig.tight_layout()
    return fig


#: chapter 6's mechanism figures that ``python -m selfevo_lite figures`` writes (file name → drawer)
FIGURES = {
    "training_curves.png": lambda runs, res: fig_training_curves(runs),
    "step_outs.png": lambda runs, res: fig_step_outs(),
}
