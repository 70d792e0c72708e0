"""Every figure and table of chapters 3 and 6, drawn from the shipped logs (``data/runs``, ``data/results``).

``python -m selfevo_lite figures`` (:mod:`selfevo_lite.figures`) regenerates them all (PNG in
``data/results/figures/``, the table as ``data/results/results.md`` + ``results.json``) in seconds; the
notebooks call the same functions. Chapter 7's figures are in :mod:`selfevo_lite.plots_ch7`, the colours
in :mod:`selfevo_lite.figstyle`.

Nothing here trains or evaluates: it only reads CSV/JSON written by ``train`` / ``evaluate``. Where the
runs are shorter or fewer than the book asks for (3 seeds × 200k decisions), every figure says so in its
title with the real numbers, and the table's header states the steps and seeds behind each column.

| function | shows | reads |
|---|---|---|
| :func:`fig_learning_curve` | paper Fig. "average return": mean evaluation return vs decisions, band over seeds, bc_rho / rule lines | learning_curve.csv, eval_*.json |
| :func:`results_table` | paper Table I, 30-run and full views, 95 % CIs, the claims check | eval_*.json, run.json |
| :func:`fig_lambda_training` | λ (and η) over training | train_episodes.csv, learning_curve.csv |
| :func:`fig_lambda_context` | λ per scenario type | eval_proposed.json |
| :func:`fig_mixing_trace` | ã vs a vs a_mix, η and n over one episode | eval_proposed.json traces |
"""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from selfevo_lite import paths
from selfevo_lite.agents import LABELS, LEARNED, METHODS
from selfevo_lite.stats import summarise
from selfevo_lite.training import read_csv
from selfevo_lite.figstyle import COLORS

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
            rec["run"] = json.loads((sd / "run.json").read_text()) if (sd / "run.json").exists() else {}
            out.setdefault(m, {})[int(sd.name)] = rec
    return out


def load_results(results_dir: Path | None = None) -> dict[str, dict]:
    """``{method: eval JSON}`` from ``data/results/eval_<method>.json``."""
    d = Path(results_dir or paths.RESULTS)
    out = {}
    for m in METHODS:
        p = d / f"eval_{m}.json"
        if p.exists():
            out[m] = json.loads(p.read_text())
    return out


def load_curve_refs(results_dir: Path | None = None) -> dict[str, dict]:
    """``{method: eval JSON}`` of bc_rho / rule on the periodic-evaluation episodes (``curve_ref_<m>.json``)."""
    d = Path(results_dir or paths.RESULTS)
    out = {}
    for m in ("bc_rho", "rule"):
        p = d / f"curve_ref_{m}.json"
        if p.exists():
            out[m] = json.loads(p.read_text())
    return out


def _ref(results: dict, refs: dict | None, m: str) -> tuple[float, str] | None:
    """The horizontal reference of ``m``: on the curve's own episodes if evaluated, else the table's."""
    if refs and m in refs:
        r = refs[m]
        return r["cumulative_reward"]["mean"], f"{r['episodes_total']} periodic-eval episodes"
    if m in results:
        r = results[m]
        return r["cumulative_reward"]["mean"], f"{r['episodes_total']} table episodes"
    return None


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


def rho_changes(runs: dict) -> dict[int, list[str]]:
    """``{step: ["method seed", ...]}``: where a shipped run continued under a changed RHO (its run.json's
    ``rho_history``, written by ``train --rho-change``; :func:`rho_change_groups` by step)."""
    out: dict[int, list[str]] = {}
    for g in rho_change_groups(runs):
        for step, run in zip(g["steps"], g["runs"]):
            out.setdefault(step, []).append(run)
    return out


def rho_change_groups(runs: dict) -> list[dict]:
    """The RHO changes of the shipped runs, one group per set of changed fields (in step order):
    ``[{"changed": [field, ...], "steps": [step, ...], "runs": ["method seed", ...]}, ...]``."""
    groups: dict[tuple, dict] = {}
    for m, by_seed in runs.items():
        for sd, rec in sorted(by_seed.items()):
            for h in (rec.get("run") or {}).get("rho_history", [])[1:]:
                g = groups.setdefault(tuple(h.get("changed") or ()), {"changed": list(h.get("changed") or ()),
                                                                       "steps": [], "runs": []})
                g["steps"].append(int(h["from_step"]))
                g["runs"].append(f"{m} {sd}")
    return sorted(groups.values(), key=lambda g: min(g["steps"]))


def _mark_rho_changes(ax, runs: dict) -> None:
    for g in rho_change_groups(runs):
        lo, hi = min(g["steps"]), max(g["steps"])
        if hi > lo:
            ax.axvspan(lo, hi, color="0.5", alpha=0.25, lw=0)
        what = ", ".join(g["changed"]) or "RHO"
        ax.axvline(hi, color="0.35", ls=":", lw=1.2,
                   label=f"RHO changed: {what}" + ("" if lo == hi else f" ({lo:,}–{hi:,})"))


def fig_learning_curve(runs: dict | None = None, results: dict | None = None, ax=None, refs: dict | None = None):
    """Mean evaluation return vs decisions (band: min–max over seeds), bc_rho and rule as lines.

    Left: the whole range; right: a zoom on the RHO methods (every arrival scores ≈ 640, so their
    differences are small). A dotted vertical line marks where runs continued under a changed RHO
    (:func:`rho_changes`). The lines are evaluated on the curve's own 5 periodic-evaluation episodes
    (``curve_ref_<m>.json``) when shipped, else on the table's episodes (the legend says which).
    """
    runs = load_runs() if runs is None else runs
    results = load_results() if results is None else results
    refs = load_curve_refs() if refs is None else refs
    st = run_status(runs)
    if ax is None:
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.6), gridspec_kw={"width_ratios": [1.3, 1]})
    else:
        fig, axes = ax.figure, [ax]
    zoom_vals = []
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
            ref = _ref(results, refs, m)
            if ref is not None:
                a.axhline(ref[0], color=COLORS[m], ls="--", lw=1.5, label=f"{LABELS[m]} ({ref[1]})")
                zoom_vals.append(ref[0])
        _mark_rho_changes(a, runs)
        a.set_xlabel("environment steps (SAC decisions of 0.5 s)")
        a.grid(alpha=0.3)
    axes[0].set_ylabel("evaluation return (deterministic policy)")
    axes[0].legend(fontsize=8, loc="lower right")
    if len(axes) > 1:
        zv = [v for v in zoom_vals if v == v]
        if zv:
            lo_, hi_ = min(zv), max(zv)
            pad = max(2.0, 0.1 * (hi_ - lo_))
            axes[1].set_ylim(lo_ - pad, hi_ + pad)
        axes[1].set_title("zoom: the RHO methods", fontsize=8)
        axes[1].legend(fontsize=7, loc="lower left")
    fig.suptitle("Average return vs training steps — " + _wrap(status_line(st), 150), fontsize=8)
    fig.tight_layout()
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
        _mark_rho_changes(ax, runs)
        ax.set_xlabel("decisions")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(_wrap(status_line(run_status(runs)), 140), fontsize=8)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------------------------------
# chapter 6: the table
# --------------------------------------------------------------------------------------------------
def _view(method: str, res: dict, first: int | None) -> dict:
    """Summary of the method's episode records: all of them, or the first ``first`` of the first seed."""
    recs = res["episode_records"]
    if first is not None:
        s0 = recs[0].get("train_seed") if recs else None
        recs = [r for r in recs if r.get("train_seed") == s0][:first]
    return summarise(method, recs)


def _fmt_ci(ci: list) -> str:
    return "–" if not ci or ci[0] is None else f"[{ci[0]:.1f}, {ci[1]:.1f}]"


def table_rows(results: dict, first: int | None) -> dict[str, dict]:
    return {m: _view(m, results[m], first) for m in METHODS if m in results}


def claims(results: dict, runs: dict, refs: dict | None = None) -> list[dict]:
    """The paper's claims checked against our numbers: ``[{"claim", "holds", "evidence"}]``."""
    out = []
    refs = load_curve_refs() if refs is None else refs
    full = table_rows(results, None)
    if len(full) == len(METHODS):
        ret = {m: full[m]["cumulative_reward"]["mean"] for m in METHODS}
        best = max(ret, key=ret.get)
        lo_p = full["proposed"]["cumulative_reward"]["ci95"][0]
        others_hi = max((full[m]["cumulative_reward"]["ci95"][1] or -math.inf) for m in METHODS if m != "proposed")
        out.append({"claim": "the proposed method has the highest cumulative reward",
                    "holds": best == "proposed",
                    "evidence": "means: " + ", ".join(f"{LABELS[m]} {ret[m]:.1f}" for m in METHODS)
                    + (f"; the highest is {LABELS[best]}" if best != "proposed" else "")
                    + ("; its 95 % CI is separated from every other method's" if lo_p is not None and lo_p > others_hi
                       else "; the 95 % CIs overlap, so the ranking is not significant")})
        col = full["proposed"]["collisions"]
        out.append({"claim": "the proposed method has 0 collisions",
                    "holds": col == 0,
                    "evidence": f"{col} collisions in {full['proposed']['episodes_total']} episodes "
                                f"(95 % CI of the rate {_fmt_ci([100 * c for c in full['proposed']['collision_ci95']])} %)"})
        sp = {m: full[m]["avg_speed"]["mean"] for m in METHODS}
        cr = {m: full[m]["collision_rate"] for m in METHODS}
        fastest, most = max(sp, key=sp.get), max(cr, key=cr.get)
        out.append({"claim": "RL is the fastest but collides the most",
                    "holds": fastest == "rl" and cr["rl"] == cr[most],
                    "evidence": "speed: " + ", ".join(f"{LABELS[m]} {sp[m]:.2f}" for m in METHODS)
                    + " m/s; collision rate: " + ", ".join(f"{LABELS[m]} {100 * cr[m]:.1f} %" for m in METHODS)})
    x, mu, _, _, n = curve_stats(runs, "proposed")
    bref = _ref(results, refs, "bc_rho")
    if n and bref is not None:
        ref = bref[0]
        d = mu[0] - ref
        out.append({"claim": "the proposed method avoids the early low-return phase (first evaluation ≥ bc_rho)",
                    "holds": bool(d >= 0),
                    "evidence": f"proposed at step {int(x[0])}: {mu[0]:.2f} (mean of {n} seed(s)), bc_rho {ref:.2f} "
                                f"({bref[1]}), difference {d:+.2f} ({100 * d / abs(ref):+.2f} %); lowest proposed "
                                f"evaluation over the curve {np.nanmin(mu):.2f} at step {int(x[int(np.nanargmin(mu))])}"})
        xr, mur, _, _, nr = curve_stats(runs, "rl_rho")
        if nr:
            i_r, i_p = int(np.nanargmin(mur)), int(np.nanargmin(mu))
            out.append({"claim": "rl_rho goes through a low-return phase that the proposed method avoids "
                                 "(the proposed curve's minimum is above rl_rho's)",
                        "holds": bool(np.nanmin(mu) > np.nanmin(mur)),
                        "evidence": f"first evaluation: rl_rho {mur[0]:.1f}, proposed {mu[0]:.1f}; lowest evaluation: "
                                    f"rl_rho {mur[i_r]:.1f} at step {int(xr[i_r])}, proposed {mu[i_p]:.1f} at step "
                                    f"{int(x[i_p])} (mean over seeds; 5 periodic-evaluation episodes each)"})
            final = mur[-1]
            hit = [s for s, v in zip(x, mu) if v >= final]
            note = ""
            if hit and hit[0] == x[0]:
                note = " — trivially, since rl_rho's last evaluation is below the proposed method's start"
            out.append({"claim": "target: proposed reaches rl_rho's final return in ≤ 25 % of the steps",
                        "holds": bool(hit and hit[0] <= 0.25 * xr[-1]),
                        "evidence": f"rl_rho's last evaluation (step {int(xr[-1])}): {final:.1f}; proposed first reaches it at "
                                    + (f"step {int(hit[0])}" if hit else "no evaluated step") + note})
    return out


def results_table(results: dict | None = None, runs: dict | None = None,
                  refs: dict | None = None) -> tuple[str, dict]:
    """The paper's table (30-run and full views) as markdown, plus the same numbers as a dict."""
    results = load_results() if results is None else results
    runs = load_runs() if runs is None else runs
    refs = load_curve_refs() if refs is None else refs
    st = run_status(runs)
    lines = ["# Results: the five methods (generated by `python -m selfevo_lite figures`; do not edit)", ""]
    lines.append(f"Training status: {status_line(st)}.")
    allsteps = [v for m in LEARNED for v in st[m]["steps"].values()]
    if allsteps and not all(st[m]["complete"] for m in LEARNED):
        lo_, hi_ = min(allsteps), max(allsteps)
        lines.append(f"The learned policies below were trained for {lo_:,}–{hi_:,} decisions: "
                     f"{100 * lo_ / TARGET_STEPS:.1f}–{100 * hi_ / TARGET_STEPS:.1f} % of the book's {TARGET_STEPS:,} and "
                     f"{100 * lo_ / 800_000:.2f}–{100 * hi_ / 800_000:.2f} % of the paper's 800,000, so they show an early "
                     "stage of learning, not converged policies.")
    lines.append("")
    data: dict[str, Any] = {"status": st, "views": {}}
    for title, first in (("30-run view (first 30 evaluation episodes of the first training seed, as in the paper)", 30),
                         ("Full view (every evaluation episode of every training seed)", None)):
        rows = table_rows(results, first)
        if not rows:
            continue
        ms = [m for m in METHODS if m in rows]
        lines.append(f"## {title}")
        lines.append("")
        lines.append("| Stats | " + " | ".join(LABELS[m] for m in ms) + " |")
        lines.append("|---|" + "---|" * len(ms))

        def row(name, f):
            lines.append(f"| {name} | " + " | ".join(f(m) for m in ms) + " |")

        row("Episodes", lambda m: str(rows[m]["episodes_total"]))
        row("Training seeds × decisions", lambda m: "–" if m not in LEARNED else
            f"{len(results[m].get('train_seeds', []))} × {', '.join(str(s) for s in results[m].get('policy_steps') or [])}")
        row("Cumulative reward", lambda m: f"{rows[m]['cumulative_reward']['mean']:.2f} ± {rows[m]['cumulative_reward']['std']:.2f}")
        row("95 % CI of the mean", lambda m: _fmt_ci(rows[m]["cumulative_reward"]["ci95"]))
        row("Avg. speed (m/s)", lambda m: f"{rows[m]['avg_speed']['mean']:.2f} ± {rows[m]['avg_speed']['std']:.2f}")
        row("Collision rate", lambda m: f"{100 * rows[m]['collision_rate']:.1f} % "
            f"[{100 * rows[m]['collision_ci95'][0]:.1f}, {100 * rows[m]['collision_ci95'][1]:.1f}]")
        row("Success rate", lambda m: f"{100 * rows[m]['success_rate']:.1f} %")
        row("RHO fallback rate", lambda m: "–" if rows[m]["rho_fallback_rate"] is None else f"{100 * rows[m]['rho_fallback_rate']:.1f} %")
        row("RHO re-solves between decisions", lambda m: "–" if rows[m].get("rho_replans_per_decision") is None
            else f"{rows[m]['rho_replans_per_decision']:.3f} per decision")
        row("Mean λ", lambda m: "–" if rows[m]["lambda_mean"] is None else f"{rows[m]['lambda_mean']:.3f}")
        row("Mean η", lambda m: "–" if rows[m]["eta_mean"] is None else f"{rows[m]['eta_mean']:.2f}")
        lines.append("")
        data["views"]["first30" if first else "full"] = {m: {k: v for k, v in rows[m].items()} for m in ms}
    lines.append("Evaluation episodes use seeds 1000 + i (disjoint from training and periodic-evaluation seeds); "
                 "the same episodes for every method and training seed. Collision-rate brackets: Wilson 95 % interval.")
    lines.append("")
    full = table_rows(results, None)
    crashed = [m for m in METHODS if m in full and full[m]["collisions"]]
    if crashed:
        lines.append("## What the collisions were")
        lines.append("")
        lines.append("Read from the final scene of every evaluation episode that ended in a collision "
                     "(`evaluation.crash_report`): what was hit, where it was, and whether the ego was between lanes.")
        lines.append("")
        for m in crashed:
            causes = full[m].get("crash_causes") or {}
            told = sum(causes.values())
            txt = ", ".join(f"{c}: {k}" for c, k in sorted(causes.items(), key=lambda kv: -kv[1]))
            if told < full[m]["collisions"]:
                txt += (", " if txt else "") + f"not recorded: {full[m]['collisions'] - told} (evaluated before crash reports)"
            lines.append(f"- **{LABELS[m]}** ({full[m]['collisions']} collisions): {txt}.")
        lines.append("")
        data["crash_causes"] = {m: full[m].get("crash_causes") or {} for m in crashed}
    cl = claims(results, runs, refs)
    data["claims"] = cl
    if cl:
        lines.append("## The paper's claims against these numbers")
        lines.append("")
        for c in cl:
            lines.append(f"- **{'holds' if c['holds'] else 'does not hold'}** — {c['claim']}: {c['evidence']}.")
        lines.append("")
    tim = timing_rows(runs)
    data["timing"] = tim
    if tim:
        lines.append("## Training cost (measured)")
        lines.append("")
        lines.append("| method | seed | decisions | wall time (h) | decisions/s | training segments |")
        lines.append("|---|---|---|---|---|---|")
        for r in tim:
            lines.append(f"| {r['method']} | {r['seed']} | {r['decisions']:,} | {r['wall_h']:.2f} | "
                         f"{r['decisions_per_s']:.1f} | {r['segments']} |")
        lines.append("")
        lines.append("Wall time includes the periodic evaluations and checkpoint writes; one CPU core, torch threads 1, "
                     "shared with other work. The paper's 800k steps: "
                     "`python -m selfevo_lite train --method M --steps 800000 --seed S --resume --set buffer_size=1000000`.")
    evs = [(m, results[m]) for m in METHODS if m in results]
    if evs:
        lines.append("")
        lines.append("Evaluation speed (decisions per wall-clock second, no learning; measured while other jobs "
                     "shared the 2 cores, so only a rough guide): " + ", ".join(
                         f"{m} {r['decisions_per_s']:.1f}" for m, r in evs if r.get("decisions_per_s")) + ".")
    return "\n".join(lines) + "\n", data


def timing_rows(runs: dict) -> list[dict]:
    out = []
    for m in LEARNED:
        for s, rec in sorted(runs.get(m, {}).items()):
            t = rec["run"].get("timing", {})
            if t.get("decisions"):
                out.append({"method": m, "seed": s, "decisions": int(t["decisions"]), "wall_h": t["wall_s"] / 3600,
                            "decisions_per_s": t["decisions_per_s"] or 0.0, "segments": len(t.get("segments", []))})
    return out


# --------------------------------------------------------------------------------------------------
# chapter 3: λ, η, traces
# --------------------------------------------------------------------------------------------------
def _smooth(y: np.ndarray, w: int) -> np.ndarray:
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
