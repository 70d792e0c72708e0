"""Chapter 6: the η discretisation on the trained agents — which n they pick, how often the lateral target
switches, how comfortably they drive, and the 0.5 s saw-tooth of the RHO methods.

The paper's second contribution (its Sec. IV.E) is a grid of n lateral targets that should make the
planned trajectories *consistent*. Read from the per-decision traces of an evaluation (``evaluate --trace
K --trace-each``, :func:`~selfevo_lite.study.evaluation.run_episode`) and its episode records:

| name | what | unit |
|---|---|---|
| :func:`n_by_context` | how often each grid size n is chosen, per context of the decision | decisions |
| :func:`target_switches_per_100m` | changes of the snapped lateral target δf_closest per 100 m driven | 1/100 m |
| :func:`comfort_summary` | share of 0.1 s steps within nuPlan's comfort limits, peak \\|a_y\\| | –, m/s² |
| :class:`SawTooth`, :func:`saw_tooth` | the longitudinal acceleration by the sim step's place inside the 0.5 s decision | m/s² |
| :func:`eta_summary` | claim 10's sample and measurements: switches per 100 m and comfort of each traced RHO method | – |
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from selfevo_lite.kinematics import DT_S
from selfevo_lite.study.stats import mean_ci

#: a change of the snapped lateral target larger than this (m) counts as a switch
SWITCH_M = 0.5


def n_by_context(traces: list[dict]) -> dict[str, Counter]:
    """``{context: Counter(n)}`` over every traced decision (methods with a wrapper)."""
    out: dict[str, Counter] = {}
    for t in traces:
        for r in t["rows"]:
            if "n" in r:
                out.setdefault(r["context"], Counter())[int(r["n"])] += 1
    return out


def target_switches_per_100m(trace: dict) -> float | None:
    """Switches of δf_closest (changes > :data:`SWITCH_M` between consecutive decisions) per 100 m of road
    driven in one traced episode; None for a method without a lateral target or an episode under 10 m."""
    rows = trace["rows"]
    if not rows or "d_closest" not in rows[0]:
        return None
    d = np.array([r["d_closest"] for r in rows])
    dist = rows[-1]["x"] - rows[0]["x"]
    if dist < 10.0:
        return None
    return float(np.sum(np.abs(np.diff(d)) > SWITCH_M) / dist * 100.0)


def comfort_summary(evaluation: dict) -> dict:
    """``{"comfortable_share", "peak_abs_lat_accel_mps2"}``: :func:`~selfevo_lite.study.stats.mean_ci` of each
    over the evaluation's episodes."""
    recs = evaluation["episode_records"]
    return {k: mean_ci([r[k] for r in recs if r.get(k) is not None])
            for k in ("comfortable_share", "peak_abs_lat_accel_mps2")}


@dataclass(frozen=True)
class SawTooth:
    """The longitudinal acceleration a = Δv/T of traced episodes, sorted by the sim step's place k = 0 … K−1
    inside its decision (K sim steps per decision): ``by_phase`` the mean a (m/s²) per k, ``jump_mps3`` the
    mean |Δa|/T across a decision boundary (from the last step of one decision to the first of the next)
    and ``within_mps3`` inside a decision; ``phase_share`` the share of a's variance that the phase means
    explain (0: no pattern tied to the decision period, 1: a pure saw-tooth)."""

    by_phase: tuple[float, ...]
    jump_mps3: float
    within_mps3: float
    phase_share: float
    steps: int


def saw_tooth(traces: list[dict], decision_steps: int) -> SawTooth:
    """:class:`SawTooth` over the per-sim-step speeds of ``traces`` (``trace["sim"]["speed_mps"]``, the
    speed after each 0.1 s step, one decision every ``decision_steps`` steps); steps stopped at 0 m/s are
    left out."""
    a_all, k_all, jumps, within = [], [], [], []
    for t in traces:
        v = np.asarray(t["sim"]["speed_mps"], dtype=float)
        a = np.diff(v) / DT_S  # v[0] is the speed at reset, v[j] after sim step j: a[i] is sim step i+1's
        k = np.arange(len(a)) % decision_steps  # ... whose place in its decision is i mod K (0: the first)
        moving = v[1:] > 0.1
        a_all += list(a[moving])
        k_all += list(k[moving])
        da = np.abs(np.diff(a)) / DT_S
        kk = k[1:]
        ok = moving[1:] & moving[:-1]
        jumps += list(da[(kk == 0) & ok])
        within += list(da[(kk != 0) & ok])
    a_all, k_all = np.array(a_all), np.array(k_all)
    phase = tuple(float(a_all[k_all == k].mean()) if np.any(k_all == k) else float("nan")
                  for k in range(decision_steps))
    fitted = np.array([phase[k] for k in k_all])
    var = float(a_all.var()) if len(a_all) else float("nan")
    share = float(((fitted - a_all.mean()) ** 2).mean() / var) if var > 0 else float("nan")
    return SawTooth(phase, float(np.mean(jumps)) if jumps else float("nan"),
                    float(np.mean(within)) if within else float("nan"), share, len(a_all))


def eta_summary(evaluations: dict[str, dict], labels: dict[str, str] | None = None) -> dict | None:
    """``{"sample", "result"}`` of claim 10 (:func:`~selfevo_lite.study.claims.reproduction_claims`) from traced
    evaluations ``{method: evaluation JSON}``: per method with a lateral target, the traced episodes, the mean
    :func:`target_switches_per_100m` and the :func:`comfort_summary` share; None when none has one."""
    labels = labels or {}
    sizes, parts = [], []
    for m, ev in evaluations.items():
        sw = [v for v in (target_switches_per_100m(t) for t in ev.get("traces", [])) if v is not None]
        if not sw:
            continue
        name = labels.get(m, m)
        sizes.append(f"{name} {len(sw)}")
        cf = comfort_summary(ev)["comfortable_share"]
        parts.append(f"{name} {np.mean(sw):.2f} switches per 100 m, {100 * cf['mean']:.0f} % of steps comfortable")
    if not parts:
        return None
    return {"sample": "traced episodes: " + ", ".join(sizes), "result": "; ".join(parts)}
