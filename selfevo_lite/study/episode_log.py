"""Recorded episodes (chapter 7): what the bird's-eye view, the sensor panels, the response figure and
the 3D replay read.

An :class:`EpisodeLog` holds, for one episode of one method in one scenario:

| field | content |
|---|---|
| ``meta`` | scenario, method, seed, policy (path, sha256, training steps), decision_steps, dt_s, the scenario config, command, provenance |
| ``road`` | lanes_count, lane_width, road_length, l_min, l_max, lane_centers (m) |
| ``frames`` | one per 0.1 s simulation step (index k, k = 0 is the reset state): ``t`` (s), ``ego`` {x, y, heading, speed, steering, accel} (m, m, rad, m/s, rad, m/s²), ``crashed``, ``parts`` [[id, kind, x, y, length, width, heading, speed, state], ...] |
| ``plans`` | one per decision of an RHO method: ``k`` (frame index the plan starts from), ``t``, ``states`` (N_p+1, 3) predicted [x, y, φ], ``target`` [v_f, d_f], ``status``, ``solver_status``, ``fallback`` |
| ``decisions`` | one per decision: ``k``, ``t``, ``reward`` and the wrapper's ``lam``, ``eta``, ``n``, ``a_tilde``, ``a_mix``, ``d_closest``, ``context``, ``rho_status`` where present |
| ``events`` | the scenario's events: ``t``, ``kind``, ``id``, ``x``, ``y``, ``note`` |
| ``outcome`` | return, crashed, arrived, collided_with, off_road, sim_time_s, avg_speed_mps, decisions |

Saved as gzip-compressed JSON (``*.json.gz``, floats rounded to 1e-5, gzip mtime 0 so the bytes depend
only on the content). :func:`record_episode` drives one episode with :mod:`selfevo_lite.sim.scenarios` and
returns the log; ``python -m selfevo_lite record-episodes`` writes the shipped ones to ``data/episodes/``.

Sensor traces (:func:`sensor_traces`), the simulated stand-ins for the paper's "sensor recording
results" (its car logged them from the integrated navigation system), from the logged states at the
frames k = 1..K−1, T = 0.1 s:

    heading          φ_k                                  (deg)
    steering angle   δ_f,k                                (deg)
    velocity         v_k                                  (m/s)
    yaw rate         r_k = (φ_k − φ_{k−1}) / T           (deg/s)   backward difference
    longitudinal a   a_x,k = (v_k − v_{k−1}) / T         (m/s²)
    lateral a        a_y,k = v_k · r_k                   (m/s²)    centripetal, kinematic bicycle (no slip)

For the kinematic bicycle driven through ``step_controls`` (every RHO method) the recorded speed and
steering at frame k are the inputs of step k−1→k, so r_k = v_k tan(δ_f,k)/L exactly and
a_y,k = v_k² tan(δ_f,k)/L (tested).
"""

from __future__ import annotations

import gzip
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from selfevo_lite import manifest, paths
from selfevo_lite.agents import (LABELS, LEARNED, METHODS, WRAPPED, check_method, default_policy_path, load_policy,
                                 make_agent)
from selfevo_lite.bc.basic_model import load_basic_model
from selfevo_lite.config import ArgumentParser, UserError, non_negative_int, output_folder
from selfevo_lite.kinematics import DT_S, WHEELBASE_M, bicycle_rollout
from selfevo_lite.method_setup import MethodSetup
from selfevo_lite.mixing import Decision
from selfevo_lite.rho import RecedingHorizonOptimizer
from selfevo_lite.sim.scenarios import SCENARIOS
from selfevo_lite.study.episode_loop import EpisodeObserver, Step, drive_episode
from selfevo_lite.train_config import book_basic_model

EPISODES: Path = paths.DATA / "episodes"
FORMAT_VERSION = 1
PART_FIELDS = ("id", "kind", "x", "y", "length", "width", "heading", "speed", "state")


def _round(obj: Any, nd: int = 5) -> Any:
    if isinstance(obj, float):
        return round(obj, nd) if math.isfinite(obj) else None
    if isinstance(obj, (np.floating,)):
        return _round(float(obj), nd)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, np.ndarray):
        return _round(obj.tolist(), nd)
    if isinstance(obj, dict):
        return {str(k): _round(v, nd) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_round(v, nd) for v in obj]
    return obj


@dataclass
class EpisodeLog:
    """One recorded episode; see the module docstring for the fields."""

    meta: dict
    road: dict
    frames: list
    plans: list = field(default_factory=list)
    decisions: list = field(default_factory=list)
    events: list = field(default_factory=list)
    outcome: dict = field(default_factory=dict)

    # ------------------------------------------------------------------ arrays
    @property
    def dt_s(self) -> float:
        return float(self.meta.get("dt_s", DT_S))

    def ego(self) -> dict[str, np.ndarray]:
        """The ego's per-frame state: ``t``, ``x``, ``y``, ``heading``, ``speed``, ``steering``, ``accel`` (K,)."""
        out = {"t": np.array([f["t"] for f in self.frames], dtype=float)}
        for k in ("x", "y", "heading", "speed", "steering", "accel"):
            out[k] = np.array([f["ego"][k] for f in self.frames], dtype=float)
        return out

    def participant_ids(self) -> list[int]:
        """Every participant id that appears in some frame, in order of first appearance."""
        seen: dict[int, None] = {}
        for f in self.frames:
            for p in f["parts"]:
                seen.setdefault(int(p[0]), None)
        return list(seen)

    def participant(self, pid: int) -> dict[str, Any]:
        """One participant's track: ``k`` (frame indices where present), ``t``, ``x``, ``y``, ``heading``,
        ``speed`` arrays, and ``kind``, ``length``, ``width``, ``states`` (list of str)."""
        ks, rows, states = [], [], []
        kind, length, width = "", 0.0, 0.0
        for k, f in enumerate(self.frames):
            for p in f["parts"]:
                if int(p[0]) == pid:
                    ks.append(k)
                    rows.append((f["t"], p[2], p[3], p[6], p[7]))
                    states.append(p[8])
                    kind, length, width = p[1], float(p[4]), float(p[5])
                    break
        a = np.array(rows, dtype=float).reshape(-1, 5)
        return {"k": np.array(ks, dtype=int), "t": a[:, 0], "x": a[:, 1], "y": a[:, 2], "heading": a[:, 3],
                "speed": a[:, 4], "kind": kind, "length": length, "width": width, "states": states}

    def events_of(self, kind: str) -> list[dict]:
        return [e for e in self.events if e["kind"] == kind]

    def plan_at(self, k: int) -> dict | None:
        """The latest plan computed at or before frame k (None before the first plan / without RHO)."""
        best = None
        for p in self.plans:
            if p["k"] <= k:
                best = p
            else:
                break
        return best

    @property
    def label(self) -> str:
        return LABELS.get(self.meta.get("method", ""), self.meta.get("method", "?"))

    # ------------------------------------------------------------------ io
    def to_dict(self) -> dict:
        return {"format_version": FORMAT_VERSION, "meta": self.meta, "road": self.road, "frames": self.frames,
                "plans": self.plans, "decisions": self.decisions, "events": self.events, "outcome": self.outcome}

    def save(self, path: str | Path) -> Path:
        """Write gzip JSON (deterministic bytes for the same content)."""
        path = Path(path)
        data = json.dumps(_round(self.to_dict()), sort_keys=True, separators=(",", ":")).encode()
        with manifest.atomic_path(path) as tmp:
            with open(tmp, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0, filename="") as gz:
                gz.write(data)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "EpisodeLog":
        """Read a log written by :meth:`save`; UserError naming the file if it is missing or not one."""
        path = Path(path)
        if not path.exists():
            raise UserError(f"{path}: episode log not found (record it with 'python -m selfevo_lite record-episodes')")
        try:
            with gzip.open(path, "rt") as f:
                d = json.load(f)
        except (OSError, json.JSONDecodeError, EOFError) as exc:
            raise UserError(f"{path}: not a gzip-JSON episode log ({type(exc).__name__}: {exc})") from None
        missing = {"meta", "road", "frames"} - set(d)
        if missing or d.get("format_version") != FORMAT_VERSION:
            raise UserError(f"{path}: expected an episode log of format_version {FORMAT_VERSION} with keys meta, "
                             f"road, frames; got format_version {d.get('format_version')!r}, missing {sorted(missing)}")
        for p in d.get("plans", []):
            p["states"] = np.asarray(p["states"], dtype=float)
        return cls(d["meta"], d["road"], d["frames"], d.get("plans", []), d.get("decisions", []),
                   d.get("events", []), d.get("outcome", {}))


# ---------------------------------------------------------------------------------------------- traces
SENSOR_CHANNELS: tuple[tuple[str, str, str], ...] = (
    ("heading_deg", "heading", "deg"),
    ("steering_deg", "steering angle", "deg"),
    ("speed_mps", "velocity", "m/s"),
    ("yaw_rate_dps", "yaw rate", "deg/s"),
    ("accel_lon_mps2", "longitudinal acceleration", "m/s²"),
    ("accel_lat_mps2", "lateral acceleration", "m/s²"),
)
"""(key, name, unit) of the six panels, in the paper's order a)–f)."""


def yaw_rate(heading_rad: Any, dt_s: float = DT_S) -> np.ndarray:
    """r_k = (φ_k − φ_{k−1}) / T for k = 1..K−1 (rad/s); ``heading_rad`` shape (K,) → (K−1,)."""
    phi = np.unwrap(np.asarray(heading_rad, dtype=float))
    return np.diff(phi) / dt_s


def lateral_acceleration(speed_mps: Any, heading_rad: Any, dt_s: float = DT_S) -> np.ndarray:
    """a_y,k = v_k · r_k (m/s²) for k = 1..K−1; inputs shape (K,) → (K−1,)."""
    return np.asarray(speed_mps, dtype=float)[1:] * yaw_rate(heading_rad, dt_s)


def sensor_traces(log: EpisodeLog) -> dict[str, np.ndarray]:
    """The six simulated sensor channels at frames k = 1..K−1 (see the module docstring).

    Returns ``{"t": (K−1,) s, "step": (K−1,) frame index, and each key of SENSOR_CHANNELS: (K−1,)}``.
    """
    e = log.ego()
    dt = log.dt_s
    if len(e["t"]) < 2:
        raise ValueError("sensor_traces: the episode has fewer than 2 frames")
    r = yaw_rate(e["heading"], dt)
    return {
        "t": e["t"][1:],
        "step": np.arange(1, len(e["t"])),
        "heading_deg": np.degrees(e["heading"][1:]),
        "steering_deg": np.degrees(e["steering"][1:]),
        "speed_mps": e["speed"][1:],
        "yaw_rate_dps": np.degrees(r),
        "accel_lon_mps2": np.diff(e["speed"]) / dt,
        "accel_lat_mps2": e["speed"][1:] * r,
    }


def lead_vehicle(log: EpisodeLog) -> np.ndarray:
    """Per frame: id of the nearest vehicle ahead of the ego in its lane (centre within half a lane of
    the ego's lane centre, centre ahead of the ego's centre), −1 if none. Shape (K,) int."""
    w = float(log.road["lane_width"])
    centers = np.asarray(log.road["lane_centers"], dtype=float)
    out = np.full(len(log.frames), -1, dtype=int)
    for k, f in enumerate(log.frames):
        ex, ey = f["ego"]["x"], f["ego"]["y"]
        c = centers[np.argmin(np.abs(centers - ey))]
        best = math.inf
        for p in f["parts"]:
            if p[1] != "vehicle" or p[2] <= ex or abs(p[3] - c) >= 0.5 * w:
                continue
            if p[2] - ex < best:
                best, out[k] = p[2] - ex, int(p[0])
    return out


def lead_changes(log: EpisodeLog) -> list[dict]:
    """Frames where the lead vehicle changes: ``{"k", "t", "from", "to"}`` (ids, −1 = none)."""
    lead = lead_vehicle(log)
    t = [f["t"] for f in log.frames]
    return [{"k": k, "t": t[k], "from": int(lead[k - 1]), "to": int(lead[k])}
            for k in range(1, len(lead)) if lead[k] != lead[k - 1]]


def crossing_intervals(log: EpisodeLog) -> list[dict]:
    """Each pedestrian's crossing: ``{"id", "x", "t_start", "t_end"}`` (t_end None if still crossing)."""
    out = []
    for pid in log.participant_ids():
        tr = log.participant(pid)
        if tr["kind"] != "pedestrian":
            continue
        idx = [i for i, s in enumerate(tr["states"]) if s == "crossing"]
        if not idx:
            continue
        i0, i1 = idx[0], idx[-1]
        done = i1 + 1 < len(tr["states"])
        out.append({"id": pid, "x": float(tr["x"][i0]), "t_start": float(tr["t"][i0]),
                    "t_end": float(tr["t"][i1 + 1]) if done else None})
    return out


def min_distance_to(log: EpisodeLog, kind: str) -> float:
    """Smallest centre-to-centre distance (m) between the ego and any participant of ``kind``."""
    best = math.inf
    for f in log.frames:
        ex, ey = f["ego"]["x"], f["ego"]["y"]
        for p in f["parts"]:
            if p[1] == kind:
                best = min(best, math.hypot(p[2] - ex, p[3] - ey))
    return best


def diagnose(log: EpisodeLog, decel_mps2: float = 5.0) -> list[str]:
    """Plain-language reading of how an episode ended (computed from the log, nothing typed in).

    * a collision after RHO plans: where the last ``optimal`` plan ended relative to what was hit, its
      end speed and the distance a stop from there needs (v²/(2·decel));
    * standing still for the last 10 s or more: where, behind what, and the targets it was given;
    * otherwise the arrival time and mean speed.
    """
    o, lab = log.outcome, log.label
    out: list[str] = []
    last = log.frames[-1]
    ex = last["ego"]["x"]
    if o.get("crashed"):
        kind = o.get("collided_with") or "?"
        cands = [p for p in last["parts"] if p[1] == kind]
        hit = min(cands, key=lambda p: math.hypot(p[2] - ex, p[3] - last["ego"]["y"])) if cands else None
        msg = f"{lab}: collision with the {kind} at t = {o['sim_time_s']:.1f} s, x = {ex:.0f} m."
        opt = [p for p in log.plans if p.get("status") == "optimal"]
        if opt and hit is not None:
            p = opt[-1]
            st = np.asarray(p["states"], dtype=float)
            v_end = float(np.hypot(*(st[-1, :2] - st[-2, :2])) / log.dt_s)
            half = 0.5 * (abs(hit[4] * math.cos(hit[6])) + abs(hit[5] * math.sin(hit[6])))
            gap = (hit[2] - half) - (st[-1, 0] + 2.5)
            after = [q["status"] for q in log.plans if q["t"] > p["t"]]
            if gap >= 0 and hit[7] < 0.5:  # something standing ahead: was the plan's end stoppable?
                msg += (f" The last 'optimal' RHO plan (t = {p['t']:.1f} s) ended {gap:.1f} m short of it at "
                        f"{v_end:.1f} m/s; stopping from there takes {v_end ** 2 / (2 * decel_mps2):.0f} m at "
                        f"{decel_mps2:g} m/s². The plan was collision-free over its horizon but left no room to stop;"
                        f" the {len(after)} plan(s) after it were fallbacks, too late.")
            else:
                msg += (f" It was moving at {hit[7]:.1f} m/s, {hit[3] - last['ego']['y']:+.1f} m to the side; the last "
                        f"'optimal' RHO plan was at t = {p['t']:.1f} s, then {len(after)} fallback plan(s) "
                        f"({', '.join(sorted(set(after)))}).")
        out.append(msg)
        return out
    e = log.ego()
    moving = np.flatnonzero(e["speed"] > 0.3)
    stood = float(e["t"][-1] - e["t"][moving[-1]]) if len(moving) else float(e["t"][-1])
    if stood >= 10.0:
        ahead = [p for p in last["parts"] if p[2] > ex and abs(p[3] - last["ego"]["y"]) < 4.0]
        what = min(ahead, key=lambda p: p[2] - ex) if ahead else None
        msg = f"{lab}: stood still for the last {stood:.0f} s at x = {ex:.0f} m"
        msg += f", {what[2] - ex:.1f} m (centre to centre) behind the {what[1]}" if what else ""
        tail = [d for d in log.decisions if d["t"] >= e["t"][-1] - stood]
        if tail and "d_closest" in tail[-1]:
            d = tail[-1]
            msg += (f"; its target was v_f = {d['a_mix'][0]:.1f} m/s, d_f = {d['a_mix'][1]:.2f} m, snapped to "
                    f"δf_closest = {d['d_closest']:.2f} m with n = {d['n']} layers: the RHO found no plan past it"
                    " towards that target and kept the ego waiting (safe, but the course is not completed).")
        else:
            msg += "."
        out.append(msg)
        return out
    out.append(f"{lab}: " + ("arrived" if o.get("arrived") else "time limit") +
               f" after {o['sim_time_s']:.1f} s at {o['avg_speed_mps']:.2f} m/s on average, no collision.")
    return out


# ---------------------------------------------------------------------------------------------- recording
class RecordingPlanner:
    """Wraps an RHO (a :class:`~selfevo_lite.mixing.PlannerLike`) and keeps every plan it returns.

    ``plans`` entries: ``t`` (scene time, s), ``states`` (N_p+1, 3) predicted ζ — the PlanResult's own
    ``states`` when it has them, else the controls rolled out with the same Euler bicycle — ``target``,
    ``status``, ``solver_status`` (the solver's own words, e.g. why a fallback ran), ``fallback``.
    """

    def __init__(self, planner: Any) -> None:
        self.planner = planner
        self.plans: list[dict] = []

    @property
    def cfg(self) -> Any:
        """The real planner's config."""
        return self.planner.cfg

    def reset(self) -> None:
        self.planner.reset()

    def plan_still_safe(self, scene: Any, controls: Any) -> bool:
        return self.planner.plan_still_safe(scene, controls)

    def solve(self, scene: Any, v_f: float, d_f: float) -> Any:
        res = self.planner.solve(scene, v_f, d_f)
        states = res.states
        if states is None or np.ndim(states) != 2:
            e = scene.ego
            states = bicycle_rollout([e.x, e.y, e.heading], np.asarray(res.controls, dtype=float),
                                     wheelbase=getattr(e, "wheelbase", WHEELBASE_M))
        self.plans.append({"t": float(scene.time_s), "states": np.asarray(states, dtype=float)[:, :3].copy(),
                           "target": [float(v_f), float(d_f)], "status": str(res.status),
                           "solver_status": str(res.solver_status), "fallback": bool(res.fallback)})
        return res


def _policy_meta(policy: Any) -> dict:
    if isinstance(policy, (str, Path)):
        js = Path(policy).with_suffix(".json")
        if js.exists():
            return json.loads(js.read_text())
    return {}


class DecisionRows(EpisodeObserver):
    """The decision rows of an episode log (:attr:`rows`, :func:`_decision_row`) and its return; forgets the
    plans its :class:`RecordingPlanner` recorded before the episode (the scenario env's first reset)."""

    def __init__(self, planner: "RecordingPlanner | None") -> None:
        self.planner, self.rows, self.ret, self._k = planner, [], 0.0, 0

    def on_reset(self, env: Any, obs: Any) -> None:
        if self.planner is not None:
            self.planner.plans.clear()

    def before_step(self, env: Any) -> None:
        self._k = len(env.unwrapped.frames) - 1  # the frame the decision starts at

    def on_step(self, env: Any, step: Step) -> None:
        self.ret += step.reward
        self.rows.append(_decision_row(self._k, float(env.unwrapped.frames[self._k]["t"]), step.reward, step.decision))


def _decision_row(k: int, t: float, reward: float, dec: Decision | None) -> dict:
    """One decision of an episode log: its first frame ``k`` and time ``t`` (s), its reward, and for the
    wrapped methods the wrapper's :class:`~selfevo_lite.mixing.Decision` (λ, η, n, ã, a, a_mix, the RHO)."""
    row = {"k": k, "t": t, "reward": reward}
    if dec is not None:
        row.update(lam=dec.lam, eta=dec.eta, n=dec.n, d_closest=dec.d_closest, context=dec.context,
                   rho_status=dec.rho_status, rho_fallback=dec.rho_fallback)
        for key in ("a_tilde", "a", "a_mix"):
            row[key] = [float(x) for x in np.asarray(getattr(dec, key)).reshape(-1)]
    return row


def _plans_at_frames(recorded: list[dict], frames: list[dict]) -> list[dict]:
    """The recorded RHO plans, each with the index ``k`` of the frame it was solved at."""
    t_to_k = {round(f["t"], 6): i for i, f in enumerate(frames)}
    return [{**p, "k": int(t_to_k.get(round(p["t"], 6), 0))} for p in recorded]


def record_episode(method: str | MethodSetup, scenario: Any, seed: int = 0, policy: Any = None,
                   basic_model: Any = None, planner: Any = None, max_decisions: int | None = None,
                   command: str = "") -> EpisodeLog:
    """Drive one episode of a method in ``scenario`` (reset seed ``seed``) and return its log.

    Args:
        method: one of :data:`selfevo_lite.agents.METHODS`, driven as its policy (``policy``) or the book
            sets it up (:meth:`~selfevo_lite.method_setup.MethodSetup.of_policy`: the policy's env config
            scored with the paper's reward, else the book's env, so every method has the same decision
            period; the policy's own RHO, else the method's); or a
            :class:`~selfevo_lite.method_setup.MethodSetup` (``MethodSetup.of_policy_file(...)``, with
            :meth:`~selfevo_lite.method_setup.MethodSetup.with_rho` for another RHO), which also names the
            policy it drives.
        scenario: a key of :data:`selfevo_lite.sim.scenarios.SCENARIOS`, or a function ``seed -> config``.
        seed: the reset seed (scenario variant and env randomness).
        policy: with a method's name, for learned methods: a ``policy.pt`` path, an
            :class:`~selfevo_lite.agents.ExportedPolicy` or an SB3 model.
        basic_model, planner: stand-ins for the basic model and the RHO (tests; as for
            :func:`selfevo_lite.agents.make_env`).
        max_decisions: stop early after this many decisions (tests; the outcome then says so).
    """
    meta_p: dict = {}
    if isinstance(method, MethodSetup):
        setup, pol_path = method, method.policy
        if policy is not None:
            raise ValueError("record_episode: a MethodSetup names its policy; pass no policy= with it")
        if pol_path is not None:
            policy = load_policy(pol_path)[0]
            meta_p = policy.meta
    else:
        check_method(method)
        trained = None
        pol_path = Path(policy) if isinstance(policy, (str, Path)) else None
        if pol_path is not None:
            policy, trained = load_policy(pol_path)
            meta_p = policy.meta
        # a proposed policy's own basic model, by sha256; bc_rho's: the book's (unless one is given)
        setup = MethodSetup.of_policy(method, meta_p, trained, policy=pol_path, resolve_basic_model=basic_model is None)
    if basic_model is not None:
        setup = replace(setup, basic_model=basic_model)
    method = setup.method
    rec = None
    if method in WRAPPED:
        rec = RecordingPlanner(planner if planner is not None else RecedingHorizonOptimizer(setup.rho))
    env = setup.make_env(scenario=scenario, seed=seed, planner=rec)
    agent = make_agent(method, policy)
    base = env.unwrapped
    rows = DecisionRows(rec)
    last = drive_episode(env, agent, seed, [rows], max_decisions)
    info, term, trunc, n, ret, decisions = last.info, last.terminated, last.truncated, len(rows.rows), rows.ret, rows.rows
    plans = _plans_at_frames(rec.plans, base.frames) if rec is not None else []
    e = [f["ego"]["speed"] for f in base.frames]
    cfg = base.env_cfg
    road = {"lanes_count": cfg.lanes_count, "lane_width": cfg.lane_width_m, "road_length": cfg.road_length_m,
            "l_min": base.l_min, "l_max": base.l_max, "lane_centers": list(base.lane_centers)}
    meta = {
        "scenario": base.scenario_name, "method": method, "seed": int(seed), "dt_s": DT_S,
        "decision_steps": int(cfg.decision_steps),
        "policy": str(pol_path) if pol_path is not None else None,
        "policy_sha256": manifest.sha256_of(pol_path) if pol_path is not None else None,
        "policy_steps": meta_p.get("num_timesteps"),
        "basic_model_sha256": getattr(setup.basic_model, "weights_sha256", None),
        "scenario_config": _jsonable(base.scenario_config),
        "command": command,
        "provenance": manifest.provenance(command or f"record_episode({method!r}, {scenario!r}, seed={seed})", seed),
    }
    outcome = {"return": ret, "crashed": bool(info.get("crashed", False)), "arrived": bool(info.get("arrived", False)),
               "collided_with": info.get("collided_with"), "off_road": bool(info.get("off_road", False)),
               "truncated": bool(trunc), "stopped_early": not (term or trunc),
               "sim_time_s": float(base.frames[-1]["t"]), "avg_speed_mps": float(np.mean(e)), "decisions": n}
    return EpisodeLog(meta, road, [dict(f) for f in base.frames], plans, decisions, list(base.events), outcome)


def _jsonable(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _jsonable(v) for k, v in d.items()}
    if isinstance(d, (list, tuple)):
        return [_jsonable(v) for v in d]
    if hasattr(d, "to_dict"):
        return d.to_dict()
    return d


def shipped_policy(method: str, policy_seed: int | None = None) -> Path | None:
    """data/runs/<method>/<policy_seed>/policy.pt, or with ``policy_seed=None`` the lowest shipped seed's; None if absent."""
    if policy_seed is not None:
        p = default_policy_path(method, policy_seed)
        return p if p.exists() else None
    root = paths.RUNS / method
    seeds = sorted(int(d.name) for d in root.iterdir() if d.is_dir() and d.name.isdigit()
                   and (d / "policy.pt").exists()) if root.exists() else []
    return default_policy_path(method, seeds[0]) if seeds else None


def method_status(method: str, policy_seed: int | None = None) -> tuple[bool, str, Path | None]:
    """Can ``method`` be driven with what is shipped? ``(ok, reason, policy path or None)``.

    rule: always; bc_rho: the book's basic model (:func:`~selfevo_lite.train_config.book_basic_model`, the
    one :func:`record_episode` drives it with) loads and the RHO imports; learned methods also need
    ``data/runs/<method>/<policy_seed>/policy.pt`` (None: the lowest shipped seed).
    """
    check_method(method)
    if method == "rule":
        return True, "IDM + MOBIL, nothing to load", None
    if method in ("bc_rho", "proposed"):
        try:
            load_basic_model(book_basic_model())
        except Exception as exc:  # noqa: BLE001
            return False, f"no usable basic model ({exc})", None
    if method in LEARNED:
        pol = shipped_policy(method, policy_seed)
        if pol is None:
            where = f"data/runs/{method}/{policy_seed if policy_seed is not None else '*'}/policy.pt"
            return False, f"no shipped policy ({where})", None
        meta = _policy_meta(pol)
        return True, (f"policy data/runs/{method}/{pol.parent.name} ({meta.get('num_timesteps', '?')} training "
                      "decisions)"), pol
    return True, f"basic model {book_basic_model().name} + RHO", None


# ---------------------------------------------------------------------------------------------- CLI
def episode_path(scenario: str, method: str, seed: int, folder: Path | None = None) -> Path:
    """data/episodes/<scenario>__<method>__seed<seed>.json.gz"""
    return (folder or EPISODES) / f"{scenario}__{method}__seed{int(seed)}.json.gz"


def cli_record_episodes(argv: list[str]) -> int:
    """Record episodes of methods in a scenario into data/episodes/ (gzip JSON) for the chapter-7 figures and replay."""
    p = ArgumentParser(prog="python -m selfevo_lite record-episodes", description=cli_record_episodes.__doc__)
    p.add_argument("--scenario", required=True, choices=sorted(SCENARIOS))
    p.add_argument("--methods", nargs="+", default=["proposed", "bc_rho", "rule"], choices=METHODS)
    p.add_argument("--seed", type=non_negative_int, default=0, help="reset seed of the episode")
    p.add_argument("--policy-seed", type=non_negative_int, default=None,
                   help="learned methods: use data/runs/<method>/<policy-seed>/policy.pt (default: the lowest shipped seed)")
    p.add_argument("--out", default=None, type=output_folder, help="folder (default data/episodes)")
    p.add_argument("--skip-missing", action="store_true", help="skip learned methods without a shipped policy")
    p.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    a = p.parse_args(argv)
    folder = Path(a.out) if a.out else EPISODES
    manifest.refuse_unforced(folder, a.force, "--out" if a.out else "output", "e.g. --out runs_local/episodes")
    for method in a.methods:
        policy = None
        if method in LEARNED:
            policy = shipped_policy(method, a.policy_seed)
            if policy is None:
                msg = f"{method}: no shipped policy under data/runs/{method}/"
                if a.skip_missing:
                    print(msg + " (skipped)")
                    continue
                raise UserError(msg + " (train one, or pass --skip-missing)")
        cmd = (f"python -m selfevo_lite record-episodes --scenario {a.scenario} --methods {method} --seed {a.seed}"
               + (f" --policy-seed {policy.parent.name}" if policy is not None else ""))
        log = record_episode(method, a.scenario, a.seed, policy=policy, command=cmd)
        path = log.save(episode_path(a.scenario, method, a.seed, folder))
        manifest.record_if_shipped(path, cmd)
        o = log.outcome
        print(f"{method:9s} {a.scenario}: {o['sim_time_s']:.1f} s, crashed={o['crashed']} ({o['collided_with']}), "
              f"arrived={o['arrived']}, mean speed {o['avg_speed_mps']:.2f} m/s, {len(log.plans)} plans -> {path}")
    return 0
