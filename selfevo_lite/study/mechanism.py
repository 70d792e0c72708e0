"""Chapter 6: why the fast methods collide — P(collision | the ego's speed at the moment a pedestrian steps out).

Every evaluation episode records each pedestrian who stepped out (:func:`~selfevo_lite.study.evaluation.step_out_records`:
the ego's speed and front gap at that moment, whether she was a close step-out, whether the ego hit her).
A close step-out comes no nearer than d_min, the stopping distance of the cautious driver at v_c
(:attr:`~selfevo_lite.sim.env_config.EnvConfig.close_step_out_min_m`), so below v_c every one leaves room to
stop; the RHO brakes at ``decel_max_mps2`` after one 0.1 s re-check, which stops within d_min from up to
:func:`braking_speed_mps`.

| name | what |
|---|---|
| :func:`close_step_outs` | the close step-outs ahead of the ego in an evaluation's episodes |
| :class:`SpeedBin`, :func:`collision_by_speed` | the share of them that ended in a collision, per band of ego speed, with Wilson intervals |
| :class:`SpeedSplit`, :func:`split_at_speed` | the close step-outs and collisions below and at or above one speed (the braking speed) |
| :func:`braking_speed_mps` | the fastest ego speed from which the RHO's emergency brake stops within d_min |
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from selfevo_lite.kinematics import DT_S
from selfevo_lite.study.stats import wilson

#: the bands of ego speed (m/s) of :func:`collision_by_speed`
SPEED_EDGES_MPS = (0.0, 4.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.5)


def close_step_outs(evaluation: dict) -> list[dict]:
    """Every close step-out ahead of the ego (gap > 0 m) in ``evaluation``'s episode records, each
    ``{"speed_mps", "gap_m", "hit", "seed", "train_seed"}``. Raises ValueError for an evaluation run before
    episodes recorded their step-outs."""
    recs = evaluation["episode_records"]
    if recs and "step_outs" not in recs[0]:
        raise ValueError(f"{evaluation.get('method')}: its episodes do not record their step-outs; evaluate again")
    return [{**s, "seed": r["seed"], "train_seed": r.get("train_seed")}
            for r in recs for s in r["step_outs"] if s["close"] and s["gap_m"] > 0]


@dataclass(frozen=True)
class SpeedBin:
    """Close step-outs with the ego's speed in [lo_mps, hi_mps): how many, how many it hit, the share hit
    and its Wilson 95 % interval."""

    lo_mps: float
    hi_mps: float
    step_outs: int
    hits: int

    @property
    def share(self) -> float:
        return self.hits / self.step_outs if self.step_outs else math.nan

    @property
    def ci95(self) -> list:
        return wilson(self.hits, self.step_outs)


def collision_by_speed(step_outs: list[dict], edges: tuple = SPEED_EDGES_MPS) -> list[SpeedBin]:
    """:class:`SpeedBin` per band of ``edges`` (m/s) over ``step_outs`` (:func:`close_step_outs`)."""
    out = []
    for lo, hi in zip(edges, edges[1:]):
        inside = [s for s in step_outs if lo <= s["speed_mps"] < hi]
        out.append(SpeedBin(lo, hi, len(inside), sum(bool(s["hit"]) for s in inside)))
    return out


def braking_speed_mps(d_min_m: float, decel_mps2: float, reaction_s: float = DT_S) -> float:
    """The fastest speed v (m/s) with v·t_r + v²/(2b) ≤ d_min: from it a brake of ``decel_mps2`` after
    ``reaction_s`` (one 0.1 s re-check of the RHO) stops within ``d_min_m`` (m)."""
    b, t = decel_mps2, reaction_s
    return -b * t + math.sqrt((b * t) ** 2 + 2 * b * d_min_m)


@dataclass(frozen=True)
class SpeedSplit:
    """An evaluation's close step-outs split at ``speed_mps`` (m/s): how many came with the ego below it
    and how many of those it hit, and the same at or above it."""

    speed_mps: float
    below: int
    below_hits: int
    above: int
    above_hits: int

    @property
    def step_outs(self) -> int:
        return self.below + self.above

    @property
    def hits(self) -> int:
        return self.below_hits + self.above_hits


def split_at_speed(evaluation: dict, speed_mps: float) -> SpeedSplit:
    """:class:`SpeedSplit` of ``evaluation``'s close step-outs (:func:`close_step_outs`) at ``speed_mps``."""
    so = close_step_outs(evaluation)
    slow = [s for s in so if s["speed_mps"] < speed_mps]
    fast = [s for s in so if s["speed_mps"] >= speed_mps]
    return SpeedSplit(speed_mps, len(slow), sum(bool(s["hit"]) for s in slow),
                      len(fast), sum(bool(s["hit"]) for s in fast))
