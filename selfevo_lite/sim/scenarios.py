"""Chapter 7: the paper's real-vehicle test course, and the dense mixed-traffic scene, rebuilt in the chapter-1 env.

The paper (section VI.B) drives a real car on a 430 m road of Tongji University's test field, on a
virtual-real platform (ROS, real car, virtual traffic), through *continuous events*: "a stationary
obstacle diagonally intruding into the current lane, a suddenly crossing pedestrian, and a dynamic
vehicle cutting into the current lane". We have no car and no ROS platform; we rebuild the same
course in :class:`selfevo_lite.sim.env.MixedTrafficEnv` and drive it with the same policies.

Scenarios (registry :data:`SCENARIOS`: ``name -> (seed -> config dict)``; a method's env on one:
``agents.make_env(method, scenario=name)``)

``real_vehicle_test`` — 3 lanes of 4 m (lane i centred at y = 4i m; road y ∈ [−2, 10] m), 430 m long,
no random traffic, no random pedestrians. The ego starts at x = 20 m in the middle lane (lane 1,
y = 4 m) at ≈ 8 m/s. Nominal placements (``jitter=False``; with the default ``jitter=True`` the seed
moves each by the ± amount shown, uniformly):

| # | event | nominal placement | jitter |
|---|---|---|---|
| 1 | stationary obstacle (a parked car, 4.6 m × 1.9 m) | centre x = 100 m, heading −0.35 rad (nose towards the ego's lane), its front corner 1.4 m inside lane 1 (the right lane line is y = 6 m: the corner reaches y = 4.6 m) | x ± 5 m, heading ± 0.05 rad, depth ± 0.2 m |
| 2 | sudden pedestrian, from the left kerb (y = −3.5 m) to the right one | x = 200 m, 1.4 m/s | x ± 5 m, speed ± 0.2 m/s |
| 3 | cut-in vehicle | appears when the ego passes x = 250 m, 15 m behind it in the lane to its right (left if none), 4.5 m/s faster; once its rear is 6 m ahead of the ego's front it changes into the ego's lane, then slows to 7 m/s at 1.5 m/s² | activation x ± 5 m, Δv ± 0.5 m/s |

*The pedestrian's "sudden" step-out.* She waits at the kerb until the ego's front is ``d`` metres from
her crossing, ``d = max(v·t_reach, v·t_r + v²/(2 b) + m)``, with v the ego's speed, t_reach the time
she needs to reach the middle of the ego's current lane, a reaction time t_r = 0.5 s (one decision
period of the book's methods), b = 4 m/s² and m = 5 m. The first term puts her in the middle of the
ego's lane exactly when an ego that does not react arrives (ignoring her is a collision); the second
leaves a reaction and braking distance, so a careful driver can always stop. This is a scripted stress
event, not the env's stopping-distance gate (which would never let her step out in front of a car).

*The cut-in vehicle* appears out of nowhere, like the paper's virtual traffic on the virtual-real
platform ("suddenly appearing traffic vehicles"). It is an IDM vehicle (:class:`CutInVehicle`) with
MOBIL switched off and a three-phase script (``approach`` → ``cut`` → ``cruise``); like all traffic it
does not itself check collisions, only the ego does.

``mixed_traffic`` — the paper's simulation response figure: dense IDM+MOBIL traffic (16–22 vehicles,
5–12 m/s) and five pedestrians crossing at random places and times (the env's gated pedestrians),
3 lanes, 430 m. A pure env config: traffic, pedestrians and the ego's lane and speed are drawn from
the reset seed.

Per-reset seeding: ``ScenarioEnv(scenario=name).reset(seed=s)`` rebuilds the scenario config from
``SCENARIOS[name](s)`` and then resets the env with seed ``s``, so episode i of an evaluation
(seed + i) is the seeded variant i, and the same seed always gives the same episode (tested).

:class:`ScenarioEnv` also records, per 0.1 s simulation step (whatever ``decision_steps`` is), the
ego's state and every participant into ``env.frames`` and the scripted events into ``env.events``;
:mod:`selfevo_lite.study.episode_log` turns those into a saved episode.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from selfevo_lite.config import check, finite, from_dict
from selfevo_lite.kinematics import DT_S
from selfevo_lite.sim.env import MixedTrafficEnv
from selfevo_lite.sim.env_config import PEDESTRIAN_KERB_OFFSET_M, env_variant
from selfevo_lite.sim.road_users import Pedestrian, TrafficVehicle, fast_lane_update
from selfevo_lite.sim.traffic import TrafficRoad

# ------------------------------------------------------------------------------------------ the script
PEDESTRIAN_BRAKE_MPS2 = 4.0
"""b in the sudden pedestrian's step-out distance v²/(2b) + m (m/s²)."""
PEDESTRIAN_STOP_MARGIN_M = 5.0
"""m in that distance (m)."""
PEDESTRIAN_REACTION_S = 0.5
"""t_r in that distance (s): one decision period (5 × 0.1 s) of the book's methods."""


@dataclass(frozen=True)
class ScriptedPedestrian:
    """A pedestrian who steps out suddenly in front of the ego (see the module docstring).

    | field | unit | meaning |
    |---|---|---|
    | x_m | m | crossing position along the road |
    | side | – | 'left' (starts at y = l_min − kerb, walks to +y) or 'right' |
    | speed_mps | m/s | walking speed |
    | brake_mps2 | m/s² | b of the step-out distance |
    | margin_m | m | m of the step-out distance |
    | reaction_s | s | t_r of the step-out distance |
    """

    x_m: float
    side: str = "left"
    speed_mps: float = 1.4
    brake_mps2: float = PEDESTRIAN_BRAKE_MPS2
    margin_m: float = PEDESTRIAN_STOP_MARGIN_M
    reaction_s: float = PEDESTRIAN_REACTION_S

    def __post_init__(self) -> None:
        C = "ScriptedPedestrian"
        check(finite(self.reaction_s) and self.reaction_s >= 0, C, "reaction_s", self.reaction_s, ">= 0 s")
        check(finite(self.x_m) and self.x_m > 0, C, "x_m", self.x_m, "a finite x > 0 m")
        check(self.side in ("left", "right"), C, "side", self.side, "'left' or 'right'")
        check(finite(self.speed_mps) and self.speed_mps > 0, C, "speed_mps", self.speed_mps, "a speed > 0 m/s")
        check(finite(self.brake_mps2) and self.brake_mps2 > 0, C, "brake_mps2", self.brake_mps2, "> 0 m/s²")
        check(finite(self.margin_m) and self.margin_m >= 0, C, "margin_m", self.margin_m, ">= 0 m")


@dataclass(frozen=True)
class CutIn:
    """The cut-in vehicle's script (see the module docstring).

    | field | unit | meaning |
    |---|---|---|
    | activate_x_m | m | it appears when the ego's centre passes this x |
    | side | – | 'right' (+y) or 'left': the lane it appears in, next to the ego's; the other side if that lane does not exist |
    | spawn_gap_m | m | it appears this far behind the ego (centre to centre) |
    | rel_speed_mps | m/s | its speed = max(ego speed, 5) + this |
    | trigger_gap_m | m | it starts its lane change once its rear is this far ahead of the ego's front |
    | cruise_speed_mps | m/s | after the lane change it slows to this speed ... |
    | decel_mps2 | m/s² | ... lowering its IDM target speed at this rate |
    """

    activate_x_m: float = 250.0
    side: str = "right"
    spawn_gap_m: float = 15.0
    rel_speed_mps: float = 4.5
    trigger_gap_m: float = 6.0
    cruise_speed_mps: float = 7.0
    decel_mps2: float = 1.5

    def __post_init__(self) -> None:
        C = "CutIn"
        for name in ("activate_x_m", "spawn_gap_m", "rel_speed_mps", "trigger_gap_m", "cruise_speed_mps",
                     "decel_mps2"):
            v = getattr(self, name)
            check(finite(v) and v >= 0, C, name, v, "a finite number >= 0")
        check(self.side in ("left", "right"), C, "side", self.side, "'left' or 'right'")
        check(self.decel_mps2 > 0, C, "decel_mps2", self.decel_mps2, "> 0 m/s²")


@dataclass(frozen=True)
class Script:
    """The scripted part of a scenario: ``pedestrians`` (list of :class:`ScriptedPedestrian` fields) and
    ``cut_in`` (:class:`CutIn` fields, or None). The ``scripted`` key of a :class:`ScenarioEnv` config."""

    pedestrians: tuple = ()
    cut_in: CutIn | None = None

    @classmethod
    def from_value(cls, value: Any) -> "Script":
        if value is None:
            return cls()
        if isinstance(value, Script):
            return value
        if not isinstance(value, dict):
            raise ValueError(f"ScenarioEnv config: scripted = {value!r}: expected a dict with keys "
                             "'pedestrians' (list of dicts) and 'cut_in' (dict or None)")
        unknown = sorted(set(value) - {"pedestrians", "cut_in"})
        if unknown:
            raise ValueError(f"ScenarioEnv config: scripted has unknown key(s) {unknown}; valid keys are "
                             "['cut_in', 'pedestrians']")
        peds = value.get("pedestrians") or []
        if not isinstance(peds, (list, tuple)):
            raise ValueError(f"ScenarioEnv config: scripted.pedestrians = {peds!r}: expected a list of dicts")
        ps = []
        for i, p in enumerate(peds):
            if isinstance(p, ScriptedPedestrian):
                ps.append(p)
            elif isinstance(p, dict):
                try:
                    ps.append(from_dict(ScriptedPedestrian, p))
                except TypeError as exc:
                    raise ValueError(f"ScenarioEnv config: scripted.pedestrians[{i}] = {p!r}: {exc}") from None
            else:
                raise ValueError(f"ScenarioEnv config: scripted.pedestrians[{i}] = {p!r}: expected a dict")
        ci = value.get("cut_in")
        if ci is not None and not isinstance(ci, CutIn):
            if not isinstance(ci, dict):
                raise ValueError(f"ScenarioEnv config: scripted.cut_in = {ci!r}: expected a dict or None")
            ci = from_dict(CutIn, ci)
        return cls(tuple(ps), ci)

    def to_dict(self) -> dict:
        return {"pedestrians": [dataclasses.asdict(p) for p in self.pedestrians],
                "cut_in": dataclasses.asdict(self.cut_in) if self.cut_in else None}


# ------------------------------------------------------------------------------------------ actors
class CutInVehicle(TrafficVehicle):
    """The scripted cut-in vehicle: IDM longitudinally, MOBIL off, lane chosen by the script.

    Phases: ``approach`` (keeps its lane and speed), ``cut`` (target lane = the ego's lane, chosen at
    the trigger), ``cruise`` (in the ego's lane; its IDM target speed falls to ``cruise_speed_mps`` at
    ``decel_mps2``).
    """

    def __init__(self, road, position, speed, lane: int, script: CutIn, env: "ScenarioEnv") -> None:
        super().__init__(road, position, 0.0, speed, target_lane_index=("a", "b", lane), target_speed=speed,
                         enable_lane_change=False)
        self.script = script
        self.env = env
        self.phase = "approach"
        self.cut_lane: int | None = None
        self.check_collisions = False

    def act(self, action=None) -> None:
        env, s = self.env, self.script
        ego = env.vehicle
        if self.phase == "approach":
            gap = (self.position[0] - 0.5 * self.LENGTH) - (ego.position[0] + 0.5 * ego.LENGTH)
            if gap >= s.trigger_gap_m:
                self.phase = "cut"
                self.cut_lane = env.lane_of(float(ego.position[1]))
                self.target_lane_index = ("a", "b", self.cut_lane)
                env.add_event("cut_in_start", self, f"starts changing into lane {self.cut_lane}, "
                                                    f"{gap:.1f} m ahead of the ego")
        elif self.phase == "cut":
            y_t = self.cut_lane * env.env_cfg.lane_width_m
            if abs(self.position[1] - y_t) < 0.3:
                self.phase = "cruise"
                ego_x = float(ego.position[0])
                env.add_event("cut_in_done", self, f"in the ego's lane {self.position[0] - ego_x:.1f} m ahead "
                                                   "(centre to centre)")
        if self.phase == "cruise" and self.target_speed > s.cruise_speed_mps:
            self.target_speed = max(s.cruise_speed_mps, self.target_speed - s.decel_mps2 * DT_S)
        super().act(action)


def _scripted_gate(env: "ScenarioEnv", sp: ScriptedPedestrian) -> Callable[[Pedestrian], bool]:
    """The step-out rule of a scripted pedestrian: ego front within max(v·t_reach, v·t_r + v²/(2b) + m), t_reach =
    time for her leading side to reach the centre line of the ego's current lane."""

    def gate(ped: Pedestrian) -> bool:
        ego = env.vehicle
        w = env.env_cfg.lane_width_m
        lane_c = env.lane_of(float(ego.position[1])) * w
        half = 0.5 * ped.LENGTH
        if sp.side == "left":  # walking towards +y: her leading side to the middle of the ego's lane
            dist_y = lane_c - (ped.position[1] + half)
        else:
            dist_y = (ped.position[1] - half) - lane_c
        t_reach = max(0.0, dist_y) / sp.speed_mps
        v = float(ego.speed)
        d = max(v * t_reach, v * sp.reaction_s + v * v / (2.0 * sp.brake_mps2) + sp.margin_m)
        gap = (ped.position[0] - half) - (ego.position[0] + 0.5 * ego.LENGTH)
        return -ego.LENGTH < gap <= d

    return gate


class _HookedRoad(TrafficRoad):
    """The env's road with the scenario's hooks: before every ``act`` and after every ``step``."""

    scenario_env: "ScenarioEnv"

    def act(self) -> None:
        self.scenario_env._before_act()
        super().act()

    def step(self, dt: float) -> None:
        super().step(dt)
        self.scenario_env._after_step()


# ------------------------------------------------------------------------------------------ the env
class ScenarioEnv(MixedTrafficEnv):
    """:class:`~selfevo_lite.sim.env.MixedTrafficEnv` with a scripted part, per-reset scenario seeding and a recorder.

    Args:
        config: MixedTrafficEnv config keys plus ``scripted`` (see :class:`Script`). With ``scenario``
            set, this is applied *on top of* the scenario's config at every reset: an explicit override
            (e.g. ``{"ego_lane": 0}``).
        base_config: env keys applied *under* the scenario: they count only where the scenario does
            not set the key (e.g. a policy's training ``decision_steps``, ``v_max_mps``, ``reward``);
            the scenario's placements always win over them.
        render_mode: as for MixedTrafficEnv.
        scenario: a name in :data:`SCENARIOS`, a function ``seed -> config dict`` (your own scenario), or
            None (then ``config`` alone defines the episode).
        record: keep ``frames`` (one per 0.1 s sim step) and ``events`` (default True).

    After ``reset``: ``env.frames`` (list of dicts: ``t``, ``ego`` {x, y, heading, speed, steering,
    accel}, ``parts`` [[id, kind, x, y, length, width, heading, speed, state], ...]), ``env.events``
    (list of dicts: ``t``, ``kind``, ``id``, ``x``, ``y``, ``note``), ``env.scenario_config`` (the
    config dict used for this episode) and ``env.script`` (:class:`Script`).
    """

    def __init__(self, config: dict | None = None, render_mode: str | None = None, scenario: Any = None,
                 record: bool = True, base_config: dict | None = None) -> None:
        self.builder = resolve_scenario(scenario) if scenario is not None else None
        self.scenario_name = (scenario if isinstance(scenario, str) else getattr(scenario, "__name__", "custom")) \
            if scenario is not None else None
        self.user_config = dict(config or {})
        self.base_config = dict(base_config or {})
        self.record = bool(record)
        self.script = Script()
        self.frames: list[dict] = []
        self.events: list[dict] = []
        self.scenario_config: dict = {}
        self._cut_in_spawned = False
        self._ped_states: dict[int, str] = {}
        self._ped_in_lane: set[int] = set()
        first = self._compose(0)
        self.scenario_config = dict(first)
        super().__init__(first, render_mode)

    # ---------------------------------------------------------------- config
    def configure(self, config: dict | None) -> None:
        config = dict(config or {})
        if "scripted" in config:
            self.script = Script.from_value(config.pop("scripted"))
        super().configure(config)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if self.builder is not None and seed is not None:
            cfg = self._compose(int(seed))
            self.configure(dict(cfg))
            self.scenario_config = cfg
        elif not self.scenario_config:
            self.scenario_config = dict(self.user_config)
        return super().reset(seed=seed, options=options)

    def _compose(self, seed: int) -> dict:
        """base_config < the scenario's config for ``seed`` < config."""
        cfg = dict(self.base_config)
        if self.builder is not None:
            cfg.update(_build(self.builder, seed))
        cfg.update(self.user_config)
        return cfg

    # ---------------------------------------------------------------- helpers
    def lane_of(self, y: float) -> int:
        """Index of the lane whose centre is nearest to y (m)."""
        n, w = self.env_cfg.lanes_count, self.env_cfg.lane_width_m
        return int(min(max(round(y / w), 0), n - 1))

    def add_event(self, kind: str, obj: Any, note: str = "") -> None:
        """Append an event at the *current* simulation time (t of the step being computed)."""
        if not self.record:
            return
        t = round((self.steps + 1) * DT_S, 9) if self._in_step else round(self.steps * DT_S, 9)
        self.events.append({"t": t, "kind": kind, "id": int(getattr(obj, "sl_id", -1)),
                            "x": float(obj.position[0]), "y": float(obj.position[1]), "note": note})

    _in_step = False

    # ---------------------------------------------------------------- reset
    road_class = _HookedRoad

    def _create_road(self) -> _HookedRoad:
        road = super()._create_road()
        road.scenario_env = self
        return road

    def _reset(self) -> None:
        """The book's episode (the base env's hooks), then the script's pedestrians and the recorder."""
        super()._reset()
        self.frames, self.events = [], []
        self._cut_in_spawned = False
        self._ped_states, self._ped_in_lane = {}, set()
        cfg = self.env_cfg
        for sp in self.script.pedestrians:
            if sp.x_m >= cfg.road_length_m:
                raise ValueError(f"ScriptedPedestrian.x_m = {sp.x_m}: expected < road_length_m = {cfg.road_length_m}")
            y_left = self.l_min - PEDESTRIAN_KERB_OFFSET_M
            y_right = self.l_max + PEDESTRIAN_KERB_OFFSET_M
            y0, y1, heading = (y_left, y_right, math.pi / 2) if sp.side == "left" else (y_right, y_left, -math.pi / 2)
            p = Pedestrian(self.road, [float(sp.x_m), y0], heading, float(sp.speed_mps), 0.0, y1, _scripted_gate(self, sp))
            p.sl_id = self._next_id()
            p.scripted = True
            self.road.vehicles.append(p)
        for o in self.road.objects:
            self._event_now("obstacle", o, f"static obstacle {o.LENGTH:.1f} m x {o.WIDTH:.1f} m, heading "
                                           f"{o.heading:+.2f} rad")
        for v in self.road.vehicles:
            if isinstance(v, Pedestrian):
                self._ped_states[v.sl_id] = v.state
        self._record_frame(0.0)

    def _event_now(self, kind: str, obj: Any, note: str) -> None:
        self._in_step = False
        self.add_event(kind, obj, note)

    # ---------------------------------------------------------------- hooks
    def _before_act(self) -> None:
        self._in_step = True
        ci = self.script.cut_in
        ego = self.vehicle
        if ci is not None and not self._cut_in_spawned and ego.position[0] >= ci.activate_x_m:
            self._spawn_cut_in(ci)

    def _spawn_cut_in(self, ci: CutIn) -> None:
        ego = self.vehicle
        n, w = self.env_cfg.lanes_count, self.env_cfg.lane_width_m
        lane = self.lane_of(float(ego.position[1]))
        step = 1 if ci.side == "right" else -1
        side_lane = lane + step if 0 <= lane + step < n else lane - step
        if not 0 <= side_lane < n:  # a one-lane road: no cut-in possible
            self._cut_in_spawned = True
            return
        speed = max(float(ego.speed), 5.0) + ci.rel_speed_mps
        v = CutInVehicle(self.road, [float(ego.position[0]) - ci.spawn_gap_m, side_lane * w], speed, side_lane, ci, self)
        v.sl_id = self._next_id()
        v.scripted = True
        fast_lane_update(v)
        self.road.vehicles.append(v)
        self._cut_in_spawned = True
        self.add_event("cut_in_appears", v, f"appears in lane {side_lane}, {ci.spawn_gap_m:.0f} m behind the ego "
                                            f"at {speed:.1f} m/s")

    def _after_step(self) -> None:
        if not self.record:
            self._in_step = False
            return
        ego = self.vehicle
        w = self.env_cfg.lane_width_m
        ego_lane_c = self.lane_of(float(ego.position[1])) * w
        for v in self.road.vehicles:
            if not isinstance(v, Pedestrian):
                continue
            old = self._ped_states.get(v.sl_id)
            if old != v.state:
                kind = {"crossing": "pedestrian_steps_out", "done": "pedestrian_done"}.get(v.state, "pedestrian_" + v.state)
                gap = v.position[0] - (ego.position[0] + 0.5 * ego.LENGTH)
                where = f"{gap:.1f} m before the crossing" if gap > 0 else f"{-gap:.1f} m past the crossing"
                what = "steps out" if v.state == "crossing" else "reaches the far kerb"
                self.add_event(kind, v, f"{what}; the ego's front is {where}, ego at {ego.speed:.1f} m/s")
                self._ped_states[v.sl_id] = v.state
            half = 0.5 * v.WIDTH
            if (v.sl_id not in self._ped_in_lane and v.state == "crossing"
                    and v.position[1] + half > ego_lane_c - 0.5 * w and v.position[1] - half < ego_lane_c + 0.5 * w
                    and v.position[0] > ego.position[0]):
                self._ped_in_lane.add(v.sl_id)
                self.add_event("pedestrian_in_ego_lane", v, f"enters the ego's lane {v.position[0] - ego.position[0]:.1f} m "
                                                            "ahead of the ego's centre")
        self._record_frame(round((self.steps + 1) * DT_S, 9))
        self._in_step = False

    def _record_frame(self, t: float) -> None:
        if not self.record:
            return
        ego = self.vehicle
        parts = []
        for v in self.road.vehicles:
            if v is ego:
                continue
            kind = "pedestrian" if isinstance(v, Pedestrian) else "vehicle"
            parts.append([int(v.sl_id), kind, float(v.position[0]), float(v.position[1]), float(v.LENGTH),
                          float(v.WIDTH), float(v.heading), float(v.speed),
                          getattr(v, "state", getattr(v, "phase", ""))])
        for o in self.road.objects:
            parts.append([int(o.sl_id), "obstacle", float(o.position[0]), float(o.position[1]), float(o.LENGTH),
                          float(o.WIDTH), float(o.heading), 0.0, ""])
        self.frames.append({"t": float(t), "ego": {"x": float(ego.position[0]), "y": float(ego.position[1]),
                                                   "heading": float(ego.heading), "speed": float(ego.speed),
                                                   "steering": float(ego.steering), "accel": float(ego.accel)},
                            "crashed": bool(ego.crashed), "parts": parts})


# ------------------------------------------------------------------------------------------ scenarios
ROAD_LENGTH_M = 430.0
LANES = 3
LANE_WIDTH_M = 4.0


#: The pedestrian rules of both scenarios: those of the ``gated`` variant (every random pedestrian waits
#: for the ego's stopping distance, every touch is a collision), set here so that a scene does not change
#: with the variant a policy was trained in (the book's ``calibrated`` one lays its keys under a scenario).
PEDESTRIAN_RULES = env_variant("gated")


def real_vehicle_test(seed: int = 0, jitter: bool = True) -> dict:
    """The paper's real-vehicle course (module docstring table) as a :class:`ScenarioEnv` config.

    Args:
        seed: moves each placement within its jitter range (numpy ``default_rng(seed)``).
        jitter: False gives the nominal placements whatever the seed.
    """
    rng = np.random.default_rng(int(seed))

    def j(nominal: float, half: float) -> float:
        u = float(rng.uniform(-half, half))  # always draw: the same seed gives the same stream
        return nominal + u if jitter else nominal

    w = LANE_WIDTH_M
    # 1. the diagonal obstacle: a 4.6 m x 1.9 m parked car in lane 2, nose turned towards lane 1
    length, width = 4.6, 1.9
    heading = -j(0.35, 0.05)  # negative: the nose points to smaller y (left), into the ego's lane
    depth = j(1.4, 0.2)  # how far its nose corner reaches into lane 1 (m)
    half_y = 0.5 * (length * abs(math.sin(heading)) + width * math.cos(heading))
    y_line = 1.5 * w  # the line between lanes 1 and 2 (y = 6 m)
    obstacle = {"x": j(100.0, 5.0), "y": y_line - depth + half_y, "length": length, "width": width,
                "heading": heading}
    # 2. the sudden pedestrian
    ped = {"x_m": j(200.0, 5.0), "side": "left", "speed_mps": j(1.4, 0.2)}
    # 3. the cut-in vehicle
    cut = {"activate_x_m": j(250.0, 5.0), "side": "right", "rel_speed_mps": j(4.5, 0.5)}
    v0 = j(8.0, 0.5)
    return {
        "lanes_count": LANES, "lane_width_m": w, "road_length_m": ROAD_LENGTH_M,
        "vehicles_count": 0, "pedestrians_count": 0, "obstacles": [obstacle],
        "ego_start_x_m": 20.0, "ego_lane": 1, "ego_initial_speed_range_mps": (v0, v0),
        "duration_s": 120.0,
        "scripted": {"pedestrians": [ped], "cut_in": cut},
        **PEDESTRIAN_RULES,
    }


def mixed_traffic(seed: int = 0) -> dict:
    """Dense IDM+MOBIL traffic with five randomly crossing pedestrians (the paper's response figure).

    The seed is not used here: the env draws traffic, pedestrians and the ego's start from its reset
    seed (the signature matches :data:`SCENARIOS`).
    """
    del seed
    return {
        "lanes_count": LANES, "lane_width_m": LANE_WIDTH_M, "road_length_m": ROAD_LENGTH_M,
        "vehicles_count": None, "vehicles_count_range": (16, 22), "traffic_speed_range_mps": (5.0, 12.0),
        "pedestrians_count": 5, "pedestrian_speed_range_mps": (0.8, 1.8), "pedestrian_start_window_s": (0.0, 30.0),
        "sudden_pedestrians": False, "obstacles": [], "ego_start_x_m": 20.0, "ego_lane": None,
        "ego_initial_speed_range_mps": (6.0, 10.0), "duration_s": 90.0,
        "scripted": {"pedestrians": [], "cut_in": None},
        **PEDESTRIAN_RULES,
    }


SCENARIOS: dict[str, Callable[[int], dict]] = {
    "real_vehicle_test": real_vehicle_test,
    "mixed_traffic": mixed_traffic,
}
"""Scenario name → (seed → :class:`ScenarioEnv` config). Build a method's env on it with :func:`selfevo_lite.agents.make_env` (``scenario=name``)."""


def resolve_scenario(scenario: Any) -> Callable[[int], dict]:
    """A scenario builder ``seed -> config``: a :data:`SCENARIOS` name or a callable (returned as is)."""
    if callable(scenario):
        return scenario
    if isinstance(scenario, str) and scenario in SCENARIOS:
        return SCENARIOS[scenario]
    raise ValueError(f"scenario = {scenario!r}: expected one of {sorted(SCENARIOS)} or a function seed -> config dict")


def _build(builder: Callable[[int], dict], seed: int) -> dict:
    cfg = builder(int(seed))
    if not isinstance(cfg, dict):
        raise ValueError(f"scenario builder {getattr(builder, '__name__', builder)!r} returned "
                         f"{type(cfg).__name__}: expected a config dict")
    return dict(cfg)
