"""Training speed of the learned methods: decisions per second with SAC learning on, where a decision's
time goes, each :data:`~selfevo_lite.train_config.PRESETS` entry, and plain SB3 SAC on highway-env as a
reference (chapter 6).

Each method (``rl``, ``rl_rho``, ``proposed``) is trained with each preset (``default``, ``fast``) by the
book's own loop (:class:`selfevo_lite.train.training.Trainer`, the book's config: nets, batch, RHO,
``decision_steps``, then the preset) from a fixed seed in a temporary folder, on one CPU core with one
torch thread. Only ``learning_starts`` is lowered (SAC's update cost does not depend on how full the
buffer is) and the periodic evaluation and checkpoints are pushed out of the run, so the timed part is
pure training: after ``learning_starts`` random decisions and ``--warmup`` learning decisions, the
learning decisions are timed. The configurations are interleaved in ``--rounds`` rounds (alternating
order), each round timing its share of ``--decisions``, so load on a shared machine hits all alike.

**Reference**: SB3 SAC with the same SAC settings (proposed's default config: nets, batch, learning rate,
buffer, ``train_freq``/``gradient_steps``) on highway-env's ``highway-fast-v0`` with a 240-cell
``LidarObservation`` and ``ContinuousAction``, at the same 0.5 s decision period (simulation at 10 Hz,
policy at 2 Hz).

The parts are timed by wrapping methods here (the package carries no timing code); each part counts
its own time, without the parts it calls:

| key | what |
|---|---|
| ``sac_update`` | ``SAC.train``: gradient steps of actor, critics and entropy coefficient |
| ``traffic`` | ``TrafficRoad.act``: IDM + MOBIL decisions of the traffic (their neighbour queries) |
| ``sim`` | ``MixedTrafficEnv._advance`` (sim steps, collisions, reward, the 259-d observation) |
| ``bc`` | ``MixedPolicyWrapper.basic_action``: the basic model's ã |
| ``rho`` | ``RecedingHorizonOptimizer.solve`` / ``plan_still_safe``: the RHO |
| ``wrapper`` | ``MixedPolicyWrapper.step``: mixing, snapping, info |
| ``other`` | the rest of SB3's rollout step (actor sampling, replay buffer, episode resets, statistics; for the reference also highway-env's simulation and lidar) |

Prints JSON: per method and preset ``decisions_per_s``, ``timed_decisions``, ``sac_updates`` (gradient
steps), ``sac_update_mean_ms`` (one gradient step, ms) and ``split_ms`` (ms per decision); per method
``fast_speedup`` (fast over default decisions/s); ``reference`` likewise. Headline keys (proposed,
default preset): ``ours_decisions_per_s``, ``reference_decisions_per_s``, ``ratio`` (ours over the
reference), ``fast_preset_speedup`` (proposed's fast over default), ``split_ms``, ``outside_sac_ms`` (ms
per decision not spent in SAC updates), ``sac_bound_fraction`` (the share of training time in SAC updates;
a faster simulation can remove at most the rest), ``fast_neighbours_speedup`` (proposed with the traffic's
per-lane orders over highway-env's scan, ``fast_neighbours`` True vs False, same run), ``rho_fast_ms``
and ``rho_fast_speedup`` (proposed's fast preset with :data:`selfevo_lite.rho.FAST` on the RHO: RHO ms per
decision without / with it, decisions/s with over without), ``goals``
(:data:`GOALS`, each with its value and whether it is met) and ``estimates`` (hours of the book's
3 methods × 3 seeds × 200k sweep on 2 cores and of one 800k proposed run on one core, at these rates).

``--quick`` is a smoke run: a few decisions per configuration in 3 s episodes, no variants.

Usage: ``python bench/train_bench.py [--quick] [--decisions N] [--rounds R] [--methods rl,rl_rho,proposed]
[--scan] [--no-variants] [--out data/results/train_bench.json --force]`` (SELFEVO_QUICK=1 is ``--quick``;
``--scan``: ``fast_neighbours=False`` for every method; times are this process's CPU seconds unless ``--wall``). The JSON goes to stdout; a file is written only
with ``--out`` (whole, at the end), and a file under data/ (which needs ``--force`` to be replaced, refused
before anything is timed) gets its data/MANIFEST line.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import highway_env  # noqa: F401  (registers highway-fast-v0)
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from selfevo_lite import manifest, paths, rho
from selfevo_lite.config import UserError
from selfevo_lite.mixing import MixedPolicyWrapper
from selfevo_lite.sim.env import MixedTrafficEnv
from selfevo_lite.sim.env_config import SIM_FREQUENCY_HZ
from selfevo_lite.sim.traffic import TrafficRoad
from selfevo_lite.train.training import Trainer
from selfevo_lite.train_config import (BOOK_SEEDS, BOOK_STEPS, PAPER_STEPS, PRESETS, book_env_config,
                                       load_train_config)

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
METHODS = ("rl", "rl_rho", "proposed")
#: the reference: highway-env's fast highway with a lidar and continuous [accel, steer], one decision per 0.5 s
REFERENCE_ENV = "highway-fast-v0"
LIDAR_CELLS = 240
#: the clock of every timing here: this process's CPU seconds (its one thread), so that other jobs on a shared
#: machine slow the wall clock, not the measurement; ``--wall`` switches to wall seconds
CLOCK = time.process_time
QUICK_EPISODE_S = 3.0  # quick mode's episode time limit, s (the book's: 90 s)
GOALS = {"ratio": 2.0, "sac_bound_fraction": 0.85, "fast_preset_speedup": 3.0}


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
            t0 = CLOCK()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = CLOCK() - t0
                children = timer._stack.pop()[0]
                if timer._stack:
                    timer._stack[-1][0] += dt
                if timer.on:
                    timer.own[part] += dt - children

        return timed


@dataclass
class Tally:
    """Sums of one configuration over its timed windows: seconds, decisions, SAC updates, own seconds per part."""

    total_s: float = 0.0
    decisions: int = 0
    sac_updates: int = 0
    own_s: dict = field(default_factory=lambda: dict.fromkeys(PARTS, 0.0))

    def add(self, other: "Tally") -> None:
        self.total_s += other.total_s
        self.decisions += other.decisions
        self.sac_updates += other.sac_updates
        for k, v in other.own_s.items():
            self.own_s[k] += v

    def result(self) -> dict:
        n = self.decisions
        split = {k: 1e3 * v / n for k, v in self.own_s.items()}
        split["other"] = 1e3 * self.total_s / n - sum(split.values())
        return {"decisions_per_s": round(n / self.total_s, 2), "timed_decisions": n, "sac_updates": self.sac_updates,
                "ms_per_decision": round(1e3 * self.total_s / n, 2),
                "sac_update_mean_ms": round(1e3 * self.own_s["sac_update"] / max(1, self.sac_updates), 2),
                "split_ms": {k: round(v, 2) for k, v in split.items()}}


def timed_learning(start: int, run) -> Tally:
    """Run ``run()`` (an SB3 SAC learning loop) with the parts wrapped; time every decision from ``start`` on."""
    timer = PartTimer()
    tally = Tally()
    originals = [(cls, name, cls.__dict__[name]) for cls, name, _ in WRAPPED]
    orig_collect = OffPolicyAlgorithm.collect_rollouts

    def collect(model, *args, **kwargs):
        before = model.num_timesteps
        timer.on = before >= start
        t0 = CLOCK()
        out = orig_collect(model, *args, **kwargs)
        if timer.on:
            tally.total_s += CLOCK() - t0
            tally.decisions += model.num_timesteps - before
        return out

    try:
        for cls, name, part in WRAPPED:
            setattr(cls, name, timer.wrap(cls.__dict__[name], part))
        sac_train = SAC.train

        def train(model, *args, **kwargs):  # the loop's update after each rollout: counted with it
            t0 = CLOCK()
            out = sac_train(model, *args, **kwargs)
            if timer.on:
                tally.total_s += CLOCK() - t0
                tally.sac_updates += int(kwargs.get("gradient_steps", args[0] if args else 1))
            return out

        SAC.train = train
        OffPolicyAlgorithm.collect_rollouts = collect
        run()
    finally:
        OffPolicyAlgorithm.collect_rollouts = orig_collect
        for cls, name, fn in originals:
            setattr(cls, name, fn)
    tally.own_s = dict(timer.own)
    return tally


def bench_method(method: str, preset: str, decisions: int, warmup: int, learning_starts: int, seed: int,
                 scan: bool, rho_fast: bool = False, episode_s: float | None = None) -> Tally:
    """Train ``method`` with ``preset`` through the book's Trainer; the tally of its timed decisions
    (``scan``: highway-env's neighbour scan; ``rho_fast``: :data:`selfevo_lite.rho.FAST` on the RHO;
    ``episode_s``: a shorter episode time limit, s, so that a smoke run's loop stops soon after its total)."""
    base = load_train_config(method, preset=preset)
    env = dict(base.env)
    if scan:
        env["fast_neighbours"] = False
    if episode_s is not None:
        env["duration_s"] = episode_s
    extra = {"rho": {**base.rho, **rho.FAST}} if rho_fast else {}
    cfg = load_train_config(method, preset=preset, **extra, learning_starts=learning_starts,
                            total_steps=learning_starts + warmup + decisions, eval_every=10 ** 9, eval_episodes=1,
                            checkpoint_every=10 ** 9, torch_threads=1, env=env)
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(cfg, seed, run_dir=Path(tmp) / "run", ckpt_dir=Path(tmp) / "ckpt", record_manifest=False,
                          progress=False, command="bench/train_bench.py")
        return timed_learning(learning_starts + warmup, trainer.run)


def reference_env() -> gym.Env:
    """highway-env's ``highway-fast-v0`` with a 240-cell lidar and continuous [accel, steer], decided every
    0.5 s (simulation at the book's 10 Hz, policy at 2 Hz)."""
    return gym.make(REFERENCE_ENV, config={
        "observation": {"type": "LidarObservation", "cells": LIDAR_CELLS},
        "action": {"type": "ContinuousAction"},
        "simulation_frequency": SIM_FREQUENCY_HZ,
        "policy_frequency": SIM_FREQUENCY_HZ // book_env_config()["decision_steps"]})


def bench_reference(decisions: int, warmup: int, learning_starts: int, seed: int) -> Tally:
    """Plain SB3 SAC with the book's SAC settings (proposed's default config) on :func:`reference_env`."""
    c = load_train_config("proposed")
    env = reference_env()
    model = SAC("MlpPolicy", env, learning_rate=c.learning_rate, buffer_size=c.buffer_size,
                learning_starts=learning_starts, batch_size=c.batch_size, tau=c.tau, gamma=c.gamma,
                train_freq=c.train_freq, gradient_steps=c.gradient_steps, ent_coef=c.ent_coef,
                policy_kwargs={"net_arch": list(c.net_arch)}, seed=seed, device="cpu", verbose=0)
    try:
        return timed_learning(learning_starts + warmup,
                              lambda: model.learn(learning_starts + warmup + decisions, progress_bar=False))
    finally:
        env.close()


def configurations(methods: list[str], scan: bool, variants: bool) -> list[tuple[str, str, bool, bool]]:
    """(name, preset, scan, rho_fast) of every timed configuration: each method × preset; with ``variants``
    proposed with highway-env's neighbour scan (default preset) and with :data:`selfevo_lite.rho.FAST` (fast
    preset); and the reference (name ``reference``)."""
    out = [(m, p, scan, False) for m in methods for p in PRESETS]
    if variants and "proposed" in methods:
        if not scan:
            out.append(("proposed", "default", True, False))
        out.append(("proposed", "fast", scan, True))
    return out + [("reference", "default", False, False)]


def key(name: str, preset: str, scan: bool, rho_fast: bool) -> str:
    """``reference``, or ``method/preset`` with ``_scan`` / ``_rho_fast`` for the variants."""
    if name == "reference":
        return name
    return f"{name}/{preset}" + ("_scan" if scan else "") + ("_rho_fast" if rho_fast else "")


def summarise(res: dict, tallies: dict[str, Tally], methods: list[str]) -> None:
    """Fill ``res`` with per-configuration results and the headline keys, the goals and the run estimates."""
    for k, t in tallies.items():
        if k == "reference":
            res["reference"] = t.result()
            continue
        name, variant = k.split("/")
        res.setdefault(name, {})[variant] = t.result()
    for m in methods:
        d, f = res[m]["default"], res[m]["fast"]
        res[m]["fast_speedup"] = round(f["decisions_per_s"] / d["decisions_per_s"], 3)
    if "proposed" not in res:
        return
    p = res["proposed"]["default"]
    p["outside_sac_ms"] = round(p["ms_per_decision"] - p["split_ms"]["sac_update"], 2)
    # the share of training time in SAC updates: updates per second × seconds per update
    p["sac_bound_fraction"] = round(p["decisions_per_s"] * (p["sac_updates"] / p["timed_decisions"])
                                    * p["sac_update_mean_ms"] / 1e3, 3)
    res["ours_decisions_per_s"] = p["decisions_per_s"]
    res["reference_decisions_per_s"] = res["reference"]["decisions_per_s"]
    res["ratio"] = round(res["ours_decisions_per_s"] / res["reference_decisions_per_s"], 3)
    res["fast_preset_speedup"] = res["proposed"]["fast_speedup"]
    res["outside_sac_ms"] = p["outside_sac_ms"]
    res["sac_bound_fraction"] = p["sac_bound_fraction"]
    res["split_ms"] = p["split_ms"]
    if "default_scan" in res["proposed"]:
        s = res["proposed"]["default_scan"]
        res["scan_traffic_ms"] = s["split_ms"]["traffic"]
        res["fast_neighbours_speedup"] = round(p["decisions_per_s"] / s["decisions_per_s"], 3)
    if "fast_rho_fast" in res["proposed"]:
        f, fr = res["proposed"]["fast"], res["proposed"]["fast_rho_fast"]
        res["rho_fast_ms"] = {"default": f["split_ms"]["rho"], "fast": fr["split_ms"]["rho"]}
        res["rho_fast_speedup"] = round(fr["decisions_per_s"] / f["decisions_per_s"], 3)
    res["goals"] = {k: {"goal": g, "value": res[k], "met": bool(res[k] >= g)} for k, g in GOALS.items()}
    # wall time of the book's runs at these rates (one run per core; each method's decisions/s)
    est = {}
    for preset in PRESETS:
        rates = {m: res[m][preset]["decisions_per_s"] for m in methods}
        book_h = sum(BOOK_STEPS * len(BOOK_SEEDS) / r for r in rates.values()) / 3600
        est[preset] = {"book_sweep_2_cores_h": round(book_h / 2, 1), "methods": len(rates), "seeds": len(BOOK_SEEDS),
                       "steps": BOOK_STEPS, "proposed_800k_1_core_h": round(PAPER_STEPS / rates["proposed"] / 3600, 1)}
    res["estimates"] = est


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a few timed decisions per configuration (a smoke run)")
    ap.add_argument("--decisions", type=int, default=None, help="timed learning decisions per configuration, split "
                    "over the rounds (default 1500; quick 12)")
    ap.add_argument("--rounds", type=int, default=None, help="interleaved rounds over the configurations (default 2; "
                    "quick 1): load on a shared machine hits every configuration alike")
    ap.add_argument("--warmup", type=int, default=None, help="learning decisions before each timed window "
                    "(default 100; quick 4)")
    ap.add_argument("--learning-starts", type=int, default=None, help="random decisions before learning "
                    "(default 300; quick 32)")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scan", action="store_true", help="fast_neighbours=False (highway-env's neighbour scan) for "
                    "every method")
    ap.add_argument("--no-variants", action="store_true", help="do not also time proposed with the scan "
                    "(default preset) and with rho.FAST (fast preset)")
    ap.add_argument("--wall", action="store_true", help="time in wall seconds instead of this process's CPU seconds")
    ap.add_argument("--no-pin", action="store_true", help="do not pin the process to one CPU core")
    ap.add_argument("--out", default=None, help="also write the JSON here; a file under data/ gets its "
                    "data/MANIFEST line")
    ap.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    ns = ap.parse_args(argv)
    quick = ns.quick or paths.quick()
    decisions = ns.decisions or (12 if quick else 1500)
    rounds = ns.rounds or (1 if quick else 2)
    warmup = ns.warmup if ns.warmup is not None else (4 if quick else 100)
    starts = ns.learning_starts if ns.learning_starts is not None else (32 if quick else 300)
    methods = [m.strip() for m in ns.methods.split(",") if m.strip()]
    for m in methods:
        if m not in METHODS:
            print(f"error: --methods: {m!r} is not one of {', '.join(METHODS)}", file=sys.stderr)
            return 2
    if decisions < rounds or rounds < 1 or warmup < 0 or starts < 1:
        print("error: --rounds and --learning-starts must be >= 1, --decisions >= --rounds, --warmup >= 0",
              file=sys.stderr)
        return 2
    if ns.out:
        try:
            manifest.refuse_unforced(ns.out, ns.force, "--out", "e.g. --out runs_local/train_bench.json")
        except UserError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    cpu = None
    if not ns.no_pin and hasattr(os, "sched_setaffinity"):
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
    torch.set_num_threads(1)
    global CLOCK
    if ns.wall:
        CLOCK = time.perf_counter
    episode_s = QUICK_EPISODE_S if quick else None
    confs = configurations(methods, ns.scan, not ns.no_variants and not quick)
    res: dict = {"settings": {"decisions": decisions, "rounds": rounds, "warmup": warmup, "learning_starts": starts,
                              "seed": ns.seed, "episode_s": episode_s, "fast_neighbours": not ns.scan, "cpu": cpu, "torch_threads": 1,
                              "clock": "wall s" if ns.wall else "process CPU s",
                              "presets": {k: v for k, v in PRESETS.items()},
                              "reference": {"env": REFERENCE_ENV, "lidar_cells": LIDAR_CELLS,
                                            "action": "ContinuousAction", "decision_s": 0.5},
                              "note": "book configs (nets, batch, RHO, decision_steps) with each preset; "
                                      "learning_starts lowered, no periodic evaluation or checkpoint inside the "
                                      "run; configurations interleaved in rounds"}}
    tallies = {key(*c): Tally() for c in confs}
    t_start = time.perf_counter()
    for r in range(rounds):
        n = decisions // rounds + (1 if r < decisions % rounds else 0)
        for name, preset, scan, rho_fast in (confs if r % 2 == 0 else confs[::-1]):
            if name == "reference":
                t = bench_reference(n, warmup, starts, ns.seed + r)
            else:
                t = bench_method(name, preset, n, warmup, starts, ns.seed + r, scan, rho_fast, episode_s)
            k = key(name, preset, scan, rho_fast)
            tallies[k].add(t)
            print(f"round {r + 1}/{rounds} {k}: {t.decisions / t.total_s:.1f} decisions/s",
                  file=sys.stderr, flush=True)
    res["settings"]["total_s"] = round(time.perf_counter() - t_start, 1)
    res["provenance"] = manifest.provenance("python bench/train_bench.py " + " ".join(
        argv if argv is not None else sys.argv[1:]), ns.seed)
    summarise(res, tallies, methods)
    text = json.dumps(res, indent=1)
    print(text)
    if ns.out:
        out = Path(ns.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        manifest.write_atomic(out, (text + "\n").encode())
        manifest.record_if_shipped(out, "python bench/train_bench.py " + " ".join(
            argv if argv is not None else sys.argv[1:]))
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except KeyboardInterrupt:  # nothing half-written: --out is written whole at the end or not at all
        print("\ninterrupted: bench/train_bench.py stopped; nothing was written", file=sys.stderr)
        raise SystemExit(130)
