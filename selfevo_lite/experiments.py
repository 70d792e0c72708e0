"""Chapter 6 — training, evaluation and resumable runs of the five methods (paper section VI.A).

Commands (``python -m selfevo_lite <cmd> --help`` for options):

* ``train --method {rl,rl_rho,proposed} --steps N --seed S [--resume]`` — SB3 SAC on the method's env
  (:func:`selfevo_lite.agents.make_env`), periodic deterministic evaluation, checkpoints, final policy;
* ``evaluate --method {rl,rule,bc_rho,rl_rho,proposed} --episodes N --seed S --json PATH`` — the
  table's statistics over N episodes (per training seed for learned methods);
* ``train-all`` — every (method, seed) run of the book in sequence, in stages, resuming what exists.

**Steps** are SAC decisions (transitions in the replay buffer). One decision = the env's
``decision_steps`` simulation steps of 0.1 s, identical for every method, so "200k steps" means the same
simulated time for rl, rl_rho and proposed; the CSVs also log the simulated time.

**Seeds.** Training run ``S`` seeds SB3 with ``S`` and resets training episode ``i`` with
``train_episode_seed(S, i) = 10_000_000·(S+1) + i``; evaluation episodes use seeds below 10 000 000
(periodic evaluation: ``eval_seed + i``, default 500 000; ``evaluate --seed`` default 1000), so the two
never overlap (checked).

**Files** of run (method, S):

| path | what |
|---|---|
| ``data/runs/<method>/<S>/learning_curve.csv`` | step, sim time, wall time, evaluation return mean/std, collision/success rate, speed, λ, η |
| ``data/runs/<method>/<S>/train_episodes.csv`` | one row per training episode (return, length, λ, η, n, fallback, crash) |
| ``data/runs/<method>/<S>/policy.pt`` + ``.json`` | the SAC actor's state_dict + architecture (:class:`~selfevo_lite.agents.ExportedPolicy`) |
| ``data/runs/<method>/<S>/run.json`` | config, command, provenance, timing (decisions/s, wall time per segment) |
| ``runs_local/<method>/<S>/ckpt/`` (git-ignored; ``$SELFEVO_CKPT`` if set) | SB3 zip (weights + optimiser states + counters), replay buffer, RNG states |

Resume restores the step count, the replay buffer, the optimiser states, every RNG (torch, numpy,
python, the action space) and the episode counter. Checkpoints are taken at the first episode end after
every ``checkpoint_every`` steps, so the resumed run starts the very episode the uninterrupted run
started next and reproduces its updates exactly (tested).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import random
import shutil
import statistics
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from selfevo_lite import config as C
from selfevo_lite import manifest, paths
from selfevo_lite import agents as A

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
LOCAL_RUNS = Path(os.environ.get("SELFEVO_CKPT", paths.ROOT / "runs_local"))
"""Checkpoint root (git-ignored ``runs_local/`` by default; ``SELFEVO_CKPT`` moves it, e.g. outside a work
tree that is laid anew between sessions)."""
EVAL_SEED_LIMIT = 10_000_000
BOOK_SEEDS = (0, 1, 2)
BOOK_STEPS = 200_000
PAPER_STEPS = 800_000
STAGES = (5_000, 10_000, 25_000, 50_000, 100_000, BOOK_STEPS)


def train_episode_seed(seed: int, episode: int) -> int:
    """Reset seed of training episode ``episode`` of run ``seed`` (disjoint from evaluation seeds)."""
    return EVAL_SEED_LIMIT * (int(seed) + 1) + int(episode)


# --------------------------------------------------------------------------------------------------
# configuration
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrainConfig:
    """SAC training of one method (``selfevo_lite/configs/<method>.yaml``).

    | field | unit | meaning |
    |---|---|---|
    | method | – | 'rl', 'rl_rho' or 'proposed' |
    | total_steps | decisions | SAC environment steps (one decision = env ``decision_steps`` × 0.1 s) |
    | learning_rate | – | Adam step size of actor, critics and entropy coefficient |
    | buffer_size | transitions | replay buffer capacity |
    | batch_size | transitions | minibatch per gradient step |
    | tau | – | target-critic Polyak factor |
    | gamma | – | discount per decision |
    | learning_starts | decisions | uniformly random actions before the first update |
    | train_freq, gradient_steps | decisions, updates | one update per decision by default |
    | ent_coef | – | 'auto' (learned, target entropy −dim A) or a number |
    | net_arch | units | hidden layers of actor and critics |
    | eval_every | decisions | periodic deterministic evaluation interval (also at step 0) |
    | eval_episodes | episodes | episodes per periodic evaluation, seeds eval_seed + i |
    | eval_seed | – | first periodic-evaluation seed (< 10 000 000) |
    | checkpoint_every | decisions | checkpoint at the first episode end after each multiple |
    | init_lambda | – | proposed only: start the actor at λ ≈ init_lambda (None: SB3's default init) |
    | init_eta | – | proposed only: start at this η (None: bc_rho's η + 0.5/κ, the middle of the band giving bc_rho's n) |
    | init_weight_scale | – | scale of the μ-layer rows that :func:`~selfevo_lite.agents.init_actor_towards` sets |
    | env, wrapper, rho | – | overrides of the env config, :class:`~selfevo_lite.mixing.WrapperConfig`, RHO config |
    | torch_threads | – | ``torch.set_num_threads`` |
    """

    method: str = "proposed"
    total_steps: int = BOOK_STEPS
    learning_rate: float = 3e-4
    buffer_size: int = 200_000
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.99
    learning_starts: int = 1000
    train_freq: int = 1
    gradient_steps: int = 1
    ent_coef: Any = "auto"
    net_arch: tuple = (256, 256)
    eval_every: int = 5000
    eval_episodes: int = 5
    eval_seed: int = 500_000
    checkpoint_every: int = 5000
    init_lambda: float | None = 0.02
    init_eta: float | None = None
    init_weight_scale: float = 0.01
    env: dict = field(default_factory=dict)
    wrapper: dict = field(default_factory=dict)
    rho: dict = field(default_factory=dict)
    torch_threads: int = 1

    def __post_init__(self) -> None:
        n = "TrainConfig"
        C.check(self.method in A.LEARNED, n, "method", self.method, f"one of {list(A.LEARNED)}")
        for f in ("total_steps", "buffer_size", "batch_size", "train_freq", "eval_every", "eval_episodes",
                  "checkpoint_every", "torch_threads"):
            v = getattr(self, f)
            C.check(isinstance(v, int) and not isinstance(v, bool) and v >= 1, n, f, v, "an int >= 1")
        for f in ("learning_starts", "gradient_steps", "eval_seed"):
            v = getattr(self, f)
            C.check(isinstance(v, int) and not isinstance(v, bool) and v >= 0, n, f, v, "an int >= 0")
        C.check(self.eval_seed + self.eval_episodes <= EVAL_SEED_LIMIT, n, "eval_seed", self.eval_seed,
                f"eval_seed + eval_episodes <= {EVAL_SEED_LIMIT} (training seeds start there)")
        C.check(C.finite(self.learning_rate) and self.learning_rate > 0, n, "learning_rate", self.learning_rate, "> 0")
        C.check(C.finite(self.tau) and 0 < self.tau <= 1, n, "tau", self.tau, "in (0, 1]")
        C.check(C.finite(self.gamma) and 0 < self.gamma < 1, n, "gamma", self.gamma, "in (0, 1)")
        C.check(self.ent_coef == "auto" or str(self.ent_coef).startswith("auto_") or
                (C.finite(self.ent_coef) and self.ent_coef > 0), n, "ent_coef", self.ent_coef, "'auto' or a number > 0")
        arch = tuple(self.net_arch)
        C.check(len(arch) >= 1 and all(isinstance(h, int) and h >= 1 for h in arch), n, "net_arch", self.net_arch,
                "a non-empty list of positive ints")
        object.__setattr__(self, "net_arch", arch)
        if self.init_lambda is not None:
            C.check(C.finite(self.init_lambda) and 0 < self.init_lambda < 1, n, "init_lambda", self.init_lambda,
                    "None or in (0, 1)")
        for f in ("env", "wrapper", "rho"):
            C.check(isinstance(getattr(self, f), dict), n, f, getattr(self, f), "a mapping")


def load_train_config(method: str, path: str | Path | None = None, **overrides: Any) -> TrainConfig:
    """The method's YAML config (``selfevo_lite/configs/<method>.yaml`` unless ``path``), then overrides."""
    import yaml

    A.check_method(method, A.LEARNED)
    path = Path(path) if path else CONFIG_DIR / f"{method}.yaml"
    if not path.exists():
        raise ValueError(f"{path}: training config not found")
    try:
        vals = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML ({exc})") from None
    if not isinstance(vals, dict):
        raise ValueError(f"{path}: expected a mapping of TrainConfig fields, got {type(vals).__name__}")
    vals["method"] = method
    vals.update(overrides)
    try:
        return C.from_dict(TrainConfig, vals)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def book_env_config() -> dict:
    """The env config every method is trained and evaluated in (the ``env`` block of the configs)."""
    return dict(load_train_config("proposed").env)


def quick_overrides() -> dict[str, Any]:
    """Tiny sizes for quick mode (same code path): a few hundred decisions, small nets."""
    return dict(total_steps=120, learning_starts=30, batch_size=32, buffer_size=2000, net_arch=(32, 32),
                eval_every=60, eval_episodes=1, checkpoint_every=60)


# --------------------------------------------------------------------------------------------------
# wrappers used during training
# --------------------------------------------------------------------------------------------------
class SeededResets(gym.Wrapper):
    """Reset episode i with ``seed_fn(i)`` whatever seed the caller passes (makes resume exact)."""

    def __init__(self, env: gym.Env, seed_fn: Callable[[int], int]) -> None:
        super().__init__(env)
        self.seed_fn = seed_fn
        self.next_index = 0

    def reset(self, *, seed=None, options=None):
        s = self.seed_fn(self.next_index)
        self.next_index += 1
        return self.env.reset(seed=s, options=options)


class EpisodeStats(gym.Wrapper):
    """Accumulates one row per finished episode (return, decisions, sim steps, λ, η, n, fallbacks...)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.rows: list[dict] = []
        self.steps = 0
        self._acc: dict[str, list] = {}

    def reset(self, **kw):
        self._acc = {"r": [], "lam": [], "eta": [], "n": [], "fb": [], "speed": []}
        return self.env.reset(**kw)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self.steps += 1
        acc = self._acc
        acc["r"].append(float(r))
        acc["speed"].append(float(info.get("speed", math.nan)))
        for k, key in (("lam", "lam"), ("eta", "eta"), ("n", "n"), ("fb", "rho_fallback")):
            if key in info:
                acc[k].append(float(info[key]))
        if term or trunc:
            self.rows.append({
                "episode": len(self.rows), "end_step": self.steps, "return": sum(acc["r"]),
                "decisions": len(acc["r"]), "avg_speed": _nanmean(acc["speed"]),
                "crashed": int(bool(info.get("crashed", False))), "arrived": int(bool(info.get("arrived", False))),
                "lambda_mean": _nanmean(acc["lam"]), "eta_mean": _nanmean(acc["eta"]), "n_mean": _nanmean(acc["n"]),
                "fallback_rate": _nanmean(acc["fb"]),
            })
        return obs, r, term, trunc, info


def _nanmean(x: list[float]) -> float:
    x = [v for v in x if v == v]
    return float(sum(x) / len(x)) if x else math.nan


# --------------------------------------------------------------------------------------------------
# episodes and statistics
# --------------------------------------------------------------------------------------------------
TRACE_KEYS = ("lam", "eta", "n", "d_closest", "rho_solve_ms", "basic_ms")


def run_episode(env: gym.Env, agent: Any, seed: int, trace: bool = False) -> dict:
    """Run one episode (reset with ``seed``) with ``agent.act(obs, env)``; return its statistics.

    Returns ``{"seed", "return", "decisions", "sim_time_s", "avg_speed", "crashed", "arrived",
    "fallback_rate", "lambda_mean", "eta_mean", "n_mean", "rho_replans" (re-solves between decisions; None
    without an RHO), "rho_detours" (decisions whose lateral target the RHO's static detour moved; None
    without an RHO), "lambda_by_context", "wall_s"}`` and, with
    ``trace``, ``"trace"``: a list of per-decision dicts (time, ego pose, ã, a, λ, η, n, a_mix, δf, reward).
    """
    t0 = time.perf_counter()
    obs, info = env.reset(seed=int(seed))
    if hasattr(agent, "reset"):
        agent.reset()
    ret, speeds, lams, etas, ns, fbs, rows = 0.0, [], [], [], [], [], []
    replans = detours = 0
    statuses: list[str] = []
    prev_y = _ego_y(env)
    ctx: dict[str, list[float]] = {}
    k = int(getattr(env.unwrapped, "config", {}).get("decision_steps", 1))
    decisions = 0
    while True:
        action = agent.act(obs, env)
        obs, r, term, trunc, info = env.step(action)
        decisions += 1
        ret += float(r)
        speeds.append(float(info.get("speed", math.nan)))
        if "rho_status" in info:
            statuses.append(str(info["rho_status"]))
        replans += int(info.get("rho_replans", 0))
        detours += int(abs(float(info.get("rho_detour_m", 0.0))) > 0)
        if "lam" in info:
            lams.append(info["lam"]); etas.append(info["eta"]); ns.append(info["n"]); fbs.append(info["rho_fallback"])
            ctx.setdefault(info.get("context", "free"), []).append(info["lam"])
        if trace:
            row = {"decision": decisions - 1, "time_s": decisions * k * 0.1, "reward": float(r),
                   "speed": float(info.get("speed", math.nan))}
            try:
                ego = env.unwrapped.scene().ego
                row.update(x=ego.x, y=ego.y)
            except Exception:  # noqa: BLE001 - a trace is best effort on foreign envs
                pass
            for key in ("a_tilde", "a", "a_mix"):
                if key in info:
                    row[f"{key}_v"], row[f"{key}_d"] = float(info[key][0]), float(info[key][1])
            for key in TRACE_KEYS:
                if key in info:
                    row[key] = float(info[key])
            for key in ("context", "rho_status"):
                if key in info:
                    row[key] = info[key]
            if "raw" not in info:
                row.update({f"action_{j}": float(v) for j, v in enumerate(np.asarray(action).reshape(-1))})
            rows.append(row)
        if term or trunc:
            break
        prev_y = _ego_y(env)
    out = {
        "seed": int(seed), "return": ret, "decisions": decisions, "sim_time_s": decisions * k * 0.1,
        "avg_speed": _nanmean(speeds), "crashed": bool(info.get("crashed", False)),
        "arrived": bool(info.get("arrived", False)),
        "fallback_rate": _nanmean([float(f) for f in fbs]) if fbs else None,
        "lambda_mean": _nanmean(lams) if lams else None, "eta_mean": _nanmean(etas) if etas else None,
        "n_mean": _nanmean(ns) if ns else None,
        "rho_replans": replans if fbs else None,
        "rho_detours": detours if fbs else None,
        "lambda_by_context": {c: [float(sum(v)), len(v)] for c, v in ctx.items()},
        "wall_s": time.perf_counter() - t0,
    }
    if out["crashed"]:
        out["crash"] = crash_report(env, info, prev_y, k * 0.1, statuses[-3:], lams[-1] if lams else None)
    if trace:
        out["trace"] = rows
    return out


def _ego_y(env: gym.Env) -> float | None:
    try:
        return float(env.unwrapped.scene().ego.y)
    except Exception:  # noqa: BLE001 - foreign envs (tests' fakes) have no scene
        return None


def crash_report(env: gym.Env, info: dict, prev_y: float | None, period_s: float, last_status: list[str],
                 last_lambda: float | None) -> dict:
    """What a collision was, read from the final scene (computed, for the table's "why" section).

    Returns ``{"with", "cause", "dx_m", "dy_m", "other_speed_mps", "ego_speed_mps", "ego_lateral_mps",
    "lane_change", "rho_status_last", "lambda_last"}``: the kind of participant hit (or 'road edge'), its
    position relative to the ego (m, road frame, y to the ego's right), the ego's lateral speed over the
    last decision (m/s), whether the ego was between lanes (more than 1 m from a lane centre or moving
    sideways faster than 0.5 m/s), and a one-phrase ``cause`` such as 'vehicle ahead, during a lane change'
    ('ahead' / 'behind': the other's centre more than 1 m in front of / behind the ego's, else 'beside').
    """
    rep: dict[str, Any] = {"with": info.get("collided_with") or ("road edge" if info.get("off_road") else "unknown"),
                           "rho_status_last": list(last_status), "lambda_last": last_lambda}
    try:
        sc = env.unwrapped.scene()
    except Exception:  # noqa: BLE001
        rep["cause"] = rep["with"]
        return rep
    ego = sc.ego
    lat = (ego.y - prev_y) / period_s if prev_y is not None else 0.0
    off_centre = min(abs(ego.y - c) for c in sc.lane_centers) if sc.lane_centers else 0.0
    lane_change = bool(off_centre > 1.0 or abs(lat) > 0.5)
    rep.update(ego_speed_mps=float(ego.speed), ego_lateral_mps=float(lat), lane_change=lane_change)
    cands = [q for q in sc.participants if q.kind == rep["with"]]
    where = ""
    if cands:
        q = min(cands, key=lambda q: math.hypot(q.x - ego.x, q.y - ego.y))
        rep.update(dx_m=float(q.x - ego.x), dy_m=float(q.y - ego.y), other_speed_mps=float(q.speed))
        where = " ahead" if q.x - ego.x > 1.0 else (" beside" if q.x - ego.x > -1.0 else " behind")
        if rep["with"] == "vehicle" and where == " ahead" and q.speed < 0.5 * ego.speed:
            where += " (much slower)"
    rep["cause"] = rep["with"] + where + (", during a lane change" if lane_change else ", in lane")
    return rep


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
    }


# --------------------------------------------------------------------------------------------------
# training
# --------------------------------------------------------------------------------------------------
def run_dirs(method: str, seed: int, run_dir: str | Path | None = None,
             ckpt_dir: str | Path | None = None) -> tuple[Path, Path]:
    """(shipped run folder data/runs/<method>/<seed>, checkpoint folder runs_local/<method>/<seed>/ckpt)."""
    rd = Path(run_dir) if run_dir else paths.RUNS / method / str(int(seed))
    cd = Path(ckpt_dir) if ckpt_dir else LOCAL_RUNS / method / str(int(seed)) / "ckpt"
    return rd, cd


def run_decisions(run_json: str | Path) -> int | None:
    """Training decisions (``num_timesteps``) a shipped run's ``run.json`` records; ``None`` when the file is
    missing, unreadable or has no such number (the callers treat that as "no run")."""
    try:
        return int(json.loads(Path(run_json).read_text())["num_timesteps"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _default_env_factory(cfg: TrainConfig) -> gym.Env:
    return A.make_env(cfg.method, cfg.env, cfg.wrapper, rho_config=cfg.rho)


def _save_buffer(buf: Any, path: Path) -> None:
    """Write the filled part of an SB3 ReplayBuffer (np.savez, uncompressed)."""
    upto = buf.buffer_size if buf.full else buf.pos
    arrays = {k: getattr(buf, k)[:upto] for k in ("observations", "next_observations", "actions", "rewards",
                                                  "dones", "timeouts") if getattr(buf, k, None) is not None}
    np.savez(path, pos=np.array(buf.pos), full=np.array(buf.full), **arrays)


def _load_buffer(buf: Any, path: Path) -> None:
    """Fill an SB3 ReplayBuffer from :func:`_save_buffer`'s npz (no pickle); a damaged file is named."""
    try:
        z = np.load(path, allow_pickle=False)
        z.files  # noqa: B018 - a non-npz file fails here
    except Exception as exc:  # noqa: BLE001
        raise ValueError(f"{path}: unreadable replay buffer ({type(exc).__name__}: {exc}); expected the npz of "
                         "Trainer.save_checkpoint") from exc
    with z:
        upto = int(z["observations"].shape[0])
        if upto > buf.buffer_size:
            raise ValueError(f"{path}: replay buffer holds {upto} transitions, more than buffer_size {buf.buffer_size}")
        for k in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
            if k in z.files:
                getattr(buf, k)[:upto] = z[k]
        buf.pos = int(z["pos"])
        buf.full = bool(z["full"])


CKPT_FORMAT = 2
"""Version of the checkpoint layout (1 was the first session's model.zip + state.pkl)."""
CKPT_FILES = ("sac.pt", "buffer.npz", "rng.npz", "state.json")


def read_checkpoint_state(ckpt_dir: str | Path) -> dict:
    """The JSON bookkeeping of a checkpoint (``state.json``); a missing or damaged file is named."""
    path = Path(ckpt_dir) / "state.json"
    try:
        state = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{path}: no checkpoint state (expected {', '.join(CKPT_FILES)} in {ckpt_dir})") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: unreadable checkpoint state ({exc}); expected the JSON of "
                         "Trainer.save_checkpoint") from exc
    if not isinstance(state, dict) or state.get("format") != CKPT_FORMAT:
        raise ValueError(f"{path}: checkpoint format {state.get('format') if isinstance(state, dict) else None!r}, "
                         f"expected {CKPT_FORMAT}")
    return state


def segment_timing(segments: list[dict]) -> tuple[int, float, float | None]:
    """(decisions, wall seconds, decisions/s) over a run's training segments (``start_step``, ``end_step``,
    ``wall_s`` each); segments that trained nothing are left out, the rate is None without wall time."""
    segs = [g for g in segments if g["end_step"] > g["start_step"]]
    dec = sum(g["end_step"] - g["start_step"] for g in segs)
    wall = sum(g["wall_s"] for g in segs)
    return dec, wall, (dec / wall if wall > 0 else None)


CURVE_FIELDS = ["step", "sim_time_s", "wall_s", "eval_return_mean", "eval_return_std", "collision_rate",
                "success_rate", "avg_speed", "lambda_mean", "eta_mean", "n_mean", "fallback_rate", "eval_episodes"]
EPISODE_FIELDS = ["episode", "end_step", "return", "decisions", "avg_speed", "crashed", "arrived", "lambda_mean",
                  "eta_mean", "n_mean", "fallback_rate"]


def _write_csv(path: Path, fields: list[str], rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None or (isinstance(r.get(k), float) and math.isnan(r[k]))
                            else (f"{r[k]:.6g}" if isinstance(r.get(k), float) else r[k])) for k in fields})
    os.replace(tmp, path)


def read_csv(path: str | Path) -> list[dict]:
    """Rows of a CSV written here, numbers as floats (empty cells → NaN)."""
    out = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            row = {}
            for k, v in r.items():
                try:
                    row[k] = float(v) if v != "" else math.nan
                except ValueError:
                    row[k] = v
            out.append(row)
    return out


class Trainer:
    """One training run (method, seed): build or resume, learn, evaluate, checkpoint, export.

    Args:
        cfg: the run's :class:`TrainConfig`.
        seed: the training seed S.
        run_dir, ckpt_dir: see :func:`run_dirs`.
        env_factory: ``cfg -> env`` (default :func:`selfevo_lite.agents.make_env`); tests pass fakes.
        command: the command line stored with the results.
        record_manifest: add the shipped files to data/MANIFEST (only for runs under data/).
        rho_change: on resume, accept a checkpoint trained with a different RHO (the RHO is part of the
            environment's dynamics for SAC): the run continues with ``cfg.rho`` from its current step, and
            ``rho_history`` (run.json, policy.json, state.json) records each RHO with the step it started at.
            Without it a different RHO is an error.
    """

    def __init__(self, cfg: TrainConfig, seed: int, run_dir: str | Path | None = None,
                 ckpt_dir: str | Path | None = None, env_factory: Callable[[TrainConfig], gym.Env] | None = None,
                 command: str = "", record_manifest: bool | None = None, progress: bool = True,
                 rho_change: bool = False) -> None:
        self.cfg, self.seed = cfg, int(seed)
        self.rho_change = bool(rho_change)
        self.rho_history: list[dict] = []  # [{"from_step", "rho", "command"}], only once the RHO has changed
        self.run_dir, self.ckpt_dir = run_dirs(cfg.method, seed, run_dir, ckpt_dir)
        self.env_factory = env_factory or _default_env_factory
        self.command = command or f"python -m selfevo_lite train --method {cfg.method} --steps {cfg.total_steps} --seed {seed}"
        if record_manifest is None:
            try:
                self.run_dir.resolve().relative_to(paths.DATA)
                record_manifest = True
            except ValueError:
                record_manifest = False
        self.record_manifest = record_manifest
        self.progress = progress
        self.model = None
        self.curve: list[dict] = []
        self.segments: list[dict] = []
        self._eval_env = None

    # -- building ---------------------------------------------------------------------------------
    def _make_train_env(self) -> tuple[gym.Env, SeededResets, EpisodeStats]:
        base = self.env_factory(self.cfg)
        seeder = SeededResets(base, lambda i: train_episode_seed(self.seed, i))
        stats = EpisodeStats(seeder)
        return stats, seeder, stats

    def _new_model(self, env: gym.Env):
        from stable_baselines3 import SAC

        c = self.cfg
        model = SAC("MlpPolicy", env, learning_rate=c.learning_rate, buffer_size=c.buffer_size,
                    learning_starts=c.learning_starts, batch_size=c.batch_size, tau=c.tau, gamma=c.gamma,
                    train_freq=c.train_freq, gradient_steps=c.gradient_steps, ent_coef=c.ent_coef,
                    policy_kwargs={"net_arch": list(c.net_arch)}, seed=self.seed, device="cpu", verbose=0)
        if c.method == "proposed" and c.init_lambda is not None:
            wcfg = A.wrapper_config("proposed", c.wrapper)
            eta0 = c.init_eta
            if eta0 is None:  # the middle of the η band that gives bc_rho's n (η = 2 exactly sits on the n = 1|2 edge)
                bc = A.wrapper_config("bc_rho", {k: v for k, v in c.wrapper.items() if k != "mode"})
                eta0 = bc.eta_fixed + 0.5 / bc.kappa
            A.init_actor_towards(model, A.proposed_init_raw(wcfg, c.init_lambda, eta0), dims=[2, 3],
                                 weight_scale=c.init_weight_scale)
        return model

    @property
    def has_checkpoint(self) -> bool:
        """True when ckpt_dir holds a complete checkpoint (see :meth:`save_checkpoint`).

        Raises:
            ValueError: ckpt_dir holds only a legacy (pickle) checkpoint of the first session's format.
        """
        if all((self.ckpt_dir / n).exists() for n in CKPT_FILES):
            return True
        legacy = self.ckpt_dir / "state.pkl"
        if legacy.exists():
            raise ValueError(f"{legacy}: a legacy pickle checkpoint (model.zip + state.pkl); expected "
                             f"{', '.join(CKPT_FILES)}. Convert it once with "
                             f"`python scripts/migrate_legacy_ckpt.py {self.ckpt_dir}` (it unpickles your own file)")
        return False

    # -- evaluation -------------------------------------------------------------------------------
    def evaluate_now(self) -> dict:
        """Deterministic evaluation of the current actor on seeds eval_seed + i; appends a curve row."""
        import torch

        if self._eval_env is None:
            self._eval_env = self.env_factory(self.cfg)
        agent = A.PolicyAgent(self.cfg.method, A.ExportedPolicy.from_sb3(self.model))
        rng = (torch.get_rng_state(), np.random.get_state(), random.getstate())
        try:  # evaluation must not perturb the training's random streams
            eps = [run_episode(self._eval_env, agent, self.cfg.eval_seed + i) for i in range(self.cfg.eval_episodes)]
        finally:
            torch.set_rng_state(rng[0]); np.random.set_state(rng[1]); random.setstate(rng[2])
        s = summarise(self.cfg.method, eps)
        k = int(getattr(self._eval_env.unwrapped, "config", {}).get("decision_steps", 1))
        row = {"step": int(self.model.num_timesteps), "sim_time_s": self.model.num_timesteps * k * 0.1,
               "wall_s": self._wall_total(), "eval_return_mean": s["cumulative_reward"]["mean"],
               "eval_return_std": s["cumulative_reward"]["std"], "collision_rate": s["collision_rate"],
               "success_rate": s["success_rate"], "avg_speed": s["avg_speed"]["mean"],
               "lambda_mean": s["lambda_mean"], "eta_mean": s["eta_mean"], "n_mean": s["n_mean"],
               "fallback_rate": s["rho_fallback_rate"], "eval_episodes": len(eps)}
        self.curve = [r for r in self.curve if r["step"] != row["step"]] + [row]
        return row

    def _wall_total(self) -> float:
        """Wall time of all segments so far, this one included (s)."""
        done = sum(s["wall_s"] for s in self.segments[:-1]) if self.segments else 0.0
        return done + ((time.perf_counter() - self._t0) if hasattr(self, "_t0") else 0.0)

    # -- checkpoints ------------------------------------------------------------------------------
    def save_checkpoint(self) -> None:
        """Atomically write the checkpoint to ckpt_dir (no pickle anywhere), then the shipped files.

        | file | content | read with |
        |---|---|---|
        | ``sac.pt`` | state_dicts of SAC's policy (actor, critics, target critics), both Adam optimisers, the entropy coefficient and its optimiser; torch's RNG state | ``torch.load(weights_only=True)`` |
        | ``buffer.npz`` | the filled part of the replay buffer | ``np.load(allow_pickle=False)`` |
        | ``rng.npz`` | numpy's global MT19937 state, the last observation | ``np.load(allow_pickle=False)`` |
        | ``state.json`` | step and update counts, episode index, episode log, learning curve, timing segments, Python's and the action space's RNG states, the config | ``json`` |
        """
        import torch

        m = self.model
        self._update_segment()
        tmp = self.ckpt_dir.with_name(self.ckpt_dir.name + ".tmp")
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        tensors = {"policy": m.policy.state_dict(), "actor_optimizer": m.actor.optimizer.state_dict(),
                   "critic_optimizer": m.critic.optimizer.state_dict(), "torch_rng": torch.get_rng_state()}
        if m.ent_coef_optimizer is not None:
            tensors["log_ent_coef"] = m.log_ent_coef.detach().clone()
            tensors["ent_coef_optimizer"] = m.ent_coef_optimizer.state_dict()
        torch.save(tensors, tmp / "sac.pt")
        _save_buffer(m.replay_buffer, tmp / "buffer.npz")
        kind, keys, pos, has_gauss, cached = np.random.get_state()
        np.savez(tmp / "rng.npz", np_keys=keys, np_pos=np.array(pos), np_has_gauss=np.array(has_gauss),
                 np_cached_gaussian=np.array(cached), last_obs=np.array(m._last_obs))
        py = random.getstate()
        state = {
            "format": CKPT_FORMAT, "num_timesteps": int(m.num_timesteps), "n_updates": int(m._n_updates),
            "episode_num": int(m._episode_num), "next_index": self.seeder.next_index,
            "stats_rows": self.stats.rows, "stats_steps": self.stats.steps, "curve": self.curve,
            "segments": self.segments, "np_rng_kind": kind, "py_rng": [py[0], list(py[1]), py[2]],
            "space_rng": m.action_space.np_random.bit_generator.state, "cfg": C.asdict(self.cfg), "seed": self.seed,
            "rho": A.resolved_rho(self.cfg.method, self.cfg.rho), "rho_history": self.rho_history,
        }
        (tmp / "state.json").write_text(json.dumps(state))
        old = self.ckpt_dir.with_name(self.ckpt_dir.name + ".old")
        if old.exists():
            shutil.rmtree(old)
        if self.ckpt_dir.exists():
            os.replace(self.ckpt_dir, old)
        os.replace(tmp, self.ckpt_dir)
        if old.exists():
            shutil.rmtree(old)
        self.write_shipped()

    def _open_segment(self) -> None:
        """Start a timing segment (one per ``run`` call: a session of training)."""
        self._t0 = time.perf_counter()
        self.segments.append({"start_step": int(self.model.num_timesteps), "end_step": int(self.model.num_timesteps),
                              "wall_s": 0.0, "host": platform.node(), "started": time.strftime("%Y-%m-%dT%H:%M:%S")})

    def _update_segment(self) -> None:
        if self.segments and hasattr(self, "_t0"):
            self.segments[-1]["wall_s"] = time.perf_counter() - self._t0
            self.segments[-1]["end_step"] = int(self.model.num_timesteps)

    def load_checkpoint(self) -> None:
        """Rebuild the SAC model from ckpt_dir (files of :meth:`save_checkpoint`; no pickle is read).

        Raises:
            ValueError: a file is missing or unreadable (named), or the checkpoint's config or seed differs.
        """
        import torch

        state = read_checkpoint_state(self.ckpt_dir)
        saved = C.asdict(self.cfg)
        diff = {k: (state["cfg"].get(k), v) for k, v in saved.items()
                if k not in ("total_steps", "rho") and state["cfg"].get(k) != v}  # the RHO: compared resolved, below
        if diff:
            raise ValueError(f"{self.ckpt_dir}: the checkpoint was made with a different config {diff}; "
                             "use --fresh (or another --ckpt-dir) to start over")
        if state["seed"] != self.seed:
            raise ValueError(f"{self.ckpt_dir}: checkpoint of seed {state['seed']}, not {self.seed}")
        # the RHO is part of the environment's dynamics: a run continues only with the RHO it was trained with
        # (read like a policy's JSON: no "rho" entry = rho.LEGACY_OVERRIDES, missing fields = rho.PRE_RECHECK)
        if self.cfg.method in A.WRAPPED:
            was = A.resolved_rho(self.cfg.method, A.policy_rho_config(self.cfg.method, state))  # as for a policy
            now = A.resolved_rho(self.cfg.method, self.cfg.rho)
            rdiff = {k: (was.get(k), v) for k, v in now.items() if was.get(k) != v}
            self.rho_history = list(state.get("rho_history") or [])
            if rdiff and not self.rho_change:
                raise ValueError(f"{self.ckpt_dir}: the checkpoint was trained with a different RHO {rdiff} "
                                 "(checkpoint, now); pass those values in the config's rho block to continue it, "
                                 "--rho-change to continue it with the new RHO (recorded in rho_history), "
                                 "or use --fresh (or another --ckpt-dir) to start over")
            if rdiff:
                if not self.rho_history:
                    self.rho_history = [{"from_step": 0, "rho": was, "command": None}]
                self.rho_history.append({"from_step": int(state["num_timesteps"]), "rho": now,
                                         "command": self.command, "changed": sorted(rdiff)})
        try:
            tensors = torch.load(self.ckpt_dir / "sac.pt", map_location="cpu", weights_only=True)
            with np.load(self.ckpt_dir / "rng.npz", allow_pickle=False) as z:
                rng = {k: z[k] for k in z.files}
        except Exception as exc:  # noqa: BLE001 - any damage is reported with the file's name
            raise ValueError(f"{self.ckpt_dir}: sac.pt / rng.npz unreadable ({type(exc).__name__}: {exc}); expected "
                             "the files written by Trainer.save_checkpoint") from exc
        env, self.seeder, self.stats = self._make_train_env()
        m = self._new_model(env)
        try:
            m.policy.load_state_dict(tensors["policy"])
            m.actor.optimizer.load_state_dict(tensors["actor_optimizer"])
            m.critic.optimizer.load_state_dict(tensors["critic_optimizer"])
            if m.ent_coef_optimizer is not None:
                with torch.no_grad():
                    m.log_ent_coef.copy_(tensors["log_ent_coef"])
                m.ent_coef_optimizer.load_state_dict(tensors["ent_coef_optimizer"])
        except (KeyError, RuntimeError, ValueError) as exc:
            raise ValueError(f"{self.ckpt_dir / 'sac.pt'}: does not fit this SAC model ({type(exc).__name__}: {exc})") from exc
        m.num_timesteps, m._n_updates, m._episode_num = state["num_timesteps"], state["n_updates"], state["episode_num"]
        m._last_obs = rng["last_obs"]  # (so that learn's setup does not reset the env; run() resets it)
        _load_buffer(m.replay_buffer, self.ckpt_dir / "buffer.npz")
        self.model = m
        self.seeder.next_index = state["next_index"] - 1  # re-run the reset the saved run had just done
        self.stats.rows, self.stats.steps = list(state["stats_rows"]), state["stats_steps"]
        self.curve, self.segments = list(state["curve"]), list(state["segments"])
        py = state["py_rng"]
        self._resume_state = {
            "last_obs": rng["last_obs"], "torch_rng": tensors["torch_rng"],
            "np_rng": (state["np_rng_kind"], rng["np_keys"], int(rng["np_pos"]), int(rng["np_has_gauss"]),
                       float(rng["np_cached_gaussian"])),
            "py_rng": (py[0], tuple(py[1]), py[2]), "space_rng": state["space_rng"]}

    # -- the loop ---------------------------------------------------------------------------------
    def run(self, resume: bool = False, fresh: bool = False) -> dict:
        """Train to the first episode end at or after ``cfg.total_steps`` decisions; returns run.json's dict.

        With ``resume`` an existing checkpoint is continued (exactly: checkpoints sit at episode ends);
        ``fresh`` deletes it first. Without either, an existing checkpoint is an error.
        """
        import torch
        from stable_baselines3.common.utils import set_random_seed

        torch.set_num_threads(self.cfg.torch_threads)
        if fresh and self.ckpt_dir.exists():
            shutil.rmtree(self.ckpt_dir)
        if self.has_checkpoint and not resume:
            raise ValueError(f"{self.ckpt_dir}: a checkpoint exists; pass --resume to continue it or --fresh to "
                             "start over")
        resuming = resume and self.has_checkpoint
        if resuming:
            self.load_checkpoint()
        else:
            set_random_seed(self.seed)
            env, self.seeder, self.stats = self._make_train_env()
            self.model = self._new_model(env)
            self.curve, self.segments = [], []
        m = self.model
        if self._eval_env is None:  # built now: building may draw from torch's RNG (restored below)
            self._eval_env = self.env_factory(self.cfg)
        remaining = self.cfg.total_steps - m.num_timesteps
        if remaining <= 0:
            self.write_shipped()
            return self.run_info()
        total, callback = m._setup_learn(remaining if resuming else self.cfg.total_steps, None,
                                         reset_num_timesteps=not resuming, progress_bar=False)
        if resuming:
            st = self._resume_state
            obs = m.env.reset()
            if not np.allclose(obs, st["last_obs"], atol=1e-5):
                print(f"warning: resumed first observation differs from the checkpoint's (max |Δ| = "
                      f"{float(np.max(np.abs(obs - st['last_obs']))):.3g}); the env is not deterministic given its seed",
                      file=sys.stderr)
            m._last_obs = obs
            torch.set_rng_state(st["torch_rng"])
            np.random.set_state(st["np_rng"])
            random.setstate(st["py_rng"])
            m.action_space.np_random.bit_generator.state = st["space_rng"]
        callback.on_training_start(locals(), globals())
        self._open_segment()
        next_ckpt = (m.num_timesteps // self.cfg.checkpoint_every + 1) * self.cfg.checkpoint_every
        done_evals = {int(r["step"]) for r in self.curve}
        bar = None
        if self.progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=self.cfg.total_steps, initial=m.num_timesteps, desc=f"{self.cfg.method} seed {self.seed}",
                       unit="dec", mininterval=5.0, file=sys.stderr)
        boundary = True  # at an episode start (fresh runs and checkpoints always are)
        while not (m.num_timesteps >= self.cfg.total_steps and boundary):
            if m.num_timesteps % self.cfg.eval_every == 0 and m.num_timesteps not in done_evals:
                self.evaluate_now()
                done_evals.add(m.num_timesteps)
            rollout = m.collect_rollouts(m.env, callback=callback, train_freq=m.train_freq, replay_buffer=m.replay_buffer,
                                         action_noise=m.action_noise, learning_starts=m.learning_starts, log_interval=None)
            if not rollout.continue_training:
                break
            if m.num_timesteps > 0 and m.num_timesteps > m.learning_starts and m.gradient_steps > 0:
                m.train(batch_size=m.batch_size, gradient_steps=m.gradient_steps)
            if bar is not None:
                bar.update(1)
            boundary = rollout.n_episodes > 0
            if boundary and next_ckpt <= m.num_timesteps < self.cfg.total_steps:
                self.save_checkpoint()
                next_ckpt = (m.num_timesteps // self.cfg.checkpoint_every + 1) * self.cfg.checkpoint_every
        if bar is not None:
            bar.close()
        callback.on_training_end()
        # (no extra evaluation at the stop: the curve holds the multiples of eval_every only, so a run
        # resumed in stages has exactly the curve of an uninterrupted one)
        self.save_checkpoint()
        return self.run_info()

    # -- shipped files ----------------------------------------------------------------------------
    def run_info(self) -> dict:
        dec, wall, rate = segment_timing(self.segments)
        k = None
        if self._eval_env is not None:
            k = int(getattr(self._eval_env.unwrapped, "config", {}).get("decision_steps", 1))
        return {
            "method": self.cfg.method, "seed": self.seed, "config": C.asdict(self.cfg),
            "num_timesteps": int(self.model.num_timesteps), "total_steps_requested": self.cfg.total_steps,
            "decision_steps": k, "episodes": len(self.stats.rows),
            "timing": {"decisions": dec, "wall_s": wall, "decisions_per_s": rate,
                       "segments": self.segments,
                       "note": "wall time includes the periodic evaluations and checkpoint writes"},
            "provenance": manifest.provenance(self.command, self.seed),
            **({"rho_history": self.rho_history} if self.rho_history else {}),
        }

    def write_shipped(self) -> None:
        """learning_curve.csv, train_episodes.csv, policy.pt/.json and run.json in run_dir (+ MANIFEST)."""
        rd = self.run_dir
        rd.mkdir(parents=True, exist_ok=True)
        _write_csv(rd / "learning_curve.csv", CURVE_FIELDS, sorted(self.curve, key=lambda r: r["step"]))
        _write_csv(rd / "train_episodes.csv", EPISODE_FIELDS, self.stats.rows)
        info = self.run_info()
        pol = A.ExportedPolicy.from_sb3(self.model)
        pol.save(rd / "policy.pt", extra={"method": self.cfg.method, "seed": self.seed,
                                          "num_timesteps": int(self.model.num_timesteps),
                                          "command": self.command, "decision_steps": info["decision_steps"],
                                          "wrapper": self.cfg.wrapper, "env": self.cfg.env,
                                          **({"rho": A.resolved_rho(self.cfg.method, self.cfg.rho)}
                                             if self.cfg.method in A.WRAPPED else {}),
                                          **({"rho_history": self.rho_history} if self.rho_history else {})})
        manifest.dump_json(info, rd / "run.json")
        if self.record_manifest:
            for name in ("learning_curve.csv", "train_episodes.csv", "policy.pt", "policy.json", "run.json"):
                manifest.record(rd / name, self.command)


def train(method: str, steps: int | None = None, seed: int = 0, config: str | Path | None = None,
          resume: bool = False, fresh: bool = False, overrides: dict | None = None, **kw: Any) -> dict:
    """Python entry point of ``train``: load the config, apply overrides (quick mode shrinks), run."""
    ov = dict(quick_overrides() if paths.quick() else {})
    ov.update(overrides or {})
    if steps is not None:
        ov["total_steps"] = int(steps)
    cfg = load_train_config(method, config, **ov)
    if paths.quick():  # quick-mode runs never land in data/runs (they are not the book's runs)
        if kw.get("run_dir") is None:
            kw["run_dir"] = LOCAL_RUNS / "quick" / method / str(int(seed)) / "run"
        if kw.get("ckpt_dir") is None:
            kw["ckpt_dir"] = LOCAL_RUNS / "quick" / method / str(int(seed)) / "ckpt"
    return Trainer(cfg, seed, **kw).run(resume=resume, fresh=fresh)


# --------------------------------------------------------------------------------------------------
# evaluation
# --------------------------------------------------------------------------------------------------
def shipped_policies(method: str) -> list[tuple[int, Path]]:
    """(training seed, policy.pt) of every shipped run of ``method``, by seed."""
    root = paths.RUNS / method
    out = []
    if root.exists():
        for d in root.iterdir():
            if d.is_dir() and d.name.isdigit() and (d / "policy.pt").exists():
                out.append((int(d.name), d / "policy.pt"))
    return sorted(out)


def evaluate(method: str, episodes: int, seed: int = 1000, policies: list[tuple[int, Path]] | None = None,
             env_config: dict | None = None, wrapper: dict | None = None, rho: dict | None = None,
             trace_episodes: int = 0, env: gym.Env | None = None, progress: bool = True,
             command: str = "", rho_on_trained: bool = False) -> dict:
    """Evaluate ``method`` over ``episodes`` episodes (seeds seed + i) per training seed.

    ``rho``: RHOConfig overrides on today's defaults instead of the RHO each policy was trained with; with
    ``rho_on_trained`` they override each policy's own RHO instead (e.g. ``{"static_detour": False}``).

    Learned methods: each (train seed, policy) in ``policies`` (default: every shipped run); the env and
    wrapper settings come from the policy's JSON unless given. Returns the JSON dict of the issue's schema
    plus ``per_seed``, ``episode_records`` and ``traces`` (the first ``trace_episodes`` episodes of the
    first policy, per-decision).
    """
    A.check_method(method)
    if episodes < 1:
        raise ValueError(f"evaluate: episodes = {episodes}: expected >= 1")
    if not (0 <= seed and seed + episodes <= EVAL_SEED_LIMIT):
        raise ValueError(f"evaluate: seed = {seed}: evaluation seeds must lie in [0, {EVAL_SEED_LIMIT}) "
                         "(training episodes use the seeds above)")
    if method in A.LEARNED:
        policies = policies if policies is not None else shipped_policies(method)
        if not policies:
            raise ValueError(f"evaluate: no policy for {method!r}: none shipped under {paths.RUNS / method} "
                             "and none given with --policy")
        jobs = [(s, Path(p)) for s, p in policies]
    else:
        jobs = [(None, None)]
    per_seed, records, traces = [], [], []
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=episodes * len(jobs), desc=f"evaluate {method}", unit="ep", file=sys.stderr)
    for train_seed, pol_path in jobs:
        meta: dict = {}
        if pol_path is not None:
            meta = json.loads(pol_path.with_suffix(".json").read_text())
        e_cfg = env_config if env_config is not None else meta.get("env", book_env_config())
        w_cfg = wrapper if wrapper is not None else meta.get("wrapper", {})
        trained = A.policy_rho_config(method, meta)  # the RHO it was trained with
        r_cfg = trained if rho is None else ({**(trained or {}), **rho} if rho_on_trained else rho)
        ev = env or A.make_env(method, e_cfg, w_cfg, rho_config=r_cfg)
        agent = A.make_agent(method, pol_path)
        eps = []
        for i in range(episodes):
            ep = run_episode(ev, agent, seed + i, trace=len(traces) < trace_episodes)
            if "trace" in ep:
                traces.append({"train_seed": train_seed, "seed": seed + i, "rows": ep.pop("trace")})
            ep["train_seed"] = train_seed
            eps.append(ep)
            if bar is not None:
                bar.update(1)
        s = summarise(method, eps)
        s.update(train_seed=train_seed, policy=str(pol_path.relative_to(paths.ROOT)) if pol_path and
                 pol_path.resolve().is_relative_to(paths.ROOT) else (str(pol_path) if pol_path else None),
                 policy_sha256=manifest.sha256_of(pol_path) if pol_path else None,
                 policy_steps=meta.get("num_timesteps"))
        if method in A.WRAPPED:  # the full RHOConfig this seed's episodes ran with
            s["rho"] = A.resolved_rho(method, r_cfg)
        per_seed.append(s)
        records += eps
    if bar is not None:
        bar.close()
    out = summarise(method, records)
    wall = time.perf_counter() - t0
    out.update({
        "method": method, "episodes": episodes, "seed": seed,
        "train_seeds": [s for s, _ in jobs if s is not None],
        "policy_steps": [p.get("policy_steps") for p in per_seed] if method in A.LEARNED else None,
        "per_seed": per_seed, "episode_records": records, "traces": traces,
        "eval_wall_s": wall, "decisions_per_s": out["decisions"] / wall if wall > 0 else None,
        "provenance": manifest.provenance(command or f"python -m selfevo_lite evaluate --method {method} "
                                          f"--episodes {episodes} --seed {seed}", seed),
    })
    return out


def truncate_evaluation(part: dict, first: int) -> dict:
    """An evaluation reduced to its first ``first`` episodes per training seed (seeds seed..seed+first−1)."""
    if part["episodes"] < first:
        raise ValueError(f"truncate_evaluation: {part['method']} has {part['episodes']} episodes per seed, "
                         f"fewer than {first}")
    if part["episodes"] == first:
        return part
    out = dict(part)
    recs = [r for r in part["episode_records"] if r["seed"] < part["seed"] + first]
    out["episode_records"] = recs
    out["episodes"] = first
    out["per_seed"] = []
    for ps in part["per_seed"]:
        sub = [r for r in recs if r.get("train_seed") == ps.get("train_seed")]
        new = summarise(part["method"], sub)
        new.update({k: ps[k] for k in ("train_seed", "policy", "policy_sha256", "policy_steps", "rho") if k in ps})
        out["per_seed"].append(new)
    frac = first / part["episodes"]
    out["eval_wall_s"] = part.get("eval_wall_s", 0.0) * frac
    return out


def merge_evaluations(parts: list[dict], command: str = "", first: int | None = None) -> dict:
    """Merge evaluations of one method run separately per training seed (same --seed; with ``first``, the
    first ``first`` episodes of each part, else all parts must have the same --episodes)."""
    if not parts:
        raise ValueError("merge_evaluations: nothing to merge")
    if first is not None:
        parts = [truncate_evaluation(p, first) for p in parts]
    m = {p["method"] for p in parts}
    eps = {p["episodes"] for p in parts}
    sd = {p["seed"] for p in parts}
    if len(m) != 1 or len(eps) != 1 or len(sd) != 1:
        raise ValueError(f"merge_evaluations: parts differ in method/episodes/seed: {sorted(m)}, {sorted(eps)}, {sorted(sd)}")
    method = m.pop()
    parts = sorted(parts, key=lambda p: (p.get("train_seeds") or [-1])[0])
    records = [r for p in parts for r in p["episode_records"]]
    out = summarise(method, records)
    wall = sum(p.get("eval_wall_s", 0.0) for p in parts)
    out.update({
        "method": method, "episodes": eps.pop(), "seed": sd.pop(),
        "train_seeds": [s for p in parts for s in p.get("train_seeds", [])],
        "policy_steps": [s for p in parts for s in (p.get("policy_steps") or [])] if method in A.LEARNED else None,
        "per_seed": [s for p in parts for s in p["per_seed"]], "episode_records": records,
        "traces": [t for p in parts for t in p.get("traces", [])][:max(len(parts[0].get("traces", [])), 1)],
        "eval_wall_s": wall, "decisions_per_s": out["decisions"] / wall if wall > 0 else None,
        "merged_from": [p["provenance"]["command"] for p in parts],
        "provenance": manifest.provenance(command or "python -m selfevo_lite evaluate --merge ...", None),
    })
    return out


# --------------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------------
def _parse_set(items: list[str]) -> dict:
    import yaml

    out = {}
    for it in items or []:
        if "=" not in it:
            raise ValueError(f"--set {it!r}: expected key=value (value parsed as YAML)")
        k, v = it.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def cli_train(argv: list[str]) -> int:
    """Train one method with SB3 SAC (resumable); writes data/runs/<method>/<seed>/."""
    p = argparse.ArgumentParser(prog="python -m selfevo_lite train", description=cli_train.__doc__)
    p.add_argument("--method", required=True, choices=A.LEARNED)
    p.add_argument("--steps", type=int, default=None, help=f"SAC decisions (default: the config's, {BOOK_STEPS}; "
                   f"the paper's run: {PAPER_STEPS}, with --set buffer_size=1000000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--config", default=None, help="YAML TrainConfig (default selfevo_lite/configs/<method>.yaml)")
    p.add_argument("--resume", action="store_true", help="continue the checkpoint in --ckpt-dir if any")
    p.add_argument("--fresh", action="store_true", help="delete an existing checkpoint and start over")
    p.add_argument("--rho-change", action="store_true",
                   help="with --resume: continue a checkpoint trained with another RHO under today's (recorded in "
                        "rho_history with the step it starts at)")
    p.add_argument("--run-dir", default=None, help="shipped outputs (default data/runs/<method>/<seed>)")
    p.add_argument("--ckpt-dir", default=None, help="checkpoints (default runs_local/<method>/<seed>/ckpt)")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="TrainConfig overrides, e.g. eval_every=2000")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    cmd = "python -m selfevo_lite train " + " ".join(argv)
    info = train(a.method, a.steps, a.seed, a.config, resume=a.resume, fresh=a.fresh, overrides=_parse_set(a.set),
                 run_dir=a.run_dir, ckpt_dir=a.ckpt_dir, command=cmd, progress=not a.no_progress,
                 rho_change=a.rho_change)
    t = info["timing"]
    print(f"{a.method} seed {a.seed}: {info['num_timesteps']} decisions, {info['episodes']} episodes; "
          f"this run's segments: {t['decisions']} decisions in {t['wall_s']:.0f} s "
          f"({(t['decisions_per_s'] or 0):.1f} decisions/s)")
    return 0


def _cli_path(p: str | Path) -> str:
    """``p`` as a recorded command line should show it: relative to the working directory when it lies
    under it (so ``data/MANIFEST`` does not name the machine's folders), else as given."""
    try:
        return str(Path(p).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def cli_evaluate(argv: list[str]) -> int:
    """Evaluate one method over N episodes per training seed; writes the table's JSON."""
    p = argparse.ArgumentParser(prog="python -m selfevo_lite evaluate", description=cli_evaluate.__doc__)
    p.add_argument("--method", choices=A.METHODS, help="required unless --merge")
    p.add_argument("--merge", nargs="+", default=None, metavar="JSON",
                   help="merge per-training-seed evaluation JSONs of one method into --json instead of evaluating")
    p.add_argument("--episodes", type=int, default=paths.scale(100, 2),
                   help="episodes per training seed (with --merge: keep the first N of each part; 0 = all)")
    p.add_argument("--seed", type=int, default=1000, help="episode i uses seed + i (< 10 000 000)")
    p.add_argument("--json", required=True, help="output path")
    p.add_argument("--policy", nargs="*", default=None,
                   help="policy.pt path(s) (default: every shipped data/runs/<method>/<seed>/policy.pt)")
    p.add_argument("--trace", type=int, default=0, help="record per-decision traces of the first K episodes")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--scenario", default=None,
                   help="evaluate on a chapter-7 scenario (real_vehicle_test, mixed_traffic) instead of the "
                        "default mixed traffic; same JSON plus 'scenario'")
    p.add_argument("--rho", nargs="*", default=None, metavar="KEY=VALUE",
                   help="run the RHO with these RHOConfig overrides on today's defaults (no values: the defaults) "
                        "instead of the RHO each policy was trained with (its JSON's 'rho' block)")
    p.add_argument("--rho-on-trained", action="store_true",
                   help="apply the --rho overrides to each policy's own RHO instead of today's defaults "
                        "(e.g. --rho static_detour=false --rho-on-trained: the trained RHO without the detour)")
    a = p.parse_args(argv)
    if a.rho_on_trained and not a.rho:
        p.error("--rho-on-trained needs --rho KEY=VALUE overrides")
    cmd = "python -m selfevo_lite evaluate " + " ".join(argv)
    rho_cfg = None if a.rho is None else _parse_set(a.rho)
    res = None
    if a.merge:
        first = a.episodes if "--episodes" in argv and a.episodes > 0 else None
        res = merge_evaluations([json.loads(Path(f).read_text()) for f in a.merge], cmd, first=first)
    elif not a.method:
        p.error("--method is required (unless --merge)")
    pols = None
    if a.policy:
        pols = []
        for i, path in enumerate(a.policy):
            path = Path(path).resolve()
            if not path.exists():
                p.error(f"--policy {path}: no such policy file (expected a policy.pt state_dict beside its JSON)")
            meta = json.loads(path.with_suffix(".json").read_text()) if path.with_suffix(".json").exists() else {}
            pols.append((int(meta.get("seed", i)), path))
    if res is None and a.scenario:
        # chapter 7's scenarios sit above this module in the import order: imported only for this option
        from selfevo_lite import scenarios as SC

        if a.scenario not in SC.SCENARIOS:
            p.error(f"--scenario {a.scenario!r}: expected one of {sorted(SC.SCENARIOS)}")
        res = SC.evaluate_scenario(a.method, a.scenario, a.episodes, a.seed, pols, rho_config=rho_cfg,
                                   trace_episodes=a.trace, progress=not a.no_progress, command=cmd,
                                   rho_on_trained=a.rho_on_trained)
    if res is None:
        res = evaluate(a.method, a.episodes, a.seed, pols, rho=rho_cfg, trace_episodes=a.trace,
                       progress=not a.no_progress, command=cmd, rho_on_trained=a.rho_on_trained)
    out = Path(a.json)
    manifest.dump_json(res, out)
    if out.resolve().is_relative_to(paths.DATA):  # only shipped files are listed (a bad MANIFEST raises)
        manifest.record(out, cmd)
    cr = res["cumulative_reward"]
    print(f"{res['method']}: {res['episodes_total']} episodes, return {cr['mean']:.2f} ± {cr['std']:.2f}, "
          f"collision rate {res['collision_rate']:.3f}, success {res['success_rate']:.3f}, "
          f"speed {res['avg_speed']['mean']:.2f} m/s -> {out}")
    return 0


def cli_train_all(argv: list[str]) -> int:
    """Run the book's 9 trainings (rl, rl_rho, proposed × seeds 0, 1, 2) in stages, resuming what exists.

    Stage targets (default 5k, 10k, 25k, 50k, 100k, 200k decisions): every run reaches a stage before any
    run starts the next, so an interrupted session leaves balanced, partial curves for all runs.
    """
    p = argparse.ArgumentParser(prog="python -m selfevo_lite train-all", description=cli_train_all.__doc__)
    p.add_argument("--stages", type=int, nargs="+", default=list(STAGES))
    p.add_argument("--methods", nargs="+", default=list(A.LEARNED), choices=A.LEARNED)
    p.add_argument("--seeds", type=int, nargs="+", default=list(BOOK_SEEDS))
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    failures = 0

    def one(method: str, seed: int, target: int) -> bool:
        cmd = f"python -m selfevo_lite train --method {method} --steps {BOOK_STEPS} --seed {seed} --resume"
        cfg = load_train_config(method, total_steps=target)
        tr = Trainer(cfg, seed, command=cmd, progress=not a.no_progress)
        if tr.has_checkpoint and read_checkpoint_state(tr.ckpt_dir)["num_timesteps"] >= target:
            return True
        print(f"[train-all] {time.strftime('%H:%M:%S')} {method} seed {seed} -> {target} decisions", flush=True)
        try:
            info = tr.run(resume=True)
        except (ValueError, ImportError, OSError) as exc:  # e.g. no basic model yet: go on with the others
            print(f"[train-all] {method} seed {seed}: FAILED: {type(exc).__name__}: {exc}", flush=True)
            return False
        t = info["timing"]
        print(f"[train-all] {time.strftime('%H:%M:%S')} {method} seed {seed}: {info['num_timesteps']} decisions, "
              f"{t['decisions_per_s'] or 0:.1f} decisions/s overall", flush=True)
        return True

    for target in a.stages:
        failed = [(m, s) for s in a.seeds for m in a.methods if not one(m, s, target)]
        failed = [(m, s) for m, s in failed if not one(m, s, target)]  # one retry (a missing file may have landed)
        failures += len(failed)
    return 1 if failures else 0


def train_status(root: str | Path | None = None, methods: tuple[str, ...] | list[str] = A.LEARNED,
                 seeds: tuple[int, ...] | list[int] = BOOK_SEEDS, target: int = BOOK_STEPS,
                 workers: int = 2) -> dict:
    """Where each training run stands, read from its checkpoint's ``state.json`` (nothing is loaded or run).

    Args:
        root: the checkpoint root (:data:`LOCAL_RUNS`, i.e. ``$SELFEVO_CKPT`` or ``runs_local/``); runs are
            read from ``<root>/<method>/<seed>/ckpt``.
        methods, seeds: the runs to look at.
        target: decisions each run should reach (200k for the book).
        workers: runs trained at the same time, one core each, for the estimate of the wall time left.

    Returns:
        ``{"runs": [...], "remaining_decisions", "eta_h"}``. Each run has ``decisions`` (env steps done),
        ``rate`` (decisions/s over its checkpointed segments, as in ``run.json``'s timing: evaluations and
        pauses included; None before a segment), ``wall_h`` (training hours so far), ``last_eval`` (the newest periodic evaluation:
        step, mean return, success rate), ``first_eval_return`` and ``min_eval_return`` (over the curve),
        or ``missing`` with the reason. ``eta_h`` = Σ remaining/rate ÷ workers (hours). A run without a
        rate of its own (not started, or no segment yet) is counted at the mean rate of the same method's
        runs that have one, else of all runs that have one, and ``eta_estimated`` is then True; ``eta_h``
        is None when no run has a rate.
    """
    root = Path(root) if root is not None else LOCAL_RUNS
    runs, left = [], []  # left[i]: decisions run i still needs
    for m in methods:
        for s in seeds:
            row: dict[str, Any] = {"method": m, "seed": int(s), "rate": None}
            runs.append(row)
            try:
                st = read_checkpoint_state(root / m / str(int(s)) / "ckpt")
            except ValueError as exc:
                row["missing"] = str(exc)
                left.append(int(target))
                continue
            _, wall, rate = segment_timing(st.get("segments", []))
            curve = st.get("curve", [])
            rets = [c["eval_return_mean"] for c in curve]
            left.append(max(0, target - int(st["num_timesteps"])))
            row.update(decisions=int(st["num_timesteps"]), rate=rate, wall_h=wall / 3600,
                       last_eval=({k: curve[-1][k] for k in ("step", "eval_return_mean", "success_rate")}
                                  if curve else None),
                       first_eval_return=rets[0] if rets else None, min_eval_return=min(rets) if rets else None)
    known = [r for r in runs if r["rate"]]
    cpu_s, estimated = 0.0, False
    for r, n in zip(runs, left):
        if not n:
            continue
        rate = r["rate"]
        if not rate:
            same = [k["rate"] for k in known if k["method"] == r["method"]] or [k["rate"] for k in known]
            rate, estimated = (sum(same) / len(same) if same else None), True
        cpu_s += n / rate if rate else math.nan
    return {"root": str(root), "target": int(target), "workers": int(workers), "runs": runs,
            "remaining_decisions": sum(left), "eta_estimated": estimated,
            "eta_h": None if math.isnan(cpu_s) else cpu_s / 3600 / max(1, int(workers))}


def cli_train_status(argv: list[str]) -> int:
    """Print where each training run stands (decisions, rate, newest evaluation) and the hours left."""
    p = argparse.ArgumentParser(prog="python -m selfevo_lite train-status", description=cli_train_status.__doc__)
    p.add_argument("--root", default=None, help="checkpoint root (default $SELFEVO_CKPT or runs_local/)")
    p.add_argument("--methods", nargs="+", default=list(A.LEARNED), choices=A.LEARNED)
    p.add_argument("--seeds", type=int, nargs="+", default=list(BOOK_SEEDS))
    p.add_argument("--target", type=int, default=BOOK_STEPS, help="decisions per run (default %(default)s)")
    p.add_argument("--workers", type=int, default=2, help="runs trained at once, for the estimate")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    a = p.parse_args(argv)
    if a.target < 1 or a.workers < 1:
        p.error("--target and --workers must be positive")
    st = train_status(a.root, a.methods, a.seeds, a.target, a.workers)
    if a.json:
        print(json.dumps(st, indent=1))
        return 0
    print(f"checkpoints in {st['root']}, target {st['target']} decisions per run")
    print(f"{'method':9s} {'seed':>4s} {'decisions':>9s} {'dec/s':>6s} {'hours':>6s} {'eval@step':>9s} "
          f"{'return':>8s} {'success':>7s} {'first':>8s} {'min':>8s}")
    for r in st["runs"]:
        if "missing" in r:
            print(f"{r['method']:9s} {r['seed']:4d}  missing: {r['missing']}")
            continue
        ev = r["last_eval"] or {}
        fmt = lambda v, f: format(v, f) if v is not None else "-"  # noqa: E731
        print(f"{r['method']:9s} {r['seed']:4d} {r['decisions']:9d} {fmt(r['rate'], '6.1f')} {r['wall_h']:6.2f} "
              f"{fmt(ev.get('step'), '9d')} {fmt(ev.get('eval_return_mean'), '8.2f')} "
              f"{fmt(ev.get('success_rate'), '7.2f')} {fmt(r['first_eval_return'], '8.2f')} "
              f"{fmt(r['min_eval_return'], '8.2f')}")
    eta = st["eta_h"]
    print(f"{st['remaining_decisions']} decisions left; "
          + (f"about {eta:.1f} h with {st['workers']} workers" if eta is not None else "time left unknown")
          + (" (runs without a rate of their own counted at their method's, or else all runs', mean rate)"
             if eta is not None and st["eta_estimated"] else ""))
    return 0


def cli_evaluate_all(argv: list[str]) -> int:
    """Evaluate every shipped policy per training seed (skipping up-to-date parts), then merge per method.

    Parts go to data/results/parts/eval_<method>_s<seed>.json (recomputed when the policy's sha256 or the
    episode count changed); data/results/eval_<method>.json is the merge of the parts present. rule and
    bc_rho are evaluated once (no training seeds).
    """
    p = argparse.ArgumentParser(prog="python -m selfevo_lite evaluate-all", description=cli_evaluate_all.__doc__)
    p.add_argument("--methods", nargs="+", default=list(A.METHODS), choices=A.METHODS)
    p.add_argument("--seeds", type=int, nargs="+", default=list(BOOK_SEEDS))
    p.add_argument("--episodes", type=int, default=paths.scale(100, 2))
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--trace", type=int, default=2)
    a = p.parse_args(argv)
    parts_dir = paths.RESULTS / "parts"
    for m in a.methods:
        common = ["--episodes", str(a.episodes), "--seed", str(a.seed), "--trace", str(a.trace), "--no-progress"]
        if m not in A.LEARNED:
            out = paths.RESULTS / f"eval_{m}.json"
            if out.exists() and json.loads(out.read_text()).get("episodes", 0) >= a.episodes:
                continue
            cli_evaluate(["--method", m, "--json", _cli_path(out)] + common)
            continue
        parts = []
        for sd in a.seeds:
            pol = paths.RUNS / m / str(sd) / "policy.pt"
            if not pol.exists():
                continue
            out = parts_dir / f"eval_{m}_s{sd}.json"
            fresh = True
            if out.exists():
                old = json.loads(out.read_text())
                fresh = not (old.get("episodes", 0) >= a.episodes and old.get("seed") == a.seed
                             and old["per_seed"][0].get("policy_sha256") == manifest.sha256_of(pol))
            if fresh:
                cli_evaluate(["--method", m, "--policy", _cli_path(pol), "--json", _cli_path(out)] + common)
            parts.append(out)
        if parts:  # a part may hold more episodes than asked (an earlier, longer evaluation): keep the first N
            cli_evaluate(["--merge"] + [_cli_path(x) for x in parts] + ["--episodes", str(a.episodes),
                                                                         "--json", _cli_path(paths.RESULTS / f"eval_{m}.json")])
    return 0
