"""Chapter 6's results table (the paper's Table I beside ours) and the check of the paper's claims.

:func:`results_table` writes ``data/results/results.md`` + ``results.json`` (``python -m selfevo_lite
figures``, :mod:`selfevo_lite.figures.regenerate`) from the evaluation JSONs and the runs' logs, loaded by
:mod:`selfevo_lite.figures.plots`.

| function | gives | reads |
|---|---|---|
| :func:`results_table` | paper Table I beside ours, 30-run and full views, 95 % CIs, the metrics, the claims check | eval_*.json, run.json |
| :func:`report_claims` | the paper's claims, numbered and tested (:mod:`selfevo_lite.study.claims`) | every method's 300-episode evaluation, learning_curve.csv, traced/eval_<method>.json |
| :func:`median_of_minima` | the TTC rows: median of the episode minima and the share of episodes with one | episode records |
| :func:`timing_rows` | wall time and decisions/s of each run | run.json |
| :func:`agreement` | two evaluations on the same episodes (two presets, two methods) metric by metric: do their 95 % intervals separate? | two eval JSONs |
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from selfevo_lite import paths
from selfevo_lite.agents import LABELS, LEARNED, METHODS, WRAPPED
from selfevo_lite.figures.plots import TARGET_STEPS, load_results, load_runs, run_status, status_line
from selfevo_lite.study import claims as claims_mod
from selfevo_lite.study.consistency import eta_summary
from selfevo_lite.study.stats import separation, speed_ci, summarise, wilson

#: The paper's Table I (30 runs each; no RL+RHO column): cumulative reward, average speed (m/s) ± its std,
#: collision rate.
PAPER_TABLE = {
    "rl": {"reward": 343.67, "speed": 12.94, "speed_std": 2.95, "collision_rate": 0.10},
    "rule": {"reward": 378.91, "speed": 7.07, "speed_std": 0.98, "collision_rate": 0.033},
    "bc_rho": {"reward": 337.78, "speed": 9.28, "speed_std": 0.74, "collision_rate": 0.066},
    "proposed": {"reward": 415.04, "speed": 9.33, "speed_std": 0.48, "collision_rate": 0.0},
}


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


def report_claims(runs: dict, results_dir=None, evaluations: dict | None = None) -> list[claims_mod.Claim]:
    """The numbered claims (:func:`selfevo_lite.study.claims.reproduction_claims`) on the shipped evaluations:
    every method on the 300 episodes from seed 1000 (:func:`~selfevo_lite.study.claims.load_samples`), the
    learning curves ``runs``, the proposed actor at step 0 against BC+RHO on its episodes, and the traced
    evaluations of the RHO methods (claim 10, :func:`~selfevo_lite.study.consistency.eta_summary`)."""
    import json

    from selfevo_lite.study.evaluation import truncate_evaluation

    root = paths.RESULTS if results_dir is None else results_dir
    samples = claims_mod.load_samples(root, evaluations)
    step0 = bc = None
    f0, fb = root / "eval_calibrated_proposed_step0.json", root / claims_mod.SAMPLE_FILES["bc_rho"]
    if f0.exists() and fb.exists():
        step0 = json.loads(f0.read_text())
        bc = truncate_evaluation(json.loads(fb.read_text()), step0["episodes"])
    traced = {m: json.loads(f.read_text()) for m in WRAPPED if (f := root / "traced" / f"eval_{m}.json").exists()}
    return claims_mod.reproduction_claims(samples, runs, step0, bc, eta=eta_summary(traced, LABELS))


def _view_lines(title: str, rows: dict, ms: list[str], src: dict, first: int | None) -> list[str]:
    """The markdown of one view of the table: a row per statistic, a column per method in ``ms``
    (``rows``: :func:`table_rows` of the evaluations ``src``; ``first``: the 30-run view's episodes)."""
    lines: list[str] = []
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
    def seeds_row(m):
        if m not in LEARNED:
            return "–"
        steps = src[m].get("policy_steps") or []
        if first is not None:  # the 30-run view: the first training seed only
            steps = steps[:1]
        return f"{len(steps)} × {', '.join(str(s) for s in steps)}"

    row("Training seeds × decisions", seeds_row)
    row("Cumulative reward", lambda m: f"{rows[m]['cumulative_reward']['mean']:.2f} ± {rows[m]['cumulative_reward']['std']:.2f}")
    row("95 % CI of the mean", lambda m: _fmt_ci(rows[m]["cumulative_reward"]["ci95"]))
    row("Avg. speed (m/s)", lambda m: f"{rows[m]['avg_speed']['mean']:.2f} ± {rows[m]['avg_speed']['std']:.2f}")
    row("Collision rate", lambda m: f"{100 * rows[m]['collision_rate']:.1f} % "
        f"[{100 * rows[m]['collision_ci95'][0]:.1f}, {100 * rows[m]['collision_ci95'][1]:.1f}]")
    row("Success rate", lambda m: f"{100 * rows[m]['success_rate']:.1f} %")
    row("*Paper (Table I, 30 runs):* cumulative reward", lambda m: paper(m, lambda p: f"{p['reward']:.2f}"))
    row("*Paper:* avg. speed (m/s)", lambda m: paper(m, lambda p: f"{p['speed']:.2f} ± {p['speed_std']:.2f}"))
    row("*Paper:* collision rate [Wilson 95 % on its 30 runs]", lambda m: paper(m, lambda p: (
        f"{100 * p['collision_rate']:.1f} % " + _fmt_ci([100 * v for v in wilson(
            claims_mod.PAPER_COLLISIONS_OF_30[m], 30)]))))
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
    return lines


def _crash_lines(full: dict, crashed: list[str]) -> list[str]:
    """The markdown section on what the collisions of the methods ``crashed`` were (``full``: the full
    view's :func:`table_rows`)."""
    lines: list[str] = []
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
    return lines


def _cost_lines(tim: list[dict], evs: list[tuple[str, dict]]) -> list[str]:
    """The markdown of the measured training cost (``tim``: :func:`timing_rows`) and evaluation speed
    (``evs``: (method, evaluation) pairs)."""
    lines: list[str] = []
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
    if evs:
        lines.append("")
        lines.append("Evaluation speed (decisions per wall-clock second, no learning; measured while other jobs "
                     "shared the 2 cores, so only a rough guide): " + ", ".join(
                         f"{m} {r['decisions_per_s']:.1f}" for m, r in evs if r.get("decisions_per_s")) + ".")
    return lines


def results_table(results: dict | None = None, runs: dict | None = None,
                  refs: dict | None = None, results_dir=None, safety_layer: bool = False) -> tuple[str, dict]:
    """The paper's table (30-run and full views) as markdown, plus the same numbers as a dict.

    The claims (:func:`report_claims`) are tested on the evaluations in ``results_dir`` (a folder laid
    out as data/results); when ``results`` is loaded here (None), on data/results; when ``results`` is
    given without a ``results_dir``, no claims are tested. With ``safety_layer`` (and a ``results_dir``)
    they are tested again with the RHO methods driving through the safety layer
    (:func:`~selfevo_lite.study.claims.safety_layer_claims`, key ``"claims_safety_layer"``)."""
    if results is None and results_dir is None:
        results_dir = paths.RESULTS
    results = load_results() if results is None else results
    evaluations = claims_mod.load_evaluations(results_dir) if results_dir is not None else {}
    full_results = {**results, **{m: ev for m, (ev, _) in evaluations.items()}}  # every method on 300 episodes
    runs = load_runs() if runs is None else runs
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
                         ("Full view (every method on the same 300 episodes; the learned methods: each training seed's policy on all 300)", None)):
        rows = table_rows(results if first else full_results, first)
        if not rows:
            continue
        ms = [m for m in METHODS if m in rows]
        lines += _view_lines(title, rows, ms, results if first else full_results, first)
        data["views"]["first30" if first else "full"] = {m: {k: v for k, v in rows[m].items()} for m in ms}
    lines.append("Evaluation episodes use seeds 1000 + i (disjoint from training and periodic-evaluation seeds); "
                 "the same episodes for every method and training seed. Collision-rate brackets: Wilson 95 % interval. "
                 "The paper's rows are its Table I (30 runs each; it has no RL+RHO column and gives no interval of the "
                 "reward). The metric rows are defined in `selfevo_lite.study.evaluation` (units there). The TTC rows give the median of "
                 "the episode minima over the episodes in which one was defined (their share in brackets): a gap "
                 "that barely closes has a TTC of minutes, and a few such episodes would set a mean.")
    lines.append("")
    full = table_rows(full_results, None)
    crashed = [m for m in METHODS if m in full and full[m]["collisions"]]
    if crashed:
        lines += _crash_lines(full, crashed)
        data["crash_causes"] = {m: full[m].get("crash_causes") or {} for m in crashed}
    cl = report_claims(runs, results_dir, evaluations) if results_dir is not None else []
    data["claims"] = [dataclasses.asdict(c) for c in cl]
    if cl:
        lines.append("## The paper's claims, tested")
        lines.append("")
        lines.append("Every method on the same 300 episodes from seed 1000 (the learned methods: each of their 3 "
                     "training seeds' policies on all 300). A claim **holds** when the shipped policies (episodes "
                     "pooled: Fisher's exact test for rates, Welch's t for means) and the training seeds (Welch's t "
                     "on the per-seed values between two learned methods; against a method without training seeds, "
                     "every seed's policy on its own) both separate in the claimed direction at p < 0.05 "
                     "(two-sided), **does not hold** when both separate the other way, and is **not separable at "
                     "this sample** otherwise; **untestable here** names what the setup cannot test "
                     "(`selfevo_lite.study.claims`). Rates in %; the Newcombe bracket is the 95 % interval of the "
                     "difference.")
        lines.append("")
        lines += claims_mod.claims_markdown(cl)
        lines.append("")
    if safety_layer and results_dir is not None:
        cs = claims_mod.safety_layer_claims(results_dir)
        data["claims_safety_layer"] = [dataclasses.asdict(c) for c in cs]
        lines += ["## The claims with the safety layer", "",
                  "The same tests with BC+RHO, RL+RHO and the proposed method driving the same episodes through the "
                  "safety layer (pedestrians predicted by their reachable sets, the verified emergency brake; the "
                  "shipped policies as trained: " + ", ".join(f"`{f}`" for f in claims_mod.SAFETY_LAYER_FILES.values())
                  + "), claim 2 also in the adversarial variant (`" + claims_mod.ADVERSARIAL_FILES["proposed"]
                  + "`); RL and the rule driver have no RHO and keep their evaluations.", ""]
        lines += claims_mod.claims_markdown(cs, paper=False)
        lines.append("")
    data["timing"] = timing_rows(runs)
    lines += _cost_lines(data["timing"], [(m, results[m]) for m in METHODS if m in results])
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


#: The metrics :func:`agreement` compares: (key, label, unit, where the interval is in an evaluation JSON).
AGREEMENT_METRICS = (
    ("collision_rate", "collision rate", "", lambda r: (r["collision_rate"], r["collision_ci95"])),
    ("success_rate", "arrived", "", lambda r: (r["success_rate"], r["success_ci95"])),
    ("return", "return", "", lambda r: (r["cumulative_reward"]["mean"], r["cumulative_reward"]["ci95"])),
    ("avg_speed", "average speed", "m/s", lambda r: (r["avg_speed"]["mean"], speed_ci(r["avg_speed"], r["episodes_total"]))),
    ("time_to_destination_s", "time to destination", "s",
     lambda r: (r["metrics"]["time_to_destination_s"]["mean"], r["metrics"]["time_to_destination_s"]["ci95"])),
)


def agreement(a: dict, b: dict) -> dict:
    """Two evaluations on the same episodes compared metric by metric: a fast-preset and a default-preset
    run of one method and seed, or two methods.

    ``a``, ``b``: evaluation JSONs (``evaluate``'s output). Returns ``{"rows": [{"key", "label", "unit", "a":
    value, "a_ci95": [lo, hi], "b", "b_ci95", "separation": +1 (a above b) / −1 / 0 (the 95 % intervals
    overlap)}], "same": True when no metric separates}``. "Same" is what this sample size can say: the
    intervals overlap, not that the two are equal.

    Raises:
        ValueError: the two are evaluations of different episodes (first seed or episodes per policy).
    """
    if (a["seed"], a["episodes"]) != (b["seed"], b["episodes"]):
        raise ValueError(f"agreement: episodes from seed {a['seed']} ({a['episodes']} per policy) and from seed "
                         f"{b['seed']} ({b['episodes']}): not the same episodes")
    rows = []
    for key, label, unit, get in AGREEMENT_METRICS:
        (va, ca), (vb, cb) = get(a), get(b)
        rows.append({"key": key, "label": label, "unit": unit, "a": va, "a_ci95": list(ca), "b": vb,
                     "b_ci95": list(cb), "separation": separation(list(ca), list(cb))})
    return {"rows": rows, "same": all(r["separation"] == 0 for r in rows)}


def agreement_lines(ag: dict) -> list[str]:
    """The rows of :func:`agreement`'s result as aligned text lines: each quantity's value and 95 % interval
    for a and b, its unit and whether a lies higher, lower or within b's interval ("overlap")."""
    side = {1: "higher", -1: "lower", 0: "overlap"}
    return [f"   {r['label']:20s} {r['a']:7.2f} [{r['a_ci95'][0]:6.2f}, {r['a_ci95'][1]:6.2f}]  vs "
            f"{r['b']:7.2f} [{r['b_ci95'][0]:6.2f}, {r['b_ci95'][1]:6.2f}] {r['unit']:4s} {side[r['separation']]}"
            for r in ag["rows"]]
