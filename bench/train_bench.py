"""Training speed of the learned methods: decisions per second with SAC learning on, and where a
decision's time goes (chapter 6).

Each method (``rl``, ``rl_rho``, ``proposed``) is trained by the book's own loop
(:class:`selfevo_lite.training.Trainer`, the book's config: nets, batch, RHO, ``decision_steps``)
from a fixed seed in a temporary folder, on one CPU core with one torch thread. Only
``learning_starts`` is lowered (SAC's update cost does not depend on how full the buffer is) and the
periodic evaluation and checkpoints are pushed out of the run, so the timed part is pure training:
after ``learning_starts`` random decisions and ``--warmup`` learning decisions, ``--decisions``
learning decisions are timed.

The parts are timed by wrapping methods here (the package carries no timing code); each part counts
its own time, without the parts it calls:

| key | what |
|---|---|
| ``sac_update`` | ``SAC.train``: one gradient step of actor, critics and entropy coefficient |
| ``traffic`` | ``TrafficRoad.act``: IDM + MOBIL decisions of the traffic (their neighbour queries) |
| ``sim`` | ``MixedTrafficEnv._advance`` (sim steps, collisions, reward, the 259-d observation) |
| ``bc`` | ``MixedPolicyWrapper.basic_action``: the basic model's ã |
| ``rho`` | ``RecedingHorizonOptimizer.solve`` / ``plan_still_safe``: the RHO |
| ``wrapper`` | ``MixedPolicyWrapper.step``: mixing, snapping, info |
| ``other`` | the rest of SB3's rollout step (actor sampling, replay buffer, episode resets, statistics) |

Prints JSON: per method ``decisions_per_s``, ``timed_decisions`` (at least ``--decisions``: the
book's loop stops at the first episode end after its total), ``sac_update_mean_ms`` (one SAC update,
ms) and ``split_ms`` (ms per decision); for proposed also ``outside_sac_ms`` (ms per decision not spent
in SAC updates) and ``sac_bound_fraction`` (its decisions/s × its mean SAC-update seconds: the share of
training time in SAC updates; a faster simulation can remove at most the rest).

Usage: ``python bench/train_bench.py [--quick] [--decisions N] [--methods rl,rl_rho,proposed] [--scan]``
(``--scan``: the env's ``fast_neighbours=False``, highway-env's own neighbour scan; SELFEVO_QUICK=1
is ``--quick``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import torch
from stable_baselines3 import SAC
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from selfevo_lite import paths, rho
from selfevo_lite.env import MixedTrafficEnv
from selfevo_lite.train_config import load_train_config
from selfevo_lite.training import Trainer
from selfevo_lite.mixing import MixedPolicyWrapper
from selfevo_lite.traffic import TrafficRoad

PARTS = ("sac_update", "traffic", "sim", "bc", "rho", "wrapper")
WRAPPED = (
    (SAC, "train", "sac_update"),
    (TrafficRoad, "act", "traffic"),
    (MixedTrafficEnv, "_advance", "sim"),
    (MixedPolicyWrapper, "basic_action", "bc"),
    (rho.RecedingHorizonOptimizer, "solve", "rho"),
    (rho.RecedingHorizonOptimizer, "plan_still_safe", "rho"),
    (MixedPolicyWrapper, "step", "wrapper"),
)


class PartTimer:
    """Own time (s) per part, inside the timed window only; nested parts are subtracted from their caller."""

    def __init__(self) -> None:
        self.on = False
        self.own = dict.fromkeys(PARTS, 0.0)
        self._stack: list[list[float]] = []  # [time spent in timed children]

    def wrap(self, fn, part: str):
        timer = self

        def timed(*args, **kwargs):
            timer._stack.append([0.0])
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = time.perf_counter() - t0
                children = timer._stack.pop()[0]
                if timer._stack:
                    timer._stack[-1][0] += dt
                if timer.on:
                    timer.own[part] += dt - children

        return timed


def bench_method(method: str, decisions: int, warmup: int, learning_starts: int, seed: int, scan: bool) -> dict:
    env = dict(load_train_config(method).env)
    if scan:
        env["fast_neighbours"] = False
    cfg = load_train_config(method, learning_starts=learning_starts, total_steps=learning_starts + warmup + decisions,
                            eval_every=10 ** 9, eval_episodes=1, checkpoint_every=10 ** 9, torch_threads=1, env=env)
    timer = PartTimer()
    start = learning_starts + warmup
    state = {"total": 0.0, "n": 0, "sac": 0}
    originals = [(cls, name, cls.__dict__[name]) for cls, name, _ in WRAPPED]
    orig_collect = OffPolicyAlgorithm.collect_rollouts

    def collect(model, *args, **kwargs):
        before = model.num_timesteps
        timer.on = before >= start
        t0 = time.perf_counter()
        out = orig_collect(model, *args, **kwargs)
        if timer.on:
            state["total"] += time.perf_counter() - t0
            state["n"] += model.num_timesteps - before
        return out

    try:
        for cls, name, part in WRAPPED:
            setattr(cls, name, timer.wrap(cls.__dict__[name], part))
        sac_train = SAC.train

        def train(model, *args, **kwargs):  # the loop's update after each decision: counted with it
            t0 = time.perf_counter()
            out = sac_train(model, *args, **kwargs)
            if timer.on:
                state["total"] += time.perf_counter() - t0
                state["sac"] += 1
            return out

        SAC.train = train
        OffPolicyAlgorithm.collect_rollouts = collect
        with tempfile.TemporaryDirectory() as tmp:
            Trainer(cfg, seed, run_dir=Path(tmp) / "run", ckpt_dir=Path(tmp) / "ckpt", record_manifest=False,
                    progress=False, command="bench/train_bench.py").run()
    finally:
        OffPolicyAlgorithm.collect_rollouts = orig_collect
        for cls, name, fn in originals:
            setattr(cls, name, fn)
    n = state["n"]
    split = {k: 1e3 * v / n for k, v in timer.own.items()}
    split["other"] = 1e3 * state["total"] / n - sum(split.values())
    return {"decisions_per_s": round(n / state["total"], 2), "timed_decisions": n,
            "sac_updates": int(state["sac"]), "ms_per_decision": round(1e3 * state["total"] / n, 2),
            "sac_update_mean_ms": round(1e3 * timer.own["sac_update"] / max(1, state["sac"]), 2),
            "split_ms": {k: round(v, 2) for k, v in split.items()}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a few dozen timed decisions (a smoke run)")
    ap.add_argument("--decisions", type=int, default=None, help="timed learning decisions per method (default "
                    "1500; quick 40)")
    ap.add_argument("--warmup", type=int, default=None, help="learning decisions before the timed part "
                    "(default 100; quick 10)")
    ap.add_argument("--learning-starts", type=int, default=None, help="random decisions before learning "
                    "(default 300; quick 64)")
    ap.add_argument("--methods", default="rl,rl_rho,proposed")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scan", action="store_true", help="fast_neighbours=False (highway-env's neighbour scan)")
    ap.add_argument("--no-pin", action="store_true", help="do not pin the process to one CPU core")
    ns = ap.parse_args(argv)
    quick = ns.quick or paths.quick()
    decisions = ns.decisions or (40 if quick else 1500)
    warmup = ns.warmup if ns.warmup is not None else (10 if quick else 100)
    starts = ns.learning_starts if ns.learning_starts is not None else (64 if quick else 300)
    methods = [m.strip() for m in ns.methods.split(",") if m.strip()]
    for m in methods:
        if m not in ("rl", "rl_rho", "proposed"):
            print(f"train_bench: --methods: {m!r} is not one of rl, rl_rho, proposed", file=sys.stderr)
            return 2
    if decisions < 1 or warmup < 0 or starts < 1:
        print("train_bench: --decisions and --learning-starts must be >= 1, --warmup >= 0", file=sys.stderr)
        return 2
    cpu = None
    if not ns.no_pin and hasattr(os, "sched_setaffinity"):
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
    torch.set_num_threads(1)
    res: dict = {"settings": {"decisions": decisions, "warmup": warmup, "learning_starts": starts, "seed": ns.seed,
                              "fast_neighbours": not ns.scan, "cpu": cpu, "torch_threads": 1,
                              "note": "book configs (nets, batch, RHO, decision_steps); learning_starts lowered, "
                                      "no periodic evaluation or checkpoint inside the run"}}
    for m in methods:
        res[m] = bench_method(m, decisions, warmup, starts, ns.seed, ns.scan)
        print(f"{m}: {res[m]['decisions_per_s']} decisions/s", file=sys.stderr)
    if "proposed" in res:
        p = res["proposed"]
        p["outside_sac_ms"] = round(p["ms_per_decision"] - p["split_ms"]["sac_update"], 2)
        p["sac_bound_fraction"] = round(p["decisions_per_s"] * p["sac_update_mean_ms"] / 1e3, 3)
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
