"""Timing of the receding horizon optimiser (chapter 5) on scenes recorded from the chapter-1 env.

1. **Record**: drive ``MixedTrafficEnv`` (random traffic density and pedestrians, static obstacles in
   some episodes, one seed per episode) with the RHO and a randomised target policy standing in for
   the SAC: every ~2 s a new lane (any lane, biased to the neighbours) and speed, d_f with noise snapped
   on the η grid with a random η ∈ [1, 12]. Each decision's (scene, v_f, δf_closest) is stored.
2. **Replay** the recorded sequence through a fresh optimiser built once (warm starts as in the loop):
   wall time of each ``solve`` call (set-up + solver + check), the solver call alone, its thread CPU
   time (robust to other jobs on the shared cores), iterations, converged and fallback shares.
3. **Rebuild**: the naive variant that constructs the NLP and IPOPT inside every solve, on an evenly
   spread subset of the scenes; ``speedup_vs_rebuild`` = its median over the built-once median on the
   same subset.
4. **Back-ends and IPOPT options** (``--variants``): the same replay for fatrop and for IPOPT with other
   warm starts / tolerances / the Gauss-Newton Hessian.
5. **Closed loop**: decisions per second of env + RHO on one thread (``gap_target`` driving).
6. **Stress**: half as many scenes recorded with purely random targets (``stress_random_targets``).

``python -m selfevo_lite rho-bench`` (:func:`cli_rho_bench`) runs :func:`run` and writes the JSON the
chapter reads, ``data/results/rho_bench.json`` (``n_scenes``, ``median_ms``, ``p99_ms``,
``converged_rate``, ``fallback_rate``, ``rebuild_median_ms``, ``speedup_vs_rebuild``,
``closed_loop_steps_per_s`` and more: ``*_cpu_ms``, ``solver_*``, ``iterations_*``, ``variants``,
``samples`` for the chapter's histogram, ``provenance``), with its line in data/MANIFEST. The shipped
file: ``python -m selfevo_lite rho-bench --scenes 1000 --variants --no-progress`` (``--scenes 200``
finishes in under a minute on two cores). ``bench/rho_bench.py`` runs the same timing and only prints it.

This module imports the chapter-1 env (to record scenes), so ``selfevo_lite.rho`` does not import it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from selfevo_lite import discretise, manifest, paths
from selfevo_lite.env import MixedTrafficEnv
from selfevo_lite.rho.closed_loop import drive, gap_target
from selfevo_lite.rho.optimizer import RecedingHorizonOptimizer

#: IPOPT / back-end variants replayed with ``--variants`` (name → RHOConfig overrides)
VARIANTS = {
    "ipopt_cold": {"warm_start": "none"},
    "ipopt_primal_dual": {"warm_start": "primal_dual"},
    "ipopt_ipopt_defaults": {"tol": 1e-8, "mu_init": 0.1},  # IPOPT's own tol and mu_init
    "ipopt_tol1e-6": {"tol": 1e-6},
    "ipopt_gauss_newton": {"hessian": "gauss_newton"},
    "ipopt_mu_adaptive": {"ipopt_options": {"mu_strategy": "adaptive"}},
    "ipopt_retry": {"retry": True},
    "fatrop": {"solver": "fatrop"},
}


def episode_config(rng: np.random.Generator) -> dict:
    """A random chapter-1 env config: traffic density, pedestrians, sometimes sudden ones and obstacles."""
    cfg = {
        "vehicles_count": int(rng.integers(6, 22)),
        "pedestrians_count": int(rng.integers(1, 7)),
        "pedestrian_start_window_s": (0.0, 20.0),
        "sudden_pedestrians": False,  # the training distribution: a careful driver can always stop
        "duration_s": 40.0,
        "ego_start_x_m": float(rng.uniform(20.0, 330.0)),
    }
    if rng.random() < 0.4:  # static boxes at least 50 m ahead of the start (never dropped onto the ego)
        cfg["obstacles"] = [{"x": float(rng.uniform(cfg["ego_start_x_m"] + 50.0, 420.0)),
                             "y": float(rng.choice([0.0, 4.0, 8.0])),
                             "length": float(rng.uniform(1.0, 4.0)), "width": float(rng.uniform(0.8, 2.0)),
                             "heading": float(rng.uniform(-0.5, 0.5))} for _ in range(int(rng.integers(1, 4)))]
    return cfg


class RandomTarget:
    """Stand-in for the SAC's target [v_f, δf_closest], held for 1–4 s, then drawn again.

    ``mix`` is the share of draws that follow :func:`selfevo_lite.gap_target` (the sensible lane and
    speed); the others pick a random lane (biased to the neighbours) and speed. d_f gets noise and is
    snapped on the η grid with a random η ∈ [ETA_MIN, ETA_MAX], as in the SAC wrapper.
    ``mix = 0.7``: the *policy-like* distribution of the headline numbers; ``mix = 0``: the *random*
    stress distribution (targets that often ask for conflicting or aggressive manoeuvres).
    """

    def __init__(self, rng: np.random.Generator, mix: float = 0.7):
        self.rng = rng
        self.mix = float(mix)
        self.current = None
        self.until = -1.0

    def __call__(self, scene):
        rng = self.rng
        if self.current is None or scene.time_s >= self.until or scene.time_s < self.until - 5.0:
            self.until = scene.time_s + float(rng.uniform(1.0, 4.0))
            eta = float(rng.uniform(discretise.ETA_MIN, discretise.ETA_MAX))
            if rng.random() < self.mix:
                self.current = ("gap", eta)
            else:
                centres = np.asarray(scene.lane_centers, dtype=float)
                cur = int(np.argmin(np.abs(centres - scene.ego.y)))
                lane = int(np.clip(cur + rng.choice([-1, 0, 1]), 0, len(centres) - 1)) if rng.random() < 0.8 \
                    else int(rng.integers(len(centres)))
                self.current = (float(rng.uniform(0.3, 1.0) * scene.v_max), float(centres[lane]), eta)
        if self.current[0] == "gap":
            v_f, d_f = gap_target(scene)
            eta = self.current[1]
        else:
            v_f, d_f, eta = self.current
        return v_f, discretise.snap_for_scene(scene, d_f + float(rng.normal(0, 0.5)), eta)


def record(n: int, seed: int, progress: bool = True, per_episode: int = 100, mix: float = 0.7):
    """(scenes, targets, crashes, episodes) from driving the env with the RHO and :class:`RandomTarget`.

    Episodes last at most ``per_episode`` decisions and start at a random x on the road, so that the
    scenes cover many traffic configurations."""
    rng = np.random.default_rng(seed)
    opt = RecedingHorizonOptimizer()
    scenes, targets = [], []
    crashes = episodes = 0
    bar = None
    if progress:
        bar = tqdm(total=n, desc="record scenes", leave=False, file=sys.stderr)
    ep = 0
    while len(scenes) < n:
        env = MixedTrafficEnv(episode_config(rng))
        env.reset(seed=seed + ep)
        opt.reset()
        target = RandomTarget(rng, mix)
        for _ in range(per_episode):
            if len(scenes) >= n:
                break
            sc = env.scene()
            v_f, d_f = target(sc)
            plan = opt.solve(sc, v_f, d_f)
            scenes.append(sc)
            targets.append((v_f, d_f))
            if bar:
                bar.update(1)
            _, _, term, trunc, info = env.step_controls(plan.controls[:1])
            if term or trunc:
                crashes += int(info["crashed"])
                break
        ep += 1
        env.close()
    episodes = ep
    if bar:
        bar.close()
    return scenes, targets, crashes, episodes


def replay(scenes, targets, cfg: dict | None = None, rebuild: bool = False, progress: bool = False) -> dict:
    """Solve the recorded sequence in order with one optimiser; per-scene timings and outcomes."""
    opt = RecedingHorizonOptimizer(cfg or {}, rebuild_every_solve=rebuild)
    out = {k: [] for k in ("wall_ms", "cpu_ms", "solver_ms", "iterations", "success", "fallback", "status", "safe")}
    prev_t = None
    it = zip(scenes, targets)
    if progress:
        it = tqdm(list(it), desc="replay" + (" (rebuild)" if rebuild else ""), leave=False, file=sys.stderr)
    for sc, (v_f, d_f) in it:
        if prev_t is not None and sc.time_s < prev_t:
            opt.reset()  # a new episode
        prev_t = sc.time_s
        c0 = time.thread_time()
        t0 = time.perf_counter()
        plan = opt.solve(sc, v_f, d_f)
        out["wall_ms"].append((time.perf_counter() - t0) * 1e3)
        out["cpu_ms"].append((time.thread_time() - c0) * 1e3)
        out["solver_ms"].append(plan.solver_time_ms)
        out["iterations"].append(plan.iterations)
        out["success"].append(plan.success)
        out["fallback"].append(plan.fallback)
        out["status"].append(plan.status)
        out["safe"].append(plan.safe)
    return {k: np.asarray(v) for k, v in out.items()} | {"build_ms": opt.build_time_ms}


def summary(r: dict) -> dict:
    w, c, s, it = r["wall_ms"], r["cpu_ms"], r["solver_ms"], r["iterations"]
    return {
        "n": int(len(w)),
        "median_ms": float(np.median(w)), "p99_ms": float(np.percentile(w, 99)), "max_ms": float(np.max(w)),
        "median_cpu_ms": float(np.median(c)), "p99_cpu_ms": float(np.percentile(c, 99)),
        "solver_median_ms": float(np.median(s)), "solver_p99_ms": float(np.percentile(s, 99)),
        "iterations_median": float(np.median(it)), "iterations_p99": float(np.percentile(it, 99)),
        "converged_rate": float(np.mean(r["success"])), "fallback_rate": float(np.mean(r["fallback"])),
        "fallback_shifted_rate": float(np.mean(r["status"] == "fallback_shifted")),
        "fallback_brake_rate": float(np.mean(r["status"] == "fallback_brake")),
        "unsafe_returned_rate": float(np.mean(~r["safe"])), "build_ms": float(r["build_ms"]),
    }


def closed_loop(steps: int, seed: int) -> dict:
    env = MixedTrafficEnv({})
    log = drive(env, gap_target, steps=steps, seed=seed)
    return {"closed_loop_steps_per_s": float(log["steps_per_s"]), "closed_loop_steps": int(len(log["x"])),
            "closed_loop_crashes": int(log["crashes"]), "closed_loop_episodes": int(log["episodes"]),
            "closed_loop_fallback_rate": float(np.mean(log["fallback"]))}


def run(n_scenes: int = 1000, seed: int = 0, n_rebuild: int = 100, variants: bool = False,
        closed_loop_steps: int = 400, progress: bool = True) -> dict:
    try:  # torch is heavy and not needed here: only pin its threads if it is installed
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass
    t_all = time.perf_counter()
    scenes, targets, crashes, episodes = record(n_scenes, seed, progress)
    main = replay(scenes, targets, progress=progress)
    res = {"n_scenes": len(scenes), "episodes": episodes, "recording_crashes": crashes}
    sm = summary(main)
    res.update({k: v for k, v in sm.items() if k != "n"})
    # naive rebuild on an evenly spread subset, against the built-once times on the same scenes
    idx = np.unique(np.linspace(0, len(scenes) - 1, min(n_rebuild, len(scenes))).astype(int))
    reb = replay([scenes[i] for i in idx], [targets[i] for i in idx], rebuild=True, progress=progress)
    cold = replay([scenes[i] for i in idx], [targets[i] for i in idx], progress=False)  # same subset, built once
    res["rebuild_n"] = int(len(idx))
    res["rebuild_median_ms"] = float(np.median(reb["wall_ms"]))
    res["rebuild_median_cpu_ms"] = float(np.median(reb["cpu_ms"]))
    res["subset_median_ms"] = float(np.median(cold["wall_ms"]))
    res["speedup_vs_rebuild"] = res["rebuild_median_ms"] / res["subset_median_ms"]
    res["speedup_vs_rebuild_cpu"] = res["rebuild_median_cpu_ms"] / float(np.median(cold["cpu_ms"]))
    res.update(closed_loop(closed_loop_steps, seed))
    # the random-target stress distribution (mix = 0), same env configs
    n_stress = max(1, n_scenes // 2)
    st_scenes, st_targets, st_crashes, st_eps = record(n_stress, seed + 10_000, progress, mix=0.0)
    stress = summary(replay(st_scenes, st_targets, progress=progress))
    stress.update(recording_crashes=st_crashes, episodes=st_eps)
    res["stress_random_targets"] = stress
    if variants:
        res["variants"] = {name: summary(replay(scenes, targets, cfg)) for name, cfg in VARIANTS.items()}
        res["variants"]["ipopt_default"] = sm
    res["samples"] = {"wall_ms": [round(float(x), 4) for x in main["wall_ms"]],
                      "iterations": [int(x) for x in main["iterations"]],
                      "status": [str(s) for s in main["status"]]}
    if variants:
        fat = replay(scenes, targets, VARIANTS["fatrop"])
        res["samples"]["fatrop_wall_ms"] = [round(float(x), 4) for x in fat["wall_ms"]]
    res["goals"] = {"median_ms<=2": res["median_ms"] <= 2.0, "p99_ms<=10": res["p99_ms"] <= 10.0,
                    "converged>=0.995": res["converged_rate"] >= 0.995, "speedup>=15": res["speedup_vs_rebuild"] >= 15,
                    "closed_loop>=100/s": res["closed_loop_steps_per_s"] >= 100}
    res["total_s"] = time.perf_counter() - t_all
    res["cpu_count"] = os.cpu_count()
    try:
        res["load_average_1min"] = os.getloadavg()[0]
    except OSError:  # pragma: no cover
        res["load_average_1min"] = None
    return res


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The timing options shared by ``rho-bench`` and ``bench/rho_bench.py``."""
    ap.add_argument("--scenes", type=int, default=1000, help="recorded decisions to replay (default 1000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rebuild", type=int, default=100, help="scenes for the naive rebuild comparison")
    ap.add_argument("--closed-loop-steps", type=int, default=400)
    ap.add_argument("--variants", action="store_true", help="also replay fatrop and other IPOPT options")
    ap.add_argument("--no-progress", action="store_true")


def run_from_args(ap: argparse.ArgumentParser, ns: argparse.Namespace) -> dict:
    """:func:`run` with the options of :func:`add_arguments` (counts < 1: a usage error, exit 2)."""
    if ns.scenes < 1 or ns.rebuild < 1 or ns.closed_loop_steps < 1:
        ap.error("--scenes, --rebuild and --closed-loop-steps must be >= 1")
    return run(ns.scenes, ns.seed, ns.rebuild, ns.variants, ns.closed_loop_steps, not ns.no_progress)


def short(res: dict) -> dict:
    """The headline numbers of a :func:`run` result (no samples, variants or provenance)."""
    out = {k: v for k, v in res.items() if k not in ("samples", "variants", "provenance", "stress_random_targets")}
    out["stress_random_targets"] = {k: res["stress_random_targets"][k] for k in
                                    ("n", "median_ms", "p99_ms", "converged_rate", "fallback_rate", "recording_crashes")}
    return out


def cli_rho_bench(argv: list[str]) -> int:
    """``python -m selfevo_lite rho-bench [...]``: time the RHO, write data/results/rho_bench.json + its MANIFEST line."""
    ap = argparse.ArgumentParser(prog="python -m selfevo_lite rho-bench", description=__doc__.split("\n\n")[0])
    add_arguments(ap)
    ap.add_argument("--out", default=str(paths.RESULTS / "rho_bench.json"),
                    help="where to write the JSON (default data/results/rho_bench.json; under data/ it is "
                         "also recorded in data/MANIFEST)")
    ns = ap.parse_args(argv)
    res = run_from_args(ap, ns)
    cmd = " ".join(["python -m selfevo_lite rho-bench", *argv])
    res["provenance"] = manifest.provenance(cmd, ns.seed)
    print(json.dumps(short(res), indent=2, sort_keys=True))
    out = Path(ns.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2, sort_keys=True) + "\n")
    if out.resolve().is_relative_to(paths.DATA.resolve()):
        manifest.record(out, cmd)
    return 0
