"""The env's configuration: :class:`EnvConfig` (every field with its unit and reason) and the named
scenario variants (:data:`ENV_VARIANTS`, :func:`env_variant`) of chapter 1.

The env (:mod:`selfevo_lite.sim.env`) reads these; they import nothing of highway-env, so a config can be
built, validated and printed without the simulator.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from selfevo_lite.config import UserError, check, finite, from_dict
from selfevo_lite.sim.reward import RewardConfig

RUNOUT_M = 150.0
"""Lanes extend this far (m) beyond the destination so traffic keeps driving."""
PEDESTRIAN_KERB_OFFSET_M = 1.5
"""A waiting pedestrian's centre is this far (m) outside the road edge (beyond highway-env's 1 m on-lane margin, so IDM traffic ignores waiting pedestrians)."""
PEDESTRIAN_SIZE_M = 0.6
"""A pedestrian's square footprint side (m)."""
SIM_FREQUENCY_HZ = 10


def _pair(v: Any) -> bool:
    return isinstance(v, (tuple, list)) and len(v) == 2 and all(finite(x) for x in v) and v[0] <= v[1]


@dataclass
class EnvConfig:
    """The env's own configuration (validated; ``MixedTrafficEnv(config=dict)`` builds it).

    | key | default | unit | meaning |
    |---|---|---|---|
    | lanes_count | 3 | – | number of lanes (≥ 1) |
    | lane_width_m | 4.0 | m | lane width |
    | road_length_m | 430.0 | m | destination x (the road's end) |
    | vehicles_count | None | – | traffic vehicles; None → drawn from vehicles_count_range per episode |
    | vehicles_count_range | (8, 14) | – | inclusive range for the traffic count |
    | traffic_speed_range_mps | (5.0, 12.0) | m/s | IDM target (and initial) speeds, uniform |
    | pedestrians_count | 3 | – | crossing pedestrians per episode (0 allowed) |
    | pedestrian_speed_range_mps | (0.5, 2.0) | m/s | walking speeds, uniform |
    | pedestrian_start_window_s | (0.0, 40.0) | s | earliest crossing start time, uniform |
    | pedestrian_brake_decel_mps2 | 3.0 | m/s² | b in the stopping-distance gate v²/(2b) + margin |
    | pedestrian_margin_m | 10.0 | m | margin in that gate |
    | pedestrian_close_share | 0.0 | – | probability (per pedestrian, from the seed) of a close step-out timed on the ego (module docstring); 0 → every pedestrian is gated. The ``calibrated`` variant sets it to make the scene hard for a driver who goes too fast |
    | pedestrian_cautious_speed_mps | 8.0 | m/s | v_c: a driver no faster than this can stop for every close step-out (the fairness bound) |
    | pedestrian_close_reaction_s | 0.5 | s | t_r of that bound: one decision period (5 × 0.1 s) of the book's methods |
    | pedestrian_close_decel_mps2 | 4.0 | m/s² | b_c of that bound: firm braking, below the ego's 5 m/s² limit |
    | pedestrian_close_margin_m | 3.0 | m | m_c of that bound: the gap left when the cautious driver stops |
    | pedestrian_at_fault_only | False | – | False: every touch between the ego and a pedestrian is a collision, also one where she walks into a car that stands or into its rear half (our pedestrians walk straight on and do not look); True (the ``calibrated`` variant): only a touch the ego drives into counts, by nuPlan's at-fault classes — the ego moves (> 0.05 m/s, nuPlan's stopped threshold) and she is ahead of the car's centre; otherwise she steps round the car |
    | steer_rate_max_radps | None | rad/s | None: ``step(a)`` sets δ_f to the commanded angle at once (±30° within one 0.1 s step); r: δ_f follows the command at most r·0.1 s per sim step, the steering actuator the RHO plans with (its ``steer_rate_max_radps``, 0.6 rad/s). Acts on direct control (the ``rl`` baseline) only; the RHO's plans already obey it |
    | direct_steer_max_rad | None | rad | None: ``step(a)`` maps a[1] = ±1 to ±STEER_MAX_RAD (30°); δ: to ±δ, a finer steering range for direct control (the ``rl`` baseline: at 13 m/s a 30° wheel held for one 0.5 s decision turns the car by about 1.5 rad). Clipped to STEER_MAX_RAD; the RHO's controls are not affected |
    | pedestrian_worst_case | False | – | True (the ``adversarial`` variant): every pedestrian waits at the kerb next to the ego's starting lane (either kerb, drawn from the seed, when it starts in the middle lane) and steps out at the worst moment the stated pedestrian model allows — at the last 0.1 s step before the ego's front comes within d_min (``close_step_out_min_m``) of her, at the top of ``pedestrian_speed_range_mps`` — while the traffic keeps its stopping-distance gate (module docstring) |
    | sudden_pedestrians | False | – | True: step out when the ego is 10–35 m away, no gate |
    | obstacles | [] | – | list of {x, y, length, width, heading} (m, m, m, m, rad) static boxes |
    | decision_steps | 1 | – | 0.1 s sim steps per ``step`` (decision period = decision_steps × 0.1 s) |
    | duration_s | 90.0 | s | time limit (truncation) |
    | v_max_mps | 20.0 | m/s | reward normaliser v_max and the ego's speed cap |
    | ego_start_x_m | 20.0 | m | ego centre x at reset |
    | ego_lane | None | – | ego start lane index; None → random |
    | ego_initial_speed_range_mps | (6.0, 10.0) | m/s | ego start speed, uniform |
    | reward | {} | – | RewardConfig overrides {c_d, c_v, c_c, c_s} |
    | fast_neighbours | True | – | traffic's neighbour queries from per-lane orders built once per sim step (:mod:`selfevo_lite.sim.traffic`); False → highway-env's own scan per query (same answers, slower) |
    """

    lanes_count: int = 3
    lane_width_m: float = 4.0
    road_length_m: float = 430.0
    vehicles_count: int | None = None
    vehicles_count_range: tuple = (8, 14)
    traffic_speed_range_mps: tuple = (5.0, 12.0)
    pedestrians_count: int = 3
    pedestrian_speed_range_mps: tuple = (0.5, 2.0)
    pedestrian_start_window_s: tuple = (0.0, 40.0)
    pedestrian_brake_decel_mps2: float = 3.0
    pedestrian_margin_m: float = 10.0
    pedestrian_close_share: float = 0.0
    pedestrian_cautious_speed_mps: float = 8.0
    pedestrian_close_reaction_s: float = 0.5
    pedestrian_close_decel_mps2: float = 4.0
    pedestrian_close_margin_m: float = 3.0
    pedestrian_at_fault_only: bool = False
    steer_rate_max_radps: float | None = None
    direct_steer_max_rad: float | None = None
    pedestrian_worst_case: bool = False
    sudden_pedestrians: bool = False
    obstacles: list = field(default_factory=list)
    decision_steps: int = 1
    duration_s: float = 90.0
    v_max_mps: float = 20.0
    ego_start_x_m: float = 20.0
    ego_lane: int | None = None
    ego_initial_speed_range_mps: tuple = (6.0, 10.0)
    reward: dict = field(default_factory=dict)
    fast_neighbours: bool = True

    def __post_init__(self) -> None:
        C = "MixedTrafficEnv config"

        def integer(name, lo):
            v = getattr(self, name)
            check(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= lo, C, name, v,
                  f"an integer >= {lo}")

        def positive(name):
            v = getattr(self, name)
            check(finite(v) and v > 0, C, name, v, "a finite number > 0")

        integer("lanes_count", 1)
        positive("lane_width_m")
        positive("road_length_m")
        if self.vehicles_count is not None:
            integer("vehicles_count", 0)
        for name in ("vehicles_count_range", "traffic_speed_range_mps", "pedestrian_speed_range_mps",
                     "pedestrian_start_window_s", "ego_initial_speed_range_mps"):
            v = getattr(self, name)
            check(_pair(v) and v[0] >= 0, C, name, v, "a pair (low, high) with 0 <= low <= high")
        check(all(float(x).is_integer() for x in self.vehicles_count_range), C, "vehicles_count_range",
              self.vehicles_count_range, "a pair of integers")
        check(self.traffic_speed_range_mps[1] > 0, C, "traffic_speed_range_mps", self.traffic_speed_range_mps,
              "a positive upper speed")
        check(self.pedestrian_speed_range_mps[0] > 0, C, "pedestrian_speed_range_mps",
              self.pedestrian_speed_range_mps, "speeds > 0")
        integer("pedestrians_count", 0)
        positive("pedestrian_brake_decel_mps2")
        check(finite(self.pedestrian_margin_m) and self.pedestrian_margin_m >= 0, C, "pedestrian_margin_m",
              self.pedestrian_margin_m, "a number >= 0")
        check(finite(self.pedestrian_close_share) and 0.0 <= self.pedestrian_close_share <= 1.0, C,
              "pedestrian_close_share", self.pedestrian_close_share, "a probability in [0, 1]")
        positive("pedestrian_cautious_speed_mps")
        positive("pedestrian_close_decel_mps2")
        for name in ("pedestrian_close_reaction_s", "pedestrian_close_margin_m"):
            v = getattr(self, name)
            check(finite(v) and v >= 0, C, name, v, "a number >= 0")
        check(isinstance(self.pedestrian_at_fault_only, bool), C, "pedestrian_at_fault_only",
              self.pedestrian_at_fault_only, "a bool")
        if self.steer_rate_max_radps is not None:
            positive("steer_rate_max_radps")
        if self.direct_steer_max_rad is not None:
            positive("direct_steer_max_rad")
        check(isinstance(self.sudden_pedestrians, bool), C, "sudden_pedestrians", self.sudden_pedestrians, "a bool")
        check(isinstance(self.pedestrian_worst_case, bool), C, "pedestrian_worst_case", self.pedestrian_worst_case,
              "a bool")
        check(isinstance(self.fast_neighbours, bool), C, "fast_neighbours", self.fast_neighbours, "a bool")
        check(isinstance(self.obstacles, (list, tuple)), C, "obstacles", self.obstacles, "a list of dicts")
        for i, ob in enumerate(self.obstacles):
            keys = {"x", "y", "length", "width", "heading"}
            check(isinstance(ob, dict) and {"x", "y", "length", "width"} <= set(ob) <= keys, C,
                  f"obstacles[{i}]", ob, "a dict with keys x, y, length, width and optional heading")
            for k in ob:
                check(finite(ob[k]), C, f"obstacles[{i}].{k}", ob[k], "a finite number")
            check(ob["length"] > 0 and ob["width"] > 0, C, f"obstacles[{i}]", ob, "length and width > 0")
        integer("decision_steps", 1)
        positive("duration_s")
        positive("v_max_mps")
        check(finite(self.ego_start_x_m) and 0 <= self.ego_start_x_m < self.road_length_m, C, "ego_start_x_m",
              self.ego_start_x_m, f"a number in [0, road_length_m={self.road_length_m})")
        if self.ego_lane is not None:
            integer("ego_lane", 0)
            check(self.ego_lane < self.lanes_count, C, "ego_lane", self.ego_lane,
                  f"an index < lanes_count={self.lanes_count}")
        check(self.ego_initial_speed_range_mps[1] <= self.v_max_mps, C, "ego_initial_speed_range_mps",
              self.ego_initial_speed_range_mps, f"speeds <= v_max_mps={self.v_max_mps}")
        check(isinstance(self.reward, (dict, RewardConfig)), C, "reward", self.reward, "a dict of RewardConfig fields")

    @property
    def close_step_out_min_m(self) -> float:
        """d_min (m): the cautious driver's stopping distance v_c t_r + v_c²/(2 b_c) + m_c, the closest a
        close step-out comes to the ego's front."""
        v = self.pedestrian_cautious_speed_mps
        return (v * self.pedestrian_close_reaction_s + v * v / (2.0 * self.pedestrian_close_decel_mps2)
                + self.pedestrian_close_margin_m)

    @property
    def reward_config(self) -> RewardConfig:
        if isinstance(self.reward, RewardConfig):
            return self.reward
        return from_dict(RewardConfig, self.reward)


ENV_KEYS = tuple(f.name for f in dataclasses.fields(EnvConfig))

ENV_VARIANTS: dict[str, dict[str, Any]] = {
    "calibrated": {
        "pedestrian_close_share": 0.3,
        "pedestrian_at_fault_only": True,
    },
    "gated": {},
    "adversarial": {
        "pedestrian_worst_case": True,
        "pedestrian_at_fault_only": True,
    },
}
"""Named scenario variants (overrides of the :class:`EnvConfig` defaults; :func:`env_variant`).

``calibrated``: the book's scenario, the one every method is trained and evaluated in (the training
configs' ``env`` block lays these keys over the defaults, :func:`selfevo_lite.train_config.book_env_config`).
Close step-outs (the field table's ``pedestrian_close_*`` rows) surprise a driver faster than
``pedestrian_cautious_speed_mps``; their share is calibrated so that the rule driver collides in a few
per cent of the episodes (the paper's rule baseline: 3.3 %) while the cautious rule driver hits no
pedestrian (``python -m selfevo_lite calibrate-env``); a pedestrian who walks into the standing ego or
into its rear half is not a collision there (``pedestrian_at_fault_only``), so every pedestrian
collision counted is one the driver drove into. ``gated``: the :class:`EnvConfig` defaults, every
pedestrian gated by the ego's stopping distance, so a driver that brakes for what it sees never hits
one; a reader switches to it (``--env gated``) to see how little the table separates the methods when
nobody is surprised (chapter 1). ``adversarial``: the guarantee's test (chapter 5) — every pedestrian
waits at the kerb next to the ego's lane and steps out at the worst moment the stated pedestrian model
allows (just before the ego's front comes within d_min = ``close_step_out_min_m`` of her, at the top
walking speed; ``pedestrian_worst_case``), with at-fault counting as in ``calibrated``. An RHO that
predicts pedestrians by their reachable sets under that model (``RHOConfig.pedestrian_prediction``)
should never collide with one there."""


BOOK_VARIANT = "calibrated"
"""The book's scenario, and the default of every ``--env``: the training configs' ``env`` blocks hold its keys, so
a run trains in it without ``--env``, and ``--env calibrated`` names what a command does anyway."""

TEST_VARIANTS = ("adversarial",)
"""Variants that test a driver rather than train one: their keys appear only in their own overrides, so
the training configs' env blocks (and every run they recorded) stay as they are."""


def env_option_help(what: str, default: str = "") -> str:
    """The help of an ``--env`` option: ``what`` it does with the variant, the choices and the default
    (:data:`BOOK_VARIANT`, or ``default`` where the option's default is another thing that is it)."""
    default = default or f"{BOOK_VARIANT}, the book's scenario"
    return f"{what} (choices: {', '.join(sorted(ENV_VARIANTS))}; default {default})"


def env_variant(name: str) -> dict[str, Any]:
    """The env config overrides of variant ``name`` of :data:`ENV_VARIANTS`: every key a training variant
    sets, at this variant's value or else the default (so it also undoes another variant's keys), plus this
    variant's own keys. A :data:`TEST_VARIANTS` key is not undone by the others: no policy is trained in one.

    Raises:
        UserError: an unknown name (the message lists the variants).
    """
    if name not in ENV_VARIANTS:
        raise UserError(f"env variant {name!r}: expected one of {sorted(ENV_VARIANTS)}")
    defaults = EnvConfig()
    keys = sorted({k for n, v in ENV_VARIANTS.items() if n not in TEST_VARIANTS for k in v} | set(ENV_VARIANTS[name]))
    return {k: ENV_VARIANTS[name].get(k, getattr(defaults, k)) for k in keys}
