"""The paper's 259-d state s = [S_ego, S_navi, S_lidar] (section III.B), built from the scene view.

Layout (MetaDrive's ``LidarStateObservation``, which the paper cites), every entry normalised to
**[0, 1]**, float32:

| slice | size | content |
|---|---|---|
| ``EGO`` = s[0:9] | 9 | :data:`EGO_FEATURES` |
| ``NAVI`` = s[9:19] | 10 | two checkpoints ahead × :data:`NAVI_FEATURES_PER_CHECKPOINT` |
| ``LIDAR`` = s[19:259] | 240 | distance along each ray to the nearest vehicle, pedestrian or obstacle / 50 m (1.0 = nothing) |

Ego features (``EGO_FEATURES``; the normalisation, all clipped to [0, 1]):

| # | name | value |
|---|---|---|
| 0 | dist_left_edge | (y − l_min) / (l_max − l_min): distance to the left road edge over the road width |
| 1 | dist_right_edge | (l_max − y) / (l_max − l_min) |
| 2 | heading_error | ½ + ½·wrap(φ − φ_lane)/π (the road is straight: φ_lane = 0); 0.5 = aligned |
| 3 | speed | v / v_max |
| 4 | steering | ½ + ½·δ_f / δ_max |
| 5 | last_accel | ½ + ½·a₀ (the last action, in [-1, 1]) |
| 6 | last_steer | ½ + ½·a₁ |
| 7 | yaw_rate | ½ + ½·φ'/φ'_max, φ' = v tan δ_f / L, φ'_max = 1 rad/s |
| 8 | lane_lateral | ½ + (y − y_lane)/w_lane, y_lane the nearest lane centre; 0.5 = centred |

By default our steering acts instantly (kinematic bicycle), so ``steering`` and ``last_steer`` carry the
same information; MetaDrive keeps both because its steering has dynamics, and we keep its layout. With the
env's ``steer_rate_max_radps`` (a steering actuator for direct control) they differ: ``steering`` is the
angle reached, ``last_steer`` the one commanded.

Navigation (``NAVI_FEATURES_PER_CHECKPOINT`` for each of two checkpoints): the checkpoints are the
centre of the ego's current lane at the next two multiples of ``NAVI_SEGMENT_M`` = 50 m along x
(capped at the destination, the road's end). Features: the checkpoint's position in the ego frame,
½ + ½·dx/100 m and ½ + ½·dy/100 m, then MetaDrive's bend radius, bend direction and lane angle, which
on our straight road are the constants 0, 0.5, 0.5 (kept so the layout matches MetaDrive's).

Lidar: 240 rays from the ego centre, 50 m range. **Ray 0 points straight ahead and the rays run
clockwise** seen from above in the road frame (x along the road, y to the ego's right): ray k points
at angle φ + k·2π/240, so an object directly to the right (+y) is in ray 60, behind in ray 120 and
left (−y) in ray 180. Each ray's distance is the exact ray–rectangle intersection with every
participant's footprint (vectorised slab test); road edges are not seen (they are in S_ego).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from selfevo_lite.kinematics import ACCEL_MAX_MPS2, STEER_MAX_RAD
from selfevo_lite.scene import Scene

EGO_DIM: int = 9
NAVI_DIM: int = 10
LIDAR_DIM: int = 240
STATE_DIM: int = EGO_DIM + NAVI_DIM + LIDAR_DIM  # 259
EGO = slice(0, EGO_DIM)
NAVI = slice(EGO_DIM, EGO_DIM + NAVI_DIM)
LIDAR = slice(EGO_DIM + NAVI_DIM, STATE_DIM)

EGO_FEATURES: tuple[str, ...] = (
    "dist_left_edge",
    "dist_right_edge",
    "heading_error",
    "speed",
    "steering",
    "last_accel",
    "last_steer",
    "yaw_rate",
    "lane_lateral",
)
NAVI_FEATURES_PER_CHECKPOINT: tuple[str, ...] = ("dx", "dy", "bend_radius", "bend_direction", "lane_angle")
NAVI_FEATURES: tuple[str, ...] = tuple(
    f"ckpt{i}_{n}" for i in (1, 2) for n in NAVI_FEATURES_PER_CHECKPOINT
)
STATE_NAMES: tuple[str, ...] = EGO_FEATURES + NAVI_FEATURES + tuple(f"lidar_{k:03d}" for k in range(LIDAR_DIM))

LIDAR_RANGE_M: float = 50.0
NAVI_SEGMENT_M: float = 50.0
NAVI_RANGE_M: float = 100.0
YAW_RATE_MAX_RADPS: float = 1.0

_RAY_ANGLES = np.arange(LIDAR_DIM) * (2 * np.pi / LIDAR_DIM)


def ray_angles(n_rays: int = LIDAR_DIM) -> np.ndarray:
    """Ego-frame angle (rad) of each ray: ray k at k·2π/n, positive = clockwise = towards the ego's right."""
    return np.arange(n_rays) * (2 * np.pi / n_rays)


def ray_index_of_point(ego_x: float, ego_y: float, ego_heading: float, px: float, py: float,
                       n_rays: int = LIDAR_DIM) -> int:
    """The ray (0 … n_rays−1) whose direction is closest to the point (px, py), road frame (m, rad)."""
    ang = math.atan2(py - ego_y, px - ego_x) - ego_heading
    ang %= 2 * math.pi
    return int(round(ang / (2 * math.pi / n_rays))) % n_rays


def lidar_scan(origin_x: float, origin_y: float, heading: float, boxes: np.ndarray,
               n_rays: int = LIDAR_DIM, max_range: float = LIDAR_RANGE_M) -> np.ndarray:
    """Distance (m) along each ray to the nearest box, ``max_range`` where nothing is hit.

    Args:
        origin_x, origin_y, heading: the sensor pose (m, m, rad) in the road frame.
        boxes: (P, 5) array of [x_centre, y_centre, length, width, heading] (m, m, m, m, rad).
        n_rays, max_range: ray count (ray k at heading + k·2π/n, clockwise) and range (m).

    Returns:
        (n_rays,) float64 distances in [0, max_range]; 0 if the origin is inside a box.
    """
    out = np.full(n_rays, float(max_range))
    b = np.asarray(boxes, dtype=float).reshape(-1, 5)
    if len(b) == 0:
        return out
    rx, ry = origin_x - b[:, 0], origin_y - b[:, 1]
    near = np.hypot(rx, ry) - 0.5 * np.hypot(b[:, 2], b[:, 3]) <= max_range
    if not near.any():
        return out
    b, rx, ry = b[near], rx[near], ry[near]
    c, s = np.cos(b[:, 4]), np.sin(b[:, 4])
    # ray origin in each box's frame, (P, 1)
    ox = (c * rx + s * ry)[:, None]
    oy = (-s * rx + c * ry)[:, None]
    angles = _RAY_ANGLES if n_rays == LIDAR_DIM else ray_angles(n_rays)
    rel = heading + angles[None, :] - b[:, 4:5]  # ray direction in each box's frame, (P, n)
    dx, dy = np.cos(rel), np.sin(rel)
    dx = np.where(np.abs(dx) < 1e-12, 1e-12, dx)
    dy = np.where(np.abs(dy) < 1e-12, 1e-12, dy)
    hl, hw = 0.5 * b[:, 2:3], 0.5 * b[:, 3:4]
    ix, iy = 1.0 / dx, 1.0 / dy
    t1, t2 = (-hl - ox) * ix, (hl - ox) * ix
    t3, t4 = (-hw - oy) * iy, (hw - oy) * iy
    t_near = np.maximum(np.minimum(t1, t2), np.minimum(t3, t4))
    t_far = np.minimum(np.maximum(t1, t2), np.maximum(t3, t4))
    hit = (t_far >= t_near) & (t_far >= 0.0)
    dist = np.where(hit, np.maximum(t_near, 0.0), np.inf).min(axis=0)
    return np.minimum(dist, max_range, out=out)


def scene_boxes(scene: Scene) -> np.ndarray:
    """(P, 5) [x, y, length, width, heading] of every participant in ``scene``."""
    if not scene.participants:
        return np.zeros((0, 5))
    return np.array([(p.x, p.y, p.length, p.width, p.heading) for p in scene.participants], dtype=float)


def _u(x: float) -> float:
    return 0.0 if x < 0.0 else 1.0 if x > 1.0 else x


def ego_features(scene: Scene, last_action: Sequence[float] | None = None) -> np.ndarray:
    """S_ego (9,) in [0, 1]; ``last_action`` in [-1, 1]² (default: the ego's accel/steering, normalised)."""
    e = scene.ego
    width = scene.l_max - scene.l_min
    if last_action is None:
        last_action = (e.accel / ACCEL_MAX_MPS2, e.steering / STEER_MAX_RAD)
    a0 = max(-1.0, min(1.0, float(last_action[0])))
    a1 = max(-1.0, min(1.0, float(last_action[1])))
    herr = (e.heading + math.pi) % (2 * math.pi) - math.pi
    yaw_rate = e.speed * math.tan(e.steering) / e.wheelbase
    centres = scene.lane_centers
    y_lane = min(centres, key=lambda c: abs(c - e.y)) if centres else 0.5 * (scene.l_min + scene.l_max)
    return np.array(
        [
            _u((e.y - scene.l_min) / width),
            _u((scene.l_max - e.y) / width),
            _u(0.5 + 0.5 * herr / math.pi),
            _u(e.speed / scene.v_max),
            _u(0.5 + 0.5 * e.steering / STEER_MAX_RAD),
            0.5 + 0.5 * a0,
            0.5 + 0.5 * a1,
            _u(0.5 + 0.5 * yaw_rate / YAW_RATE_MAX_RADPS),
            _u(0.5 + (e.y - y_lane) / scene.lane_width),
        ],
        dtype=float,
    )


def checkpoints(scene: Scene) -> np.ndarray:
    """(2, 2) road-frame [x, y] of the two navigation checkpoints ahead (see the module docstring)."""
    e = scene.ego
    centres = scene.lane_centers
    y_lane = min(centres, key=lambda c: abs(c - e.y)) if centres else 0.5 * (scene.l_min + scene.l_max)
    x1 = min(scene.road_length, (math.floor(e.x / NAVI_SEGMENT_M) + 1) * NAVI_SEGMENT_M)
    x2 = min(scene.road_length, x1 + NAVI_SEGMENT_M)
    return np.array([[x1, y_lane], [x2, y_lane]], dtype=float)


def navi_features(scene: Scene) -> np.ndarray:
    """S_navi (10,) in [0, 1]."""
    e = scene.ego
    c, s = math.cos(e.heading), math.sin(e.heading)
    out = []
    for xc, yc in checkpoints(scene):
        dx, dy = xc - e.x, yc - e.y
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        out += [_u(0.5 + 0.5 * lx / NAVI_RANGE_M), _u(0.5 + 0.5 * ly / NAVI_RANGE_M), 0.0, 0.5, 0.5]
    return np.array(out, dtype=float)


def lidar_features(scene: Scene, boxes: np.ndarray | None = None) -> np.ndarray:
    """S_lidar (240,) in [0, 1]: distance / 50 m, ray 0 ahead, clockwise."""
    e = scene.ego
    b = scene_boxes(scene) if boxes is None else boxes
    return lidar_scan(e.x, e.y, e.heading, b) / LIDAR_RANGE_M


def build_state(scene: Scene, last_action: Sequence[float] | None = None,
                boxes: np.ndarray | None = None) -> np.ndarray:
    """The 259-d state s = [S_ego, S_navi, S_lidar], float32 in [0, 1]."""
    s = np.empty(STATE_DIM, dtype=np.float32)
    s[EGO] = ego_features(scene, last_action)
    s[NAVI] = navi_features(scene)
    s[LIDAR] = lidar_features(scene, boxes)
    return s


def describe(state: np.ndarray) -> dict[str, float]:
    """``{name: value}`` of the ego and navigation features of a 259-d state (for printing)."""
    st = np.asarray(state).reshape(-1)
    if st.shape != (STATE_DIM,):
        raise ValueError(f"describe: expected a ({STATE_DIM},) state, got shape {st.shape}")
    return {n: float(st[i]) for i, n in enumerate(EGO_FEATURES + NAVI_FEATURES)}
