"""The stated pedestrian model of the RHO's reachable sets, and what it implies for the ego's speed (chapter 5).

The model (``RHOConfig.pedestrian_prediction='reachable'``) is an assumption, stated as one, in the manner of
RSS's "reasonable worst case" (Shalev-Shwartz et al. 2017) and SPOT's reachable occupancy (Koschi et al. 2018):

* **A1 (speed)**: a pedestrian walks no faster than v_p = ``pedestrian_speed_max_mps``, in any direction, and
  may start, stop or turn at any moment;
* **A2 (no step-out in front of a close car)**: one who stands at the kerb does not step out while the ego's
  front is within D = ``pedestrian_no_step_out_m`` of her (and has not passed her).

Under A1–A2 the RHO keeps every plan out of what each pedestrian can reach before the ego could have stopped.
For a pedestrian at the kerb next to the ego's path that is a stopping condition: while the gap g (the ego's
front to her near side) exceeds D she may step out now, so braking from now at b must stop the ego before the
point she can reach in the time the brake takes,

    v²/(2b) + v_p·(v/b + T) + m ≤ g,

T the re-planning period (one 0.1 s step) and m the longitudinal margin; the largest such v is

    v_safe(g) = −v_p + sqrt(v_p² + 2b(g − m − v_p·T)),

the **safe approach speed**. At g = D it is the speed at which the ego may pass her: once the ego's front is
within D, A2 says she stays, and the ego may speed up again.

| function | paper symbol | returns |
|---|---|---|
| :func:`safe_approach_speed` | – | v_safe(g) (m/s): the fastest the ego may approach a kerb pedestrian g metres ahead |
| :func:`braking_reach_m` | – | how far she can walk while the ego brakes from v (m) |
"""

from __future__ import annotations

import numpy as np

from selfevo_lite.rho.config import RHOConfig


def _brake(cfg: RHOConfig) -> float:
    """b (m/s²): the deceleration the safe-stop rows plan with (terminal_brake_mps2, else decel_max_mps2)."""
    return cfg.terminal_brake_mps2 if cfg.terminal_brake_mps2 > 0 else cfg.decel_max_mps2


def braking_reach_m(speed_mps, cfg: RHOConfig | None = None) -> np.ndarray:
    """How far (m) a pedestrian walking at v_p can get while the ego brakes to a stop from ``speed_mps``
    (any shape) at b, one re-planning period T included: v_p·(v/b + T)."""
    cfg = cfg or RHOConfig()
    v = np.asarray(speed_mps, dtype=float)
    return cfg.pedestrian_speed_max_mps * (v / _brake(cfg) + cfg.dt_s)


def safe_approach_speed(gap_m, cfg: RHOConfig | None = None) -> np.ndarray:
    """v_safe(g) (m/s; the shape of ``gap_m``): the largest speed v with v²/(2b) + v_p·(v/b + T) + m ≤ g.

    ``gap_m``: the ego's front to the pedestrian's near side (m). b = ``terminal_brake_mps2``, v_p =
    ``pedestrian_speed_max_mps``, T = ``dt_s``, m = ``margin_lon_m`` of ``cfg`` (default :class:`RHOConfig`).
    0 where even a standing ego is too close (g ≤ m + v_p·T); capped at ``v_max_mps``. For g ≤ D the
    model does not ask for it (she does not step out), so a caller wanting the speed the RHO allows at a gap
    evaluates it at max(g, D) until the ego has passed.
    """
    cfg = cfg or RHOConfig()
    g = np.asarray(gap_m, dtype=float)
    b, vp = _brake(cfg), cfg.pedestrian_speed_max_mps
    room = np.maximum(g - cfg.margin_lon_m - vp * cfg.dt_s, 0.0)
    v = -vp + np.sqrt(vp * vp + 2.0 * b * room)
    return np.clip(v, 0.0, cfg.v_max_mps)
