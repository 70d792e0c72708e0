"""Timing of the receding horizon optimiser (chapter 5) on scenes recorded from the chapter-1 env.

Every number is measured for three configurations in the same run: the default :class:`RHOConfig` (reachable
pedestrian sets, the verified emergency brake; top-level keys), :data:`~selfevo_lite.rho.config.CONSTANT_VELOCITY`
(the RHO the shipped policies were trained with; the ``previous_default`` block, with the default's medians
over its own as ``median_over_previous``) and :data:`~selfevo_lite.rho.config.FAST` (soft rows with
exact L1 slacks, IPOPT's adaptive barrier; the ``fast`` block). The machine is shared and absolute times drift,
so the goals (:data:`GOALS`) are ratios measured in one run.

1. **Record**: drive ``MixedTrafficEnv`` (random traffic density and pedestrians, static obstacles in
   some episodes, one seed per episode) with the RHO and a randomised target policy standing in for
   the SAC: every ~2 s a new lane (any lane, biased to the neighbours) and speed, d_f with noise snapped
   on the η grid with a random η ∈ [1, 12]. Each decision's (scene, v_f, δf_closest) is stored.
2. **Replay** the recorded sequence through a fresh optimiser built once (warm starts as in the loop):
   wall time of each ``solve`` call (set-up + solver + check), the solver call alone, its thread CPU
   time (robust to other jobs on the shared cores), iterations, ``p99_over_median``, the share of decisions
   whose requested target was solved (``converged_rate``), the share of solver calls that converged
   (``solver_converged_rate``; the pre-check sends hopeless targets on without a call, ``precheck_rate``),
   fallback shares, and ``unsafe_returned_rate``: returned plans (any status) whose controls, re-simulated,
   break a clearance to a constant-velocity prediction, the road band or the heading bound
   (:func:`returned_plan_safe`, independent of the solver's status).
3. **Rebuild and Opti** (:func:`paired`), on an evenly spread subset of the scenes, scene by scene in turn:
   the naive variant that constructs the NLP and its solver inside every solve, and the same NLP written
   with CasADi's ``Opti`` stack and solved by IPOPT without ``expand`` (:class:`~selfevo_lite.rho.opti.OptiSolver`,
   the pattern of safe-control-gym's MPC); ``speedup_vs_rebuild`` / ``speedup_vs_opti`` = their medians
   over the built-once median on the same scenes.
4. **Back-ends and IPOPT options** (``--variants``): the same replay for fatrop and for IPOPT with other
   warm starts / tolerances / the Gauss-Newton Hessian, and the soft rows with other solvers.
5. **Closed loop**: decisions per second of env + RHO on one thread (``gap_target`` driving).
6. **Stress**: half as many scenes recorded with purely random targets (``stress_random_targets``).

``python -m selfevo_lite rho-bench`` (:func:`cli_rho_bench`) runs :func:`run` and writes the JSON the
chapter reads, ``data/results/rho_bench.json`` (``n_scenes``, ``median_ms``, ``p99_ms``,
``converged_rate``, ``fallback_rate``, ``rebuild_median_ms``, ``speedup_vs_rebuild``, ``speedup_vs_opti``,
``p99_over_median``, ``unsafe_returned_rate``, ``closed_loop_steps_per_s`` and more: ``*_cpu_ms``,
``solver_*``, ``iterations_*``, ``fast``, ``goals``, ``variants``, ``samples`` for the chapter's histogram,
``provenance``), with its line in data/MANIFEST. The shipped file: ``python -m selfevo_lite rho-bench
--scenes 1000 --variants --no-progress`` (``--scenes 200`` finishes in under a minute on two cores).
``bench/rho_bench.py`` runs the same timing and only prints it.

This module imports the chapter-1 env (to record scenes), so it lives beside :mod:`selfevo_lite.rho`, not in it:
nothing under ``selfevo_lite/rho/`` imports the env.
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
from selfevo_lite.config import ArgumentParser, output_file
from selfevo_lite.kinematics import bicycle_rollout
from selfevo_lite.rho.closed_loop import drive, gap_target
from selfevo_lite.rho.config import CONSTANT_VELOCITY, FAST, RHOConfig
from selfevo_lite.rho.optimizer import RecedingHorizonOptimizer
from selfevo_lite.rho.predict import check_plan, predict_for, road_band
from selfevo_lite.sim.env import MixedTrafficEnv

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
    "soft_ipopt_monotone": {"soft_constraints": True},  # FAST without the adaptive barrier update
    "soft_fatrop": {"soft_constraints": True, "solver": "fatrop"},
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


def returned_plan_safe(plan, scene, cfg: RHOConfig) -> bool:
    """The independent check of a returned plan, whatever its status: its controls re-simulated from the ego
    now keep the clearances to every participant's prediction under ``cfg`` (:func:`predict_for`: with
    ``pedestrian_prediction='reachable'`` the pedestrians' reachable sets), the road band and the heading
    bound, within 1 mm / 1e-6 rad."""
    ego = scene.ego
    sim = bicycle_rollout([ego.x, ego.y, ego.heading], np.asarray(plan.controls, dtype=float), cfg.dt_s,
                          cfg.wheelbase_m)
    ok, _ = check_plan(sim, scene, predict_for(scene, cfg), cfg.margin_lon_m - 1e-3, cfg.margin_lat_m - 1e-3)
    lo, hi = road_band(scene, cfg.margin_road_m)
    return bool(ok and np.all(sim[1:, 1] >= lo - 1e-3) and np.all(sim[1:, 1] <= hi + 1e-3)
                and np.all(np.abs(sim[1:, 2]) <= cfg.heading_max_rad + 1e-6))


def replay(scenes, targets, cfg: dict | None = None, rebuild: bool = False, progress: bool = False,
           opti: bool = False) -> dict:
    """Solve the recorded sequence in order with one optimiser; per-scene timings and outcomes.

    ``rebuild``: the NLP is built again inside every solve; ``opti``: the same NLP through the Opti stack
    (:class:`~selfevo_lite.rho.opti.OptiSolver`, IPOPT, no expand)."""
    opt = RecedingHorizonOptimizer(cfg or {}, rebuild_every_solve=rebuild, opti=opti)
    out = {k: [] for k in ("wall_ms", "cpu_ms", "solver_ms", "iterations", "success", "fallback", "status", "safe",
                           "checked_safe", "solver_calls", "solver_converged")}
    prev_t = None
    it = zip(scenes, targets)
    if progress:
        it = tqdm(list(it), desc="replay" + (" (rebuild)" if rebuild else " (opti)" if opti else ""), leave=False,
                  file=sys.stderr)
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
        out["checked_safe"].append(returned_plan_safe(plan, sc, opt.cfg))
        out["solver_calls"].append(plan.solver_calls)
        out["solver_converged"].append(plan.solver_converged)
    return {k: np.asarray(v) for k, v in out.items()} | {"build_ms": opt.build_time_ms}


def paired(scenes, targets, cfg: dict, progress: bool = False) -> dict:
    """Built once, rebuilt every solve and through Opti, scene by scene in turn (so that a drift of the machine's
    speed hits all three alike): wall and CPU ms per scene of each, and the medians' ratios."""
    opts = {"once": RecedingHorizonOptimizer(cfg), "rebuild": RecedingHorizonOptimizer(cfg, rebuild_every_solve=True),
            "opti": RecedingHorizonOptimizer(dict(cfg, solver="ipopt"), opti=True)}
    wall = {k: [] for k in opts}
    cpu = {k: [] for k in opts}
    it = zip(scenes, targets)
    if progress:
        it = tqdm(list(it), desc="rebuild / opti", leave=False, file=sys.stderr)
    for sc, (v_f, d_f) in it:
        for k, o in opts.items():
            o.reset()  # the subset's scenes are far apart: every variant starts cold
            c0 = time.thread_time()
            t0 = time.perf_counter()
            o.solve(sc, v_f, d_f)
            wall[k].append((time.perf_counter() - t0) * 1e3)
            cpu[k].append((time.thread_time() - c0) * 1e3)
    med = {k: float(np.median(v)) for k, v in wall.items()}
    med_cpu = {k: float(np.median(v)) for k, v in cpu.items()}
    return {"n": len(wall["once"]), "subset_median_ms": med["once"], "rebuild_median_ms": med["rebuild"],
            "opti_median_ms": med["opti"], "rebuild_median_cpu_ms": med_cpu["rebuild"],
            "opti_median_cpu_ms": med_cpu["opti"], "subset_median_cpu_ms": med_cpu["once"],
            "speedup_vs_rebuild": med["rebuild"] / med["once"], "speedup_vs_opti": med["opti"] / med["once"],
            "speedup_vs_rebuild_cpu": med_cpu["rebuild"] / med_cpu["once"],
            "speedup_vs_opti_cpu": med_cpu["opti"] / med_cpu["once"]}


def summary(r: dict) -> dict:
    w, c, s, it = r["wall_ms"], r["cpu_ms"], r["solver_ms"], r["iterations"]
    calls = int(np.sum(r["solver_calls"]))
    return {
        "n": int(len(w)),
        "median_ms": float(np.median(w)), "p99_ms": float(np.percentile(w, 99)), "max_ms": float(np.max(w)),
        "p99_over_median": float(np.percentile(w, 99) / np.median(w)),
        "median_cpu_ms": float(np.median(c)), "p99_cpu_ms": float(np.percentile(c, 99)),
        "p99_over_median_cpu": float(np.percentile(c, 99) / np.median(c)),
        "solver_median_ms": float(np.median(s)), "solver_p99_ms": float(np.percentile(s, 99)),
        "iterations_median": float(np.median(it)), "iterations_p99": float(np.percentile(it, 99)),
        "converged_rate": float(np.mean(r["success"])), "fallback_rate": float(np.mean(r["fallback"])),
        "solver_calls": calls,
        "solver_converged_rate": float(np.sum(r["solver_converged"]) / calls) if calls else 1.0,
        "precheck_rate": float(np.mean(r["solver_calls"] == 0)),
        "fallback_shifted_rate": float(np.mean(r["status"] == "fallback_shifted")),
        "fallback_brake_rate": float(np.mean(r["status"] == "fallback_brake")),
        "unsafe_flagged_rate": float(np.mean(~r["safe"])),
        "unsafe_returned_rate": float(np.mean(~r["checked_safe"])),
        "unsafe_returned_nonbrake_rate": float(np.mean(~r["checked_safe"] & (r["status"] != "fallback_brake"))),
        "build_ms": float(r["build_ms"]),
    }


def closed_loop(steps: int, seed: int, cfg: dict | None = None) -> dict:
    env = MixedTrafficEnv({})
    log = drive(env, gap_target, steps=steps, seed=seed, optimizer=RecedingHorizonOptimizer(cfg or {}))
    return {"closed_loop_steps_per_s": float(log["steps_per_s"]), "closed_loop_steps": int(len(log["x"])),
            "closed_loop_crashes": int(log["crashes"]), "closed_loop_episodes": int(log["episodes"]),
            "closed_loop_fallback_rate": float(np.mean(log["fallback"]))}


#: the goals of a configuration, each a ratio measured in one run (absolute times drift with the machine's load)
GOALS = {
    "speedup_vs_rebuild>=40": lambda r: r["speedup_vs_rebuild"] >= 40,
    "speedup_vs_opti>=8": lambda r: r["speedup_vs_opti"] >= 8,
    "p99_over_median<=4": lambda r: r["p99_over_median"] <= 4,
    "solver_converged>=0.995": lambda r: r["solver_converged_rate"] >= 0.995,
    "unsafe_returned_rate==0": lambda r: r["unsafe_returned_rate"] == 0,
}


#: what the default (reachable pedestrian sets, verified brake) must keep against :data:`CONSTANT_VELOCITY` on the
#: same scenes: the set-based prediction has to pay for itself
PREVIOUS_GOALS = {
    "median_over_previous<=1.3": lambda r: r["median_over_previous"] <= 1.3,
    "converged>=0.97": lambda r: r["converged_rate"] >= 0.97,
    "p99_over_median<=4": lambda r: r["p99_over_median"] <= 4,
    "unsafe_returned_nonbrake_rate==0": lambda r: r["unsafe_returned_nonbrake_rate"] == 0,
}


def run(n_scenes: int = 1000, seed: int = 0, n_rebuild: int = 100, variants: bool = False,
        closed_loop_steps: int = 400, progress: bool = True) -> dict:
    """Record, replay and compare the default configuration and :data:`~selfevo_lite.rho.config.FAST`.

    The top-level timing keys are the default configuration's; ``fast`` holds the same keys for the fast one
    (and its ``config``); ``goals`` says for both which of :data:`GOALS` they meet."""
    try:  # torch is heavy and not needed here: only pin its threads if it is installed
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass
    t_all = time.perf_counter()
    scenes, targets, crashes, episodes = record(n_scenes, seed, progress)
    main = replay(scenes, targets, progress=progress)
    fast = replay(scenes, targets, FAST, progress=progress)
    res = {"n_scenes": len(scenes), "episodes": episodes, "recording_crashes": crashes}
    sm = summary(main)
    res.update({k: v for k, v in sm.items() if k != "n"})
    # rebuilt every solve and through Opti, on an evenly spread subset, against built-once times on the same scenes
    idx = np.unique(np.linspace(0, len(scenes) - 1, min(n_rebuild, len(scenes))).astype(int))
    sub_s, sub_t = [scenes[i] for i in idx], [targets[i] for i in idx]
    pd = paired(sub_s, sub_t, {}, progress=progress)
    res["rebuild_n"] = pd.pop("n")
    res.update(pd)
    # the RHO the shipped policies were trained with (constant-velocity pedestrians, the largest-gap brake) on
    # the same scenes, and the default's medians against it
    prev = summary(replay(scenes, targets, CONSTANT_VELOCITY, progress=progress))
    res["previous_default"] = {"config": dict(CONSTANT_VELOCITY)} | {k: v for k, v in prev.items() if k != "n"}
    res["median_over_previous"] = res["median_ms"] / prev["median_ms"]
    res["median_cpu_over_previous"] = res["median_cpu_ms"] / prev["median_cpu_ms"]
    res["fast"] = {"config": dict(FAST)} | {k: v for k, v in summary(fast).items() if k != "n"} | \
        {k: v for k, v in paired(sub_s, sub_t, FAST, progress=progress).items() if k != "n"}
    res.update(closed_loop(closed_loop_steps, seed))
    res["fast"].update(closed_loop(closed_loop_steps, seed, FAST))
    # the random-target stress distribution (mix = 0), same env configs
    n_stress = max(1, n_scenes // 2)
    st_scenes, st_targets, st_crashes, st_eps = record(n_stress, seed + 10_000, progress, mix=0.0)
    stress = summary(replay(st_scenes, st_targets, progress=progress))
    stress.update(recording_crashes=st_crashes, episodes=st_eps)
    res["stress_random_targets"] = stress
    res["fast"]["stress_random_targets"] = summary(replay(st_scenes, st_targets, FAST))
    if variants:
        res["variants"] = {name: summary(replay(scenes, targets, cfg)) for name, cfg in VARIANTS.items()}
        res["variants"]["ipopt_default"] = sm
        res["variants"]["fast"] = summary(fast)
    res["samples"] = {"wall_ms": [round(float(x), 4) for x in main["wall_ms"]],
                      "iterations": [int(x) for x in main["iterations"]],
                      "status": [str(s) for s in main["status"]],
                      "fast_wall_ms": [round(float(x), 4) for x in fast["wall_ms"]]}
    if variants:
        fat = replay(scenes, targets, VARIANTS["fatrop"])
        res["samples"]["fatrop_wall_ms"] = [round(float(x), 4) for x in fat["wall_ms"]]
    res["goals"] = {"default": {k: bool(f(res)) for k, f in GOALS.items()},
                    "fast": {k: bool(f(res["fast"])) for k, f in GOALS.items()}}
    res["goals"]["default_vs_previous"] = {k: bool(f(res)) for k, f in PREVIOUS_GOALS.items()}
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
    out = {k: v for k, v in res.items() if k not in ("samples", "variants", "provenance", "stress_random_targets", "fast",
                                                     "previous_default")}
    if "previous_default" in res:
        out["previous_default"] = {k: res["previous_default"][k] for k in
                                   ("median_ms", "p99_ms", "p99_over_median", "converged_rate", "fallback_rate",
                                    "unsafe_returned_rate")}
    out["stress_random_targets"] = {k: res["stress_random_targets"][k] for k in
                                    ("n", "median_ms", "p99_ms", "converged_rate", "fallback_rate", "recording_crashes")}
    out["fast"] = {k: v for k, v in res["fast"].items() if k != "stress_random_targets"}
    return out


def cli_rho_bench(argv: list[str]) -> int:
    """``python -m selfevo_lite rho-bench [...]``: time the RHO, write data/results/rho_bench.json + its MANIFEST line."""
    ap = ArgumentParser(prog="python -m selfevo_lite rho-bench", description=__doc__.split("\n\n")[0])
    add_arguments(ap)
    ap.add_argument("--out", default=str(paths.RESULTS / "rho_bench.json"), type=output_file,
                    help="where to write the JSON (default data/results/rho_bench.json; under data/ it is "
                         "also recorded in data/MANIFEST)")
    ap.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    ns = ap.parse_args(argv)
    manifest.refuse_unforced(ns.out, ns.force, "--out", "e.g. --out runs_local/rho_bench.json")
    res = run_from_args(ap, ns)
    cmd = " ".join(["python -m selfevo_lite rho-bench", *argv])
    res["provenance"] = manifest.provenance(cmd, ns.seed)
    print(json.dumps(short(res), indent=2, sort_keys=True))
    out = Path(ns.out)
    manifest.dump_json(res, out)
    if out.resolve().is_relative_to(paths.DATA.resolve()):
        manifest.record(out, cmd)
    return 0
