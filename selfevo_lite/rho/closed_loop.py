"""The RHO in closed loop: a stand-in target policy, the controller object, the env loop, a braking leader.

| name | what |
|---|---|
| :func:`gap_target` | a simple stand-in for the policy's target [v_f, d_f]: cruise, pick the freest lane |
| :class:`RHOController` | the small object a decision loop calls each step: target → controls (k, 2) |
| :func:`drive` | drive the chapter-1 env with the RHO (optional η snap of d_f), one row per decision |
| :func:`braking_leader` | car following against a leader braking to a stop, without the env |
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np
from tqdm.auto import tqdm

from selfevo_lite import discretise
from selfevo_lite.kinematics import step_scalar
from selfevo_lite.rho.config import PlanResult, RHOConfig
from selfevo_lite.rho.optimizer import RecedingHorizonOptimizer
from selfevo_lite.scene import EgoView, Participant, Scene


def gap_target(scene: Scene, v_cruise: float | None = None, switch_gain_m: float = 15.0,
               horizon_m: float = 60.0) -> tuple[float, float]:
    """A simple stand-in for the policy's target [v_f (m/s), d_f (m)]: cruise, pick the freest lane.

    For the ego's lane and its neighbours, the free distance ahead is the gap to the nearest participant
    in that lane (pedestrians crossing count in every lane they overlap); the ego moves to a neighbour
    lane when its gap is ``switch_gain_m`` longer. v_f = ``v_cruise`` (default 0.8·v_max), reduced
    to the lead's speed when the chosen lane's gap is under ``horizon_m``. Used by the chapter-5 demos,
    the tests and the benchmark until the basic model (chapter 2) drives the loop.
    """
    ego = scene.ego
    v_cruise = 0.8 * scene.v_max if v_cruise is None else float(v_cruise)
    centres = np.asarray(scene.lane_centers if scene.lane_centers else (ego.y,), dtype=float)
    cur = int(np.argmin(np.abs(centres - ego.y)))
    half = 0.5 * float(scene.lane_width)
    gaps = np.full(len(centres), np.inf)
    lead_v = np.full(len(centres), v_cruise)
    for p in scene.participants:
        dx = p.x - ego.x
        if dx <= 0:
            continue
        ext = 0.5 * (abs(math.sin(p.heading)) * p.length + abs(math.cos(p.heading)) * p.width)
        for li, c in enumerate(centres):
            if abs(p.y - c) < half + ext:
                if dx < gaps[li]:
                    gaps[li] = dx
                    lead_v[li] = p.vx
    best = cur
    for li in (cur - 1, cur + 1):
        if 0 <= li < len(centres) and gaps[li] > gaps[best] + switch_gain_m:
            best = li
    v_f = v_cruise if gaps[best] > horizon_m else float(np.clip(lead_v[best], 0.0, v_cruise))
    return float(v_f), float(centres[best])


class RHOController:
    """The small object a decision loop (the SAC wrapper, chapter 3) calls every decision step.

    ``RHOController(env_cfg, rho_cfg).act(scene, v_f, d_f) -> controls (k, 2)`` with k the env's
    ``decision_steps``; :attr:`last` is the full :class:`PlanResult`. ``reset()`` between episodes.
    """

    def __init__(self, env_cfg: dict | None = None, rho_cfg: RHOConfig | dict | None = None):
        env_cfg = dict(env_cfg or {})
        self.decision_steps = int(env_cfg.get("decision_steps", 1))
        if self.decision_steps < 1:
            raise ValueError(f"RHOController: env_cfg['decision_steps'] = {self.decision_steps!r}: expected an integer >= 1")
        self.optimizer = RecedingHorizonOptimizer(rho_cfg)
        if self.decision_steps > self.optimizer.cfg.horizon_steps:
            raise ValueError(f"RHOController: decision_steps = {self.decision_steps} exceeds the horizon "
                             f"N_p = {self.optimizer.cfg.horizon_steps}")
        self.last: PlanResult | None = None

    def reset(self) -> None:
        self.optimizer.reset()
        self.last = None

    def act(self, scene: Scene, v_f: float, d_f: float) -> np.ndarray:
        """Controls for the next decision period, shape (decision_steps, 2) = [v (m/s), δ_f (rad)]."""
        self.last = self.optimizer.solve(scene, v_f, d_f)
        return np.asarray(self.last.controls[: self.decision_steps], dtype=float)


#: per-decision fields :func:`drive` records
DRIVE_FIELDS = ("episode", "time_s", "x", "y", "speed", "heading", "v_f", "d_f", "d_target", "status", "solver_status",
                "success",
                "fallback", "solve_ms", "solver_ms", "iterations", "active_obstacle", "obstacle_rows", "active_rate",
                "active_road", "min_gap_m", "reward", "crashed", "arrived")


def drive(env: Any, target_fn: Callable[[Scene], tuple[float, float]] = gap_target, steps: int = 200,
          seed: int = 0, optimizer: RecedingHorizonOptimizer | None = None, eta: float | None = None,
          kappa: float | None = None, sigma: float | None = None, span: str | None = None,
          episodes: int | None = None, keep_plans: bool = False, progress: bool = False) -> dict:
    """Drive the chapter-1 env with the RHO: each decision step target → (optional η snap) → plan → env.

    Args:
        env: a ``MixedTrafficEnv`` (or a gymnasium wrapper of one): ``env.unwrapped.scene()`` and
            ``env.unwrapped.step_controls``; its ``decision_steps`` controls are applied per decision.
        target_fn: scene → (v_f (m/s), d_f (m)), e.g. :func:`gap_target` (default), the basic model, SAC.
        steps: decision steps in total (episodes restart with seed + i on termination/truncation).
        seed: the first episode's seed.
        optimizer: a :class:`RecedingHorizonOptimizer` (default: a new one with the default config).
        eta, kappa, sigma, span: if ``eta`` is given, d_f is snapped to the η grid (chapter 4) first.
        episodes: stop after this many episodes (None: only ``steps`` limits).
        keep_plans: also return the list of :class:`PlanResult` objects.
    Returns:
        dict with one array per :data:`DRIVE_FIELDS` entry (one row per decision), plus ``wall_s``
        (total wall time), ``steps_per_s`` (decisions per second, env + RHO), ``episodes``, ``crashes``,
        ``arrivals`` and, with ``keep_plans``, ``plans``.
    """
    if not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"drive: steps = {steps!r}: expected an integer >= 1")
    opt = optimizer or RecedingHorizonOptimizer()
    base = env.unwrapped
    k = int(getattr(base, "config", {}).get("decision_steps", 1)) if isinstance(getattr(base, "config", None), dict) else 1
    kappa = discretise.KAPPA if kappa is None else kappa
    sigma = discretise.SIGMA if sigma is None else sigma
    span = discretise.DEFAULT_SPAN if span is None else span
    rows: dict[str, list] = {f: [] for f in DRIVE_FIELDS}
    plans = []
    ep = 0
    env.reset(seed=seed)
    opt.reset()
    crashes = arrivals = 0
    it = range(int(steps))
    if progress:
        it = tqdm(it, desc="drive", leave=False)
    t0 = time.perf_counter()
    for _ in it:
        scene = base.scene()
        v_f, d_f = target_fn(scene)
        d_target = d_f
        if eta is not None:
            d_target = discretise.snap_for_scene(scene, d_f, eta, kappa, sigma, span)
        plan = opt.solve(scene, v_f, d_target)
        _, reward, term, trunc, info = base.step_controls(plan.controls[:k])
        if keep_plans:
            plans.append(plan)
        act = plan.active or {}
        for f, v in (("episode", ep), ("time_s", scene.time_s), ("x", scene.ego.x), ("y", scene.ego.y),
                     ("speed", scene.ego.speed), ("heading", scene.ego.heading), ("v_f", v_f), ("d_f", d_f),
                     ("d_target", d_target), ("status", plan.status), ("solver_status", plan.solver_status),
                     ("success", plan.success),
                     ("fallback", plan.fallback), ("solve_ms", plan.solve_time_ms), ("solver_ms", plan.solver_time_ms),
                     ("iterations", plan.iterations), ("active_obstacle", act.get("obstacle", 0)),
                     ("obstacle_rows", act.get("obstacle_rows", 0)), ("active_rate", act.get("rate", 0)),
                     ("active_road", act.get("road", 0)), ("min_gap_m", plan.min_clearance_m), ("reward", reward),
                     ("crashed", bool(info.get("crashed", False))), ("arrived", bool(info.get("arrived", False)))):
            rows[f].append(v)
        if term or trunc:
            crashes += int(bool(info.get("crashed", False)))
            arrivals += int(bool(info.get("arrived", False)))
            ep += 1
            if episodes is not None and ep >= episodes:
                break
            env.reset(seed=seed + ep)
            opt.reset()
    wall = time.perf_counter() - t0
    out = {f: np.asarray(v) for f, v in rows.items()}
    n = len(rows["x"])
    out.update(wall_s=wall, steps_per_s=n / wall if wall > 0 else math.inf, episodes=ep, crashes=crashes,
               arrivals=arrivals)
    if keep_plans:
        out["plans"] = plans
    return out


def braking_leader(cfg: RHOConfig | dict | None = None, leader_decel_mps2: float = 6.0, gap_m: float = 25.0,
                   speed_mps: float = 12.0, brake_at_s: float = 1.0, v_f: float = 14.0, decisions: int = 16,
                   decision_steps: int = 5) -> dict:
    """Car following against a leader that brakes to a stop, in closed loop, without the env.

    The ego (centre at x = 0, lane centre y = 4 m, ``speed_mps``) follows a 5 m long leader whose centre is
    ``gap_m`` ahead at the same speed; from ``brake_at_s`` on the leader brakes at ``leader_decel_mps2`` to a
    stop. Every decision the RHO plans towards [v_f, 4 m] (keep the lane, faster than the leader) from the
    constant-velocity prediction it always uses, and the first ``decision_steps`` controls are applied with
    the bicycle model — open loop for the decision period (0.5 s), as the SAC wrapper runs it with
    ``recheck=False``; the leader's braking is what the safe-stop rows alone must answer.

    Returns a dict of arrays over the 0.1 s steps — ``t_s``, ``ego_x_m``, ``ego_v_mps``, ``lead_x_m``,
    ``lead_v_mps``, ``gap_m`` (bumper to bumper; negative = the cars overlap) — plus ``status`` (one RHO status
    per decision) and ``min_gap_m``.
    """
    opt = RecedingHorizonOptimizer(cfg)
    T = opt.cfg.dt_s
    lanes = dict(l_min=-2.0, l_max=10.0, lane_centers=(0.0, 4.0, 8.0), lane_width=4.0)
    x, y, phi, v, d = 0.0, 4.0, 0.0, float(speed_mps), 0.0
    xl, vl, t = float(gap_m), float(speed_mps), 0.0
    out = {k: [] for k in ("t_s", "ego_x_m", "ego_v_mps", "lead_x_m", "lead_v_mps", "gap_m")}
    status = []
    for _ in range(int(decisions)):
        sc = Scene(t, EgoView(x, y, phi, v, d), (Participant("vehicle", 1, xl, 4.0, 5.0, 2.0, 0.0, vl),), **lanes)
        plan = opt.solve(sc, v_f, 4.0)
        status.append(plan.status)
        for u in plan.controls[:decision_steps]:
            v, d = float(u[0]), float(u[1])
            x, y, phi = step_scalar(x, y, phi, v, d, T, opt.cfg.wheelbase_m)
            t += T
            if t > brake_at_s + 1e-9:
                vl = max(0.0, vl - leader_decel_mps2 * T)
            xl += vl * T
            for k, val in zip(out, (t, x, v, xl, vl, (xl - 2.5) - (x + 2.5))):
                out[k].append(val)
    res = {k: np.asarray(val) for k, val in out.items()}
    res["status"] = status
    res["min_gap_m"] = float(res["gap_m"].min())
    return res
