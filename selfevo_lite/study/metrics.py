"""Chapter 6: the per-episode metrics that separate the methods beyond return, speed and collisions.

:class:`EpisodeMeter` is fed the scene after every 0.1 s sim step (``MixedTrafficEnv.sim_step_listeners``)
and the wrapper's :class:`~selfevo_lite.mixing.Decision` after every decision;
:func:`selfevo_lite.study.evaluation.run_episode` adds :meth:`EpisodeMeter.record` to each episode's record.
The functions below it work on plain traces, so each metric can be checked on a hand-built one.

| function | returns | unit |
|---|---|---|
| :func:`route_completion` | fraction of the route from the ego's front at reset to the destination driven | – |
| :func:`lead_ttc` | time to collision with the lead vehicle in the ego's lane (None: not closing) | s |
| :func:`pedestrian_ttc` | time until the ego's front reaches a pedestrian whose predicted path crosses its corridor | s |
| :func:`pedestrian_clearance` | smallest footprint-to-footprint distance to a pedestrian | m |
| :func:`comfort` | peak jerks and lateral acceleration, share of steps within :data:`NUPLAN_COMFORT` | m/s³, m/s², – |

Comfort limits (:class:`ComfortLimits`) are nuPlan's ``ego_is_comfortable`` thresholds, from the nuPlan
devkit's planner metric configuration (``ego_lon_acceleration``: −4.05 … 2.40 m/s²,
``ego_lat_acceleration``: |a_y| ≤ 4.89 m/s², ``ego_lon_jerk``: 4.13 m/s³, ``ego_jerk`` (derivative of
the acceleration magnitude): 8.37 m/s³, ``ego_yaw_rate``: 0.95 rad/s, ``ego_yaw_acceleration``:
1.93 rad/s²). nuPlan smooths the states with a Savitzky–Golay filter before differencing; here the
derivatives are raw backward differences at T = 0.1 s, so the peaks are upper bounds of nuPlan's and the
share within limits is a lower bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from selfevo_lite.kinematics import DT_S
from selfevo_lite.mixing import Decision
from selfevo_lite.scene import EgoView, Scene

#: pedestrians farther than this (m, centre to centre) are skipped by the clearance computation
CLEARANCE_RANGE_M = 60.0
#: a pedestrian moving sideways faster than this (m/s) counts as crossing
CROSSING_SPEED_MPS = 0.05


@dataclass(frozen=True)
class ComfortLimits:
    """nuPlan's ``ego_is_comfortable`` thresholds (see the module docstring)."""

    min_lon_accel: float = -4.05   # m/s²
    max_lon_accel: float = 2.40    # m/s²
    max_abs_lat_accel: float = 4.89  # m/s²
    max_abs_lon_jerk: float = 4.13   # m/s³
    max_abs_mag_jerk: float = 8.37   # m/s³
    max_abs_yaw_rate: float = 0.95   # rad/s
    max_abs_yaw_accel: float = 1.93  # rad/s²


NUPLAN_COMFORT = ComfortLimits()


def route_completion(front_start_x: float, front_x: float, destination_x: float, arrived: bool) -> float:
    """Fraction of the route driven: (front_x − front_start_x) / (destination_x − front_start_x) in [0, 1]
    (m, the ego's front bumper along the road); 1.0 when ``arrived``."""
    if arrived:
        return 1.0
    route = destination_x - front_start_x
    return float(min(1.0, max(0.0, (front_x - front_start_x) / route))) if route > 0 else 1.0


def _ego_lane_centre(sc: Scene) -> float:
    return min(sc.lane_centers, key=lambda c: abs(c - sc.ego.y)) if sc.lane_centers else sc.ego.y


def lead_ttc(sc: Scene) -> float | None:
    """Time to collision (s) with the nearest vehicle ahead whose centre lies in the ego's lane (the lane
    centre nearest the ego's y, ± half a lane width): bumper gap / closing speed at constant speeds; 0.0 when
    the footprints already overlap along x; None when there is no lead vehicle or it is not closing."""
    ego = sc.ego
    c, half = _ego_lane_centre(sc), 0.5 * sc.lane_width
    front = ego.x + 0.5 * ego.length
    lead, gap = None, math.inf
    for q in sc.participants:
        if q.kind != "vehicle" or abs(q.y - c) >= half or q.x <= ego.x:
            continue
        g = (q.x - 0.5 * q.length) - front
        if g < gap:
            lead, gap = q, g
    if lead is None:
        return None
    if gap <= 0.0:
        return 0.0
    closing = ego.speed * math.cos(ego.heading) - lead.vx
    return gap / closing if closing > 1e-9 else None


def pedestrian_ttc(sc: Scene) -> float | None:
    """Smallest time (s) until the ego's front reaches a crossing pedestrian (|v_y| > 0.05 m/s) or one
    standing in its corridor, ahead of it, whose y at that moment (constant velocities; the ego's y held)
    lies within the ego's corridor (|y_p − y_ego| < (w_ego + w_p)/2); 0.0 when a pedestrian in the corridor
    already overlaps the ego along x; None when no pedestrian's path meets the ego's."""
    ego = sc.ego
    front, rear = ego.x + 0.5 * ego.length, ego.x - 0.5 * ego.length
    evx = ego.speed * math.cos(ego.heading)
    best = None
    for p in sc.participants:
        if p.kind != "pedestrian":
            continue
        corridor = 0.5 * (ego.width + p.width)
        near, far = p.x - 0.5 * p.length, p.x + 0.5 * p.length
        if far < rear:
            continue  # behind the ego
        in_corridor = abs(p.y - ego.y) < corridor
        if near <= front:  # beside the ego
            if in_corridor:
                best = 0.0
            continue
        if not (in_corridor or abs(p.vy) > CROSSING_SPEED_MPS):
            continue
        closing = evx - p.vx
        if closing <= 1e-9:
            continue
        t = (near - front) / closing
        if abs(p.y + p.vy * t - ego.y) < corridor and (best is None or t < best):
            best = t
    return best


def _corners(x: float, y: float, heading: float, length: float, width: float) -> np.ndarray:
    c, s = math.cos(heading), math.sin(heading)
    hl, hw = 0.5 * length, 0.5 * width
    d = np.array([(hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw)])
    return np.column_stack([x + c * d[:, 0] - s * d[:, 1], y + s * d[:, 0] + c * d[:, 1]])


def _points_to_edges(p: np.ndarray, q: np.ndarray) -> float:
    """Smallest distance (m) from the points ``p`` (k, 2) to the edges of the polygon ``q`` (4, 2)."""
    a, ab = q, np.roll(q, -1, axis=0) - q
    ap = p[:, None, :] - a[None, :, :]
    t = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    return float(np.sqrt(((ap - t[..., None] * ab) ** 2).sum(-1)).min())


def box_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Distance (m) between two rectangles given as (4, 2) corner arrays in order; 0.0 when they overlap."""
    edges = np.vstack([a[1:3] - a[0:2], b[1:3] - b[0:2]])
    axes = np.column_stack([-edges[:, 1], edges[:, 0]])  # the rectangles' edge normals (separating axes)
    pa, pb = a @ axes.T, b @ axes.T
    if not np.any((pa.max(0) < pb.min(0)) | (pb.max(0) < pa.min(0))):
        return 0.0
    return min(_points_to_edges(a, b), _points_to_edges(b, a))


def pedestrian_clearance(sc: Scene) -> float | None:
    """Smallest distance (m) between the ego's footprint and a pedestrian's within 60 m; None without one."""
    ego = sc.ego
    best = None
    box = None
    r_ego = 0.5 * math.hypot(ego.length, ego.width)
    for p in sc.participants:
        if p.kind != "pedestrian":
            continue
        centres = math.hypot(p.x - ego.x, p.y - ego.y)
        if centres > CLEARANCE_RANGE_M or (best is not None and centres - r_ego - 0.5 * math.hypot(p.length, p.width) >= best):
            continue  # too far, or farther than the best so far whatever the orientations
        if box is None:
            box = _corners(ego.x, ego.y, ego.heading, ego.length, ego.width)
        d = box_distance(box, _corners(p.x, p.y, p.heading, p.length, p.width))
        best = d if best is None else min(best, d)
    return best


def comfort(speed: list[float] | np.ndarray, heading: list[float] | np.ndarray, dt: float = DT_S,
            limits: ComfortLimits = NUPLAN_COMFORT) -> dict:
    """Comfort of a trace sampled every ``dt`` s: ``speed`` (m/s) and ``heading`` (rad), shape (K,).

    Backward differences: a_x = Δv/dt, yaw rate r = Δφ/dt, a_y = v·r, yaw acceleration Δr/dt, longitudinal
    jerk Δa_x/dt and nuPlan's jerk Δ|a|/dt with |a| = √(a_x² + a_y²). Returns ``{"peak_abs_jerk_mps3",
    "peak_abs_lon_jerk_mps3", "peak_abs_lat_accel_mps2", "comfortable_share"}`` (None with fewer than 2 or
    3 samples): the share is over the steps k ≥ 1, each counted comfortable when every quantity defined at
    it lies within ``limits``.
    """
    v = np.asarray(speed, dtype=float)
    phi = np.unwrap(np.asarray(heading, dtype=float))
    out: dict = {"peak_abs_jerk_mps3": None, "peak_abs_lon_jerk_mps3": None, "peak_abs_lat_accel_mps2": None,
                 "comfortable_share": None}
    if len(v) < 2:
        return out
    ax = np.diff(v) / dt
    r = np.diff(phi) / dt
    ay = v[1:] * r
    ok = (ax >= limits.min_lon_accel) & (ax <= limits.max_lon_accel) & (np.abs(ay) <= limits.max_abs_lat_accel) \
        & (np.abs(r) <= limits.max_abs_yaw_rate)
    out["peak_abs_lat_accel_mps2"] = float(np.abs(ay).max())
    if len(v) >= 3:
        jl = np.diff(ax) / dt
        jm = np.diff(np.hypot(ax, ay)) / dt
        ya = np.diff(r) / dt
        ok[1:] &= (np.abs(jl) <= limits.max_abs_lon_jerk) & (np.abs(jm) <= limits.max_abs_mag_jerk) \
            & (np.abs(ya) <= limits.max_abs_yaw_accel)
        out["peak_abs_jerk_mps3"] = float(np.abs(jm).max())
        out["peak_abs_lon_jerk_mps3"] = float(np.abs(jl).max())
    out["comfortable_share"] = float(ok.mean())
    return out


def _min(a: float | None, b: float | None) -> float | None:
    return b if a is None else (a if b is None else min(a, b))


@dataclass
class EpisodeMeter:
    """Accumulates one episode's metrics: :meth:`from_reset` with the reset scene, :meth:`on_sim_step` after each
    sim step, :meth:`on_decision` after each decision of a wrapped method, :meth:`record` at the end."""

    front_start_x: float = 0.0
    half_length: float = 0.0
    destination_x: float = 0.0
    last_x: float = 0.0
    last_y: float = 0.0
    steps: int = 0
    distance_m: float = 0.0
    min_ttc_lead: float | None = None
    min_ttc_ped: float | None = None
    min_clear_ped: float | None = None
    speed: list[float] = field(default_factory=list)
    heading: list[float] = field(default_factory=list)
    speed_gap: list[float] = field(default_factory=list)
    lateral_gap: list[float] = field(default_factory=list)
    target_shift: list[float] = field(default_factory=list)

    @classmethod
    def from_reset(cls, sc: Scene) -> "EpisodeMeter":
        """A meter for the episode whose reset scene is ``sc``."""
        ego: EgoView = sc.ego
        m = cls(half_length=0.5 * ego.length, front_start_x=ego.x + 0.5 * ego.length, destination_x=sc.road_length,
                last_x=ego.x, last_y=ego.y, speed=[ego.speed], heading=[ego.heading])
        m._observe(sc)
        return m

    def _observe(self, sc: Scene) -> None:
        self.min_ttc_lead = _min(self.min_ttc_lead, lead_ttc(sc))
        self.min_ttc_ped = _min(self.min_ttc_ped, pedestrian_ttc(sc))
        self.min_clear_ped = _min(self.min_clear_ped, pedestrian_clearance(sc))

    def on_sim_step(self, sc: Scene) -> None:
        """One 0.1 s sim step has run; ``sc`` is the scene after it."""
        ego = sc.ego
        self.steps += 1
        self.distance_m += math.hypot(ego.x - self.last_x, ego.y - self.last_y)
        self.last_x, self.last_y = ego.x, ego.y
        self.speed.append(ego.speed)
        self.heading.append(ego.heading)
        self._observe(sc)

    def on_decision(self, dec: Decision, sc: Scene) -> None:
        """A decision ended in scene ``sc``: how far the executed speed (m/s) and lateral position (m) are
        from a_mix, and how far the RHO's lateral target (δf_closest + detour) moved from a_mix's d_f."""
        v_mix, d_mix = float(dec.a_mix[0]), float(dec.a_mix[1])
        self.speed_gap.append(abs(v_mix - sc.ego.speed))
        self.lateral_gap.append(abs(d_mix - sc.ego.y))
        self.target_shift.append(abs(dec.d_closest + dec.rho_detour_m - d_mix))

    def record(self, arrived: bool, collision: str | None) -> dict:
        """The episode's metric fields (see :func:`selfevo_lite.study.evaluation.run_episode`)."""
        c = comfort(self.speed, self.heading)

        def mean(x: list[float]) -> float | None:
            return float(np.mean(x)) if x else None

        return {
            "route_completion": route_completion(self.front_start_x, self.last_x + self.half_length,
                                                 self.destination_x, arrived),
            "time_to_destination_s": round(self.steps * DT_S, 9) if arrived else None,
            "distance_m": self.distance_m, "collision_type": collision,
            "min_ttc_lead_s": self.min_ttc_lead, "min_ttc_pedestrian_s": self.min_ttc_ped,
            "min_clearance_pedestrian_m": self.min_clear_ped,
            **c,
            "rho_speed_gap_mps": mean(self.speed_gap), "rho_lateral_gap_m": mean(self.lateral_gap),
            "rho_target_shift_m": mean(self.target_shift),
        }
