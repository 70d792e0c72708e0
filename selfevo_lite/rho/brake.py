"""The emergency brake: the last rung of the RHO's fallback ladder (``fallback_brake``).

:func:`emergency_brake` is full braking while steering to one lateral target; which target is applied (the
nearest lane centre, the current y or the second-nearest centre, each re-checked against the predictions) is
chosen by :class:`~selfevo_lite.rho.optimizer.RecedingHorizonOptimizer`.
"""

from __future__ import annotations

import numpy as np

from selfevo_lite.kinematics import step_scalar
from selfevo_lite.rho.config import RHOConfig
from selfevo_lite.scene import Scene


def emergency_brake(scene: Scene, cfg: RHOConfig | None = None, y_target: float | None = None) -> np.ndarray:
    """The last-resort plan: full braking while steering to a lateral target (N_p, 2).

    v_i = max(0, v − decel·(i+1)·T); δ_i follows a P-law on the lateral error and the heading towards
    ``y_target`` (m; default the nearest lane centre), clipped to ±δ_max and rate-limited to
    steer_rate_max·T per step.
    """
    cfg = cfg or RHOConfig()
    N, T = cfg.horizon_steps, cfg.dt_s
    ego = scene.ego
    if y_target is None:
        centres = np.asarray(scene.lane_centers, dtype=float) if scene.lane_centers else np.array([ego.y])
        yc = float(centres[np.argmin(np.abs(centres - ego.y))])
    else:
        yc = float(y_target)
    x, y, phi = float(ego.x), float(ego.y), float(ego.heading)
    d = float(np.clip(ego.steering, -cfg.steer_max_rad, cfg.steer_max_rad))
    v = float(ego.speed)
    rate = cfg.steer_rate_max_radps * T
    out = np.empty((N, 2))
    for i in range(N):
        v = max(0.0, v - cfg.decel_max_mps2 * T)
        cmd = min(max(-0.08 * (y - yc) - 0.6 * phi, -cfg.steer_max_rad), cfg.steer_max_rad)
        d = d + min(max(cmd - d, -rate), rate)
        out[i] = v, d
        x, y, phi = step_scalar(x, y, phi, v, d, T, cfg.wheelbase_m)
    return out
