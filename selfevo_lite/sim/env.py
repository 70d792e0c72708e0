"""The driving MDP of chapter 1: a straight multi-lane road with IDM/MOBIL traffic and crossing pedestrians.

``import selfevo_lite`` registers ``selfevo_lite/MixedTraffic-v0`` → :class:`MixedTrafficEnv`, a
highway-env ``AbstractEnv`` subclass (paper sections III.A–III.C).

* **Road**: ``lanes_count`` straight lanes of ``lane_width_m`` (lane i's centre at y = i·w), the
  destination at x = ``road_length_m`` (the paper's 430 m test road). The lanes run on for
  ``RUNOUT_M`` beyond the destination so traffic does not fall off the end. ``arrived`` when the
  ego's front (x + length/2) passes the destination.
* **Traffic**: highway-env ``IDMVehicle`` (IDM + MOBIL lane changes); count and target speeds drawn
  from the seed. Like ``highway-fast-v0`` only the ego checks collisions (traffic–traffic and
  traffic–pedestrian contacts are not simulated). Their neighbour queries are answered from per-lane
  orders built once per sim step (:class:`selfevo_lite.sim.traffic.TrafficRoad`, exactly highway-env's
  answers; ``fast_neighbours=False`` uses highway-env's own scan).
* **Pedestrians**: :class:`Pedestrian`, a ``Vehicle`` subclass in ``road.vehicles`` (highway-env never
  steps ``road.objects``), so IDM traffic brakes for them (``Road.neighbour_vehicles`` sees every
  entry of ``road.vehicles`` on the lane), the lidar sees them and touching one is a collision. Each
  waits at a kerb, ``PEDESTRIAN_KERB_OFFSET_M`` outside the road, at a random x, until a random start
  time, then crosses at a random speed — but only *while every vehicle approaching the crossing
  (the ego included) is farther than its comfortable stopping distance* ``v²/(2 b) + margin`` with
  ``b = pedestrian_brake_decel_mps2`` (3 m/s²) and ``margin = pedestrian_margin_m`` (10 m), measured
  from the vehicle's front to the pedestrian's near side. A careful driver can therefore always stop.
  *Close step-outs* (``pedestrian_close_share`` > 0, the ``calibrated`` variant): that share of the
  pedestrians (drawn per pedestrian from the seed) ignores the ego's stopping distance and times the
  step-out to enter the ego's path (her near side at the near side of an ego in the middle of its
  current lane) just when an ego that does not brake gets there: she steps out when the ego's front
  is ``max(v·t_enter, d_min)`` from the crossing, v the ego's speed, t_enter her walk into that path,
  and ``d_min = v_c t_r + v_c²/(2 b_c) + m_c`` (:attr:`EnvConfig.close_step_out_min_m`) the stopping distance of a *cautious* driver at
  ``v_c = pedestrian_cautious_speed_mps`` who reacts within ``t_r`` and brakes at ``b_c``. A driver no
  faster than v_c can always stop; a faster one can be surprised (fair, but not forgiving). Traffic
  keeps the gate (she waits while another vehicle is within its stopping distance), so a close
  step-out surprises the ego only; she never steps out with the ego's front closer than d_min (then
  she waits until it has passed and the stopping-distance gate lets her go).
  ``sudden_pedestrians=True`` drops the gate: each pedestrian steps out when the ego's front is a
  random 10–35 m away (a stress test; collisions may be unavoidable).
  Pedestrians walk straight on and do not look: with ``pedestrian_at_fault_only`` (the ``calibrated``
  variant) only a touch the ego drives into is a collision, by nuPlan's at-fault classes (the ego
  moves faster than 0.05 m/s and she is ahead of the car's centre); one who walks into a standing ego or
  into its rear half steps round it. Without it every touch ends the episode.
* **Variants** (:data:`~selfevo_lite.sim.env_config.ENV_VARIANTS`, :func:`~selfevo_lite.sim.env_config.env_variant`): ``calibrated``, the scenario the book
  trains and evaluates every method in (close step-outs, their share calibrated so that the rule
  driver collides in a few per cent of the episodes while a cautious one hits no pedestrian, and only
  the ego's at-fault pedestrian contacts counted; the training configs lay its keys over the
  defaults), ``gated`` (the defaults above, every pedestrian gated) and ``adversarial`` (every pedestrian
  waits at the kerb next to the ego's lane and steps out at the worst moment the stated pedestrian model
  allows: just before the ego's front comes within d_min of her, at the top walking speed; the test of the
  RHO's guarantee, chapter 5).
* **Obstacles**: static highway-env ``Obstacle`` boxes from ``obstacles`` (list of dicts).
* **Ego**: :class:`EgoVehicle` integrates exactly :func:`selfevo_lite.kinematics.bicycle_step` (the
  paper's kinematic bicycle at the centre, forward Euler, T = 0.1 s). Speed is clipped to
  [0, v_max], δ_f to ±``STEER_MAX_RAD``.
* **Actions**: ``env.step(a)``, a = [acceleration, steering] ∈ [-1, 1]² ↦ [±ACCEL_MAX_MPS2, ±STEER_MAX_RAD]
  (v ← v + a·T), held for ``decision_steps`` sim steps; or ``env.unwrapped.step_controls(u)`` with
  u of shape (k, 2) = [v (m/s), δ_f (rad)] per 0.1 s sim step (the RHO's inputs).
  With ``steer_rate_max_radps`` set, δ_f follows the commanded steering at that rate, and with
  ``direct_steer_max_rad`` set, a[1] = ±1 ↦ ± that angle instead (direct control only).
* **Termination**: collision with a vehicle, pedestrian or obstacle, or leaving the road (the ego's
  centre outside [l_min, l_max] or heading more than 90° off the road) → terminated with r_c; arrival →
  terminated with r_s; ``duration_s`` → truncated.
* **Observation**: the 259-d state of :mod:`selfevo_lite.sim.state`; :meth:`MixedTrafficEnv.scene` is the
  structured read-only view (:mod:`selfevo_lite.scene`).

Config keys (``MixedTrafficEnv(config)``; unknown keys or bad values raise ``ValueError``): see
:class:`EnvConfig`. highway-env's rendering keys (``screen_width`` …) are accepted too.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import register, registry
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.common.action import ContinuousAction
from highway_env.envs.common.observation import ObservationType
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import RoadNetwork
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Obstacle

from selfevo_lite.kinematics import ACCEL_MAX_MPS2, DT_S, STEER_MAX_RAD
from selfevo_lite.scene import EgoView, Participant, Scene
from selfevo_lite.sim import state
from selfevo_lite.sim.env_config import ENV_KEYS, PEDESTRIAN_KERB_OFFSET_M, RUNOUT_M, SIM_FREQUENCY_HZ, EnvConfig
from selfevo_lite.sim.reward import reward_terms
from selfevo_lite.sim.road_users import EgoVehicle, Pedestrian, TrafficVehicle, front_gap, kind_of
from selfevo_lite.sim.traffic import TrafficRoad

ENV_ID = "selfevo_lite/MixedTraffic-v0"
_HIGHWAY_KEYS = (
    "observation", "action", "simulation_frequency", "policy_frequency", "other_vehicles_type",
    "screen_width", "screen_height", "centering_position", "scaling", "show_trajectories", "render_agent",
    "offscreen_rendering", "manual_control", "real_time_rendering", "neighbour_vehicles_connected_lanes",
)


class _StateObservation(ObservationType):
    def __init__(self, env: "MixedTrafficEnv") -> None:
        super().__init__(env)

    def space(self) -> spaces.Space:
        return spaces.Box(0.0, 1.0, shape=(state.STATE_DIM,), dtype=np.float32)

    def observe(self) -> np.ndarray:
        return self.env._observe()


# ----------------------------------------------------------------------------------------------- the env
class MixedTrafficEnv(AbstractEnv):
    """Mixed traffic with crossing pedestrians on a straight road; see the module docstring."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, config: dict | None = None, render_mode: str | None = None) -> None:
        self.env_cfg = EnvConfig()
        self._last_action = np.zeros(2)
        self._scene_cache: Scene | None = None
        self._id_counter = 0
        #: called with the scene after every 0.1 s sim step (observers that only read, e.g. the evaluation's metrics)
        self.sim_step_listeners: list[Callable[[Scene], None]] = []
        super().__init__(config, render_mode)

    # -------------------------------------------------------------------- configuration
    @classmethod
    def default_config(cls) -> dict:
        cfg = super().default_config()
        cfg.update(
            {
                "observation": {"type": "selfevo_lite.sim.state"},
                "action": {"type": "ContinuousAction"},
                "simulation_frequency": SIM_FREQUENCY_HZ,
                "policy_frequency": SIM_FREQUENCY_HZ,
                "screen_width": 900,
                "screen_height": 200,
                "centering_position": [0.3, 0.5],
                "scaling": 5.0,
            }
        )
        cfg.update(dataclasses.asdict(EnvConfig()))
        return cfg

    def configure(self, config: dict | None) -> None:
        if config:
            if not isinstance(config, dict):
                raise ValueError(f"MixedTrafficEnv config: expected a dict, got {type(config).__name__}")
            unknown = sorted(set(config) - set(ENV_KEYS) - set(_HIGHWAY_KEYS))
            if unknown:
                raise ValueError(f"MixedTrafficEnv config: unknown key(s) {unknown}; valid keys are {sorted(ENV_KEYS)} "
                                 f"(plus highway-env's rendering keys)")
            for k in ("simulation_frequency", "policy_frequency"):
                if k in config and config[k] != SIM_FREQUENCY_HZ:
                    raise ValueError(f"MixedTrafficEnv config: {k} = {config[k]!r}: expected {SIM_FREQUENCY_HZ} "
                                     f"(the sim step is fixed at 0.1 s; use decision_steps for longer decisions)")
        merged = {k: self.config.get(k) for k in ENV_KEYS}
        merged.update({k: v for k, v in (config or {}).items() if k in ENV_KEYS})
        env_cfg = EnvConfig(**merged)
        env_cfg.reward_config  # noqa: B018  (validates the reward dict)
        super().configure(config)
        self.env_cfg = env_cfg

    def define_spaces(self) -> None:
        self.observation_type = _StateObservation(self)
        self.action_type = ContinuousAction(
            self, acceleration_range=(-ACCEL_MAX_MPS2, ACCEL_MAX_MPS2), steering_range=(-STEER_MAX_RAD, STEER_MAX_RAD)
        )
        self.observation_space = self.observation_type.space()
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    # -------------------------------------------------------------------- geometry
    @property
    def l_min(self) -> float:
        """Left road edge y (m): the smallest road y."""
        return -0.5 * self.env_cfg.lane_width_m

    @property
    def l_max(self) -> float:
        """Right road edge y (m): the largest road y."""
        return (self.env_cfg.lanes_count - 0.5) * self.env_cfg.lane_width_m

    @property
    def lane_centers(self) -> tuple[float, ...]:
        return tuple(i * self.env_cfg.lane_width_m for i in range(self.env_cfg.lanes_count))

    # -------------------------------------------------------------------- reset
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        gym.Env.reset(self, seed=seed)
        if options and "config" in options:
            self.configure(options["config"])
        self.update_metadata()
        self.define_spaces()
        self.time = 0.0
        self.steps = 0
        self.done = False
        self._last_action = np.zeros(2)
        self._scene_cache = None
        self._reset()
        self.road.neighbour_vehicles_connected_lanes = False
        obs = self._observe()
        info = self._make_info({"r_d": 0.0, "r_v": 0.0, "r_c": 0.0, "r_s": 0.0, "total": 0.0}, False, False)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _next_id(self) -> int:
        self._id_counter += 1
        return self._id_counter

    #: the road's class; a subclass may hook into its ``act`` and ``step`` (the course scenario does)
    road_class: type[TrafficRoad] = TrafficRoad

    def _reset(self) -> None:
        """The episode's road and road users, each built by a hook a subclass may override (as highway-env's
        envs do): road, ego, traffic, pedestrians, obstacles. The hooks draw from ``np_random`` in this
        order, so the episode of a seed is the same whichever hook a subclass extends after its draws."""
        self.road = self._create_road()
        self._id_counter = 0
        ego, lane = self._create_ego()
        self._create_traffic(lane)
        self._create_pedestrians(ego, lane)
        self._create_obstacles()

    def _create_road(self) -> TrafficRoad:
        """A straight road of ``lanes_count`` lanes of ``lane_width_m`` from x = 0 to ``road_length_m`` plus
        the run-out, as :attr:`road_class`."""
        cfg = self.env_cfg
        w, n = cfg.lane_width_m, cfg.lanes_count
        net = RoadNetwork()
        for i in range(n):
            lt = (LineType.CONTINUOUS_LINE if i == 0 else LineType.STRIPED,
                  LineType.CONTINUOUS_LINE if i == n - 1 else LineType.NONE)
            net.add_lane("a", "b", StraightLane([0.0, i * w], [cfg.road_length_m + RUNOUT_M, i * w], width=w,
                                                line_types=lt, speed_limit=cfg.v_max_mps))
        return self.road_class(network=net, np_random=self.np_random, record_history=self.config["show_trajectories"],
                               fast_neighbours=cfg.fast_neighbours)

    def _create_ego(self) -> tuple[EgoVehicle, int]:
        """The ego at ``ego_start_x_m`` in ``ego_lane`` (drawn where None) at a drawn initial speed; returns
        it and its lane index."""
        cfg, rng = self.env_cfg, self.np_random
        lane = int(rng.integers(cfg.lanes_count)) if cfg.ego_lane is None else int(cfg.ego_lane)
        v0 = float(rng.uniform(*cfg.ego_initial_speed_range_mps))
        ego = EgoVehicle(self.road, [cfg.ego_start_x_m, lane * cfg.lane_width_m], 0.0, v0, v_max=cfg.v_max_mps)
        ego.pedestrian_at_fault_only = cfg.pedestrian_at_fault_only
        ego.steer_rate_max_radps = cfg.steer_rate_max_radps
        ego.sl_id = 0
        self.road.vehicles.append(ego)
        self.controlled_vehicles = [ego]
        return ego, lane

    def _create_traffic(self, ego_lane: int) -> None:
        """``vehicles_count`` IDM/MOBIL vehicles (drawn from ``vehicles_count_range`` where None), positions
        rejection-sampled with IDM-like gaps, clear of the ego's start in ``ego_lane``."""
        cfg, rng = self.env_cfg, self.np_random
        w, n = cfg.lane_width_m, cfg.lanes_count
        count = cfg.vehicles_count
        if count is None:
            lo, hi = (int(x) for x in cfg.vehicles_count_range)
            count = int(rng.integers(lo, hi + 1))
        placed: list[tuple[int, float]] = []
        for _ in range(count):
            for _try in range(40):
                li = int(rng.integers(n))
                x = float(rng.uniform(0.0, cfg.road_length_m))
                dx_ego = x - cfg.ego_start_x_m
                if li == ego_lane and -20.0 < dx_ego < 30.0 or abs(dx_ego) < 8.0:
                    continue
                if any(pl == li and abs(px - x) < 20.0 for pl, px in placed):
                    continue
                placed.append((li, x))
                break
        for li, x in placed:
            speed = float(rng.uniform(*cfg.traffic_speed_range_mps))
            v = TrafficVehicle(self.road, [x, li * w], 0.0, speed, target_lane_index=("a", "b", li),
                               target_speed=speed)
            v.randomize_behavior()
            v.check_collisions = False
            v.sl_id = self._next_id()
            self.road.vehicles.append(v)

    def _create_pedestrians(self, ego: EgoVehicle, ego_lane: int) -> None:
        """``pedestrians_count`` pedestrians at the kerbs ahead of the ego, each with her gate: the
        stopping-distance gate, the close step-out (``pedestrian_close_share``), the sudden one
        (``sudden_pedestrians``) or the worst case of the stated model (``pedestrian_worst_case``)."""
        cfg, rng = self.env_cfg, self.np_random
        n = cfg.lanes_count
        for _ in range(cfg.pedestrians_count):
            lo_x = min(cfg.ego_start_x_m + 50.0, cfg.road_length_m - 10.0)
            x = float(rng.uniform(lo_x, max(lo_x, cfg.road_length_m - 20.0)))
            from_left = bool(rng.integers(2))
            speed = float(rng.uniform(*cfg.pedestrian_speed_range_mps))
            t0 = float(rng.uniform(*cfg.pedestrian_start_window_s))
            y_left = self.l_min - PEDESTRIAN_KERB_OFFSET_M
            y_right = self.l_max + PEDESTRIAN_KERB_OFFSET_M
            y0, y1, heading = (y_left, y_right, math.pi / 2) if from_left else (y_right, y_left, -math.pi / 2)
            close = False
            if cfg.pedestrian_worst_case:  # the kerb next to the ego's lane, the top speed, the worst moment
                side = ego_lane < (n - 1) / 2 or (ego_lane == (n - 1) / 2 and from_left)
                y0, y1, heading = (y_left, y_right, math.pi / 2) if side else (y_right, y_left, -math.pi / 2)
                speed = float(cfg.pedestrian_speed_range_mps[1])
                gate, t0, close = self._worst_case_gate, 0.0, True
            elif cfg.sudden_pedestrians:
                trigger = float(rng.uniform(10.0, 35.0))
                gate = self._sudden_gate(trigger)
                t0 = 0.0
            elif cfg.pedestrian_close_share > 0 and float(rng.uniform()) < cfg.pedestrian_close_share:
                gate, t0, close = self._close_gate, 0.0, True  # (no draw at share 0: the book's episodes stay)
            else:
                gate = self._safe_gate
            p = Pedestrian(self.road, [x, y0], heading, speed, t0, y1, gate, close, watch=ego)
            p.sl_id = self._next_id()
            self.road.vehicles.append(p)

    def _create_obstacles(self) -> None:
        """The static obstacles of ``obstacles`` (x, y, heading, length, width)."""
        for ob in self.env_cfg.obstacles:
            o = Obstacle(self.road, [float(ob["x"]), float(ob["y"])], float(ob.get("heading", 0.0)))
            o.LENGTH, o.WIDTH = float(ob["length"]), float(ob["width"])
            o.diagonal = math.hypot(o.LENGTH, o.WIDTH)
            o.sl_id = self._next_id()
            self.road.objects.append(o)

    def _safe_gate(self, ped: Pedestrian, skip: Vehicle | None = None) -> bool:
        """True while every vehicle approaching the crossing (but ``skip``) is beyond v²/(2b) + margin of it."""
        cfg = self.env_cfg
        b, margin = cfg.pedestrian_brake_decel_mps2, cfg.pedestrian_margin_m
        x_near = ped.position[0] - 0.5 * ped.LENGTH
        for v in self.road.vehicles:
            if isinstance(v, Pedestrian) or v is skip:
                continue
            gap = x_near - (v.position[0] + 0.5 * v.LENGTH)  # front of v to the crossing's near side
            if gap < -(v.LENGTH + ped.LENGTH):  # fully past the crossing
                continue
            if gap <= v.speed ** 2 / (2 * b) + margin:
                return False
        return True

    def _close_gate(self, ped: Pedestrian) -> bool:
        """True while the ego's front is within [d_min, max(v·t_enter, d_min)] of the crossing and the
        traffic keeps the stopping-distance gate (module docstring); once the ego is past, that gate decides."""
        ego = self.vehicle
        gap = front_gap(ego, ped)
        if gap <= 0.0:
            return self._safe_gate(ped)
        cfg = self.env_cfg
        lane_y = min(max(round(ego.position[1] / cfg.lane_width_m), 0), cfg.lanes_count - 1) * cfg.lane_width_m
        # her near side reaches the ego's near side: the walk until she is in the ego's path
        walk = abs(lane_y - ped.position[1]) - 0.5 * (ego.WIDTH + ped.WIDTH)
        t_enter = max(walk, 0.0) / ped.walk_speed
        d_min = cfg.close_step_out_min_m
        if gap < d_min or gap > max(ego.speed * t_enter, d_min):
            return False  # never closer than d_min: she waits for the ego to pass
        return self._safe_gate(ped, skip=ego)

    def _worst_case_gate(self, ped: Pedestrian) -> bool:
        """True at the last 0.1 s step before the ego's front comes within d_min of her (it is at least d_min
        away now and would be closer after one more step at its speed) while the traffic keeps the
        stopping-distance gate; once the ego is past, that gate decides."""
        ego = self.vehicle
        gap = front_gap(ego, ped)
        if gap <= 0.0:
            return self._safe_gate(ped)
        d_min = self.env_cfg.close_step_out_min_m
        if gap < d_min or gap - ego.speed * DT_S >= d_min:
            return False
        return self._safe_gate(ped, skip=ego)

    def _sudden_gate(self, trigger_m: float):
        def gate(ped: Pedestrian) -> bool:
            ego = self.vehicle
            gap = ped.position[0] - 0.5 * ped.LENGTH - (ego.position[0] + 0.5 * ego.LENGTH)
            return gap <= trigger_m

        return gate

    # -------------------------------------------------------------------- stepping
    def step(self, action):
        """a = [acceleration, steering] ∈ [-1, 1]², held for ``decision_steps`` sim steps of 0.1 s."""
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f"MixedTrafficEnv.step: action must be 2 finite numbers [accel, steer] in [-1, 1], got {action!r}")
        a = np.clip(a, -1.0, 1.0)
        steer_max = self.env_cfg.direct_steer_max_rad or STEER_MAX_RAD
        acc, steer = a[0] * ACCEL_MAX_MPS2, a[1] * steer_max
        self._last_action = a
        return self._advance([("accel", acc, steer)] * self.env_cfg.decision_steps)

    def step_controls(self, controls):
        """Apply u = [v (m/s), δ_f (rad)] per 0.1 s sim step; ``controls`` shape (k, 2), k ≥ 1 (the RHO's inputs).

        Returns (obs, reward, terminated, truncated, info) like :meth:`step`, the reward covering the k steps.
        """
        u = np.asarray(controls, dtype=float)
        if u.ndim == 1:
            u = u.reshape(1, -1)
        if u.ndim != 2 or u.shape[1] != 2 or len(u) < 1 or not np.all(np.isfinite(u)):
            raise ValueError(f"MixedTrafficEnv.step_controls: controls must be a finite (k, 2) array of [v_mps, delta_rad] "
                             f"with k >= 1, got shape {u.shape}")
        ego = self.vehicle
        v_prev = ego.speed
        self._note_last_control(u[-1, 0], u[-2, 0] if len(u) > 1 else None, u[-1, 1], v_prev)
        return self._advance([("control", float(r[0]), float(r[1])) for r in u])

    def _note_last_control(self, v_last, v_before, delta, v_prev) -> None:
        """The observation's last action from the last applied [v, δ_f] row: (Δv/T/a_max, δ_f/δ_max) in
        [-1, 1]; ``v_before`` is the row before it (None: the speed ``v_prev`` before the decision)."""
        vm = self.env_cfg.v_max_mps
        v_last = float(np.clip(v_last, 0.0, vm))
        v_before = v_prev if v_before is None else float(np.clip(v_before, 0.0, vm))
        self._last_action = np.clip([(v_last - v_before) / DT_S / ACCEL_MAX_MPS2, delta / STEER_MAX_RAD], -1, 1)

    def step_control_fn(self, control_fn, k: int):
        """Like :meth:`step_controls`, but the control of each of the ``k`` sim steps comes from
        ``control_fn(i, scene) -> [v (m/s), δ_f (rad)]``, called before sim step i with the scene of that
        moment (closed loop inside one decision: the wrapper's RHO re-check). Stops early like
        :meth:`step_controls` on a crash, leaving the road or arriving; the reward covers the steps run.
        """
        if not isinstance(k, (int, np.integer)) or k < 1:
            raise ValueError(f"MixedTrafficEnv.step_control_fn: k must be an int >= 1, got {k!r}")
        applied: list[tuple[float, float]] = []

        def inputs():
            for i in range(int(k)):
                self._scene_cache = None
                u = np.asarray(control_fn(i, self.scene()), dtype=float).reshape(-1)
                if u.shape != (2,) or not np.all(np.isfinite(u)):
                    raise ValueError(f"MixedTrafficEnv.step_control_fn: control_fn({i}) must return a finite "
                                     f"[v_mps, delta_rad], got {u!r}")
                applied.append((float(u[0]), float(u[1])))
                # the observation's last action, as step_controls sets it
                self._note_last_control(u[0], applied[-2][0] if len(applied) > 1 else None, u[1], v_prev)
                yield ("control", float(u[0]), float(u[1]))

        v_prev = self.vehicle.speed
        return self._advance(inputs())

    def _advance(self, inputs):
        cfg = self.env_cfg
        ego = self.vehicle
        x_start = float(ego.position[0])
        off_road = arrived = False
        for mode, p, delta in inputs:
            if mode == "accel":
                ego.set_accel_steer(p, delta)
            else:
                ego.set_control(p, delta)
            self.road.act()
            self.road.step(DT_S)
            self.steps += 1
            self.time = round(self.steps * DT_S, 9)
            if self.sim_step_listeners:
                self._scene_cache = None
                sc = self.scene()
                for listener in self.sim_step_listeners:
                    listener(sc)
            off_road = self._off_road()
            arrived = ego.position[0] + 0.5 * ego.LENGTH >= cfg.road_length_m
            if ego.crashed or off_road or arrived:
                break
            self._automatic_rendering()
        self._scene_cache = None
        crashed = bool(ego.crashed or off_road)
        arrived = bool(arrived and not crashed)
        terms = reward_terms(x_start, float(ego.position[0]), ego.speed, cfg.v_max_mps, crashed, arrived,
                             cfg.reward_config)
        obs = self._observe()
        terminated = crashed or arrived
        truncated = (not terminated) and self.time >= cfg.duration_s - 1e-9
        self.done = terminated or truncated
        info = self._make_info(terms, crashed, arrived, off_road)
        if self.render_mode == "human":
            self.render()
        return obs, float(terms["total"]), terminated, truncated, info

    def _off_road(self) -> bool:
        ego = self.vehicle
        y = ego.position[1]
        return bool(y < self.l_min or y > self.l_max or math.cos(ego.heading) < 0.0)

    def _make_info(self, terms, crashed, arrived, off_road=False) -> dict:
        ego = self.vehicle
        return {
            "rewards": dict(terms),
            "crashed": bool(crashed),
            "arrived": bool(arrived),
            "off_road": bool(off_road),
            "collided_with": ego.collided_with,
            "collided_close_step_out": bool(ego.collided_close_step_out),
            "speed": float(ego.speed),
            "x": float(ego.position[0]),
            "y": float(ego.position[1]),
            "heading": float(ego.heading),
            "time_s": float(self.time),
        }

    # the AbstractEnv hooks (used by tools that call them directly)
    def _reward(self, action) -> float:
        return 0.0

    def _is_terminated(self) -> bool:
        ego = self.vehicle
        return bool(ego.crashed or self._off_road() or ego.position[0] + 0.5 * ego.LENGTH >= self.env_cfg.road_length_m)

    def _is_truncated(self) -> bool:
        return self.time >= self.env_cfg.duration_s

    # -------------------------------------------------------------------- views
    def scene(self) -> Scene:
        """The read-only structured view of this moment (road frame, see :mod:`selfevo_lite.scene`)."""
        if self._scene_cache is not None:
            return self._scene_cache
        ego = self.vehicle
        parts = []
        for v in self.road.vehicles:
            if v is ego:
                continue
            parts.append(Participant(kind_of(v), v.sl_id, float(v.position[0]), float(v.position[1]),
                                     float(v.LENGTH), float(v.WIDTH), float(v.heading), float(v.speed)))
        for o in self.road.objects:
            parts.append(Participant("obstacle", o.sl_id, float(o.position[0]), float(o.position[1]),
                                     float(o.LENGTH), float(o.WIDTH), float(o.heading), 0.0))
        cfg = self.env_cfg
        sc = Scene(
            time_s=float(self.time),
            ego=EgoView(float(ego.position[0]), float(ego.position[1]), float(ego.heading), float(ego.speed),
                        float(ego.steering), float(ego.accel), ego.LENGTH, ego.WIDTH, ego.WHEELBASE),
            participants=tuple(parts),
            l_min=self.l_min,
            l_max=self.l_max,
            lane_centers=self.lane_centers,
            lane_width=cfg.lane_width_m,
            road_length=cfg.road_length_m,
            v_max=cfg.v_max_mps,
        )
        self._scene_cache = sc
        return sc

    def _observe(self) -> np.ndarray:
        return state.build_state(self.scene(), self._last_action)

    def pedestrians(self) -> list[Pedestrian]:
        """The pedestrian objects (with their ``state``: waiting / crossing / done)."""
        return [v for v in self.road.vehicles if isinstance(v, Pedestrian)]


if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="selfevo_lite.sim.env:MixedTrafficEnv")
