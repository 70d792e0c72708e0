"""The ego vehicle's kinematics: the paper's kinematic bicycle, integrated by forward Euler (chapter 1).

Paper, "Kinematic Vehicle Model" (eq. ``state_transfer``)::

    x' = v cos φ,   y' = v sin φ,   φ' = v tan(δ_f) / L
    ζ_{i+1} = f(ζ_i, u_i),   ζ = [x, y, φ]ᵀ,   u = [v, δ_f]ᵀ,   sampling interval T

:func:`bicycle_step` is that ``f`` for forward Euler with step ``T = dt``::

    x_{i+1} = x_i + T v cos φ_i
    y_{i+1} = y_i + T v sin φ_i
    φ_{i+1} = φ_i + T v tan(δ_f) / L

**Which bicycle.** We apply the model at the ego's *centre* (the point the scene view reports), with
heading rate ``v tan δ_f / L`` and no slip angle. highway-env's own ``Vehicle.step`` uses a slip-angle
variant at the centre (β = atan(½ tan δ_f), velocity along φ + β, φ' = v sin β / (LENGTH/2)). We chose the
paper's form because the RHO of chapter 5 predicts with exactly this Euler model: the ego in
:mod:`selfevo_lite.sim.env` integrates :func:`bicycle_step` and nothing else, so the planner has no model
mismatch. highway-env's model is a bicycle whose axles sit at ±LENGTH/2 (an effective wheelbase of the
full 5 m car length), so for the same δ_f it turns about half as sharply as ours with L = 2.5 m
(path radius ≈ LENGTH/δ_f = 5 m/δ_f vs L/tan δ_f ≈ 2.5 m/δ_f); chapter 1's notebook draws both. ``tests/test_env.py``
checks that the env's ego reproduces :func:`bicycle_step` to 1e-12 in both action modes.

Frame: highway-env's road frame (``shared/design.md``): x along the road, y to the right of a vehicle
heading +x, φ positive towards +y, so a positive δ_f turns right (towards +y).

| constant | value | unit | meaning |
|---|---|---|---|
| ``WHEELBASE_M`` | 2.5 | m | L of the bicycle |
| ``EGO_LENGTH_M`` ``EGO_WIDTH_M`` | 5.0, 2.0 | m | ego footprint (highway-env's default car) |
| ``ACCEL_MAX_MPS2`` | 5.0 | m/s² | action[0] = ±1 ↔ ±5 m/s² (accel/steer mode) |
| ``STEER_MAX_RAD`` | π/6 ≈ 0.524 | rad | action[1] = ±1 ↔ ±30° front-wheel angle; also the clip on δ_f in control mode |
| ``DT_S`` | 0.1 | s | simulation step = the RHO's sampling interval T |
"""

from __future__ import annotations

import math

import numpy as np

WHEELBASE_M: float = 2.5
EGO_LENGTH_M: float = 5.0
EGO_WIDTH_M: float = 2.0
ACCEL_MAX_MPS2: float = 5.0
STEER_MAX_RAD: float = math.pi / 6
DT_S: float = 0.1


def bicycle_step(state, u, dt: float = DT_S, wheelbase: float = WHEELBASE_M) -> np.ndarray:
    """One forward-Euler step of the paper's kinematic bicycle, ζ_{i+1} = f(ζ_i, u_i).

    Args:
        state: ζ = [x (m), y (m), φ (rad)], shape (3,) or batched (..., 3).
        u: [v (m/s), δ_f (rad)], shape (2,) or batched (..., 2) (broadcast against ``state``).
        dt: T, the sampling interval (s), > 0.
        wheelbase: L (m), > 0.

    Returns:
        ζ_{i+1}, float64 array of the broadcast shape (..., 3). The input is not modified.
    """
    s = np.asarray(state, dtype=float)
    u = np.asarray(u, dtype=float)
    if s.shape[-1:] != (3,):
        raise ValueError(f"bicycle_step: state must have last dimension 3 ([x, y, phi]), got shape {s.shape}")
    if u.shape[-1:] != (2,):
        raise ValueError(f"bicycle_step: u must have last dimension 2 ([v, delta_f]), got shape {u.shape}")
    if not (dt > 0) or not (wheelbase > 0):
        raise ValueError(f"bicycle_step: dt and wheelbase must be > 0, got dt={dt}, wheelbase={wheelbase}")
    x, y, phi = s[..., 0], s[..., 1], s[..., 2]
    v, delta = u[..., 0], u[..., 1]
    return np.stack(
        np.broadcast_arrays(
            x + dt * v * np.cos(phi),  # x' = v cos φ
            y + dt * v * np.sin(phi),  # y' = v sin φ
            phi + dt * v * np.tan(delta) / wheelbase,  # φ' = v tan δ_f / L
        ),
        axis=-1,
    )


def bicycle_rollout(state0, controls, dt: float = DT_S, wheelbase: float = WHEELBASE_M) -> np.ndarray:
    """ζ_0..ζ_k (k+1, 3) from ζ_0 (3,) under ``controls`` (k, 2) = [v, δ_f] rows: :func:`bicycle_step`'s
    forward Euler, by the env's own scalar step (:func:`step_scalar`), so a rollout is exactly what the
    env will do (the RHO checks its plans with it)."""
    u = np.asarray(controls, dtype=float).reshape(-1, 2)
    out = np.empty((len(u) + 1, 3))
    x, y, phi = (float(v) for v in np.asarray(state0, dtype=float).reshape(3))
    out[0] = x, y, phi
    for i, (v, d) in enumerate(u.tolist()):
        x, y, phi = step_scalar(x, y, phi, v, d, dt, wheelbase)
        out[i + 1] = x, y, phi
    return out


def step_scalar(x: float, y: float, phi: float, v: float, delta: float, dt: float, wheelbase: float):
    """Scalar fast path of :func:`bicycle_step` (same equations) used inside the env's step."""
    return (
        x + dt * v * math.cos(phi),
        y + dt * v * math.sin(phi),
        phi + dt * v * math.tan(delta) / wheelbase,
    )
