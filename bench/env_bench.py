"""Step cost of ``selfevo_lite/MixedTraffic-v0`` against highway-env's ``highway-fast-v0`` (chapter 1).

Ours: the default config (IDM/MOBIL traffic, 3 crossing pedestrians, the full 259-d state with the
240-ray lidar). Reference: ``highway-fast-v0`` with a 240-cell ``LidarObservation``, continuous
actions, simulation and policy frequency 10 Hz (same 0.1 s step). Both are driven by the same seeded
random actions; only the time inside ``step`` is counted (resets excluded), interleaved in rounds so
that load on the shared CPUs hits both alike.

Prints JSON: ``ours_steps_per_s``, ``reference_steps_per_s``, ``cost_ratio`` (our time per step over the
reference's; goal ≤ 1.25) and the settings. Usage: ``python bench/env_bench.py [--steps N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _make():
    import gymnasium as gym
    import highway_env  # noqa: F401

    import selfevo_lite.env  # noqa: F401  (registers selfevo_lite/MixedTraffic-v0)

    ours = gym.make("selfevo_lite/MixedTraffic-v0")
    ref = gym.make(
        "highway-fast-v0",
        config={
            "observation": {"type": "LidarObservation", "cells": 240},
            "action": {"type": "ContinuousAction"},
            "simulation_frequency": 10,
            "policy_frequency": 10,
        },
    )
    return ours, ref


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
    ours, ref = _make()
    rng_o, rng_r = np.random.default_rng(0), np.random.default_rng(0)
    _time_steps(ours, 50, rng_o, 999)  # warm-up
    _time_steps(ref, 50, rng_r, 999)
    t_o = t_r = 0.0
    n_o = n_r = 0
    per = max(1, ns.steps // ns.rounds)
    for k in range(ns.rounds):
        dt, n = _time_steps(ours, per, rng_o, 100 * k)
        t_o, n_o = t_o + dt, n_o + n
        dt, n = _time_steps(ref, per, rng_r, 100 * k)
        t_r, n_r = t_r + dt, n_r + n
    ours_sps, ref_sps = n_o / t_o, n_r / t_r
    print(json.dumps({
        "ours_steps_per_s": round(ours_sps, 1),
        "reference_steps_per_s": round(ref_sps, 1),
        "cost_ratio": round((t_o / n_o) / (t_r / n_r), 3),
        "steps_each": n_o,
        "ours": "selfevo_lite/MixedTraffic-v0 default config, 259-d state (240-ray lidar), pedestrians",
        "reference": "highway-fast-v0, LidarObservation cells=240, ContinuousAction, 10 Hz sim and policy",
    }, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
