"""Chapter 2 — the scripted careful expert that drives the shipped demonstrations, and its data card.

The paper (Sec. IV.B) recorded a human on a Logitech G29 driving simulator. We have no human here, so
the shipped log ``data/demos/expert_demos.npz`` comes from :class:`CarefulExpert`: the chapter-1 rule
driver (IDM + MOBIL) with per-episode random parameters, a small steering noise and a privileged
look-ahead guard. ``python -m selfevo_lite make-demos`` (:func:`cli_make_demos`) drives it, writes the log
in the :mod:`selfevo_lite.bc.demos` format and the data card (:func:`write_data_card`).
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from selfevo_lite import manifest, paths
from selfevo_lite.bc.demos import (DEFAULT_DEMOS, DEFAULT_HORIZON_S, FORMAT_VERSION, DemoLog, EpisodeBuffer, save_demos,
                                summarise)
from selfevo_lite.config import ArgumentParser, non_negative_int, output_file, positive_int
from selfevo_lite.kinematics import ACCEL_MAX_MPS2, DT_S
import selfevo_lite.sim.env  # noqa: F401  (registers the env)
from selfevo_lite.sim.rule_driver import RuleDriver

#: Per-episode parameter ranges of the scripted expert (uniform draws), see :class:`CarefulExpert`.
EXPERT_RANGES: dict[str, tuple[float, float]] = {
    "target_speed_mps": (9.0, 14.0),       # desired speed v₀ of IDM
    "time_headway_s": (1.3, 2.2),          # IDM time gap T (a careful driver keeps ≥ 1.3 s)
    "accel_mps2": (1.2, 2.2),              # IDM a_max
    "comfort_decel_mps2": (2.0, 3.0),      # IDM b
    "politeness": (0.0, 0.5),              # MOBIL p
    "lane_change_gain_mps2": (0.15, 0.6),  # MOBIL threshold: how eager to overtake
    "lookahead_time_s": (0.9, 1.5),        # pure-pursuit look-ahead per m/s: how smooth a lane change is
    "steer_noise": (0.0, 0.012),           # σ of the OU steering noise, in units of STEER_MAX (≈ 0–0.36°)
}


@dataclass
class ExpertParams:
    """One episode's expert parameters (drawn by :meth:`CarefulExpert.sample`)."""

    target_speed_mps: float = 12.0
    time_headway_s: float = 1.6
    accel_mps2: float = 1.8
    comfort_decel_mps2: float = 2.5
    politeness: float = 0.2
    lane_change_gain_mps2: float = 0.3
    lookahead_time_s: float = 1.2
    steer_noise: float = 0.005
    steer_noise_tau_s: float = 1.0
    guard_horizon_s: float = 2.5
    guard_margin_m: float = 1.0


class CarefulExpert:
    """A scripted driver that drives like a careful human (it may read the privileged scene).

    Built on :class:`selfevo_lite.sim.rule_driver.RuleDriver` (IDM car-following that treats walking
    pedestrians as obstacles + MOBIL overtaking + pure-pursuit lane keeping), with

    * **per-episode stochasticity** (:data:`EXPERT_RANGES`): desired speed, headway, acceleration and
      comfortable deceleration, politeness and lane-change threshold, look-ahead (smoothness of lane
      changes), and the size of a small Ornstein–Uhlenbeck steering noise (τ = 1 s) — so the log shows
      a spread of driving styles, not one deterministic controller;
    * a **privileged safety guard**: every step it predicts the ego (current speed, heading and
      steering) and every participant (constant velocity) over ``guard_horizon_s`` and, if any
      footprint pair — inflated by ``guard_margin_m`` — would overlap within the time the ego needs to
      stop at ``comfort_decel``·1.5, it brakes (harder the sooner the conflict) and straightens the
      wheel noise off. This is the "careful human looks ahead" part; it uses the true positions and
      velocities of everyone (privileged information no learner sees).

    It does **not** use the chapter-5 optimiser (the RHO sits above this module in the import order).
    """

    def __init__(self, params: ExpertParams | None = None, seed: int = 0) -> None:
        self.p = params or ExpertParams()
        self.driver = RuleDriver(target_speed_mps=self.p.target_speed_mps, time_headway_s=self.p.time_headway_s,
                                 accel_mps2=self.p.accel_mps2, comfort_decel_mps2=self.p.comfort_decel_mps2,
                                 politeness=self.p.politeness, lane_change_gain_mps2=self.p.lane_change_gain_mps2,
                                 lookahead_time_s=self.p.lookahead_time_s)
        self.rng = np.random.default_rng(seed)
        self.noise = 0.0
        self.guard_active_steps = 0

    @staticmethod
    def sample(rng: np.random.Generator) -> ExpertParams:
        """Draw one episode's parameters uniformly from :data:`EXPERT_RANGES`."""
        return ExpertParams(**{k: float(rng.uniform(lo, hi)) for k, (lo, hi) in EXPERT_RANGES.items()})

    def reset(self) -> None:
        self.driver.reset()
        self.noise = 0.0
        self.guard_active_steps = 0

    def act(self, scene) -> np.ndarray:
        """[accel, steer] ∈ [-1, 1]² for ``scene`` (float32, shape (2,))."""
        a = self.driver.act(scene).astype(np.float64)
        # OU steering noise: dn = -n/τ dt + σ √(2 dt/τ) ξ
        p = self.p
        k = DT_S / p.steer_noise_tau_s
        self.noise += -k * self.noise + p.steer_noise * math.sqrt(2 * k) * float(self.rng.normal())
        a[1] += self.noise
        ttc = self._time_to_conflict(scene)
        if ttc is not None:
            v = scene.ego.speed
            stop_time = v / (1.5 * p.comfort_decel_mps2)
            if ttc <= stop_time + 0.5:
                # brake so that the ego stops (relative to the conflict) in time: a = v / ttc, bounded
                need = v / max(ttc, 0.1)
                a[0] = min(a[0], -min(1.0, need / ACCEL_MAX_MPS2 + 0.1))
                a[1] -= self.noise  # no wandering while braking
                self.guard_active_steps += 1
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def _time_to_conflict(self, scene) -> float | None:
        """Earliest time (s) within the guard horizon at which the inflated ego footprint overlaps a
        participant's (constant-velocity prediction; the ego keeps speed and steering), or None."""
        e, p = scene.ego, self.p
        if not scene.participants:
            return None
        steps = int(round(p.guard_horizon_s / DT_S))
        ts = np.arange(1, steps + 1) * DT_S
        # ego rollout (kinematic bicycle at the centre, constant v and δ)
        phi = e.heading + np.cumsum(np.full(steps, e.speed * math.tan(e.steering) / e.wheelbase * DT_S))
        ex = e.x + np.cumsum(e.speed * np.cos(phi) * DT_S)
        ey = e.y + np.cumsum(e.speed * np.sin(phi) * DT_S)
        hl, hw = 0.5 * e.length + p.guard_margin_m, 0.5 * e.width + 0.3
        first = None
        for q in scene.participants:
            if abs(q.x - e.x) > 80.0:
                continue
            qx = q.x + q.vx * ts
            qy = q.y + q.vy * ts
            # axis-aligned overlap in the ego's heading frame (headings are near 0 on a straight road)
            qhx = 0.5 * (abs(q.length * math.cos(q.heading)) + abs(q.width * math.sin(q.heading)))
            qhy = 0.5 * (abs(q.length * math.sin(q.heading)) + abs(q.width * math.cos(q.heading)))
            ahead = qx > ex  # only conflicts in front matter for braking
            hit = ahead & (np.abs(qx - ex) < hl + qhx) & (np.abs(qy - ey) < hw + qhy)
            if hit.any():
                t = float(ts[np.argmax(hit)])
                first = t if first is None else min(first, t)
        return first


def run_expert_episode(env, expert: CarefulExpert, seed: int, episode_id: int = 0,
                       max_steps: int | None = None) -> tuple[DemoLog, dict]:
    """Drive one seeded episode with ``expert``; returns (its log, an info dict with the outcome)."""
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    expert.reset()
    buf = EpisodeBuffer()
    ret, steps = 0.0, 0
    while True:
        scene = base.scene()
        a = expert.act(scene)
        buf.add(obs, scene, scene.time_s, a)
        obs, r, term, trunc, info = env.step(a)
        ret += r
        steps += 1
        if term or trunc or (max_steps and steps >= max_steps):
            break
    outcome = ("off_road" if info["off_road"] else "collision" if info["crashed"]
               else "arrived" if info["arrived"] else "time_limit" if trunc else "step_limit")
    return buf.to_log(episode_id), {"seed": seed, "outcome": outcome, "records": len(buf), "return": float(ret),
                                    "collided_with": info["collided_with"],
                                    "guard_active_steps": expert.guard_active_steps}


def generate_expert_demos(n_episodes: int = 40, seed: int = 0, env_config: dict | None = None,
                          max_attempts: int | None = None, max_steps: int | None = None,
                          progress: bool = True, command: str = "") -> DemoLog:
    """Seeded expert demonstrations: attempt j uses env seed ``seed + j`` and expert parameters drawn
    from ``default_rng([seed, j])``; an attempt that does not arrive (collision, off the road, or
    still on the road at the time limit) is discarded — recorded with its outcome in
    ``meta['discarded']`` — and the next seed is tried until ``n_episodes`` are kept."""
    env = gym.make("selfevo_lite/MixedTraffic-v0", config=dict(env_config or {}))
    max_attempts = max_attempts or 3 * n_episodes
    logs, kept, discarded = [], [], []
    bar = tqdm(total=n_episodes, desc="make-demos", disable=not progress, leave=False)
    j = 0
    while len(logs) < n_episodes:
        if j >= max_attempts:
            raise RuntimeError(f"generate_expert_demos: only {len(logs)} collision-free episodes in {j} attempts")
        params = CarefulExpert.sample(np.random.default_rng([seed, j]))
        expert = CarefulExpert(params, seed=int(np.random.default_rng([seed, j, 1]).integers(2**31)))
        log, info = run_expert_episode(env, expert, seed + j, len(logs), max_steps)
        info["attempt"] = j
        info["params"] = asdict(params)
        if info["outcome"] != "arrived":  # collision / off road / stuck until the time limit
            discarded.append(info)
        else:
            logs.append(log)
            kept.append(info)
            bar.update(1)
        j += 1
    bar.close()
    env.close()
    meta = {"producer": "CarefulExpert (scripted, privileged scene)", "command": command, "seed": seed,
            "env_config": env_config or {}, "expert_ranges": EXPERT_RANGES, "episodes": kept,
            "discarded": discarded, "attempts": j, "collisions_kept": 0, "format_version": FORMAT_VERSION,
            "dt_s": DT_S}
    return DemoLog.concatenate(logs, meta=meta)


# ------------------------------------------------------------------------------------- data card
#: the data card's last section: the file format and the labels (``horizon_s``: T_c)
_FORMAT_SECTION = """## Format
A compressed `.npz`, loaded with `selfevo_lite.bc.demos.load_demos(path)` (no pickle):

| array | shape | dtype | unit / meaning |
|---|---|---|---|
| `obs` | (N, 259) | float32 | the normalised state s = [S_ego 9 \\| S_navi 10 \\| S_lidar 240] before the step |
| `x`, `y` | (N,) | float32 | ego centre, road frame, m (y to the right; l_min = −2 m, l_max = 10 m) |
| `speed` | (N,) | float32 | ego speed, m/s |
| `heading` | (N,) | float32 | ego heading, rad |
| `t` | (N,) | float32 | time since the episode start, s (0.1 s steps) |
| `episode` | (N,) | int32 | episode id 0…E−1 (contiguous) |
| `action` | (N, 2) | float32 | command [accel, steer] ∈ [−1, 1] sent with `env.step` |
| `ped_gap_m` | (N,) | float32 | analysis only (privileged): gap to the nearest pedestrian on the road ahead, m (999 = none) |
| `meta_json` | () | str | JSON: command, seed, env config, expert ranges, per-episode outcome and parameters, discards |

**Labels** (`selfevo_lite.bc.demos.make_labels`): the record at time t gets ã = [v_f, d_f] = the ego's speed
(m/s) and road-frame y (m) at t + T_c, T_c = N_p·T = 20 × 0.1 s = {horizon_s:g} s (the chapter-5 horizon, so the basic
model predicts the optimiser's terminal target); records whose window runs past the episode end are dropped.
"""


def _episode_row(p: dict, e: dict) -> str:
    """The data card's row of one kept episode: its statistics ``p`` and its seed and parameters ``e``."""
    return (f"| {p['episode']} | {e['seed']} | {p['records']} | {p['duration_s']:.1f} | {p['mean_speed_mps']:.2f} | "
            f"{p['lane_changes']} | {min(p['min_pedestrian_gap_m'], 999):.1f} | {e['params']['target_speed_mps']:.1f} | "
            f"{e['params']['time_headway_s']:.2f} | {e['params']['lane_change_gain_mps2']:.2f} |")


def write_data_card(log: DemoLog, path: str | Path, demos_file: str | Path) -> Path:
    """Write the data card (markdown) of an expert log: provenance, counts, statistics, format."""
    s, m = summarise(log), log.meta
    disc = m.get("discarded", [])
    by_outcome = Counter(d["outcome"] for d in disc)
    collisions_kept = sum(1 for e in m.get("episodes", []) if e["outcome"] in ("collision", "off_road"))
    demos_file = Path(demos_file)
    sp, lc, pd = s["speed_mps"], s["lane_changes"], s["pedestrians"]
    listed = " (also in `data/MANIFEST`)" if _under(demos_file, paths.DATA) else ""
    rows = "\n".join(f"| {k} | {lo:g} | {hi:g} |" for k, (lo, hi) in m.get("expert_ranges", EXPERT_RANGES).items())
    ep_rows = "\n".join(_episode_row(p, e) for p, e in zip(s["per_episode"], m.get("episodes", [])))
    disc_rows = ", ".join(f"seed {d['seed']}: {d['outcome']}" + (f" ({d['collided_with']})" if d.get("collided_with") else "")
                          for d in disc) or "none"
    text = f"""# Data card — expert demonstrations (`{demos_file.name}`)

*Generated by the command below; do not edit by hand (every number here is computed from the log).*

## Provenance
- **Command:** `{m.get('command', '')}`
- **Seed:** {m.get('seed')} (attempt j drives env seed `seed + j`; its expert parameters are drawn from
  `numpy.random.default_rng([seed, j])` and its steering noise from `default_rng([seed, j, 1])`)
- **Producer:** {m.get('producer')}: `selfevo_lite.bc.expert.CarefulExpert` = the chapter-1 rule driver
  (IDM + MOBIL, pedestrians on or entering the ego's corridor treated as standing obstacles, pure-pursuit
  lane keeping) with per-episode random parameters, a small Ornstein–Uhlenbeck steering noise, and a
  **privileged** look-ahead safety guard (true positions and velocities of every participant, 2.5 s
  constant-velocity prediction, brakes on a predicted overlap). The chapter-5 optimiser is *not* used.
- **Environment:** `selfevo_lite/MixedTraffic-v0` with config `{json.dumps(m.get('env_config', {}))}`
  (defaults: 3 lanes × 4 m, 430 m to the destination, 8–14 IDM/MOBIL vehicles, 3 crossing pedestrians).
- **Why not a human:** the paper recorded a human on a Logitech G29; we have none. Record your own with
  `python -m selfevo_lite record-demos` (same format).
- **File:** `{demos_file.name}`, {demos_file.stat().st_size / 1e6:.2f} MB, sha256 `{manifest.sha256_of(demos_file)}`{listed}.

## Counts
| quantity | value |
|---|---|
| episodes kept | {s['episodes']} |
| attempts | {m.get('attempts')} |
| attempts discarded | {len(disc)} ({', '.join(f'{k}: {v}' for k, v in sorted(by_outcome.items())) or 'none'}) |
| discarded seeds | {disc_rows} |
| **collisions in the kept episodes** | **{collisions_kept}** |
| records (0.1 s each) | {s['records']} |
| labelled records (T_c = {DEFAULT_HORIZON_S:g} s) | {s['labelled_records']} |
| driving time | {s['duration_s_total'] / 60:.1f} min |

Only episodes that reach the destination are kept. A discarded `time_limit` attempt is one where the ego
was still on the road after 90 s (e.g. queued behind stopped traffic); it is a property of the scene,
not a collision.

## Speed and lane changes
| statistic | value |
|---|---|
| speed mean ± std | {sp['mean']:.2f} ± {sp['std']:.2f} m/s |
| speed p5 / p50 / p95 | {sp['p5']:.2f} / {sp['p50']:.2f} / {sp['p95']:.2f} m/s |
| lane changes (total) | {lc['total']} |
| lane changes per episode (mean) | {lc['per_episode_mean']:.2f} |
| episodes with ≥ 1 lane change | {lc['episodes_with_any']} / {s['episodes']} |
| label v_f mean ± std | {s['label_v_f_mps']['mean']:.2f} ± {s['label_v_f_mps']['std']:.2f} m/s |
| label d_f mean ± std | {s['label_d_f_m']['mean']:.2f} ± {s['label_d_f_m']['std']:.2f} m |
| records with a pedestrian on the road ≤ 30 m ahead | {pd['records_with_pedestrian_on_road_ahead_30m']} (in {pd['episodes_with_pedestrian_on_road_ahead_30m']} episodes) |
| mean ego speed while such a pedestrian is ≤ 15 m ahead | {pd['mean_speed_mps_when_within_15m']:.2f} m/s |

A lane change is counted when the ego settles (|y − lane centre| < 1 m) in a lane other than its last one
(lane i centred at y = 4i m).

## Per-episode stochasticity (uniform draws per episode)
| parameter | low | high |
|---|---|---|
{rows}

## Per episode
| episode | env seed | records | duration s | mean speed m/s | lane changes | min gap to a pedestrian on the road ahead m | v₀ m/s | headway s | MOBIL threshold m/s² |
|---|---|---|---|---|---|---|---|---|---|
{ep_rows}

(999 = no pedestrian was on the road ahead during the episode.)

{_FORMAT_SECTION.format(horizon_s=DEFAULT_HORIZON_S)}"""
    path = Path(path)
    path.write_text(text)
    return path


# ---------------------------------------------------------------------------------------------- CLI
def cli_make_demos(argv: list[str]) -> int:
    """Drive the scripted careful expert and write the demonstration log + data card."""
    p = ArgumentParser(prog="python -m selfevo_lite make-demos", description=cli_make_demos.__doc__)
    p.add_argument("--episodes", type=positive_int, default=None, help="episodes to keep (default 40; quick mode 2)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="attempt j uses env seed seed + j")
    p.add_argument("--out", type=output_file, default=None,
                   help="output .npz (default data/demos/expert_demos.npz; quick mode runs_local/quick_demos.npz)")
    p.add_argument("--no-record", action="store_true", help="do not write the data/MANIFEST line")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    a = p.parse_args(argv)
    n = a.episodes if a.episodes is not None else paths.scale(40, 2)
    out = a.out or (paths.ROOT / "runs_local" / "quick_demos.npz" if paths.quick() else DEFAULT_DEMOS)
    manifest.refuse_unforced(out, a.force, "--out" if a.out else "output", "e.g. --out runs_local/expert_demos.npz")
    cmd = " ".join(["python -m selfevo_lite make-demos"] + list(argv))
    log = generate_expert_demos(n, seed=a.seed, progress=not a.no_progress, command=cmd)
    save_demos(log, out)
    card = write_data_card(log, out.parent / "README.md" if out.resolve() == DEFAULT_DEMOS.resolve()
                           else out.with_suffix(".md"), out)
    if not a.no_record and _under(out, paths.DATA):
        manifest.record(out, cmd)
    s = summarise(log)
    print(json.dumps({"out": str(out), "card": str(card), "episodes": s["episodes"], "records": s["records"],
                      "attempts": log.meta["attempts"], "discarded": len(log.meta["discarded"]),
                      "collisions": 0, "size_mb": round(out.stat().st_size / 1e6, 2),
                      "mean_speed_mps": round(s["speed_mps"]["mean"], 2),
                      "lane_changes": s["lane_changes"]["total"]}, indent=1))
    return 0


def _under(p: Path, root: Path) -> bool:
    try:
        p.resolve().relative_to(root.resolve())
        return True
    except ValueError:
        return False
