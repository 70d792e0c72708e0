"""Chapter 6's mechanism and η measurements on hand-built episode records and traces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from selfevo_lite.sim.env_config import EnvConfig
from selfevo_lite.study.consistency import n_by_context, saw_tooth, target_switches_per_100m
from selfevo_lite.study.mechanism import braking_speed_mps, close_step_outs, collision_by_speed


def test_the_braking_speed_of_the_calibrated_scenario():
    d_min = EnvConfig(pedestrian_close_share=0.3).close_step_out_min_m  # the cautious driver's 15 m
    v = braking_speed_mps(d_min, 5.0, 0.1)
    assert math.isclose(d_min, 15.0) and math.isclose(v * 0.1 + v * v / 10.0, d_min)
    assert 11.7 < v < 11.8 and braking_speed_mps(d_min, 5.0, 0.5) < v  # a slower reaction: a lower speed


def test_close_step_outs_are_binned_by_the_egos_speed():
    so = [{"speed_mps": 7.0, "gap_m": 20.0, "close": True, "hit": False},
          {"speed_mps": 15.0, "gap_m": 18.0, "close": True, "hit": True},
          {"speed_mps": 15.5, "gap_m": 16.0, "close": True, "hit": False},
          {"speed_mps": 15.0, "gap_m": -5.0, "close": True, "hit": False},  # behind the ego: not counted
          {"speed_mps": 15.0, "gap_m": 90.0, "close": False, "hit": False}]  # gated: not counted
    ev = {"method": "proposed", "episode_records": [{"seed": 1000, "train_seed": 0, "step_outs": so}]}
    close = close_step_outs(ev)
    assert len(close) == 3 and all(s["seed"] == 1000 for s in close)
    bins = {b.lo_mps: b for b in collision_by_speed(close, edges=(0.0, 8.0, 14.0, 16.0))}
    assert (bins[0.0].step_outs, bins[0.0].hits) == (1, 0) and bins[8.0].step_outs == 0
    assert (bins[14.0].step_outs, bins[14.0].hits, bins[14.0].share) == (2, 1, 0.5)
    assert math.isnan(bins[8.0].share) and bins[14.0].ci95[0] < 0.5 < bins[14.0].ci95[1]
    with pytest.raises(ValueError):
        close_step_outs({"method": "rl", "episode_records": [{"seed": 1}]})  # evaluated without step-outs


def _trace(d, x, n=None, ctx="free"):
    rows = [{"d_closest": di, "x": xi, "n": ni, "context": ctx} for di, xi, ni in zip(d, x, n or [2] * len(d))]
    return {"rows": rows}


def test_lateral_target_switches_and_the_grid_sizes():
    tr = _trace([0.0, 0.0, 4.0, 4.2, 8.0], [0.0, 25.0, 50.0, 75.0, 100.0], n=[1, 1, 2, 2, 3])
    assert target_switches_per_100m(tr) == pytest.approx(2.0)  # 0 → 4 and 4.2 → 8; 4 → 4.2 is no switch
    assert target_switches_per_100m(_trace([0.0, 4.0], [0.0, 5.0])) is None  # under 10 m
    assert target_switches_per_100m({"rows": [{"x": 0.0, "action_0": 1.0}]}) is None  # RL: no lateral target
    counts = n_by_context([tr, _trace([0.0], [0.0], n=[1], ctx="pedestrian")])
    assert counts["free"] == {1: 2, 2: 2, 3: 1} and counts["pedestrian"] == {1: 1}


def test_the_saw_tooth_is_the_part_of_the_acceleration_tied_to_the_decision_period():
    k = 5
    a_saw = np.tile([2.0, 1.0, 0.0, -1.0, -2.0], 20)  # per sim step, phase-locked to the decision
    v = 10.0 + np.concatenate([[0.0], np.cumsum(a_saw) * 0.1])
    s = saw_tooth([{"sim": {"speed_mps": list(v)}}], k)
    assert s.by_phase == pytest.approx((2.0, 1.0, 0.0, -1.0, -2.0))
    assert s.phase_share == pytest.approx(1.0) and s.jump_mps3 == pytest.approx(40.0)  # −2 → +2 in 0.1 s
    assert s.within_mps3 == pytest.approx(10.0)
    rng = np.random.default_rng(0)
    a_noise = rng.normal(0.0, 1.0, 1000)
    v = 10.0 + np.concatenate([[0.0], np.cumsum(a_noise) * 0.1])
    assert saw_tooth([{"sim": {"speed_mps": list(v)}}], k).phase_share < 0.02  # nothing tied to the period


def test_the_step_outs_split_at_the_braking_speed():
    from selfevo_lite.study.mechanism import split_at_speed

    so = [{"speed_mps": 7.0, "gap_m": 20.0, "close": True, "hit": False},
          {"speed_mps": 11.8, "gap_m": 18.0, "close": True, "hit": True},
          {"speed_mps": 15.5, "gap_m": 16.0, "close": True, "hit": False},
          {"speed_mps": 15.0, "gap_m": 90.0, "close": False, "hit": True}]  # not close: not counted
    sp = split_at_speed({"method": "proposed", "episode_records": [{"seed": 1, "step_outs": so}]}, 11.8)
    assert (sp.below, sp.below_hits, sp.above, sp.above_hits) == (1, 0, 2, 1)  # the speed itself counts above
    assert (sp.step_outs, sp.hits) == (3, 1)


def test_claim_10_summarises_the_traced_lateral_targets():
    from selfevo_lite.study.consistency import eta_summary

    ev = {"traces": [_trace([0.0, 4.0, 4.0, 0.0], [0.0, 50.0, 100.0, 200.0])],
          "episode_records": [{"comfortable_share": 0.5}, {"comfortable_share": 0.7}]}
    got = eta_summary({"proposed": ev, "rule": {"traces": [{"rows": [{"x": 0.0}]}], "episode_records": []}},
                      {"proposed": "Proposed"})
    assert got == {"sample": "traced episodes: Proposed 1",
                   "result": "Proposed 1.00 switches per 100 m, 60 % of steps comfortable"}
    assert eta_summary({"rule": {"traces": [], "episode_records": []}}) is None
