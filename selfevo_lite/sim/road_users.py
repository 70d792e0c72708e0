"""The road users of the chapter-1 env, as highway-env vehicles: IDM + MOBIL traffic, the ego (the
paper's kinematic bicycle driven by [v, δ_f] controls) and crossing pedestrians.

| class | what |
|---|---|
| :class:`TrafficVehicle` | highway-env's IDM + MOBIL car with the straight-road lane lookup and no reversing |
| :class:`EgoVehicle` | the ego: :func:`selfevo_lite.kinematics.bicycle_step` at the sim step |
| :class:`Pedestrian` | waits at the kerb, steps out by the env's gate, crosses at constant speed |
"""

from __future__ import annotations

import math

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Obstacle

from selfevo_lite.kinematics import (
    ACCEL_MAX_MPS2,
    EGO_LENGTH_M,
    EGO_WIDTH_M,
    STEER_MAX_RAD,
    WHEELBASE_M,
    step_scalar,
)
from selfevo_lite.sim.env_config import PEDESTRIAN_SIZE_M


STOPPED_SPEED_MPS = 0.05
"""nuPlan's threshold (m/s) below which the ego counts as stationary (its at-fault collision classes)."""


def fast_lane_update(v: Vehicle) -> None:
    """Straight-road shortcut for highway-env's ``on_state_update`` (closest lane by y), much cheaper."""
    road = v.road
    lanes = road.network.graph["a"]["b"]
    w = lanes[0].width
    i = int(round(v.position[1] / w))
    i = 0 if i < 0 else len(lanes) - 1 if i >= len(lanes) else i
    v.lane_index = ("a", "b", i)
    v.lane = lanes[i]
    if road.record_history:
        v.history.appendleft(v.create_from(v))


class TrafficVehicle(IDMVehicle):
    """highway-env's IDM + MOBIL vehicle with the straight-road lane lookup (same behaviour, cheaper).

    One fix: highway-env's IDM lets a vehicle braking for a stopped leader roll *backwards* (its speed
    may go down to ``MIN_SPEED`` = −40 m/s); here the speed is clamped at 0 (no reversing).
    """

    def step(self, dt: float) -> None:
        super().step(dt)
        if self.speed < 0.0:
            self.speed = 0.0

    def on_state_update(self) -> None:
        fast_lane_update(self)


class EgoVehicle(Vehicle):
    """The ego: the paper's kinematic bicycle at the centre (:func:`selfevo_lite.kinematics.bicycle_step`).

    Two input modes, set before each sim step: :meth:`set_accel_steer` (a in m/s², δ_f in rad; the
    position update uses the current v, then v ← v + a·T) or :meth:`set_control` (u = [v, δ_f], v used
    directly in the Euler step). v is clipped to [0, v_max], δ_f to ±STEER_MAX_RAD.

    ``pedestrian_at_fault_only``: False → every touch of a pedestrian is a collision; True → only one
    the ego drives into, by nuPlan's at-fault classes: not while the ego stands (speed ≤
    :data:`STOPPED_SPEED_MPS`) and not when she touches the rear half of the car (she walked into it);
    she then steps round the car.

    ``steer_rate_max_radps``: None → in accel/steer mode δ_f jumps to the commanded angle each sim step;
    a rate r → δ_f moves towards it by at most r·T per step (a steering actuator; the RHO's plans obey
    the same limit, ``RHOConfig.steer_rate_max_radps``). Control mode (the RHO's inputs) is not limited here.
    """

    LENGTH = EGO_LENGTH_M
    WIDTH = EGO_WIDTH_M
    WHEELBASE = WHEELBASE_M

    def __init__(self, road, position, heading=0.0, speed=0.0, v_max=20.0):
        super().__init__(road, position, heading, speed)
        self.v_max = float(v_max)
        self.steering = 0.0
        self.accel = 0.0
        self._mode = "accel"
        self._cmd = (0.0, 0.0)
        self.collided_with: str | None = None
        self.collided_close_step_out = False
        self.pedestrian_at_fault_only = False
        self.steer_rate_max_radps: float | None = None

    def _drives_into(self, ped: "Pedestrian") -> bool:
        """True when a touch of ``ped`` is the ego's doing: it moves (speed > STOPPED_SPEED_MPS) and her
        centre lies ahead of the car's centre along its heading (front half)."""
        ahead = ((ped.position[0] - self.position[0]) * math.cos(self.heading)
                 + (ped.position[1] - self.position[1]) * math.sin(self.heading))
        return self.speed > STOPPED_SPEED_MPS and ahead > 0.0

    def set_accel_steer(self, accel_mps2: float, steer_rad: float) -> None:
        self._mode, self._cmd = "accel", (float(accel_mps2), float(steer_rad))

    def set_control(self, v_mps: float, delta_rad: float) -> None:
        self._mode, self._cmd = "control", (float(v_mps), float(delta_rad))

    def act(self, action=None) -> None:  # inputs are set by the env, not by Road.act()
        pass

    def step(self, dt: float) -> None:
        a_or_v, delta = self._cmd
        delta = max(-STEER_MAX_RAD, min(STEER_MAX_RAD, delta))
        x, y = float(self.position[0]), float(self.position[1])
        if self._mode == "control":
            v = max(0.0, min(self.v_max, a_or_v))
            x, y, phi = step_scalar(x, y, self.heading, v, delta, dt, self.WHEELBASE)
            self.accel = (v - self.speed) / dt
            self.speed = v
        else:
            a = max(-ACCEL_MAX_MPS2, min(ACCEL_MAX_MPS2, a_or_v))
            if self.steer_rate_max_radps is not None:
                step = self.steer_rate_max_radps * dt
                delta = max(self.steering - step, min(self.steering + step, delta))
            x, y, phi = step_scalar(x, y, self.heading, self.speed, delta, dt, self.WHEELBASE)
            v_new = max(0.0, min(self.v_max, self.speed + a * dt))
            self.accel = (v_new - self.speed) / dt
            self.speed = v_new
        self.position = np.array([x, y])
        self.heading = phi
        self.steering = delta
        self.impact = None
        fast_lane_update(self)

    def handle_collisions(self, other, dt: float = 0) -> None:
        if self.pedestrian_at_fault_only and isinstance(other, Pedestrian) and not self._drives_into(other):
            return  # she walked into a standing car or its rear half: she steps round it
        was = self.crashed
        super().handle_collisions(other, dt)
        if self.crashed and not was:
            self.collided_with = kind_of(other)
            # a close step-out: she stepped out inside a fast driver's stopping distance but beyond a cautious one's
            self.collided_close_step_out = bool(getattr(other, "close", False))


class Pedestrian(Vehicle):
    """A crossing pedestrian: waits at the kerb, then walks straight across at constant speed.

    States: ``"waiting"`` (speed 0, off the road), ``"crossing"``, ``"done"`` (stopped at the far kerb).
    It steps out once its clock passes ``start_time_s`` and ``gate()`` allows it (see the module docstring).
    ``close``: a close step-out (timed on the ego) instead of the stopping-distance gate. When it steps
    out, ``ego_gap_at_step_out_m`` (the front of the vehicle ``watch``, the env's ego, to its near side,
    m) and ``ego_speed_at_step_out_mps`` record that vehicle's situation (None while waiting or without
    ``watch``).
    """

    LENGTH = PEDESTRIAN_SIZE_M
    WIDTH = PEDESTRIAN_SIZE_M

    def __init__(self, road, position, heading, walk_speed_mps, start_time_s, y_target, gate, close=False,
                 watch: Vehicle | None = None):
        super().__init__(road, position, heading, 0.0)
        self.close = bool(close)
        self.watch = watch
        self.ego_gap_at_step_out_m: float | None = None
        self.ego_speed_at_step_out_mps: float | None = None
        self.walk_speed = float(walk_speed_mps)
        self.start_time_s = float(start_time_s)
        self.y_target = float(y_target)
        self.gate = gate
        self.state = "waiting"
        self.clock = 0.0
        self.check_collisions = False
        self.crossed_at_s: float | None = None

    def handle_collisions(self, other, dt: float = 0) -> None:
        if isinstance(other, EgoVehicle):  # the ego decides (its at-fault rule)
            other.handle_collisions(self, dt)
            return
        super().handle_collisions(other, dt)

    def act(self, action=None) -> None:
        if self.state == "waiting" and self.clock >= self.start_time_s and self.gate(self):
            self.state = "crossing"
            self.speed = self.walk_speed
            self.crossed_at_s = self.clock
            if self.watch is not None:
                self.ego_gap_at_step_out_m = float(front_gap(self.watch, self))
                self.ego_speed_at_step_out_mps = float(self.watch.speed)

    def step(self, dt: float) -> None:
        self.clock += dt
        if self.state == "crossing":
            direction = 1.0 if math.sin(self.heading) > 0 else -1.0
            y = self.position[1] + direction * self.speed * dt
            if (y - self.y_target) * direction >= 0:
                y, self.speed, self.state = self.y_target, 0.0, "done"
            self.position = np.array([self.position[0], y])
        fast_lane_update(self)


def front_gap(vehicle: Vehicle, ped: Pedestrian) -> float:
    """x distance (m) from ``vehicle``'s front to the pedestrian's near side (negative once past it)."""
    return ped.position[0] - 0.5 * ped.LENGTH - (vehicle.position[0] + 0.5 * vehicle.LENGTH)


def kind_of(obj) -> str:
    if isinstance(obj, Pedestrian):
        return "pedestrian"
    if isinstance(obj, Obstacle):
        return "obstacle"
    return "vehicle"
