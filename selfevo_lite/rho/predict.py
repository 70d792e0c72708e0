"""What the RHO predicts and checks: the ego's rollout, the participants' boxes, the clearances.

| function | returns |
|---|---|
| :func:`predict_boxes` | :class:`Prediction`: boxes of the participants at steps 1..N: constant velocity, with the merge guard, the pedestrian look-ahead and the pedestrians' reachable sets |
| :func:`predict_for` | :func:`predict_boxes` with the options of an :class:`~selfevo_lite.rho.RHOConfig` (what the optimiser plans against) |
| :func:`plan_clearance` | (ok, min_gap_m): does a trajectory keep the clearances to every constant-velocity prediction? |
| :func:`road_band` | the bounds on the ego centre's y that keep it on the road |
"""

from __future__ import annotations

import math
from dataclasses import dataclass
import numpy as np

from selfevo_lite.kinematics import DT_S
from selfevo_lite.rho.config import RHOConfig
from selfevo_lite.scene import Scene


@dataclass
class Prediction:
    """Constant-velocity predictions of the participants at steps 1..N (relative x)."""

    ids: np.ndarray     # (J,)
    xmin: np.ndarray    # (J, N) bounding box of the footprint, x relative to the ego's x now
    xmax: np.ndarray
    ymin: np.ndarray
    ymax: np.ndarray
    px0: np.ndarray     # (J,) centre x relative to the ego now
    py0: np.ndarray     # (J,)
    ey: np.ndarray      # (J,) lateral half extent
    vx: np.ndarray      # (J,) velocity along x (m/s)
    reach_mps: np.ndarray | None = None  # (J,) v_p of a pedestrian predicted by her reachable set, else 0

    def __post_init__(self) -> None:
        if self.reach_mps is None:
            self.reach_mps = np.zeros(len(self.ids))


def predict_boxes(scene: Scene, N: int, dt: float, ahead_m: float | None = None, merge_guard_mps: float = 0.0,
             merge_window_m: float = 20.0, merge_guard_cap: str = "centre", pedestrian_sweep_s: float = 0.0,
             pedestrian_yield_m: float | None = None, pedestrian_reach_mps: float = 0.0,
             pedestrian_reach_extra_s: float = 0.0, pedestrian_no_step_out_m: float = 0.0) -> Prediction:
    """Constant-velocity predictions; a vehicle's lateral drift stops at the next lane centre.

    ``pedestrian_reach_mps`` = v_p > 0: pedestrians are predicted by what they can reach
    (``RHOConfig.pedestrian_prediction='reachable'``): at step i a pedestrian's box grows along x by
    v_p·t_i (where she can be at t_i) and along y by v_p·(t_i + τ), τ = ``pedestrian_reach_extra_s`` (the
    caller passes the ego's stopping time v/b: the lateral band she can reach before the ego could have
    stopped, so that the rows treat her as ahead in the ego's band, with safe-stop rows, as soon as she could
    get there), united with her constant-velocity box; ``reach_mps`` of the result says whom (v_p, else 0),
    and the safe-stop rows add her walk while the ego brakes, v_p·v_i/b (:func:`~selfevo_lite.rho.rows.obstacle_rows`). This covers every pedestrian ahead of the ego's centre (x_max > x_ego)
    who walks, who is on the road, or who stands off the road with her near side more than
    ``pedestrian_no_step_out_m`` = D ahead of the ego's front; one who stands off the road with the ego's
    front within D is predicted standing (she does not step out in front of a car that close: the stated
    assumption). Shapes: each box coordinate (J, N); r (N,), m.

    ``pedestrian_sweep_s`` = τ > 0: a walking pedestrian's box at step i is the bounding box of its
    footprint along its straight path from t_i to t_i + τ (its position at t_i and at t_i + τ; it walks on
    at constant velocity), so it occupies now where it will walk within τ (``RHOConfig.pedestrian_lookahead``).

    ``pedestrian_yield_m`` = s (m), if given: a walking pedestrian whose footprint begins more than s ahead
    of the ego's front now (s: the ego's stopping distance plus a margin, from the caller) also occupies,
    at every step, the rest of its path across the road: from where it is at t_i to the road edge it walks
    towards (``scene.l_min`` / ``l_max``, plus its half width). The plan then cannot pass in front of it,
    only stop before its path (or pass behind it, where it has already walked). One nearer than s keeps
    the τ sweep: the ego could not stop for it any more, and a wall it cannot stop before would leave
    braking into the pedestrian's path as the only plan (the dilemma zone of a traffic light: stop if
    you can, else go on).

    ``merge_guard_mps`` > 0: a vehicle two or more lanes from the ego's lane (nearest centres) and within
    ``merge_window_m`` of the ego along x (centre to centre, beyond half their lengths) may start a lane
    change towards the ego's side at any moment (MOBIL does not see a lane change the ego has begun):
    its predicted box grows towards the ego by ``merge_guard_mps``·t, at most into the next lane (from the
    lane it is in now; a car already drifting there grows no further), so the plan does not enter the lane
    between them while it is alongside. How far: ``merge_guard_cap="centre"`` stops the box's
    near edge at the next lane's centre plus the car's half width ey (and grows by at most one lane width);
    ``"boundary"`` stops it at the next lane's edge towards the ego (centre ± w_lane/2), so the ego keeps
    out of the lane between altogether.

    ``ahead_m``: if given, participants that cannot come within [−(L/2 + 5 m), ahead_m] of the ego's x
    during the horizon (from their speed) are left out (they cannot meet the ego: its x advances by at
    most ``ahead_m`` − margins).
    """
    ps = scene.participants
    if ahead_m is not None and ps:
        x0, tc, back = scene.ego.x, N * dt, scene.ego.length / 2 + 5.0
        reach_m = pedestrian_reach_mps * (tc + pedestrian_reach_extra_s)

        def travel(p) -> float:  # how far p can move along x within the horizon (m)
            return max(abs(p.speed) * tc, reach_m) if p.kind == "pedestrian" else abs(p.speed) * tc

        ps = tuple(p for p in ps if (p.x - x0) - travel(p) - p.length < ahead_m
                   and (p.x - x0) + travel(p) + p.length > -back)
    J = len(ps)
    if J == 0:
        z = np.zeros((0, N))
        return Prediction(np.zeros(0, int), z, z, z, z, np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
    arr = np.array([(p.x, p.y, p.length, p.width, p.heading, p.speed, p.id) for p in ps], dtype=float)
    x, y, L, W, h, v = (arr[:, i] for i in range(6))
    kinds = np.array([p.kind for p in ps])
    c, s = np.abs(np.cos(h)), np.abs(np.sin(h))
    ex = 0.5 * (c * L + s * W)  # half extents of the footprint's axis-aligned bounding box
    ey = 0.5 * (s * L + c * W)
    t = dt * np.arange(1, N + 1)
    vy = v * np.sin(h)
    cx = (x - scene.ego.x)[:, None] + (v * np.cos(h))[:, None] * t
    cy = y[:, None] + vy[:, None] * t
    # vehicles changing lanes stop drifting at the next lane centre in their direction of motion
    # (IDM/MOBIL lane changes end on a lane centre); pedestrians walk straight on, obstacles stand still
    if scene.lane_centers:
        centres = np.sort(np.asarray(scene.lane_centers, dtype=float))
        moving = np.nonzero((np.abs(vy) > 0.2) & (kinds == "vehicle"))[0]
        if moving.size:
            yj, up = y[moving], vy[moving] > 0
            # next lane centre in the direction of motion (beyond the outer centres: no clip)
            hi_idx = np.searchsorted(centres, yj + 0.05, side="right")
            lo_idx = np.searchsorted(centres, yj - 0.05, side="left") - 1
            stop_up = np.where(hi_idx < len(centres), centres[np.minimum(hi_idx, len(centres) - 1)], np.inf)
            stop_dn = np.where(lo_idx >= 0, centres[np.maximum(lo_idx, 0)], -np.inf)
            cy[moving] = np.where(up[:, None], np.minimum(cy[moving], stop_up[:, None]),
                                  np.maximum(cy[moving], stop_dn[:, None]))
    ymin, ymax = cy - ey[:, None], cy + ey[:, None]
    xmin, xmax = cx - ex[:, None], cx + ex[:, None]
    if pedestrian_sweep_s > 0:  # a walking pedestrian's box covers its path over [t_i, t_i + τ]
        walk = np.nonzero((kinds == "pedestrian") & (np.abs(v) > 0.05))[0]
        if walk.size:
            dx = (v * np.cos(h))[walk, None] * pedestrian_sweep_s
            dy = vy[walk, None] * pedestrian_sweep_s
            xmin[walk] = np.minimum(xmin[walk], xmin[walk] + dx)
            xmax[walk] = np.maximum(xmax[walk], xmax[walk] + dx)
            ymin[walk] = np.minimum(ymin[walk], ymin[walk] + dy)
            ymax[walk] = np.maximum(ymax[walk], ymax[walk] + dy)
    if pedestrian_yield_m is not None:  # the rest of its crossing, for one the ego can still stop for
        ahead = (x - scene.ego.x) - ex - 0.5 * scene.ego.length > pedestrian_yield_m
        ped = (kinds == "pedestrian") & ahead
        up, dn = np.nonzero(ped & (vy > 0.05))[0], np.nonzero(ped & (vy < -0.05))[0]
        ymax[up] = np.maximum(ymax[up], scene.l_max + ey[up, None])
        ymin[dn] = np.minimum(ymin[dn], scene.l_min - ey[dn, None])
    reach = np.zeros(J)
    if pedestrian_reach_mps > 0:  # the reachable sets of the pedestrians who may move
        ego = scene.ego
        ped = kinds == "pedestrian"
        on_road = (y + ey > scene.l_min) & (y - ey < scene.l_max)
        gap = (x - ex) - (ego.x + 0.5 * ego.length)  # the ego's front to her near side (m)
        free = ped & (x + ex > ego.x) & ((np.abs(v) > 0.05) | on_road | (gap > pedestrian_no_step_out_m))
        k = np.nonzero(free)[0]
        if k.size:
            rx = (pedestrian_reach_mps * t)[None, :]  # (1, N)
            ry = (pedestrian_reach_mps * (t + pedestrian_reach_extra_s))[None, :]
            xr, yr = (x - ego.x)[k, None], y[k, None]
            xmin[k] = np.minimum(xmin[k], xr - ex[k, None] - rx)
            xmax[k] = np.maximum(xmax[k], xr + ex[k, None] + rx)
            ymin[k] = np.minimum(ymin[k], yr - ey[k, None] - ry)
            ymax[k] = np.maximum(ymax[k], yr + ey[k, None] + ry)
            reach[k] = pedestrian_reach_mps
    if merge_guard_mps > 0 and scene.lane_centers and len(scene.lane_centers) >= 3:  # (centres: sorted, above)
        lane_w = float(np.min(np.diff(centres)))
        ego = scene.ego
        lane_e = int(np.argmin(np.abs(centres - ego.y)))
        lane_p = np.argmin(np.abs(centres[None, :] - y[:, None]), axis=1)
        near = np.abs(x - ego.x) < merge_window_m + 0.5 * (L + ego.length)
        veh = kinds == "vehicle"
        if merge_guard_cap == "boundary":  # up to the next lane's edge towards the ego
            grow = (merge_guard_mps * t)[None, :]  # (1, N)
            reach_hi = reach_lo = np.full_like(ey, 0.5 * lane_w)
        else:  # "centre": the next lane's centre plus the car's half width, ≤ one lane width
            grow = np.minimum(merge_guard_mps * t, lane_w)[None, :]
            reach_hi = reach_lo = ey
        below = veh & near & (lane_p <= lane_e - 2)
        above = veh & near & (lane_p >= lane_e + 2)
        # at most into the next lane towards the ego, counted from the lane it is in now (a car already
        # drifting there is not grown any further)
        cap_hi = centres[np.minimum(lane_p + 1, len(centres) - 1)] + reach_hi
        cap_lo = centres[np.maximum(lane_p - 1, 0)] - reach_lo
        ymax = np.where(below[:, None], np.maximum(ymax, np.minimum(ymax + grow, cap_hi[:, None])), ymax)
        ymin = np.where(above[:, None], np.minimum(ymin, np.maximum(ymin - grow, cap_lo[:, None])), ymin)
    return Prediction(arr[:, 6].astype(int), xmin, xmax, ymin, ymax, x - scene.ego.x, y, ey, v * np.cos(h), reach)


def predict_for(scene: Scene, cfg: RHOConfig, ahead_m: float | None = None) -> Prediction:
    """The predictions an optimiser with ``cfg`` plans and checks against: :func:`predict_boxes` over the horizon
    with its merge guard, its pedestrian look-ahead and, with ``pedestrian_prediction='reachable'``, the
    pedestrians' reachable sets (the lateral reach over the horizon plus the ego's stopping time v/b)."""
    sweep, yield_m = 0.0, None
    v = max(0.0, float(scene.ego.speed))
    b = cfg.terminal_brake_mps2 if cfg.terminal_brake_mps2 > 0 else cfg.decel_max_mps2
    if cfg.pedestrian_lookahead in ("stopping", "yield") and cfg.terminal_brake_mps2 > 0:
        sweep = v / cfg.terminal_brake_mps2  # τ = v/b: the ego's time to stop
        if cfg.pedestrian_lookahead == "yield":  # yield to the ones it can still stop for: v²/(2b) + margin
            yield_m = v * v / (2 * cfg.terminal_brake_mps2) + cfg.margin_lon_m
    reach = cfg.pedestrian_speed_max_mps if cfg.pedestrian_prediction == "reachable" else 0.0
    return predict_boxes(scene, cfg.horizon_steps, cfg.dt_s, ahead_m=ahead_m, merge_guard_mps=cfg.merge_guard_mps,
                    merge_guard_cap=cfg.merge_guard_cap, pedestrian_sweep_s=sweep, pedestrian_yield_m=yield_m,
                    pedestrian_reach_mps=reach, pedestrian_reach_extra_s=v / b,
                    pedestrian_no_step_out_m=cfg.pedestrian_no_step_out_m)


def ego_extents(states_rel: np.ndarray, length: float, width: float):
    """Exact footprint bounding boxes of the ego at the given states (..., 3) → xmin, xmax, ymin, ymax."""
    phi = states_rel[..., 2]
    c, s = np.abs(np.cos(phi)), np.abs(np.sin(phi))
    ex = 0.5 * (c * length + s * width)
    ey = 0.5 * (s * length + c * width)
    x, y = states_rel[..., 0], states_rel[..., 1]
    return x - ex, x + ex, y - ey, y + ey


def _clearances(states_rel: np.ndarray, pred: Prediction, length: float, width: float, mask: np.ndarray | None = None):
    """Per (participant, step): separation along x and along y (m; negative = overlap on that axis)."""
    exmin, exmax, eymin, eymax = ego_extents(states_rel[1:], length, width)  # (N,)
    sx = np.maximum(pred.xmin - exmax[None], exmin[None] - pred.xmax)
    sy = np.maximum(pred.ymin - eymax[None], eymin[None] - pred.ymax)
    return sx, sy


def plan_clearance(states: np.ndarray, scene: Scene, margin_lon_m: float, margin_lat_m: float,
                   dt: float = DT_S, ignore_followers: bool = True) -> tuple[bool, float]:
    """Does a predicted ego trajectory keep the clearances to every participant's prediction?

    Args:
        states: (N+1, 3) absolute [x, y, φ] (ζ_0 = now).
        scene: the scene the plan was made for (constant-velocity predictions of its participants).
        margin_lon_m, margin_lat_m: required separation along x or along y (m).
        ignore_followers: skip vehicles behind the ego in its own lateral band (not constrained by the RHO).
    Returns:
        (ok, min_gap_m): ok if at every step i ≥ 1 each participant's predicted bounding box is at least
        margin_lon_m away along x or margin_lat_m along y from the ego's exact footprint; min_gap_m is the
        smallest over pairs and steps of the larger of the two axis separations (m, inf without participants,
        negative = overlap).
    """
    st = np.asarray(states, dtype=float)
    return check_plan(st, scene, predict_boxes(scene, len(st) - 1, dt), margin_lon_m, margin_lat_m, ignore_followers)


def check_plan(states: np.ndarray, scene: Scene, pred: "Prediction", margin_lon_m: float, margin_lat_m: float,
                ignore_followers: bool = True) -> tuple[bool, float]:
    if len(pred.ids) == 0:
        return True, math.inf
    rel = states.copy()
    rel[:, 0] -= scene.ego.x
    sx, sy = _clearances(rel, pred, scene.ego.length, scene.ego.width)
    ok_pair = (sx >= margin_lon_m - 1e-6) | (sy >= margin_lat_m - 1e-6)
    gap = np.maximum(sx, sy)
    if ignore_followers:
        fol = follower_mask(scene, pred)
        ok_pair[fol] = True
        gap[fol] = np.inf
    return bool(np.all(ok_pair)), float(np.min(gap)) if gap.size else math.inf


def follower_mask(scene: Scene, pred: Prediction) -> np.ndarray:
    ego = scene.ego
    lat_overlap0 = np.abs(pred.py0 - ego.y) < pred.ey + ego.width / 2
    return (pred.px0 <= 0.0) & lat_overlap0


def road_band(scene: Scene, margin_road_m: float) -> tuple[float, float]:
    """Bounds on the ego centre's y that keep its width ``margin_road_m`` inside the road edges (m)."""
    hy = scene.ego.width / 2 + margin_road_m
    lo, hi = scene.l_min + hy, scene.l_max - hy
    if lo > hi:
        lo = hi = 0.5 * (scene.l_min + scene.l_max)
    return lo, hi
