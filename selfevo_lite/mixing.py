"""The self-evolutionary mixed policy (paper section IV.C) and the actor approximator's wrapper (IV.D, V.A).

The paper's policy mixing, eq. "policy mixing"::

    a_mix = ã (1 − λ) + a λ                                                       (IV.C)

with ã = [v_f, d_f] the frozen basic model's initial policy, a = [v_f, d_f] the SAC's *additional*
policy and λ ∈ [0, 1] the mixing proportion, both learned by the SAC's actor together with the
discretisation factor η of section IV.D (n = ⌊κη + σ⌋ layers, δf_closest = the grid point P_i nearest
to d_f). The receding horizon optimiser (section V) turns [v_f, δf_closest] into controls u = [v, δ_f]
that the environment applies for one decision period.

This module holds

* :func:`mix` — the mixing equation, vectorised (numpy or torch);
* :class:`ActionMap` and :func:`map_action` — the SAC's raw action in [-1, 1]^4 → (a, λ, η), and the
  inverse :func:`unmap_action`;
* :func:`scene_context` — a coarse label of the situation ('pedestrian' / 'vehicle' / 'free') used to
  show λ per scenario type;
* :class:`MixedPolicyWrapper` — the ``gymnasium.Wrapper`` that SB3's SAC sees as its environment:
  basic model + mixing + discretisation + RHO + the chapter-1 env, one decision per ``step``.

Frames and units follow ``shared/design.md``: speeds in m/s, lateral targets are road-frame y in m
(growing to the right of a vehicle heading +x), so ã, a, a_mix, the grid and the RHO speak the same
language.

The three learned/unlearned variants are the same wrapper with parts switched off (``mode``):

| mode | SAC action (raw) | ã | λ | η |
|---|---|---|---|---|
| ``proposed`` | 4-d: [v_f, d_f, λ, η] | basic model | learned | learned |
| ``rl_rho`` | 3-d: [v_f, d_f, η] | – (unused) | ≡ 1 | learned |
| ``bc_rho`` | 4-d, ignored | basic model | ≡ 0 | fixed ``eta_fixed`` |

``rl_rho`` drops the λ dimension instead of carrying a dead one: with λ ≡ 1 it has no effect on the
return, and a dead dimension would only add entropy noise to SAC's objective.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
import torch

from selfevo_lite.config import check, finite

MODES = ("proposed", "rl_rho", "bc_rho")


# --------------------------------------------------------------------------------------------------
# the mixing equation
# --------------------------------------------------------------------------------------------------
def mix(a_tilde: Any, a: Any, lam: Any) -> Any:
    """Policy mixing, paper eq. (IV.C): ``a_mix = ã (1 − λ) + a λ``.

    Args:
        a_tilde: ã, the basic model's action, shape (..., 2) (or any shape matching ``a``).
        a: the additional (SAC) action, same shape as ``a_tilde``.
        lam: λ ∈ [0, 1]; a scalar, or shape (...,) (one λ per row of a batch), or the full shape.

    Returns:
        a_mix with the shape of ``a`` (numpy array, or a torch tensor when the inputs are tensors).

    Raises:
        ValueError: if λ lies outside [0, 1] or the shapes do not broadcast.
    """
    if isinstance(a_tilde, torch.Tensor) or isinstance(a, torch.Tensor) or isinstance(lam, torch.Tensor):
        # torch tensors: same arithmetic, no numpy conversion (keeps the graph)
        a_t = torch.as_tensor(a_tilde, dtype=torch.float32)
        a_a = torch.as_tensor(a, dtype=torch.float32)
        l_t = torch.as_tensor(lam, dtype=torch.float32)
        if bool(((l_t < 0) | (l_t > 1)).any()):
            raise ValueError(f"mix: lam must lie in [0, 1], got min {float(l_t.min())}, max {float(l_t.max())}")
        if l_t.dim() > 0 and l_t.dim() == a_a.dim() - 1:
            l_t = l_t.unsqueeze(-1)
        return a_t * (1.0 - l_t) + a_a * l_t
    a_t = np.asarray(a_tilde, dtype=float)
    a_a = np.asarray(a, dtype=float)
    l_a = np.asarray(lam, dtype=float)
    if l_a.size and (not np.all(np.isfinite(l_a)) or l_a.min() < 0.0 or l_a.max() > 1.0):
        raise ValueError(f"mix: lam must lie in [0, 1], got {l_a!r}")
    if a_t.shape != a_a.shape:
        try:
            np.broadcast_shapes(a_t.shape, a_a.shape)
        except ValueError:
            raise ValueError(f"mix: a_tilde shape {a_t.shape} and a shape {a_a.shape} do not broadcast") from None
    if l_a.ndim > 0 and l_a.ndim == a_a.ndim - 1:  # one λ per row of a batch
        l_a = l_a[..., None]
    # a_mix = ã (1 − λ) + a λ
    return a_t * (1.0 - l_a) + a_a * l_a


# --------------------------------------------------------------------------------------------------
# the action map: raw SAC action in [-1, 1]^d  ->  (a = [v_f, d_f], λ, η)
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ActionMap:
    """Bounds of the affine maps from the SAC's raw action in [-1, 1] to physical quantities.

    | field | unit | meaning |
    |---|---|---|
    | v_max | m/s | v_f ∈ [0, v_max] |
    | d_lo, d_hi | m | d_f ∈ [d_lo, d_hi] (road-frame y; the wrapper uses the η grid's span) |
    | eta_min, eta_max | – | η ∈ [eta_min, eta_max] |

    Each raw component r ∈ [-1, 1] maps as ``lo + (r + 1)/2 · (hi − lo)``; λ = (r + 1)/2. No field has
    a default: the wrapper builds one per scene from its :class:`WrapperConfig` and the grid span.
    """

    v_max: float
    d_lo: float
    d_hi: float
    eta_min: float
    eta_max: float

    def __post_init__(self) -> None:
        for name in ("v_max", "d_lo", "d_hi", "eta_min", "eta_max"):
            check(finite(getattr(self, name)), "ActionMap", name, getattr(self, name), "a finite number")
        check(self.v_max > 0, "ActionMap", "v_max", self.v_max, "> 0 m/s")
        check(self.d_hi > self.d_lo, "ActionMap", "d_hi", self.d_hi, f"> d_lo = {self.d_lo}")
        check(self.eta_max > self.eta_min, "ActionMap", "eta_max", self.eta_max, f"> eta_min = {self.eta_min}")


def _affine(r: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return lo + (r + 1.0) * 0.5 * (hi - lo)


def map_action(raw: Any, amap: ActionMap, mode: str = "proposed") -> tuple[np.ndarray, float, float]:
    """Map a raw SAC action to ``(a, λ, η)``.

    Args:
        raw: the SAC action in [-1, 1]; shape (4,) = [v_f, d_f, λ, η] for ``proposed`` and ``bc_rho``,
            (3,) = [v_f, d_f, η] for ``rl_rho`` (λ ≡ 1). Values outside [-1, 1] are clipped.
        amap: the bounds.
        mode: one of :data:`MODES`.

    Returns:
        ``a`` = [v_f (m/s), d_f (m)] shape (2,), ``λ`` ∈ [0, 1], ``η`` ∈ [eta_min, eta_max]
        (for ``bc_rho`` λ = 0 and η is whatever the raw action says: the wrapper replaces it with its
        fixed η).
    """
    if mode not in MODES:
        raise ValueError(f"map_action: mode = {mode!r}: expected one of {MODES}")
    r = np.asarray(raw, dtype=float).reshape(-1)
    want = 3 if mode == "rl_rho" else 4
    if r.shape != (want,):
        raise ValueError(f"map_action: raw action for mode {mode!r} must have shape ({want},), got {r.shape}")
    if not np.all(np.isfinite(r)):
        raise ValueError(f"map_action: raw action must be finite, got {r}")
    r = np.clip(r, -1.0, 1.0)
    v_f = float(_affine(r[0], 0.0, amap.v_max))
    d_f = float(_affine(r[1], amap.d_lo, amap.d_hi))
    if mode == "rl_rho":
        lam, eta = 1.0, float(_affine(r[2], amap.eta_min, amap.eta_max))
    else:
        lam = float((r[2] + 1.0) * 0.5)  # λ = (raw + 1)/2 ∈ [0, 1]
        eta = float(_affine(r[3], amap.eta_min, amap.eta_max))
        if mode == "bc_rho":
            lam = 0.0
    return np.array([v_f, d_f]), lam, eta


def unmap_action(a: Any, lam: float, eta: float, amap: ActionMap, mode: str = "proposed") -> np.ndarray:
    """The inverse of :func:`map_action`: the raw action in [-1, 1] that gives ``(a, λ, η)``."""
    if mode not in MODES:
        raise ValueError(f"unmap_action: mode = {mode!r}: expected one of {MODES}")
    a = np.asarray(a, dtype=float).reshape(2)

    def inv(x: float, lo: float, hi: float) -> float:
        return float(np.clip(2.0 * (x - lo) / (hi - lo) - 1.0, -1.0, 1.0))

    v = inv(a[0], 0.0, amap.v_max)
    d = inv(a[1], amap.d_lo, amap.d_hi)
    e = inv(eta, amap.eta_min, amap.eta_max)
    if mode == "rl_rho":
        return np.array([v, d, e])
    return np.array([v, d, float(np.clip(2.0 * lam - 1.0, -1.0, 1.0)), e])


# --------------------------------------------------------------------------------------------------
# situation labels (for "λ per scenario type")
# --------------------------------------------------------------------------------------------------
CONTEXTS = ("pedestrian", "vehicle", "free")


def scene_context(scene: Any, ped_range_m: float = 40.0, veh_range_m: float = 30.0) -> str:
    """A coarse label of the situation the ego is in, from the scene view.

    * ``'pedestrian'``: a pedestrian within ``ped_range_m`` ahead of the ego (any lateral position);
    * ``'vehicle'``: otherwise, a vehicle or static obstacle within ``veh_range_m`` ahead and less than
      one lane width to the side;
    * ``'free'``: neither.
    """
    ego = scene.ego
    label = "free"
    for p in scene.participants:
        dx = p.x - ego.x
        if p.kind == "pedestrian" and -2.0 < dx < ped_range_m:
            return "pedestrian"
        if p.kind in ("vehicle", "obstacle") and 0.0 < dx < veh_range_m and abs(p.y - ego.y) < scene.lane_width:
            label = "vehicle"
    return label


# --------------------------------------------------------------------------------------------------
# the wrapper
# --------------------------------------------------------------------------------------------------
class BasicModelLike(Protocol):
    def predict(self, obs: np.ndarray) -> np.ndarray: ...  # (259,) -> [v_f m/s, d_f m]


class PlanLike(Protocol):
    """What the wrapper reads of a plan (:class:`selfevo_lite.rho.PlanResult`)."""

    controls: np.ndarray  # (N_p, 2): u_i = [v (m/s), δ_f (rad)]
    status: str  # 'optimal' or the fallback taken
    solver_status: str  # the solver's own words ('Solve_Succeeded', why a fallback ran, …)
    fallback: bool  # a fallback plan was returned
    solve_time_ms: float  # wall time of the solve (ms)
    detour_m: float  # how far the RHO's static detour moved the lateral target (m; 0: not moved)


class PlannerCfgLike(Protocol):
    recheck: bool  # re-check the rest of the plan before each later sim step of a decision


@runtime_checkable
class PlannerLike(Protocol):
    """What the wrapper calls of a planner (:class:`selfevo_lite.rho.RecedingHorizonOptimizer`)."""

    cfg: PlannerCfgLike

    def reset(self) -> None: ...  # forget the previous episode's plan (warm start, fallback)

    def solve(self, scene: Any, v_f: float, d_f: float) -> PlanLike: ...  # plan towards [v_f m/s, d_f m]

    def plan_still_safe(self, scene: Any, controls: np.ndarray) -> bool: ...  # rest of a plan (k, 2) still safe?


DECISION_KEY = "decision"
"""The ``info`` key under which :class:`MixedPolicyWrapper` puts its :class:`Decision`."""


@dataclass(frozen=True)
class Decision:
    """One decision of :class:`MixedPolicyWrapper`, in ``info[DECISION_KEY]``.

    | field | shape / type | unit | meaning |
    |---|---|---|---|
    | raw | (4,) or (3,) float | – | the SAC action in [-1, 1] (rl_rho: 3-d) |
    | a_tilde | (2,) float | [m/s, m] | ã = [v_f, d_f] of the basic model (NaN for rl_rho) |
    | a | (2,) float | [m/s, m] | the additional policy a = [v_f, d_f] |
    | lam | float | – | λ ∈ [0, 1] (rl_rho ≡ 1, bc_rho ≡ 0) |
    | eta | float | – | η, the discretisation factor |
    | n | int | layers | n = ⌊κη + σ⌋, clamped to [1, n_max] |
    | a_mix | (2,) float | [m/s, m] | a_mix = ã(1 − λ) + aλ, v_f clipped to [0, v_max] (before snapping) |
    | d_closest | float | m | δf_closest: a_mix's d_f snapped to the η grid |
    | rho_status | str | – | the status of the decision's first RHO solve |
    | rho_fallback | bool | – | that solve returned a fallback plan |
    | rho_solve_ms | float | ms | its wall time |
    | basic_ms | float | ms | basic-model inference time (0 for rl_rho) |
    | context | str | – | :func:`scene_context` at the decision ('pedestrian', 'vehicle', 'free') |
    | rho_replans | int | – | re-solves inside the decision (planner ``cfg.recheck``) |
    | rho_replan_status | tuple of str | – | their statuses |
    | rho_detour_m | float | m | how far the RHO's static detour moved the lateral target (0: not moved) |
    """

    raw: np.ndarray
    a_tilde: np.ndarray
    a: np.ndarray
    lam: float
    eta: float
    n: int
    a_mix: np.ndarray
    d_closest: float
    rho_status: str
    rho_fallback: bool
    rho_solve_ms: float
    basic_ms: float
    context: str
    rho_replans: int
    rho_replan_status: tuple[str, ...]
    rho_detour_m: float


@dataclass(frozen=True)
class WrapperConfig:
    """The actor approximator's settings. κ, σ and the η range have no defaults here: they are the
    discretisation's (:mod:`selfevo_lite.discretise`), which :func:`selfevo_lite.agents.wrapper_config`
    passes in.

    | field | unit | meaning |
    |---|---|---|
    | mode | – | 'proposed', 'rl_rho' or 'bc_rho' (see the module docstring) |
    | eta_min, eta_max | – | η range of the SAC's η output |
    | kappa, sigma | – | n = ⌊κη + σ⌋ (paper eq. IV.D) |
    | eta_fixed | – | η used by ``bc_rho`` (and by the others when not None: η then is not learned) |
    | n_max | – | upper clamp on n (layers) |
    | v_max | m/s | v_f range [0, v_max] of the additional policy a; ã and a_mix are clipped to it |
    | lateral_span | – | the span of a's d_f and of the η grid: 'lane_centres' (outer lane centres, discretise's default) or 'edges' (road edges l_min..l_max, the paper's literal choice) |
    """

    mode: str
    eta_min: float
    eta_max: float
    kappa: float
    sigma: float
    eta_fixed: float | None = None
    n_max: int = 64
    v_max: float = 20.0
    lateral_span: str = "lane_centres"

    def __post_init__(self) -> None:
        check(self.mode in MODES, "WrapperConfig", "mode", self.mode, f"one of {MODES}")
        for name in ("eta_min", "eta_max", "kappa", "sigma", "v_max"):
            check(finite(getattr(self, name)), "WrapperConfig", name, getattr(self, name), "a finite number")
        check(self.eta_max > self.eta_min, "WrapperConfig", "eta_max", self.eta_max, f"> eta_min = {self.eta_min}")
        check(self.v_max > 0, "WrapperConfig", "v_max", self.v_max, "> 0 m/s")
        check(isinstance(self.n_max, int) and self.n_max >= 1, "WrapperConfig", "n_max", self.n_max, "an int >= 1")
        check(self.lateral_span in ("lane_centres", "edges"), "WrapperConfig", "lateral_span", self.lateral_span,
              "'lane_centres' or 'edges'")
        if self.eta_fixed is not None:
            check(finite(self.eta_fixed), "WrapperConfig", "eta_fixed", self.eta_fixed, "a finite number or None")
        if self.mode == "bc_rho":
            check(self.eta_fixed is not None, "WrapperConfig", "eta_fixed", self.eta_fixed,
                  "a number for mode 'bc_rho' (its η is fixed)")


class MixedPolicyWrapper(gym.Wrapper):
    """The actor approximator as SAC's environment: basic model + mixing + η grid + RHO + env.

    One ``step(raw)`` is one decision:

    1. ``a, λ, η = map_action(raw)``; ã = basic_model.predict(s) (frozen; never trained here);
    2. ``a_mix = mix(ã, a, λ)`` (paper IV.C), v_f clipped to [0, v_max];
    3. ``n = layer_count(η, κ, σ)``, ``δf_closest = snap_lateral(d_f, lo, hi, n)`` (IV.D) on the grid
       span (lo, hi) = ``grid_span(scene, cfg.lateral_span)`` (the outer lane centres by default);
    4. ``plan = planner.solve(scene, v_f, δf_closest)`` (V); the first ``decision_steps`` rows of
       ``plan.controls`` go to ``env.unwrapped.step_controls`` (the RHO never raises: on failure it
       returns its fallback).

    ``info`` carries, besides the env's own keys, the decision's :class:`Decision` under
    ``info[DECISION_KEY]`` (ã, a, λ, η, n, a_mix, δf_closest, the RHO's status and timing, ...).

    With the planner's ``cfg.recheck`` on, step 4 is closed loop: before each later sim step of the
    decision, ``planner.plan_still_safe(scene, rest of the plan)`` checks the plan against the scene of
    that moment, and a plan that no longer keeps the clearances is replaced by a new solve for the same
    [v_f, δf_closest] (``env.unwrapped.step_control_fn``). ``rho_status`` stays the decision's first solve.

    Args:
        env: the chapter-1 env (a ``MixedTrafficEnv`` or a wrapper of it); its ``unwrapped`` must have
            ``scene()``, ``step_controls(controls)`` and ``config['decision_steps']``.
        cfg: :class:`WrapperConfig`.
        basic_model: object with ``predict(obs (259,)) -> [v_f, d_f]``; required except for ``rl_rho``.
        planner: object with ``solve(scene, v_f, d_f) -> PlanResult``.
        layer_count: ``(eta, kappa, sigma) -> n``.
        snap_lateral: ``(d_f, l_min, l_max, n) -> δf_closest``.
        grid_span: ``(scene, span) -> (lo, hi)``, the span of the η grid.
    """

    def __init__(
        self,
        env: gym.Env,
        cfg: WrapperConfig,
        basic_model: BasicModelLike | None,
        planner: PlannerLike,
        layer_count: Callable[[float, float, float], int],
        snap_lateral: Callable[[float, float, float, int], float],
        grid_span: Callable[[Any, str], tuple[float, float]],
    ) -> None:
        super().__init__(env)
        if cfg.mode != "rl_rho" and basic_model is None:
            raise ValueError(f"MixedPolicyWrapper: mode {cfg.mode!r} needs a basic_model (got None)")
        self.cfg = cfg
        self.basic_model = basic_model
        self.planner = planner
        self._layer_count = layer_count
        self._snap = snap_lateral
        self._span = grid_span
        self.action_space = gym.spaces.Box(-1.0, 1.0, (3 if cfg.mode == "rl_rho" else 4,), dtype=np.float32)
        self._obs: np.ndarray | None = None
        self.decision_steps = int(self.env.unwrapped.config.get("decision_steps", 1))

    # -- helpers ---------------------------------------------------------------------------------
    def action_map(self, scene: Any) -> ActionMap:
        """The :class:`ActionMap` for the current scene (d_f spans the grid span of the road)."""
        lo, hi = self._span(scene, self.cfg.lateral_span)
        return ActionMap(v_max=self.cfg.v_max, d_lo=lo, d_hi=hi, eta_min=self.cfg.eta_min, eta_max=self.cfg.eta_max)

    def basic_action(self, obs: np.ndarray) -> tuple[np.ndarray, float]:
        """ã = basic_model.predict(obs) (float64 (2,)) and the inference time (ms)."""
        t0 = time.perf_counter()
        a_tilde = np.asarray(self.basic_model.predict(np.asarray(obs, dtype=np.float32)), dtype=float).reshape(-1)[:2]
        return a_tilde, (time.perf_counter() - t0) * 1e3

    # -- gym API -----------------------------------------------------------------------------------
    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.planner.reset()  # forget the previous episode's plan (warm start, fallback)
        self._obs = obs
        return obs, info

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("MixedPolicyWrapper.step called before reset()")
        scene = self.env.unwrapped.scene()
        amap = self.action_map(scene)
        mode = self.cfg.mode
        a, lam, eta = map_action(action if mode != "bc_rho" else np.zeros(4), amap, mode)
        if self.cfg.eta_fixed is not None:
            eta = float(self.cfg.eta_fixed)
        if self.basic_model is not None and mode != "rl_rho":
            a_tilde, basic_ms = self.basic_action(self._obs)
        else:  # rl_rho: no basic model, λ ≡ 1 makes ã irrelevant
            a_tilde, basic_ms = np.full(2, np.nan), 0.0
        # a_mix = ã(1 − λ) + aλ   (paper IV.C); λ ≡ 1 needs no ã
        a_mix = a.copy() if lam == 1.0 else np.asarray(mix(a_tilde, a, lam), dtype=float)
        a_mix[0] = float(np.clip(a_mix[0], 0.0, self.cfg.v_max))
        # n = ⌊κη + σ⌋ ; P_i = l_min + iΔx ; δf_closest = argmin |P_i − d_f|   (paper IV.D)
        n = int(min(max(int(self._layer_count(eta, self.cfg.kappa, self.cfg.sigma)), 1), self.cfg.n_max))
        d_closest = float(self._snap(float(a_mix[1]), amap.d_lo, amap.d_hi, n))
        plan = self.planner.solve(scene, float(a_mix[0]), d_closest)
        replans, statuses = 0, []
        if self.planner.cfg.recheck and self.decision_steps > 1:
            # closed loop inside the decision: before each later sim step the rest of the plan is checked
            # against the scene of that moment; if it no longer keeps the clearances, re-solve (same target)
            cur = {"plan": plan, "row": 0}

            def control(i: int, sc: Any) -> np.ndarray:
                nonlocal replans
                if i > 0:
                    rest = np.asarray(cur["plan"].controls, dtype=float)[cur["row"]:]
                    if not self.planner.plan_still_safe(sc, rest):
                        cur["plan"], cur["row"] = self.planner.solve(sc, float(a_mix[0]), d_closest), 0
                        replans += 1
                        statuses.append(str(cur["plan"].status))
                u = np.asarray(cur["plan"].controls, dtype=float)[cur["row"]]
                cur["row"] += 1
                return u

            obs, reward, terminated, truncated, info = self.env.unwrapped.step_control_fn(control, self.decision_steps)
        else:
            controls = np.asarray(plan.controls, dtype=float)[: self.decision_steps]
            obs, reward, terminated, truncated, info = self.env.unwrapped.step_controls(controls)
        self._obs = obs
        info = dict(info)
        info[DECISION_KEY] = Decision(
            raw=np.asarray(action, dtype=float).copy(), a_tilde=a_tilde, a=a, lam=float(lam), eta=float(eta), n=n,
            a_mix=a_mix, d_closest=d_closest, rho_status=str(plan.status), rho_fallback=bool(plan.fallback),
            rho_solve_ms=float(plan.solve_time_ms), basic_ms=basic_ms, context=scene_context(scene),
            rho_replans=replans, rho_replan_status=tuple(statuses), rho_detour_m=float(plan.detour_m),
        )
        return obs, float(reward), bool(terminated), bool(truncated), info
