"""The quintic reference f_traj and the terminal target ζ_des of the RHO (paper Section V, cost design).

| function | returns |
|---|---|
| :func:`quintic` | coefficients c_0..c_5 (6,) of the fifth-degree polynomial meeting p, ṗ, p̈ at t = 0 and T |
| :func:`quintic_eval` | p(t), ṗ(t) or p̈(t) of such a polynomial |
| :func:`reference` | :class:`Reference`: the lateral and longitudinal quintics sampled at t_i = iT, and ζ_des |
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from selfevo_lite.config import finite
from selfevo_lite.kinematics import ACCEL_MAX_MPS2, DT_S
from selfevo_lite.scene import Scene


def _fin(name: str, v: Any) -> float:
    if not finite(v) and not (isinstance(v, np.floating) and math.isfinite(v)):
        raise ValueError(f"{name} = {v!r}: expected a finite real number")
    return float(v)


def quintic(p0: float, v0: float, a0: float, p1: float, v1: float, a1: float, T: float) -> np.ndarray:
    """Coefficients c_0..c_5 of p(t) = Σ_k c_k t^k meeting p, ṗ, p̈ at t = 0 and t = T (paper's quintic).

    Solves the 6×6 linear system of the six boundary conditions

        p(0) = p0, ṗ(0) = v0, p̈(0) = a0, p(T) = p1, ṗ(T) = v1, p̈(T) = a1.

    Args:
        p0, v0, a0: position (m), velocity (m/s), acceleration (m/s²) at t = 0.
        p1, v1, a1: the same at t = T.
        T: duration (s), > 0.
    Returns:
        float64 array (6,), c_k in m/s^k.
    """
    vals = [_fin(n, v) for n, v in zip(("p0", "v0", "a0", "p1", "v1", "a1", "T"), (p0, v0, a0, p1, v1, a1, T))]
    p0, v0, a0, p1, v1, a1, T = vals
    if T <= 0:
        raise ValueError(f"T = {T!r}: expected a duration > 0 s")
    A = np.array([
        [1, 0, 0, 0, 0, 0],
        [0, 1, 0, 0, 0, 0],
        [0, 0, 2, 0, 0, 0],
        [1, T, T**2, T**3, T**4, T**5],
        [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4],
        [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3],
    ], dtype=float)
    return np.linalg.solve(A, np.array([p0, v0, a0, p1, v1, a1], dtype=float))


def quintic_fast(p0, v0, a0, p1, v1, a1, T):
    """Closed form of :func:`quintic` (no checks), used every solve."""
    h = p1 - p0
    T2 = T * T
    c3 = (20 * h - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T2) / (2 * T2 * T)
    c4 = (-30 * h + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T2) / (2 * T2 * T2)
    c5 = (12 * h - 6 * (v1 + v0) * T + (a1 - a0) * T2) / (2 * T2 * T2 * T)
    return np.array([p0, v0, 0.5 * a0, c3, c4, c5])


def quintic_eval(c: Any, t: Any, derivative: int = 0) -> np.ndarray:
    """p(t), ṗ(t) or p̈(t) (``derivative`` 0, 1, 2) of the quintic with coefficients ``c`` (6,)."""
    c = np.asarray(c, dtype=float).reshape(6)
    t = np.asarray(t, dtype=float)
    if derivative == 0:
        k = c
    elif derivative == 1:
        k = np.array([c[1], 2 * c[2], 3 * c[3], 4 * c[4], 5 * c[5], 0.0])
    elif derivative == 2:
        k = np.array([2 * c[2], 6 * c[3], 12 * c[4], 20 * c[5], 0.0, 0.0])
    else:
        raise ValueError(f"derivative = {derivative!r}: expected 0, 1 or 2")
    return ((((k[5] * t + k[4]) * t + k[3]) * t + k[2]) * t + k[1]) * t + k[0]


_POWERS: dict = {}


def _powers(N: int, dt: float):
    """t_i = iT (N+1,), and the matrices mapping quintic coefficients to p(t_i) and ṗ(t_i) (cached)."""
    key = (int(N), float(dt))
    if key not in _POWERS:
        t = np.arange(N + 1) * dt
        P0 = t[:, None] ** np.arange(6)[None, :]
        P1 = np.zeros_like(P0)
        P1[:, 1:] = np.arange(1, 6)[None, :] * t[:, None] ** np.arange(5)[None, :]
        _POWERS[key] = (t, P0, P1)
    return _POWERS[key]


@dataclass(frozen=True)
class Reference:
    """The quintic reference f_traj sampled at t_i = iT, i = 0..N_p (road frame, absolute x)."""

    t: np.ndarray        #: (N+1,) s
    x: np.ndarray        #: (N+1,) m
    y: np.ndarray        #: (N+1,) m
    phi: np.ndarray      #: (N+1,) rad, atan2(ẏ, ẋ)
    v: np.ndarray        #: (N+1,) m/s, speed along the path
    coeffs_x: np.ndarray  #: (6,) longitudinal quintic (x relative to the ego's x)
    coeffs_y: np.ndarray  #: (6,) lateral quintic
    zeta_des: np.ndarray  #: (3,) terminal target [x, y, φ] at T_c


def reference(scene: Scene, v_f: float, d_f: float, horizon_steps: int = 20, dt: float = DT_S,
              accel_limit: float = ACCEL_MAX_MPS2) -> Reference:
    """The smooth trajectory f_traj and the terminal target ζ_des of the paper (Section V, cost design).

    Lateral: quintic y(t) from (y, v sin φ, v² tan δ_f cos φ / L) to (d_f, 0, 0) over T_c = N_p·T.
    Longitudinal: quintic s(t) from (0, v cos φ, a) to (s_f, v_f, 0) with s_f = (v cos φ + v_f)/2 · T_c,
    the distance of a smooth speed change (for a = 0 its speed is the smooth-step from v to v_f).
    ζ_des = [x(T_c), y(T_c), atan2(ẏ, ẋ)(T_c)].
    """
    ego = scene.ego
    Tc = horizon_steps * dt
    vx0 = ego.speed * math.cos(ego.heading)
    vy0 = ego.speed * math.sin(ego.heading)
    ay0 = ego.speed**2 * math.tan(ego.steering) / max(ego.wheelbase, 1e-6) * math.cos(ego.heading)
    ax0 = float(np.clip(ego.accel, -accel_limit, accel_limit))
    cy = quintic_fast(ego.y, vy0, float(np.clip(ay0, -10.0, 10.0)), float(d_f), 0.0, 0.0, Tc)
    s_f = 0.5 * (vx0 + float(v_f)) * Tc
    cx = quintic_fast(0.0, vx0, ax0, s_f, float(v_f), 0.0, Tc)
    t, P0, P1 = _powers(horizon_steps, dt)
    C = np.stack([cx, cy], axis=1)  # (6, 2)
    xs, ys = (P0 @ C).T
    dxs, dys = (P1 @ C).T
    phi = np.arctan2(dys, np.maximum(dxs, 1e-6))
    v = np.hypot(dxs, dys)
    zeta = np.array([ego.x + xs[-1], ys[-1], phi[-1]])
    return Reference(t, ego.x + xs, ys, phi, v, cx, cy, zeta)
