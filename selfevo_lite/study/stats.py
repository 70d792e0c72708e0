"""Chapter 6: the statistics of the results table (t-intervals of means, Wilson intervals of rates).

| function | returns |
|---|---|
| :func:`t_quantile_975` (df) | Student-t 97.5 % quantile |
| :func:`mean_ci` (x) | mean, sample std, 95 % t-interval of the mean |
| :func:`wilson` (k, n) | Wilson 95 % interval of the proportion k/n |
| :func:`summarise` (method, episodes) | the table's row over :func:`selfevo_lite.study.evaluation.run_episode` results |
| :func:`summarise_metrics` (episodes) | the summary of the episode metrics (see :mod:`selfevo_lite.study.evaluation`) |
| :func:`pooled_mean_ci` (groups) | :func:`mean_ci` of groups given as (mean, std, n) |
| :func:`speed_ci` (avg_speed, n) | t-interval of a mean speed from its mean and std |
| :func:`separation` (a, b), :func:`verdict` (signs) | whether two 95 % intervals separate (the agreement of two runs) |
| :func:`newcombe` (k1, n1, k2, n2) | Newcombe's 95 % interval of the difference of two rates (from the Wilson intervals) |
| :func:`zero_event_upper` (n) | one-sided 95 % upper bound of a rate after 0 events in n (exact binomial) |

The tests of significance (Fisher, Boschloo, Welch, the seeds a separation needs) are in
:mod:`selfevo_lite.study.significance`; this module is plain Python, so that evaluation and training, which
summarise every run with it, do not load scipy.stats.
"""

from __future__ import annotations

import math
import statistics
from collections import Counter



def nanmean(x: list[float]) -> float:
    """Mean of the non-NaN values of ``x``; NaN when there are none."""
    x = [v for v in x if v == v]
    return float(sum(x) / len(x)) if x else math.nan


def t_quantile_975(df: int) -> float:
    """Student-t 97.5 % quantile (Cornish–Fisher expansion around the normal; exact table for df ≤ 5)."""
    table = {1: 12.7062, 2: 4.3027, 3: 3.1824, 4: 2.7764, 5: 2.5706}
    if df < 1:
        return math.nan
    if df in table:
        return table[df]
    z = 1.959963984540054
    return (z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)
            + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * df**3))


def mean_ci(x: list[float]) -> dict:
    """``{"mean", "std", "ci95": [lo, hi], "n"}``: sample std (ddof 1), t-interval of the mean."""
    x = [float(v) for v in x]
    n = len(x)
    if n == 0:
        return {"mean": None, "std": None, "ci95": [None, None], "n": 0}
    m = sum(x) / n
    s = statistics.stdev(x) if n > 1 else 0.0
    h = t_quantile_975(n - 1) * s / math.sqrt(n) if n > 1 else math.nan
    return {"mean": m, "std": s, "ci95": [m - h, m + h] if n > 1 else [None, None], "n": n}


def wilson(k: int, n: int) -> list[float | None]:
    """Wilson 95 % interval of a proportion k/n."""
    if n == 0:
        return [None, None]
    z = 1.959963984540054
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return [max(0.0, c - h), min(1.0, c + h)]


def summarise(method: str, episodes: list[dict]) -> dict:
    """The table's statistics over a list of :func:`run_episode` results."""
    n = len(episodes)
    crashes = sum(1 for e in episodes if e["crashed"])
    succ = sum(1 for e in episodes if e["arrived"])
    sp = mean_ci([e["avg_speed"] for e in episodes])
    fb = [e["fallback_rate"] for e in episodes if e.get("fallback_rate") is not None]
    rp = [(e["rho_replans"], e["decisions"]) for e in episodes if e.get("rho_replans") is not None]
    dt = [e["rho_detours"] for e in episodes if e.get("rho_detours") is not None]
    lam = [e["lambda_mean"] for e in episodes if e.get("lambda_mean") is not None]
    eta = [e["eta_mean"] for e in episodes if e.get("eta_mean") is not None]
    nn = [e["n_mean"] for e in episodes if e.get("n_mean") is not None]
    by_ctx: dict[str, list[float]] = {}
    for e in episodes:
        for c, (s, k) in e.get("lambda_by_context", {}).items():
            acc = by_ctx.setdefault(c, [0.0, 0])
            acc[0] += s
            acc[1] += k
    return {
        "method": method, "episodes_total": n,
        "cumulative_reward": mean_ci([e["return"] for e in episodes]),
        "avg_speed": {"mean": sp["mean"], "std": sp["std"]},
        "collision_rate": crashes / n if n else None, "collision_ci95": wilson(crashes, n), "collisions": crashes,
        "success_rate": succ / n if n else None, "success_ci95": wilson(succ, n),
        "rho_fallback_rate": (sum(fb) / len(fb)) if fb else None,
        "rho_replans_per_decision": (sum(r for r, _ in rp) / max(1, sum(d for _, d in rp))) if rp else None,
        "rho_detour_decisions": sum(dt) if dt else None,
        "lambda_mean": (sum(lam) / len(lam)) if lam else None,
        "eta_mean": (sum(eta) / len(eta)) if eta else None,
        "n_mean": (sum(nn) / len(nn)) if nn else None,
        "lambda_by_context": {c: {"mean": s / k, "decisions": k} for c, (s, k) in sorted(by_ctx.items()) if k},
        "decisions": sum(e["decisions"] for e in episodes),
        "wall_s": sum(e["wall_s"] for e in episodes),
        "crash_causes": dict(sorted(Counter(e["crash"]["cause"] for e in episodes if e.get("crash")).items())),
        "metrics": summarise_metrics(episodes),
    }


#: the per-episode metric fields summarised by :func:`summarise_metrics` (see :mod:`selfevo_lite.study.evaluation`)
METRIC_FIELDS = ("route_completion", "time_to_destination_s", "min_ttc_lead_s", "min_ttc_pedestrian_s",
                 "min_clearance_pedestrian_m", "peak_abs_jerk_mps3", "peak_abs_lon_jerk_mps3",
                 "peak_abs_lat_accel_mps2", "comfortable_share", "rho_speed_gap_mps", "rho_lateral_gap_m",
                 "rho_target_shift_m")
COLLISION_TYPES = ("vehicle", "pedestrian", "obstacle", "road edge")


def summarise_metrics(episodes: list[dict]) -> dict:
    """``{field: mean_ci over the episodes where it is defined, ..., "km_driven", "collisions_per_1000km"}``;
    episodes evaluated without the metric fields count as undefined (``n`` 0, ``km_driven`` None)."""
    out: dict = {f: mean_ci([e[f] for e in episodes if e.get(f) is not None]) for f in METRIC_FIELDS}
    metered = [e for e in episodes if "distance_m" in e]
    km = sum(e["distance_m"] for e in metered) / 1000.0
    out["km_driven"] = km if metered else None
    per: dict = {}
    if metered and km > 0:
        kinds = Counter(e["collision_type"] for e in metered if e.get("collision_type"))
        per = {k: 1000.0 * kinds.get(k, 0) / km for k in COLLISION_TYPES + tuple(sorted(set(kinds) - set(COLLISION_TYPES)))}
        per["all"] = 1000.0 * sum(kinds.values()) / km
    out["collisions_per_1000km"] = per or None
    return out


def pooled_mean_ci(groups: list[tuple[float, float, int]]) -> dict:
    """:func:`mean_ci` of the union of groups given as (mean, sample std (ddof 1), n), e.g. the per-seed
    rows of a learning curve: the pooled mean, the pooled sample std and its t-interval."""
    groups = [(float(m), float(s) if s == s else 0.0, int(n)) for m, s, n in groups if n > 0]
    n = sum(k for _, _, k in groups)
    if n == 0:
        return {"mean": None, "std": None, "ci95": [None, None], "n": 0}
    m = sum(mu * k for mu, _, k in groups) / n
    ss = sum((k - 1) * s * s + k * (mu - m) ** 2 for mu, s, k in groups)
    s = math.sqrt(ss / (n - 1)) if n > 1 else 0.0
    h = t_quantile_975(n - 1) * s / math.sqrt(n) if n > 1 else math.nan
    return {"mean": m, "std": s, "ci95": [m - h, m + h] if n > 1 else [None, None], "n": n}


def speed_ci(avg_speed: dict, n: int) -> list[float | None]:
    """The 95 % t-interval of a mean speed from the table's ``{"mean", "std"}`` over ``n`` episodes."""
    if n < 2 or avg_speed.get("std") is None:
        return [None, None]
    h = t_quantile_975(n - 1) * avg_speed["std"] / math.sqrt(n)
    return [avg_speed["mean"] - h, avg_speed["mean"] + h]


HOLDS, FAILS, UNSEPARATED = "holds", "does not hold", "not separable at this sample size"


def separation(a: list, b: list) -> int:
    """+1 when interval ``a`` = [lo, hi] lies wholly above ``b``, −1 wholly below, 0 when they overlap or
    either is undefined."""
    if None in (a[0], a[1], b[0], b[1]):
        return 0
    return 1 if a[0] > b[1] else (-1 if a[1] < b[0] else 0)


def verdict(signs: list[int]) -> str:
    """A claim that one method is better than each of the others, from the :func:`separation` of its
    interval from each other's in the claimed direction: :data:`HOLDS` when every one separates that way,
    :data:`FAILS` when any separates the other way, else :data:`UNSEPARATED`."""
    if signs and all(s > 0 for s in signs):
        return HOLDS
    if any(s < 0 for s in signs):
        return FAILS
    return UNSEPARATED


def newcombe(k1: int, n1: int, k2: int, n2: int) -> list[float]:
    """Newcombe's hybrid score interval (his method 10, 1998) of the difference p1 − p2 of two rates, from
    the Wilson 95 % intervals of each: [lo, hi] within [−1, 1]. Unlike the Wald interval it stays
    sensible at 0 events."""
    p1, p2 = k1 / n1, k2 / n2
    l1, u1 = wilson(k1, n1)
    l2, u2 = wilson(k2, n2)
    d = p1 - p2
    lo = d - math.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2)
    hi = d + math.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2)
    return [max(-1.0, lo), min(1.0, hi)]


def zero_event_upper(n: int, level: float = 0.95) -> float:
    """The one-sided ``level`` upper bound of a rate after 0 events in n trials: 1 − (1 − level)^(1/n)
    (exact binomial; ≈ 3/n, the rule of three)."""
    return 1.0 - (1.0 - level) ** (1.0 / n)
