"""Chapter 6: evaluation of the five methods (paper section VI.A) and of chapter 7's scenarios.

Commands (``python -m selfevo_lite <cmd> --help`` for options; their command lines are read by
:mod:`selfevo_lite.study.evaluation_cli`):

* ``evaluate --method {rl,rule,bc_rho,rl_rho,proposed} --episodes N --seed S --out PATH`` — the
  table's statistics over N episodes (per training seed for learned methods); ``--scenario NAME`` runs
  them on a chapter-7 scenario (:func:`evaluate_scenario`);
* ``evaluate-all`` — every shipped policy per training seed, merged per method.

Episode ``i`` of an evaluation resets with seed ``seed + i``; every policy is evaluated with the RHO it
was trained with (the ``rho`` block of its JSON) unless ``--rho`` says otherwise, and scored with the
paper's reward whatever reward it was trained with
(:func:`~selfevo_lite.method_setup.scoring_env_config`); :class:`~selfevo_lite.method_setup.MethodSetup` resolves both.

The metrics that separate the methods beyond return, speed and collisions, in every episode record
(computed by :class:`selfevo_lite.study.metrics.EpisodeMeter` from the scene after every 0.1 s sim step and the
wrapper's :class:`~selfevo_lite.mixing.Decision`; None where not defined):

| field | unit | meaning |
|---|---|---|
| route_completion | – | fraction of the route (ego's front at reset → destination x) driven; 1.0 on arrival |
| time_to_destination_s | s | simulated time to arrival (sim steps × 0.1 s); None unless arrived |
| distance_m | m | path length driven (sum of the sim steps' displacements) |
| collision_type | – | 'vehicle', 'pedestrian', 'obstacle' or 'road edge'; None without a collision |
| min_ttc_lead_s | s | smallest time to collision with the lead vehicle in the ego's lane (None: never closing) |
| min_ttc_pedestrian_s | s | smallest time until the ego's front reaches a pedestrian whose path crosses its corridor |
| min_clearance_pedestrian_m | m | smallest footprint distance to a pedestrian within 60 m (≥ 0; None: none came near) |
| peak_abs_jerk_mps3 | m/s³ | peak |d|a|/dt|, |a| = √(a_x² + a_y²) (nuPlan's ``ego_jerk``) |
| peak_abs_lon_jerk_mps3 | m/s³ | peak |da_x/dt| |
| peak_abs_lat_accel_mps2 | m/s² | peak |a_y| = |v · yaw rate| |
| comfortable_share | – | share of sim steps within nuPlan's ``ego_is_comfortable`` limits (:data:`~selfevo_lite.study.metrics.NUPLAN_COMFORT`) |
| rho_speed_gap_mps | m/s | mean over decisions of |v_f(a_mix) − the speed at the decision's end| (RHO methods) |
| rho_lateral_gap_m | m | mean over decisions of |d_f(a_mix) − the ego's y at the decision's end| (RHO methods) |
| rho_target_shift_m | m | mean over decisions of |δf_closest + detour − d_f(a_mix)|: how far the η snap and the RHO's detour moved the lateral target |
| step_outs | – | every pedestrian who stepped out during the episode (:func:`step_out_records`): the ego's speed (m/s) and front gap (m) at that moment, whether she was a close step-out, whether the ego hit her |

Their summary (:func:`selfevo_lite.study.stats.summarise`, key ``"metrics"``): for each scalar field above
``{"mean", "std", "ci95", "n"}`` over the episodes where it is defined, plus ``km_driven`` (km) and
``collisions_per_1000km`` ``{type: rate, "all": rate}`` (collisions per 1,000 km driven).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from selfevo_lite import agents, manifest, paths
from selfevo_lite.config import UserError
from selfevo_lite.kinematics import DT_S
from selfevo_lite.method_setup import MethodSetup, SetupChanges
from selfevo_lite.sim.scenarios import resolve_scenario
from selfevo_lite.study.episode_loop import EpisodeObserver, Step, drive_episode
from selfevo_lite.study.metrics import EpisodeMeter
from selfevo_lite.study.stats import nanmean, summarise
from selfevo_lite.train_config import EVAL_SEED_LIMIT

TRACE_KEYS = ("lam", "eta", "n", "d_closest", "rho_solve_ms", "basic_ms")


def decision_period_s(env: gym.Env) -> float:
    """One decision of ``env`` in simulated seconds: its ``decision_steps`` × the sim step T."""
    return env.unwrapped.env_cfg.decision_steps * DT_S


def step_out_records(env: gym.Env) -> list[dict]:
    """Every pedestrian of ``env``'s episode who has stepped out so far, as ``{"speed_mps", "gap_m", "close",
    "hit"}``: the ego's speed (m/s) and the gap from its front to her near side (m, along the road) at the
    moment she stepped out (:class:`~selfevo_lite.sim.road_users.Pedestrian`'s ``ego_speed_at_step_out_mps``
    and ``ego_gap_at_step_out_m``), whether she was a close step-out of the calibrated variant, and whether
    the ego collided with her (a pedestrian is marked crashed only by a contact the ego's at-fault rule
    counts). Chapter 6's P(collision | ego speed at step-out) is read from these."""
    out = []
    for ped in env.unwrapped.pedestrians():
        if ped.ego_speed_at_step_out_mps is None:
            continue
        out.append({"speed_mps": round(float(ped.ego_speed_at_step_out_mps), 4),
                    "gap_m": round(float(ped.ego_gap_at_step_out_m), 3), "close": bool(ped.close),
                    "hit": bool(ped.crashed)})
    return out


def run_episode(env: gym.Env, agent: agents.Agent, seed: int, trace: bool = False,
                observers: Sequence[EpisodeObserver] = ()) -> dict:
    """Run one episode (reset with ``seed``) with ``agent.act(obs, env)``; return its statistics.

    Returns ``{"seed", "return", "decisions", "sim_time_s", "avg_speed", "crashed", "arrived",
    "fallback_rate", "lambda_mean", "eta_mean", "n_mean", "rho_replans" (re-solves between decisions; None
    without an RHO), "rho_detours" (decisions whose lateral target the RHO's static detour moved; None
    without an RHO), "lambda_by_context", "wall_s"}``, the metric fields of the module docstring and, with
    ``trace``, ``"trace"``: a list of per-decision dicts (time, ego pose, ã, a, λ, η, n, a_mix, δf, reward),
    read from the wrapper's :class:`~selfevo_lite.mixing.Decision` (methods without one: the raw action),
    and ``"sim"``: the ego's speed (m/s) and heading (rad) after every 0.1 s sim step
    (``{"speed_mps": [...], "heading_rad": [...]}``), for what happens inside a decision.

    The loop is :func:`~selfevo_lite.study.episode_loop.drive_episode`; the statistics, the metrics meter and
    the trace are its observers (:class:`EpisodeSummary`, :class:`MeterObserver`, :class:`TraceRows`), after
    which ``observers`` see every decision too.
    """
    t0 = time.perf_counter()
    meter = MeterObserver()
    stats = EpisodeSummary(meter)
    rows = TraceRows() if trace else None
    watching = [meter, stats] + ([rows] if rows is not None else []) + list(observers)
    last = drive_episode(env, agent, seed, watching)
    out = stats.record(env, last, seed)
    out["wall_s"] = time.perf_counter() - t0
    if out["crashed"]:
        out["crash"] = crash_report(env, last.info, stats.prev_y, decision_period_s(env), stats.statuses[-3:],
                                    stats.lams[-1] if stats.lams else None)
    if rows is not None:
        out["trace"] = rows.rows
        out["sim"] = {"speed_mps": [round(float(v), 4) for v in meter.meter.speed],
                      "heading_rad": [round(float(h), 5) for h in meter.meter.heading]}
    return out


class MeterObserver(EpisodeObserver):
    """The episode's :class:`~selfevo_lite.study.metrics.EpisodeMeter` (:attr:`meter`): built from the reset scene,
    fed every 0.1 s sim step and every decision."""

    meter: EpisodeMeter

    def on_reset(self, env: gym.Env, obs: np.ndarray) -> None:
        self.meter = EpisodeMeter.from_reset(env.unwrapped.scene())
        env.unwrapped.sim_step_listeners.append(self.meter.on_sim_step)

    def on_step(self, env: gym.Env, step: Step) -> None:
        if step.decision is not None:
            self.meter.on_decision(step.decision, env.unwrapped.scene())

    def on_close(self, env: gym.Env) -> None:
        listeners = env.unwrapped.sim_step_listeners
        if hasattr(self, "meter") and self.meter.on_sim_step in listeners:
            listeners.remove(self.meter.on_sim_step)


class EpisodeSummary(EpisodeObserver):
    """What :func:`run_episode` returns of an episode: return, speeds, the wrapper's λ, η, n and fallbacks,
    the RHO's re-solves and detours, λ per context; :meth:`record` with the meter's metrics."""

    def __init__(self, meter: MeterObserver) -> None:
        self.meter = meter
        self.ret, self.speeds, self.lams, self.etas, self.ns, self.fbs = 0.0, [], [], [], [], []
        self.replans = self.detours = 0
        self.statuses: list[str] = []
        self.ctx: dict[str, list[float]] = {}
        self.prev_y: float | None = None
        self.decisions = 0

    def on_reset(self, env: gym.Env, obs: np.ndarray) -> None:
        self.prev_y = env.unwrapped.scene().ego.y

    def on_step(self, env: gym.Env, step: Step) -> None:
        self.decisions += 1
        self.ret += step.reward
        self.speeds.append(float(step.info.get("speed", math.nan)))
        dec = step.decision
        if dec is not None:
            self.statuses.append(dec.rho_status)
            self.replans += dec.rho_replans
            self.detours += int(abs(dec.rho_detour_m) > 0)
            self.lams.append(dec.lam); self.etas.append(dec.eta); self.ns.append(dec.n); self.fbs.append(dec.rho_fallback)
            self.ctx.setdefault(dec.context, []).append(dec.lam)
        if not (step.terminated or step.truncated):
            self.prev_y = env.unwrapped.scene().ego.y

    def record(self, env: gym.Env, last: Step, seed: int) -> dict:
        """The episode's statistics after its ``last`` decision (keys: :func:`run_episode`)."""
        info, fbs = last.info, self.fbs
        k = env.unwrapped.env_cfg.decision_steps
        out = {
            "seed": int(seed), "return": self.ret, "decisions": self.decisions, "sim_time_s": self.decisions * k * DT_S,
            "avg_speed": nanmean(self.speeds), "crashed": bool(info.get("crashed", False)),
            "arrived": bool(info.get("arrived", False)),
            "fallback_rate": nanmean([float(f) for f in fbs]) if fbs else None,
            "lambda_mean": nanmean(self.lams) if self.lams else None,
            "eta_mean": nanmean(self.etas) if self.etas else None,
            "n_mean": nanmean(self.ns) if self.ns else None,
            "rho_replans": self.replans if fbs else None,
            "rho_detours": self.detours if fbs else None,
            "lambda_by_context": {c: [float(sum(v)), len(v)] for c, v in self.ctx.items()},
        }
        collision = (info.get("collided_with") or ("road edge" if info.get("off_road") else "unknown")) \
            if out["crashed"] else None
        out.update(self.meter.meter.record(out["arrived"], collision))
        out["step_outs"] = step_out_records(env)
        return out


class TraceRows(EpisodeObserver):
    """The episode decision by decision (:attr:`rows`): time, ego pose, ã, a, λ, η, n, a_mix, δf, reward
    from the wrapper's :class:`~selfevo_lite.mixing.Decision` (methods without one: the raw action)."""

    def __init__(self) -> None:
        self.rows: list[dict] = []

    def on_step(self, env: gym.Env, step: Step) -> None:
        k = env.unwrapped.env_cfg.decision_steps
        ego, dec = env.unwrapped.scene().ego, step.decision
        row = {"decision": step.index, "time_s": (step.index + 1) * k * DT_S, "reward": step.reward,
               "speed": float(step.info.get("speed", math.nan)), "x": ego.x, "y": ego.y}
        if dec is not None:
            for key in ("a_tilde", "a", "a_mix"):
                v = getattr(dec, key)
                row[f"{key}_v"], row[f"{key}_d"] = float(v[0]), float(v[1])
            row.update({key: float(getattr(dec, key)) for key in TRACE_KEYS})
            row.update(context=dec.context, rho_status=dec.rho_status)
        else:
            row.update({f"action_{j}": float(v) for j, v in enumerate(np.asarray(step.action).reshape(-1))})
        self.rows.append(row)


def crash_report(env: gym.Env, info: dict, prev_y: float | None, period_s: float, last_status: list[str],
                 last_lambda: float | None) -> dict:
    """What a collision was, read from the final scene (computed, for the table's "why" section).

    Returns ``{"with", "cause", "close_step_out", "dx_m", "dy_m", "other_speed_mps", "ego_speed_mps",
    "ego_lateral_mps", "lane_change", "rho_status_last", "lambda_last"}``: the kind of participant hit (or
    'road edge'), whether she was a close step-out (env info ``collided_close_step_out``: a pedestrian of
    the ``calibrated`` scenario who stepped out inside a fast driver's stopping distance but beyond the
    cautious driver's, so that driving no faster than ``pedestrian_cautious_speed_mps`` avoids her), its
    position relative to the ego (m, road frame, y to the ego's right), the ego's lateral speed over the
    last decision (m/s), whether the ego was between lanes (more than 1 m from a lane centre or moving
    sideways faster than 0.5 m/s), and a one-phrase ``cause`` such as 'vehicle ahead, during a lane change'
    ('ahead' / 'behind': the other's centre more than 1 m in front of / behind the ego's, else 'beside').
    """
    rep: dict[str, Any] = {"with": info.get("collided_with") or ("road edge" if info.get("off_road") else "unknown"),
                           "close_step_out": bool(info.get("collided_close_step_out", False)),
                           "rho_status_last": list(last_status), "lambda_last": last_lambda}
    sc = env.unwrapped.scene()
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
    rep["cause"] = (rep["with"] + where + (", during a lane change" if lane_change else ", in lane")
                    + (", close step-out" if rep["close_step_out"] else ""))
    return rep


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


def shipped_policy_env(method: str, train_seed: int, rho_changes: dict | None = None,
                       planner: Any = None) -> tuple[gym.Env, agents.Agent]:
    """The env and agent an evaluation drives the shipped policy of ``method``, training seed ``train_seed``
    with (:func:`evaluate`, one policy, no overrides: :meth:`MethodSetup.of_policy`), with ``rho_changes`` on the
    RHO it was trained with (or ``planner`` instead); for driving one evaluation episode again, step by
    step (``env.reset(seed=s)`` with the episode's seed gives the same episode)."""
    path = agents.default_policy_path(method, train_seed)
    policy, trained = agents.load_policy(path)
    setup = MethodSetup.of_policy(method, policy.meta, trained, SetupChanges(rho=rho_changes, rho_on_trained=True),
                                  policy=path)
    return setup.make_env(planner=planner), agents.make_agent(method, policy)


def timed_out(record: dict) -> bool:
    """An episode that ran out of time: neither a collision nor an arrival (an evaluation's episode record,
    or a training episode's row of ``episodes.csv``, whose flags read as 0.0 / 1.0)."""
    return not (float(record["crashed"]) or float(record["arrived"]))


@dataclass(frozen=True)
class Traces:
    """Which episodes an evaluation records decision by decision: the first ``episodes`` of the first
    policy, or with ``each`` the first ``episodes`` of every policy."""

    episodes: int = 0
    each: bool = False


def _jobs(method: str, policies: list[tuple[int, Path]] | None) -> list[tuple[int | None, Path | None]]:
    """(training seed, policy path) of each policy an evaluation of ``method`` drives: ``policies``, else
    every shipped run; ``[(None, None)]`` for a method without a policy."""
    if method not in agents.LEARNED:
        return [(None, None)]
    policies = policies if policies is not None else shipped_policies(method)
    if not policies:
        raise UserError(f"evaluate: no policy for {method!r}: none shipped under {paths.RUNS / method} "
                        "and none given with --policy")
    return [(s, Path(p)) for s, p in policies]


def _seed_summary(method: str, eps: list[dict], train_seed: int | None, pol_path: Path | None, meta: dict,
                  run_rho: Any, bm_sha: str | None) -> dict:
    """The ``per_seed`` entry of one policy's episodes: their summary, the policy (path, sha256, decisions),
    the reward it was trained with where it differs, the full RHOConfig its episodes ran with, the basic
    model's sha256."""
    s = summarise(method, eps)
    s.update(train_seed=train_seed, policy=str(pol_path.relative_to(paths.ROOT)) if pol_path and
             pol_path.resolve().is_relative_to(paths.ROOT) else (str(pol_path) if pol_path else None),
             policy_sha256=manifest.sha256_of(pol_path) if pol_path else None,
             policy_steps=meta.get("num_timesteps"))
    if (meta.get("env") or {}).get("reward"):  # trained with other coefficients, scored with the paper's
        s["trained_reward"] = dict(meta["env"]["reward"])
    if method in agents.WRAPPED:  # the full RHOConfig this seed's episodes ran with
        s["rho"] = agents.rho_record(run_rho)
    if bm_sha:
        s["basic_model_sha256"] = bm_sha
    return s


def evaluate(method: str, episodes: int, seed: int = 1000, policies: list[tuple[int, Path]] | None = None,
             changes: SetupChanges | None = None, traces: int | Traces = 0, env: gym.Env | None = None,
             progress: bool = True) -> dict:
    """Evaluate ``method`` over ``episodes`` episodes (seeds seed + i) per training seed.

    Learned methods: each (train seed, policy) in ``policies`` (default: every shipped run), driven as
    :meth:`MethodSetup.of_policy <selfevo_lite.method_setup.MethodSetup.of_policy>` sets it up from the
    policy's JSON with ``changes`` (:class:`~selfevo_lite.method_setup.SetupChanges`: another env, wrapper or
    basic model, an env variant, RHO changes on the defaults or on each policy's own RHO, a chapter-7
    scenario). With ``changes.scenario`` every episode runs on that scenario (:func:`evaluate_scenario`):
    its env is built once, with the first policy's env, wrapper and RHO. An env variant is recorded as
    ``"env_variant"``, the basic model's sha256 as ``basic_model_sha256``. ``env``: run on this env instead
    of building one. ``traces``: the episodes recorded decision by decision (:class:`Traces`; an int: the
    first that many of the first policy). The provenance names the ``evaluate`` command of these
    arguments; a command line that ran it records itself there instead (``evaluate``, ``rho-ablation``).

    Returns the table's JSON dict plus ``per_seed``, ``episode_records`` and ``traces``, each
    ``{"train_seed", "seed", "rows": per-decision dicts, "sim": per-sim-step speed and heading}``.
    """
    changes = changes or SetupChanges()
    traces = traces if isinstance(traces, Traces) else Traces(int(traces))
    variant, scenario = changes.variant, changes.scenario
    agents.check_method(method)
    if episodes < 1:
        raise UserError(f"evaluate: episodes = {episodes}: expected >= 1")
    if not (0 <= seed and seed + episodes <= EVAL_SEED_LIMIT):
        raise UserError(f"evaluate: seed = {seed}: evaluation seeds must lie in [0, {EVAL_SEED_LIMIT}) "
                        "(training episodes use the seeds above)")
    jobs = _jobs(method, policies)
    per_seed, records, traced = [], [], []
    t0 = time.perf_counter()
    bar = tqdm(total=episodes * len(jobs), desc=f"evaluate {method}", unit="ep", file=sys.stderr) if progress else None
    scenario_rho = None
    for train_seed, pol_path in jobs:
        policy, trained, meta = None, None, {}
        if pol_path is not None:
            policy, trained = agents.load_policy(pol_path)
            meta = policy.meta
        setup = MethodSetup.of_policy(method, meta, trained, changes, policy=pol_path,
                                      resolve_basic_model=env is None)
        run_rho = setup.rho
        if env is None and scenario is not None:  # one scenario env, with the first policy's settings
            env = setup.make_env(scenario=scenario, seed=seed)
            scenario_rho = run_rho
        if scenario_rho is not None:
            run_rho = scenario_rho
        ev = env or setup.make_env()
        bm_sha = getattr(getattr(ev, "basic_model", None), "weights_sha256", None)
        agent = agents.make_agent(method, policy)
        eps = []
        traced_before = len(traced) if traces.each else 0
        for i in range(episodes):
            ep = run_episode(ev, agent, seed + i, trace=len(traced) - traced_before < traces.episodes)
            if "trace" in ep:
                traced.append({"train_seed": train_seed, "seed": seed + i, "rows": ep.pop("trace"), "sim": ep.pop("sim")})
            eps.append({**ep, "train_seed": train_seed})
            if bar is not None:
                bar.update(1)
        per_seed.append(_seed_summary(method, eps, train_seed, pol_path, meta, run_rho, bm_sha))
        records += eps
    if bar is not None:
        bar.close()
    out = summarise(method, records)
    wall = time.perf_counter() - t0
    out.update({
        "method": method, "episodes": episodes, "seed": seed,
        "train_seeds": [s for s, _ in jobs if s is not None],
        "policy_steps": [p.get("policy_steps") for p in per_seed] if method in agents.LEARNED else None,
        "per_seed": per_seed, "episode_records": records, "traces": traced,
        "eval_wall_s": wall, "decisions_per_s": out["decisions"] / wall if wall > 0 else None,
        "provenance": manifest.provenance(f"python -m selfevo_lite evaluate --method {method} --episodes {episodes} "
                                          f"--seed {seed}" + (f" --scenario {scenario}" if isinstance(scenario, str)
                                                              else ""), seed),
    })
    if variant is not None:
        out["env_variant"] = variant
    return _with_shared_basic_model(out, per_seed)


def _with_shared_basic_model(out: dict, per_seed: list[dict]) -> dict:
    """``out`` with ``basic_model_sha256`` at the top where every policy drove the same basic model."""
    shas = {p["basic_model_sha256"] for p in per_seed if p.get("basic_model_sha256")}
    if len(shas) == 1:
        out["basic_model_sha256"] = shas.pop()
    return out


def evaluate_scenario(method: str, scenario: Any, episodes: int, seed: int = 0, policies: list | None = None,
                      changes: SetupChanges | None = None, traces: int | Traces = 0, progress: bool = True) -> dict:
    """:func:`evaluate` on chapter 7's scenario ``scenario`` (same JSON schema, plus ``"scenario"``):
    episode i is the scenario variant of seed ``seed + i``.

    Learned methods use ``policies`` [(train seed, policy.pt), ...] (default: every shipped run); the env
    below the scenario gets the first policy's training ``env`` config (its ``decision_steps``), the
    others the book's env config, and every episode runs with the first policy's RHO (``changes.rho``:
    changes on the defaults, or with ``changes.rho_on_trained`` on that RHO). This is what
    ``evaluate --scenario NAME`` runs.
    """
    resolve_scenario(scenario)
    res = evaluate(method, episodes, seed, policies, replace(changes or SetupChanges(), scenario=scenario), traces,
                   progress=progress)
    res["scenario"] = scenario if isinstance(scenario, str) else getattr(scenario, "__name__", "custom")
    return res


def truncate_evaluation(part: dict, first: int) -> dict:
    """An evaluation reduced to its first ``first`` episodes per training seed (seeds seed..seed+first−1),
    every summary (the top level's and each seed's) recomputed from those episodes."""
    if part["episodes"] < first:
        raise UserError(f"truncate_evaluation: {part['method']} has {part['episodes']} episodes per seed, "
                         f"fewer than {first}")
    if part["episodes"] == first:
        return part
    recs = [r for r in part["episode_records"] if r["seed"] < part["seed"] + first]
    out = {**part, **summarise(part["method"], recs)}
    out["episode_records"] = recs
    out["episodes"] = first
    out["per_seed"] = []
    for ps in part["per_seed"]:
        sub = [r for r in recs if r.get("train_seed") == ps.get("train_seed")]
        new = summarise(part["method"], sub)
        new.update({k: ps[k] for k in PER_SEED_RECORD if k in ps})
        out["per_seed"].append(new)
    frac = first / part["episodes"]
    out["eval_wall_s"] = part.get("eval_wall_s", 0.0) * frac
    return out


#: What a per-seed entry records of its policy besides the statistics (kept where an evaluation is cut).
PER_SEED_RECORD = ("train_seed", "policy", "policy_sha256", "policy_steps", "rho", "basic_model_sha256",
                   "trained_reward")


def evaluation_of_seeds(ev: dict, train_seeds: list[int]) -> dict:
    """An evaluation of several training seeds' policies reduced to those of ``train_seeds`` (the same
    episodes), the top level's summary recomputed from their episodes: to set one seed of a merged
    evaluation against a run of the same seed."""
    keep = [int(s) for s in train_seeds]
    missing = sorted(set(keep) - set(ev.get("train_seeds") or []))
    if missing:
        raise UserError(f"evaluation_of_seeds: {ev['method']} was not evaluated for training seed(s) {missing} "
                        f"(it has {ev.get('train_seeds')})")
    if sorted(keep) == sorted(ev["train_seeds"]):
        return ev
    recs = [r for r in ev["episode_records"] if r.get("train_seed") in keep]
    per_seed = [ps for ps in ev["per_seed"] if ps.get("train_seed") in keep]
    out = {**ev, **summarise(ev["method"], recs), "per_seed": per_seed, "episode_records": recs,
           "train_seeds": [s for s in ev["train_seeds"] if s in keep],
           "traces": [t for t in ev.get("traces", []) if t.get("train_seed") in keep]}
    if ev.get("policy_steps") is not None:
        out["policy_steps"] = [ps.get("policy_steps") for ps in per_seed]
    out["eval_wall_s"] = ev.get("eval_wall_s", 0.0) * len(recs) / max(len(ev["episode_records"]), 1)
    return out


def seed_parts(method: str, results_dir: Path | None = None) -> dict | None:
    """Every shipped run of ``method`` on all the episodes its part holds (``parts/eval_<method>_s<seed>.json``
    of :func:`~selfevo_lite.study.evaluation_cli.cli_evaluate_all`, 300 per seed where the table takes the first 100), merged; None when no
    shipped seed has a part. Chapter 6 sets runs against each other on these."""
    d = Path(results_dir or paths.RESULTS) / "parts"
    parts = [manifest.read_json(f, "evaluation JSON", EVALUATION_KEYS) for s, _ in shipped_policies(method)
             if (f := d / f"eval_{method}_s{s}.json").exists()]
    return merge_evaluations(parts) if parts else None


def _policies_of(part: dict) -> tuple:
    return tuple(s.get("policy_sha256") for s in part["per_seed"])


def merge_chunks(parts: list[dict]) -> dict:
    """One evaluation from chunks of it: the same policies on consecutive episode seeds (``--seed S
    --episodes N``, then ``--seed S+N ...``), as if run at once from the first seed."""
    parts = sorted(parts, key=lambda p: p["seed"])
    method = parts[0]["method"]
    per_seed, records = [], []
    for first in parts[0]["per_seed"]:
        recs = [r for p in parts for r in p["episode_records"] if r.get("train_seed") == first.get("train_seed")]
        per_seed.append({**first, **summarise(method, recs)})
        records += recs
    return {**parts[0], **summarise(method, records), "episodes": sum(p["episodes"] for p in parts),
            "per_seed": per_seed, "episode_records": records,
            "eval_wall_s": sum(p.get("eval_wall_s", 0.0) for p in parts)}


def merge_evaluations(parts: list[dict], command: str = "", first: int | None = None) -> dict:
    """Merge evaluations of one method run separately per training seed (same --seed; with ``first``, the
    first ``first`` episodes of each part, else all parts must have the same --episodes). Parts of the same
    policies on consecutive episode seeds (chunks of one evaluation) are joined first (:func:`merge_chunks`)."""
    if not parts:
        raise UserError("merge_evaluations: nothing to merge")
    commands = [p["provenance"]["command"] for p in parts]
    by_pol: dict[tuple, list[dict]] = {}
    for p in parts:
        by_pol.setdefault(_policies_of(p), []).append(p)
    joined = []
    for group in by_pol.values():
        group = sorted(group, key=lambda p: p["seed"])
        if len(group) > 1 and all(a["seed"] + a["episodes"] == b["seed"] for a, b in zip(group, group[1:])):
            joined.append(merge_chunks(group))
        else:
            joined += group
    parts = joined
    if first is not None:
        parts = [truncate_evaluation(p, first) for p in parts]
    m = {p["method"] for p in parts}
    eps = {p["episodes"] for p in parts}
    sd = {p["seed"] for p in parts}
    if len(m) != 1 or len(eps) != 1 or len(sd) != 1:
        raise UserError(f"merge_evaluations: parts differ in method/episodes/seed: {sorted(m)}, {sorted(eps)}, {sorted(sd)}")
    method = m.pop()
    parts = sorted(parts, key=lambda p: (p.get("train_seeds") or [-1])[0])
    records = [r for p in parts for r in p["episode_records"]]
    out = summarise(method, records)
    wall = sum(p.get("eval_wall_s", 0.0) for p in parts)
    out.update({
        "method": method, "episodes": eps.pop(), "seed": sd.pop(),
        "train_seeds": [s for p in parts for s in p.get("train_seeds", [])],
        "policy_steps": [s for p in parts for s in (p.get("policy_steps") or [])] if method in agents.LEARNED else None,
        "per_seed": [s for p in parts for s in p["per_seed"]], "episode_records": records,
        "traces": [t for p in parts for t in p.get("traces", [])][:max(len(parts[0].get("traces", [])), 1)],
        "eval_wall_s": wall, "decisions_per_s": out["decisions"] / wall if wall > 0 else None,
        "merged_from": commands,
        "provenance": manifest.provenance(command or "python -m selfevo_lite evaluate --merge ...", None),
    })
    for k in ("env_variant", "scenario", "basic_model_sha256"):  # what every part shares stays recorded
        vals = {p.get(k) for p in parts}
        if len(vals) == 1 and None not in vals:
            out[k] = vals.pop()
    return out


#: the keys every evaluation JSON has (what ``evaluate --merge`` checks in each part)
EVALUATION_KEYS = ("method", "episodes", "seed", "episode_records")
