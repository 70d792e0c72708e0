"""Step cost of ``selfevo_lite/MixedTraffic-v0`` against highway-env's ``highway-fast-v0`` (chapter 1).

Ours: the default config (IDM/MOBIL traffic, 3 crossing pedestrians, the full 259-d state with the
240-ray lidar). Reference: ``highway-fast-v0`` with a 240-cell ``LidarObservation``, continuous
actions, simulation and policy frequency 10 Hz (same 0.1 s step). Both are driven by the same seeded
random actions; only the time inside ``step`` is counted (resets excluded), interleaved in rounds so
that load on the shared CPUs hits both alike.

Ours is timed twice in the same rounds: with the traffic's neighbour queries answered from per-lane
orders built once per sim step (``fast_neighbours=True``, the default, :mod:`selfevo_lite.sim.traffic`)
and with highway-env's own scan per query (``fast_neighbours=False``); both give the same trajectories.

Prints JSON: ``ours_steps_per_s``, ``ours_scan_steps_per_s``, ``reference_steps_per_s``,
``fast_neighbours_speedup`` (time per step with the scan over time per step with the orders),
``cost_ratio`` and ``cost_ratio_scan`` (our time per step over the reference's; goal ≤ 1.25),
``traffic_ms_per_step`` and ``traffic_scan_ms_per_step`` (of that, the time in ``TrafficRoad.act``: the
traffic's decisions with their neighbour queries) and the settings. Usage: ``python bench/env_bench.py [--steps N] [--rounds R]``.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import gymnasium as gym
import highway_env  # noqa: F401  (registers highway-fast-v0)
import numpy as np

import selfevo_lite.sim.env  # noqa: F401  (registers selfevo_lite/MixedTraffic-v0)
from selfevo_lite.sim.traffic import TrafficRoad

ACT_S: dict[bool, float] = {True: 0.0, False: 0.0}
"""Seconds inside ``TrafficRoad.act`` (the traffic's IDM + MOBIL decisions) by ``fast_neighbours``."""
_ACT = TrafficRoad.act


def _timed_act(road: TrafficRoad) -> None:
    t0 = time.perf_counter()
    _ACT(road)
    ACT_S[road.fast_neighbours] += time.perf_counter() - t0


def _make():
    ours = gym.make("selfevo_lite/MixedTraffic-v0", config={"fast_neighbours": True})
    scan = gym.make("selfevo_lite/MixedTraffic-v0", config={"fast_neighbours": False})
    ref = gym.make(
        "highway-fast-v0",
        config={
            "observation": {"type": "LidarObservation", "cells": 240},
            "action": {"type": "ContinuousAction"},
            "simulation_frequency": 10,
            "policy_frequency": 10,
        },
    )
    return ours, scan, ref


def _time_steps(env, n: int, rng: np.random.Generator, seed: int) -> tuple[float, int]:
    total, done_steps = 0.0, 0
    env.reset(seed=seed)
    while done_steps < n:
        a = rng.uniform(-0.3, 0.3, size=2).astype(np.float32)
        a[0] += 0.1
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        total += time.perf_counter() - t0
        done_steps += 1
        if term or trunc:
            seed += 1
            env.reset(seed=seed)
    return total, done_steps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1500, help="steps per env in total (split into rounds)")
    ap.add_argument("--rounds", type=int, default=5)
    ns = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    TrafficRoad.act = _timed_act
    envs = dict(zip(("ours", "scan", "ref"), _make()))
    rngs = {k: np.random.default_rng(0) for k in envs}
    for k, env in envs.items():
        _time_steps(env, 50, rngs[k], 999)  # warm-up
    time_s = dict.fromkeys(envs, 0.0)
    steps = dict.fromkeys(envs, 0)
    per = max(1, ns.steps // ns.rounds)
    ACT_S[True] = ACT_S[False] = 0.0
    for r in range(ns.rounds):
        for k, env in envs.items():  # same seeds and actions for each env; interleaved so load hits all alike
            dt, n = _time_steps(env, per, rngs[k], 100 * r)
            time_s[k], steps[k] = time_s[k] + dt, steps[k] + n
    per_step = {k: time_s[k] / steps[k] for k in envs}
    print(json.dumps({
        "ours_steps_per_s": round(1.0 / per_step["ours"], 1),
        "ours_scan_steps_per_s": round(1.0 / per_step["scan"], 1),
        "reference_steps_per_s": round(1.0 / per_step["ref"], 1),
        "fast_neighbours_speedup": round(per_step["scan"] / per_step["ours"], 3),
        "cost_ratio": round(per_step["ours"] / per_step["ref"], 3),
        "cost_ratio_scan": round(per_step["scan"] / per_step["ref"], 3),
        "traffic_ms_per_step": round(1e3 * ACT_S[True] / steps["ours"], 3),
        "traffic_scan_ms_per_step": round(1e3 * ACT_S[False] / steps["scan"], 3),
        "steps_each": steps["ours"],
        "ours": "selfevo_lite/MixedTraffic-v0 default config, 259-d state (240-ray lidar), pedestrians; "
                "fast_neighbours True (ours) and False (ours_scan)",
        "reference": "highway-fast-v0, LidarObservation cells=240, ContinuousAction, 10 Hz sim and policy",
    }, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
