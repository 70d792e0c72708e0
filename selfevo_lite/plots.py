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
import textwrap
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from selfevo_lite import paths
from selfevo_lite.agents import LABELS, LEARNED, METHODS
from selfevo_lite.stats import FAILS, HOLDS, UNSEPARATED, pooled_mean_ci, separation, speed_ci, summarise, verdict
from selfevo_lite.training import read_csv
from selfevo_lite.figstyle import COLORS

#: The paper's Table I (30 runs each; no RL+RHO column): cumulative reward, average speed (m/s) ± its std,
#: collision rate.
PAPER_TABLE = {
    "rl": {"reward": 343.67, "speed": 12.94, "speed_std": 2.95, "collision_rate": 0.10},
    "rule": {"reward": 378.91, "speed": 7.07, "speed_std": 0.98, "collision_rate": 0.033},
    "bc_rho": {"reward": 337.78, "speed": 9.28, "speed_std": 0.74, "collision_rate": 0.066},
    "proposed": {"reward": 415.04, "speed": 9.33, "speed_std": 0.48, "collision_rate": 0.0},
}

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


def first_reach_step(runs: dict, method: str, reference: str) -> int | None:
    """The first periodic-evaluation step (decisions) at which ``method``'s seed-mean evaluation return is
    ≥ ``reference``'s seed-mean return at its last common step (:func:`curve_stats` of each).

    ``runs`` as :func:`load_runs` returns it. None when ``method`` never reaches it, or when either method
    has no runs (or no evaluation step common to all its seeds). A plain comparison of means: the table's
    claims check (:func:`claims`) asks the same with 95 % intervals.
    """
    x, mu, _, _, n = curve_stats(runs, method)
    xr, mur, _, _, nr = curve_stats(runs, reference)
    if not n or not nr or not len(x) or not len(xr):
        return None
    hit = np.flatnonzero(mu >= mur[-1])  # False wherever a mean is NaN
    return int(x[hit[0]]) if len(hit) else None


def fig_learning_curve(runs: dict | None = None, results: dict | None = None, ax=None, refs: dict | None = None):
    """Mean evaluation return vs decisions (band: min–max over seeds), bc_rho and rule as lines.

    Left: the whole range; right: a zoom on the RHO methods (every arrival scores ≈ 640, so their
    differences are small). The lines are evaluated on the curve's own 5 periodic-evaluation episodes
    (``curve_ref_<m>.json``) when shipped, else on the table's episodes (the legend says which). A dotted
    vertical line marks :func:`first_reach_step` of proposed against rl_rho, where there is one.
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
    reach = first_reach_step(runs, "proposed", "rl_rho")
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
        if reach is not None:
            a.axvline(reach, color=COLORS["proposed"], ls=":", lw=1.5,
                      label=f"{LABELS['proposed']} reaches {LABELS['rl_rho']}'s final return at {reach:,} decisions")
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
def view_episodes(res: dict, first: int | None) -> list[dict]:
    """The episode records a table view tabulates: all of them (``first`` None), or the first ``first``
    of the first training seed (the paper's 30-run view)."""
    recs = res["episode_records"]
    if first is not None:
        s0 = recs[0].get("train_seed") if recs else None
        recs = [r for r in recs if r.get("train_seed") == s0][:first]
    return recs


#: the per-episode minimum TTC fields (s) the table reports as medians, not means
TTC_FIELDS = ("min_ttc_lead_s", "min_ttc_pedestrian_s")


def median_of_minima(episodes: list[dict], field: str) -> dict:
    """Median of an episode-minimum field over the episodes where it is defined, and how often it is.

    A minimum TTC is undefined (None) in an episode where the gap never closes, and nearly unbounded in one
    where it barely closes (a TTC of thousands of seconds), so its mean is set by a few such episodes; the
    median is not. Returns ``{"median": s or None, "defined": episodes with a value, "episodes": episodes
    that recorded the field, "share": defined / episodes or None}``; episodes evaluated before the field
    existed (no such key) count in neither.
    """
    recorded = [e[field] for e in episodes if field in e]
    vals = [float(v) for v in recorded if v is not None]
    return {"median": float(np.median(vals)) if vals else None, "defined": len(vals), "episodes": len(recorded),
            "share": len(vals) / len(recorded) if recorded else None}


def _view(method: str, res: dict, first: int | None) -> dict:
    """Summary of the view's episodes (:func:`view_episodes`), with ``"ttc_median"``:
    ``{field: median_of_minima}`` for the :data:`TTC_FIELDS`."""
    recs = view_episodes(res, first)
    out = summarise(method, recs)
    out["ttc_median"] = {f: median_of_minima(recs, f) for f in TTC_FIELDS}
    return out


def _fmt_ci(ci: list) -> str:
    return "–" if not ci or ci[0] is None else f"[{ci[0]:.1f}, {ci[1]:.1f}]"


def table_rows(results: dict, first: int | None) -> dict[str, dict]:
    return {m: _view(m, results[m], first) for m in METHODS if m in results}


def _curve_ci(runs: dict, method: str, step: int) -> dict:
    """Pooled 95 % t-interval of the periodic-evaluation returns of every seed of ``method`` at ``step``
    (each seed's row: mean, std and episodes of its evaluation)."""
    groups = []
    for rec in runs.get(method, {}).values():
        for r in rec["curve"]:
            if int(r["step"]) == int(step):
                groups.append((r["eval_return_mean"], r["eval_return_std"], int(r.get("eval_episodes") or 0)))
    return pooled_mean_ci(groups)


def _ci_txt(ci: list, digits: int = 1, scale: float = 1.0) -> str:
    return "–" if ci[0] is None else f"[{scale * ci[0]:.{digits}f}, {scale * ci[1]:.{digits}f}]"


def _claim(claim: str, source: str, verdict_: str, evidence: str) -> dict:
    return {"claim": claim, "source": source, "verdict": verdict_,
            "holds": {HOLDS: True, FAILS: False}.get(verdict_), "evidence": evidence}


def claims(results: dict, runs: dict, refs: dict | None = None) -> list[dict]:
    """The paper's claims (and our own target) checked against our numbers, noise-aware:
    ``[{"claim", "source" ('paper' / 'ours'), "verdict", "holds" (True / False / None), "evidence"}]``.

    A verdict is :data:`~selfevo_lite.stats.HOLDS` only when the 95 % intervals separate the methods in the
    claimed direction, :data:`~selfevo_lite.stats.FAILS` only when they separate in the other direction,
    else :data:`~selfevo_lite.stats.UNSEPARATED`. Intervals: returns and speeds, the t-interval of the
    mean; collision rates, Wilson; learning-curve points, the t-interval of the seeds' periodic-evaluation
    episodes pooled (:func:`~selfevo_lite.stats.pooled_mean_ci`).
    """
    out = []
    refs = load_curve_refs() if refs is None else refs
    full = table_rows(results, None)
    if len(full) == len(METHODS):
        others = [m for m in METHODS if m != "proposed"]
        rci = {m: full[m]["cumulative_reward"]["ci95"] for m in METHODS}
        ret = {m: full[m]["cumulative_reward"]["mean"] for m in METHODS}
        out.append(_claim(
            "the proposed method has the highest cumulative reward", "paper",
            verdict([separation(rci["proposed"], rci[m]) for m in others]),
            "means [95 % t-interval]: " + ", ".join(f"{LABELS[m]} {ret[m]:.1f} {_ci_txt(rci[m])}" for m in METHODS)))
        wci = {m: full[m]["collision_ci95"] for m in METHODS}
        out.append(_claim(
            "the proposed method collides least (the paper: 0 % against 3.3–10 %)", "paper",
            verdict([separation(wci[m], wci["proposed"]) for m in others]),
            "collisions / episodes [Wilson 95 %]: " + ", ".join(
                f"{LABELS[m]} {full[m]['collisions']}/{full[m]['episodes_total']} {_ci_txt(wci[m], 1, 100)} %" for m in METHODS)))
        sci = {m: speed_ci(full[m]["avg_speed"], full[m]["episodes_total"]) for m in METHODS}
        rl_others = [m for m in METHODS if m != "rl"]
        signs = [separation(sci["rl"], sci[m]) for m in rl_others] + [separation(wci["rl"], wci[m]) for m in rl_others]
        out.append(_claim(
            "RL is the fastest but collides the most", "paper", verdict(signs),
            "speed (m/s) [95 % t-interval]: " + ", ".join(f"{LABELS[m]} {full[m]['avg_speed']['mean']:.2f} "
                                                          f"{_ci_txt(sci[m], 2)}" for m in METHODS)
            + "; collision rate: " + ", ".join(f"{LABELS[m]} {100 * full[m]['collision_rate']:.1f} %" for m in METHODS)))
    x, mu, _, _, n = curve_stats(runs, "proposed")
    bref = _ref(results, refs, "bc_rho")
    if n and bref is not None:
        bsrc = refs.get("bc_rho") or results.get("bc_rho")
        bci = bsrc["cumulative_reward"]["ci95"]
        p0 = _curve_ci(runs, "proposed", int(x[0]))
        out.append(_claim(
            "the proposed method avoids the early low-return phase (its first evaluation above bc_rho's return)",
            "paper", verdict([separation(p0["ci95"], bci)]),
            f"proposed at step {int(x[0])}: {p0['mean']:.2f} {_ci_txt(p0['ci95'], 2)} ({p0['n']} episodes over {n} "
            f"seed(s)), bc_rho {bref[0]:.2f} {_ci_txt(bci, 2)} ({bref[1]}); lowest proposed evaluation over the "
            f"curve {np.nanmin(mu):.2f} at step {int(x[int(np.nanargmin(mu))])}"))
        xr, mur, _, _, nr = curve_stats(runs, "rl_rho")
        if nr:
            i_r, i_p = int(np.nanargmin(mur)), int(np.nanargmin(mu))
            lo_r, lo_p = _curve_ci(runs, "rl_rho", int(xr[i_r])), _curve_ci(runs, "proposed", int(x[i_p]))
            out.append(_claim(
                "rl_rho goes through a low-return phase that the proposed method avoids "
                "(the proposed curve's lowest point above rl_rho's)", "paper",
                verdict([separation(lo_p["ci95"], lo_r["ci95"])]),
                f"first evaluation: rl_rho {mur[0]:.1f}, proposed {mu[0]:.1f}; lowest evaluation: rl_rho "
                f"{mur[i_r]:.1f} {_ci_txt(lo_r['ci95'])} at step {int(xr[i_r])}, proposed {mu[i_p]:.1f} "
                f"{_ci_txt(lo_p['ci95'])} at step {int(x[i_p])} (seeds' periodic-evaluation episodes pooled)"))
            fin = _curve_ci(runs, "rl_rho", int(xr[-1]))
            early = [s for s in x if s <= 0.25 * xr[-1]]
            signs = [separation(_curve_ci(runs, "proposed", int(s))["ci95"], fin["ci95"]) for s in early]
            above = [int(s) for s, g in zip(early, signs) if g > 0]
            v = HOLDS if above else (FAILS if signs and all(g < 0 for g in signs) else UNSEPARATED)
            out.append(_claim(
                "our target (not the paper's): the proposed method reaches rl_rho's final return in ≤ 25 % of the steps",
                "ours", v,
                f"rl_rho's last evaluation (step {int(xr[-1])}): {mur[-1]:.1f} {_ci_txt(fin['ci95'])}; proposed "
                + (f"lies above it first at step {above[0]}" if above else
                   f"lies above it at none of its {len(early)} evaluations up to step {int(0.25 * xr[-1])}")))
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

        def paper(m, f):
            return f(PAPER_TABLE[m]) if m in PAPER_TABLE else "–"

        def metric(m, key, fmt, scale=1.0):
            mt = rows[m].get("metrics") or {}
            v = (mt.get(key) or {}).get("mean")
            return "–" if v is None else fmt.format(scale * v)

        def ttc(m, key):
            t = rows[m]["ttc_median"][key]
            if t["share"] is None:
                return "–"
            return ("–" if t["median"] is None else f"{t['median']:.2f}") + f" ({100 * t['share']:.0f} %)"

        def per_km(m, kind):
            per = (rows[m].get("metrics") or {}).get("collisions_per_1000km")
            return "–" if not per else f"{per.get(kind, 0.0):.2f}"

        row("Episodes", lambda m: str(rows[m]["episodes_total"]))
        row("Training seeds × decisions", lambda m: "–" if m not in LEARNED else
            f"{len(results[m].get('train_seeds', []))} × {', '.join(str(s) for s in results[m].get('policy_steps') or [])}")
        row("Cumulative reward", lambda m: f"{rows[m]['cumulative_reward']['mean']:.2f} ± {rows[m]['cumulative_reward']['std']:.2f}")
        row("95 % CI of the mean", lambda m: _fmt_ci(rows[m]["cumulative_reward"]["ci95"]))
        row("Avg. speed (m/s)", lambda m: f"{rows[m]['avg_speed']['mean']:.2f} ± {rows[m]['avg_speed']['std']:.2f}")
        row("Collision rate", lambda m: f"{100 * rows[m]['collision_rate']:.1f} % "
            f"[{100 * rows[m]['collision_ci95'][0]:.1f}, {100 * rows[m]['collision_ci95'][1]:.1f}]")
        row("Success rate", lambda m: f"{100 * rows[m]['success_rate']:.1f} %")
        row("*Paper (Table I, 30 runs):* cumulative reward", lambda m: paper(m, lambda p: f"{p['reward']:.2f}"))
        row("*Paper:* avg. speed (m/s)", lambda m: paper(m, lambda p: f"{p['speed']:.2f} ± {p['speed_std']:.2f}"))
        row("*Paper:* collision rate", lambda m: paper(m, lambda p: f"{100 * p['collision_rate']:.1f} %"))
        row("Route completion", lambda m: metric(m, "route_completion", "{:.1f} %", 100))
        row("Time to destination (s, arrivals)", lambda m: metric(m, "time_to_destination_s", "{:.1f}"))
        row("Collisions per 1,000 km (all)", lambda m: per_km(m, "all"))
        row("… with pedestrians / vehicles / road edge", lambda m: "–" if per_km(m, "all") == "–" else
            " / ".join(per_km(m, k) for k in ("pedestrian", "vehicle", "road edge")))
        row("Min. TTC to the lead vehicle (s, median of episode minima; episodes with one)",
            lambda m: ttc(m, "min_ttc_lead_s"))
        row("Min. TTC to crossing pedestrians (s, median of episode minima; episodes with one)",
            lambda m: ttc(m, "min_ttc_pedestrian_s"))
        row("Min. clearance to pedestrians (m, mean of episode minima)",
            lambda m: metric(m, "min_clearance_pedestrian_m", "{:.2f}"))
        row("Peak \\|jerk\\| (m/s³, mean of episode peaks)", lambda m: metric(m, "peak_abs_jerk_mps3", "{:.1f}"))
        row("Peak \\|a_y\\| (m/s², mean of episode peaks)", lambda m: metric(m, "peak_abs_lat_accel_mps2", "{:.2f}"))
        row("Steps within nuPlan's comfort limits", lambda m: metric(m, "comfortable_share", "{:.1f} %", 100))
        row("RHO: \\|v_f(a_mix) − speed\\| (m/s)", lambda m: metric(m, "rho_speed_gap_mps", "{:.2f}"))
        row("RHO: \\|d_f(a_mix) − y\\| (m)", lambda m: metric(m, "rho_lateral_gap_m", "{:.2f}"))
        row("RHO fallback rate", lambda m: "–" if rows[m]["rho_fallback_rate"] is None else f"{100 * rows[m]['rho_fallback_rate']:.1f} %")
        row("RHO re-solves between decisions", lambda m: "–" if rows[m].get("rho_replans_per_decision") is None
            else f"{rows[m]['rho_replans_per_decision']:.3f} per decision")
        row("Mean λ", lambda m: "–" if rows[m]["lambda_mean"] is None else f"{rows[m]['lambda_mean']:.3f}")
        row("Mean η", lambda m: "–" if rows[m]["eta_mean"] is None else f"{rows[m]['eta_mean']:.2f}")
        lines.append("")
        data["views"]["first30" if first else "full"] = {m: {k: v for k, v in rows[m].items()} for m in ms}
    lines.append("Evaluation episodes use seeds 1000 + i (disjoint from training and periodic-evaluation seeds); "
                 "the same episodes for every method and training seed. Collision-rate brackets: Wilson 95 % interval. "
                 "The paper's rows are its Table I (30 runs each; it has no RL+RHO column and gives no interval of the "
                 "reward). The metric rows are defined in `selfevo_lite.evaluation` (units there); \"–\" where an "
                 "evaluation was run before they were recorded, until the next `evaluate`. The TTC rows give the median of "
                 "the episode minima over the episodes in which one was defined (their share in brackets): a gap "
                 "that barely closes has a TTC of minutes, and a few such episodes would set a mean.")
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
            lines.append(f"- **{LABELS[m]}** ({full[m]['collisions']} collision{'s' * (full[m]['collisions'] != 1)}): {txt}.")
        lines.append("")
        data["crash_causes"] = {m: full[m].get("crash_causes") or {} for m in crashed}
    cl = claims(results, runs, refs)
    data["claims"] = cl
    if cl:
        lines.append("## The paper's claims (and our own target) against these numbers")
        lines.append("")
        lines.append("\"holds\" only where the 95 % intervals separate the methods in the claimed direction, \"does not "
                     "hold\" only where they separate the other way; otherwise \"not separable at this sample size\".")
        lines.append("")
        for c in cl:
            lines.append(f"- **{c['verdict']}** — {c['claim']}: {c['evidence']}.")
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
