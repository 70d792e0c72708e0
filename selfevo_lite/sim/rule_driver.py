"""The rule-based ego driver (the paper's "Rule Based" baseline, IDM + MOBIL), reading only the scene view.

* **Longitudinal: IDM** (Treiber et al.)::

      a = a_max [1 − (v/v₀)^δ − (s*/s)²],   s* = s₀ + max(0, v T + v Δv / (2 √(a_max b)))

  with the leader = the nearest participant ahead whose footprint overlaps the ego's *corridor* in a
  lane (the lane centre ± (ego width/2 + ``corridor_margin_m``)). Pedestrians count as standing
  obstacles (Δv = v) when they are **in or about to enter** that corridor: walking (speed > 0.05 m/s)
  and not yet past it, or standing inside it. A pedestrian waiting at the kerb (speed 0, off the
  road) is ignored — in the book's env the gate never lets one step out closer than v²/(2b) + margin;
  the ``calibrated`` variant's close step-outs come as close as a cautious driver's stopping distance,
  which the driver at its default 12 m/s cannot always keep (``calibrate-env``).
* **Lateral: MOBIL** lane changes (incentive a_new − a_old + p·(followers' change) > threshold, and the
  new follower must not have to brake harder than ``max_imposed_braking_mps2``), with a cooldown; the
  lane is tracked with pure pursuit from the ego's centre (look-ahead max(``lookahead_min_m``,
  ``lookahead_time_s``·v)).

``RuleDriver(...).act(scene)`` returns the env action [accel, steer] ∈ [-1, 1]² (accel / ACCEL_MAX_MPS2,
δ_f / STEER_MAX_RAD); :meth:`RuleDriver.controls` returns the same decision as RHO-style control rows
[v (m/s), δ_f (rad)] for ``env.unwrapped.step_controls``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from selfevo_lite.config import check, finite, from_dict
from selfevo_lite.kinematics import ACCEL_MAX_MPS2, DT_S, STEER_MAX_RAD
from selfevo_lite.scene import Participant, Scene


@dataclass(frozen=True)
class RuleDriverConfig:
    """IDM + MOBIL parameters.

    | field | default | unit | meaning |
    |---|---|---|---|
    | target_speed_mps | 12.0 | m/s | IDM desired speed v₀ (capped at the scene's v_max) |
    | accel_mps2 | 2.0 | m/s² | IDM maximum acceleration a_max |
    | comfort_decel_mps2 | 3.0 | m/s² | IDM comfortable deceleration b |
    | time_headway_s | 1.5 | s | IDM time gap T |
    | min_gap_m | 3.0 | m | IDM jam distance s₀ to vehicles |
    | pedestrian_gap_m | 5.0 | m | s₀ to pedestrians and obstacles |
    | delta | 4.0 | – | IDM exponent δ |
    | politeness | 0.1 | – | MOBIL politeness p |
    | lane_change_gain_mps2 | 0.3 | m/s² | MOBIL incentive threshold |
    | max_imposed_braking_mps2 | 2.0 | m/s² | MOBIL safety: the new follower's braking bound |
    | lane_change_cooldown_s | 2.0 | s | minimum time between lane-change decisions |
    | corridor_margin_m | 0.5 | m | lateral margin added to the ego's half width for "in my lane" |
    | lookahead_min_m | 10.0 | m | pure-pursuit minimum look-ahead |
    | lookahead_time_s | 1.0 | s | pure-pursuit look-ahead per m/s |
    | cut_in_horizon_s | 1.0 | s | a vehicle counts as "in a lane" if it will overlap it within this time (v_y extrapolated) |
    | side_clearance_m | 1.5 | m | no lane change (and abort one) while a vehicle in the target lane is alongside within this gap |
    """

    target_speed_mps: float = 12.0
    accel_mps2: float = 2.0
    comfort_decel_mps2: float = 3.0
    time_headway_s: float = 1.5
    min_gap_m: float = 3.0
    pedestrian_gap_m: float = 5.0
    delta: float = 4.0
    politeness: float = 0.1
    lane_change_gain_mps2: float = 0.3
    max_imposed_braking_mps2: float = 2.0
    lane_change_cooldown_s: float = 2.0
    corridor_margin_m: float = 0.5
    lookahead_min_m: float = 10.0
    lookahead_time_s: float = 1.0
    cut_in_horizon_s: float = 1.0
    side_clearance_m: float = 1.5

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            check(finite(v) and v >= 0, "RuleDriverConfig", name, v, "a finite number >= 0")
        for name in ("target_speed_mps", "accel_mps2", "comfort_decel_mps2", "delta", "lookahead_min_m"):
            check(getattr(self, name) > 0, "RuleDriverConfig", name, getattr(self, name), "a number > 0")


def _half_extent_y(p: Participant) -> float:
    return 0.5 * (abs(p.length * math.sin(p.heading)) + abs(p.width * math.cos(p.heading)))


def _half_extent_x(p: Participant) -> float:
    return 0.5 * (abs(p.length * math.cos(p.heading)) + abs(p.width * math.sin(p.heading)))


class RuleDriver:
    """IDM + MOBIL ego driver; see the module docstring. Stateful (target lane, cooldown): call
    :meth:`reset` at a new episode (done automatically when the scene's time goes backwards)."""

    def __init__(self, config: RuleDriverConfig | None = None, **overrides) -> None:
        if config is None:
            config = from_dict(RuleDriverConfig, overrides)
        elif overrides:
            raise ValueError("RuleDriver: pass either a RuleDriverConfig or keyword overrides, not both")
        self.cfg = config
        self.reset()

    def reset(self) -> None:
        self.target_lane: int | None = None
        self._last_change_s = -1e9
        self._last_time_s = -1.0

    # ------------------------------------------------------------------ helpers
    def _lane_index(self, scene: Scene, y: float) -> int:
        c = np.asarray(scene.lane_centers)
        return int(np.argmin(np.abs(c - y)))

    def _blocks(self, scene: Scene, p: Participant, lane: int) -> bool:
        """Does ``p`` occupy, or (pedestrian) head into, the ego's corridor in ``lane``?"""
        c = scene.lane_centers[lane]
        band = 0.5 * scene.ego.width + self.cfg.corridor_margin_m
        hy = _half_extent_y(p)
        lo, hi = p.y - hy, p.y + hy
        if p.kind == "vehicle" and self.cfg.cut_in_horizon_s > 0:
            # sweep the footprint over its lateral motion in the next cut_in_horizon_s: cut-ins count early
            y_pred = p.y + p.vy * self.cfg.cut_in_horizon_s
            lo, hi = min(lo, y_pred - hy), max(hi, y_pred + hy)
        inside = hi > c - band and lo < c + band
        if p.kind != "pedestrian":
            return inside
        if inside:
            return True
        if p.speed <= 0.05:
            return False
        vy = p.vy
        if vy > 0:  # walking towards +y: blocks until its trailing side passes the band's far side
            return lo < c + band and hi > scene.l_min - 1.5
        if vy < 0:
            return hi > c - band and lo < scene.l_max + 1.5
        return False

    def _leader(self, scene: Scene, lane: int):
        """(gap m, leader speed along x m/s, s0 m) of the nearest blocker ahead in ``lane``, or None."""
        e = scene.ego
        front = e.x + 0.5 * e.length
        best = None
        for p in scene.participants:
            if p.x <= e.x or not self._blocks(scene, p, lane):
                continue
            gap = p.x - _half_extent_x(p) - front
            if best is None or gap < best[0]:
                s0 = self.cfg.min_gap_m if p.kind == "vehicle" else self.cfg.pedestrian_gap_m
                vl = 0.0 if p.kind == "pedestrian" else p.vx
                best = (gap, vl, s0)
        return best

    def _follower(self, scene: Scene, lane: int):
        """(gap m, speed m/s) of the nearest vehicle behind the ego in ``lane``, or None."""
        e = scene.ego
        rear = e.x - 0.5 * e.length
        best = None
        for p in scene.participants:
            if p.kind != "vehicle" or p.x > e.x or not self._blocks(scene, p, lane):
                continue
            gap = rear - (p.x + _half_extent_x(p))
            if best is None or gap < best[0]:
                best = (gap, p.vx)
        return best

    def _alongside(self, scene: Scene, lane: int) -> bool:
        """Is a vehicle in (or cutting into) ``lane`` longitudinally overlapping the ego, ± side_clearance_m?"""
        e = scene.ego
        for p in scene.participants:
            if p.kind != "vehicle":
                continue
            if abs(p.x - e.x) < 0.5 * e.length + _half_extent_x(p) + self.cfg.side_clearance_m and self._blocks(scene, p, lane):
                return True
        return False

    def _idm(self, v: float, v0: float, leader) -> float:
        c = self.cfg
        a = c.accel_mps2 * (1.0 - (max(v, 0.0) / max(v0, 0.1)) ** c.delta)
        if leader is not None:
            gap, vl, s0 = leader
            s_star = s0 + max(0.0, v * c.time_headway_s + v * (v - vl) / (2.0 * math.sqrt(c.accel_mps2 * c.comfort_decel_mps2)))
            a -= c.accel_mps2 * (s_star / max(gap, 0.1)) ** 2
        return a

    # ------------------------------------------------------------------ decision
    def decide(self, scene: Scene) -> tuple[float, float]:
        """(acceleration m/s², front-wheel angle δ_f rad) for this scene."""
        c = self.cfg
        e = scene.ego
        if scene.time_s < self._last_time_s:
            self.reset()
        self._last_time_s = scene.time_s
        v0 = min(c.target_speed_mps, scene.v_max)
        lane = self._lane_index(scene, e.y)
        if self.target_lane is None or self.target_lane >= len(scene.lane_centers):
            self.target_lane = lane
        changing = self.target_lane != lane or abs(e.y - scene.lane_centers[self.target_lane]) > 0.5

        if not changing and scene.time_s - self._last_change_s >= c.lane_change_cooldown_s:
            self._mobil(scene, lane, v0)
        elif self.target_lane != lane and self._alongside(scene, self.target_lane):
            self.target_lane = lane  # abort: someone is alongside in (or cutting into) the target lane

        acc = self._idm(e.speed, v0, self._leader(scene, lane))
        if self.target_lane != lane:
            acc = min(acc, self._idm(e.speed, v0, self._leader(scene, self.target_lane)))
        acc = max(-ACCEL_MAX_MPS2, min(ACCEL_MAX_MPS2, acc))

        # pure pursuit towards the target lane centre, from the ego's centre
        y_t = scene.lane_centers[self.target_lane]
        ld = max(c.lookahead_min_m, c.lookahead_time_s * e.speed)
        alpha = math.atan2(y_t - e.y, ld) - e.heading
        delta = math.atan(2.0 * e.wheelbase * math.sin(alpha) / ld)
        delta = max(-STEER_MAX_RAD, min(STEER_MAX_RAD, delta))
        return acc, delta

    def _mobil(self, scene: Scene, lane: int, v0: float) -> None:
        c = self.cfg
        e = scene.ego
        a_old = self._idm(e.speed, v0, self._leader(scene, lane))
        old_f = self._follower(scene, lane)
        best_gain, best_lane = c.lane_change_gain_mps2, None
        for nl in (lane - 1, lane + 1):
            if nl < 0 or nl >= len(scene.lane_centers):
                continue
            lead = self._leader(scene, nl)
            if lead is not None and lead[0] < lead[2]:
                continue
            if self._alongside(scene, nl):
                continue
            new_f = self._follower(scene, nl)
            if new_f is not None:
                gap_f, v_f = new_f
                if gap_f < c.min_gap_m:
                    continue
                a_f_new = self._idm(v_f, max(v_f, 1.0), (gap_f, e.speed, c.min_gap_m))
                if a_f_new < -c.max_imposed_braking_mps2:
                    continue
                a_f_old = self._idm(v_f, max(v_f, 1.0), None)
                d_newf = a_f_new - a_f_old
            else:
                d_newf = 0.0
            a_new = self._idm(e.speed, v0, lead)
            d_oldf = 0.0
            if old_f is not None:
                gap_of, v_of = old_f
                d_oldf = self._idm(v_of, max(v_of, 1.0), None) - self._idm(v_of, max(v_of, 1.0), (gap_of, e.speed, c.min_gap_m))
            gain = a_new - a_old + c.politeness * (d_newf + d_oldf)
            if gain > best_gain:
                best_gain, best_lane = gain, nl
        if best_lane is not None:
            self.target_lane = best_lane
            self._last_change_s = scene.time_s

    def act(self, scene: Scene) -> np.ndarray:
        """The env action [accel / ACCEL_MAX_MPS2, δ_f / STEER_MAX_RAD] ∈ [-1, 1]², float32, shape (2,)."""
        acc, delta = self.decide(scene)
        return np.clip(np.array([acc / ACCEL_MAX_MPS2, delta / STEER_MAX_RAD], dtype=np.float32), -1.0, 1.0)

    def controls(self, scene: Scene, k: int = 1, dt: float = DT_S) -> np.ndarray:
        """The same decision as (k, 2) control rows [v (m/s), δ_f (rad)], v_i = clip(v + a·dt·(i+1), 0, v_max)."""
        if k < 1:
            raise ValueError(f"RuleDriver.controls: k = {k!r}: expected >= 1")
        acc, delta = self.decide(scene)
        v = np.clip(scene.ego.speed + acc * dt * np.arange(1, k + 1), 0.0, scene.v_max)
        return np.stack([v, np.full(k, delta)], axis=1)


def drive_rule_episode(env, driver: RuleDriver | None = None, seed: int = 0, use_controls: bool = False,
                max_steps: int | None = None) -> dict:
    """Drive one episode of ``env`` (a MixedTrafficEnv, wrapped or not) with the rule driver.

    Returns a dict with ``return``, ``steps``, ``crashed``, ``arrived``, ``collided_with``, ``mean_speed``
    and per-step lists ``x``, ``y``, ``speed``, ``rewards`` (the info reward dicts).
    """
    driver = driver or RuleDriver()
    driver.reset()
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    out = {"return": 0.0, "steps": 0, "x": [info["x"]], "y": [info["y"]], "speed": [info["speed"]], "rewards": []}
    k = base.env_cfg.decision_steps
    while True:
        sc = base.scene()
        if use_controls:
            obs, r, term, trunc, info = base.step_controls(driver.controls(sc, k))
        else:
            obs, r, term, trunc, info = env.step(driver.act(sc))
        out["return"] += r
        out["steps"] += 1
        out["x"].append(info["x"]); out["y"].append(info["y"]); out["speed"].append(info["speed"])
        out["rewards"].append(info["rewards"])
        if term or trunc or (max_steps and out["steps"] >= max_steps):
            break
    out.update(crashed=info["crashed"], arrived=info["arrived"], collided_with=info["collided_with"],
               truncated=bool(trunc), mean_speed=float(np.mean(out["speed"])))
    return out
