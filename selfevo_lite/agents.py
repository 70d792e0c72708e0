"""The five methods of the paper's comparison (section VI.A) behind one interface.

| method | environment the agent acts in | action | learning |
|---|---|---|---|
| ``rl`` | the chapter-1 env directly | [accel, steer] ∈ [-1, 1]² (env's action space) | SAC |
| ``rule`` | the chapter-1 env directly | IDM + MOBIL (:class:`selfevo_lite.sim.rule_driver.RuleDriver`) | none |
| ``bc_rho`` | :class:`~selfevo_lite.mixing.MixedPolicyWrapper`, λ ≡ 0, fixed η | ignored (ã only) | none |
| ``rl_rho`` | the wrapper, no basic model, λ ≡ 1 | [v_f, d_f, η] ∈ [-1, 1]³ | SAC |
| ``proposed`` | the wrapper, everything on | [v_f, d_f, λ, η] ∈ [-1, 1]⁴ | SAC |

All five share the env's ``decision_steps`` (one decision = ``decision_steps`` × 0.1 s of simulation,
identical for every method), so their returns, which the env accumulates per decision, are comparable.

* :func:`make_env` builds the env a method acts in, on the mixed-traffic road or on a chapter-7 scenario
  (``scenario=``): the one place the wrapper is wired;
* :func:`load_policy` loads a shipped policy with the :class:`~selfevo_lite.rho.RHOConfig` it was trained
  with (the RHO is part of the environment's dynamics, so a policy always travels with its own);
* :func:`make_agent` returns an object with ``act(obs, env) -> action`` (learned methods take a
  policy: an :class:`ExportedPolicy` or an SB3 model);
* :class:`ExportedPolicy` is the SAC actor as a plain ``torch.nn.Module`` (``state_dict`` + JSON, loaded
  with ``torch.load(weights_only=True)``), so shipped policies survive SB3 version changes;
* :func:`init_actor_towards` starts the proposed method's actor at λ ≈ λ₀ (≈ 0: the basic model) and
  η = the bc_rho η — our choice, the paper does not say how the actor is initialised.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from selfevo_lite import discretise, manifest, paths
from selfevo_lite.bc.basic_model import load_basic_model, model_with_sha256
from selfevo_lite.config import UserError, asdict, from_dict
from selfevo_lite.mixing import ActionMap, MixedPolicyWrapper, WrapperConfig, unmap_action
from selfevo_lite.rho import RecedingHorizonOptimizer, RHOConfig, rho_from_record
from selfevo_lite.sim.env import MixedTrafficEnv
from selfevo_lite.sim.rule_driver import RuleDriver, RuleDriverConfig
from selfevo_lite.sim.scenarios import ScenarioEnv

METHODS = ("rl", "rule", "bc_rho", "rl_rho", "proposed")
LEARNED = ("rl", "rl_rho", "proposed")
WRAPPED = ("bc_rho", "rl_rho", "proposed")
LABELS = {"rl": "RL", "rule": "Rule based", "bc_rho": "BC+RHO", "rl_rho": "RL+RHO", "proposed": "Proposed"}


def check_method(method: str, allowed: tuple[str, ...] = METHODS) -> str:
    """``method`` itself; :class:`~selfevo_lite.config.UserError` unless it is one of ``allowed``."""
    if method not in allowed:
        raise UserError(f"method = {method!r}: expected one of {list(allowed)}")
    return method


# --------------------------------------------------------------------------------------------------
# environments
# --------------------------------------------------------------------------------------------------
def base_env(env_config: dict | None = None) -> gym.Env:
    """The chapter-1 env (``MixedTrafficEnv``), no gymnasium wrappers, ``render_mode='rgb_array'``."""
    return MixedTrafficEnv(dict(env_config or {}))


def wrapper_config(method: str, overrides: dict | None = None, v_max: float | None = None) -> WrapperConfig:
    """The :class:`WrapperConfig` of a wrapped method: discretise's κ, σ, η range and grid span
    (bc_rho: also its fixed η, ``discretise.ETA_DEFAULT``), the env's ``v_max``, then ``overrides``."""
    check_method(method, WRAPPED)
    vals: dict[str, Any] = {"kappa": discretise.KAPPA, "sigma": discretise.SIGMA, "eta_min": discretise.ETA_MIN,
                            "eta_max": discretise.ETA_MAX, "lateral_span": discretise.DEFAULT_SPAN}
    if method == "bc_rho":
        vals["eta_fixed"] = discretise.ETA_DEFAULT
    if v_max is not None:
        vals["v_max"] = float(v_max)
    vals.update(dict(overrides or {}))
    vals["mode"] = method
    return from_dict(WrapperConfig, vals)


def make_env(method: str, env_config: dict | None = None, wrapper: dict | None = None,
             basic_model: Any = None, planner: Any = None, rho: RHOConfig | None = None,
             scenario: Any = None, seed: int = 0, record: bool = True) -> gym.Env:
    """The env ``method`` acts in (see the module table): the only place the wrapper is wired.

    Args:
        method: one of :data:`METHODS`.
        env_config: chapter-1 env config overrides (``decision_steps`` etc.); with ``scenario`` they are
            applied *under* the scenario (``base_config`` of :class:`~selfevo_lite.sim.scenarios.ScenarioEnv`):
            they count wherever the scenario does not set the key, its placements always win.
        wrapper: :class:`WrapperConfig` overrides for the wrapped methods.
        basic_model: a frozen basic model (default: the shipped one, :func:`load_basic_model`).
        planner: an RHO (default: ``RecedingHorizonOptimizer(rho)``).
        rho: the :class:`~selfevo_lite.rho.RHOConfig` of the default planner (default: ``RHOConfig()``;
            a policy's own comes from :func:`load_policy`).
        scenario: None → the mixed-traffic env; a key of :data:`~selfevo_lite.sim.scenarios.SCENARIOS` or a
            function ``seed -> config`` → that chapter-7 scenario (reset once with ``seed``; every later
            ``reset(seed=s)`` re-derives the scenario from s).
        seed, record: the scenario's construction seed; keep per-step frames and events.

    Raises:
        ValueError: unknown method or scenario.
    """
    check_method(method)
    if scenario is None:
        env = base_env(env_config)
    else:
        env = ScenarioEnv(scenario=scenario, record=record, base_config=dict(env_config or {}))
        env.reset(seed=int(seed))
    if method in ("rl", "rule"):
        return env
    cfg = wrapper_config(method, wrapper, v_max=float(env.unwrapped.env_cfg.v_max_mps))
    if method != "rl_rho" and basic_model is None:
        basic_model = load_basic_model()
    if planner is None:
        planner = RecedingHorizonOptimizer(rho if rho is not None else RHOConfig())
    return MixedPolicyWrapper(env, cfg, basic_model if method != "rl_rho" else None, planner,
                              discretise.layer_count, discretise.snap_lateral, discretise.grid_span)


def rho_config(method: str, overrides: dict | None = None) -> RHOConfig | None:
    """The :class:`~selfevo_lite.rho.RHOConfig` a wrapped method runs with (``overrides`` on the
    defaults); None for methods without an RHO."""
    if method not in WRAPPED:
        return None
    return from_dict(RHOConfig, dict(overrides or {}))


def rho_record(cfg: RHOConfig | None) -> dict | None:
    """An RHOConfig as the JSON dict stored with checkpoints, policies and evaluations (None stays None)."""
    return None if cfg is None else json.loads(json.dumps(asdict(cfg)))


# --------------------------------------------------------------------------------------------------
# the SAC actor as plain torch
# --------------------------------------------------------------------------------------------------
class ExportedPolicy(nn.Module):
    """SB3's SAC actor, rebuilt in plain torch: obs (259,) → latent MLP → μ, log σ; action = tanh(μ).

    The parameter names equal SB3's ``policy.actor`` (``latent_pi.*``, ``mu.*``, ``log_std.*``), so
    ``load_state_dict(sac.policy.actor.state_dict())`` works; the deterministic action equals
    ``sac.predict(obs, deterministic=True)`` for a Box(-1, 1) action space.
    """

    def __init__(self, obs_dim: int, act_dim: int, net_arch: list[int] | tuple[int, ...] = (256, 256),
                 activation: str = "relu") -> None:
        super().__init__()
        acts = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}
        if activation not in acts:
            raise ValueError(f"ExportedPolicy.activation = {activation!r}: expected one of {sorted(acts)}")
        layers: list[nn.Module] = []
        w = obs_dim
        for h in net_arch:
            layers += [nn.Linear(w, int(h)), acts[activation]()]
            w = int(h)
        self.latent_pi = nn.Sequential(*layers)
        self.mu = nn.Linear(w, act_dim)
        self.log_std = nn.Linear(w, act_dim)
        self.meta = {"obs_dim": int(obs_dim), "act_dim": int(act_dim), "net_arch": [int(h) for h in net_arch],
                     "activation": activation}

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """obs (B, obs_dim) → deterministic action tanh(μ) (B, act_dim) in [-1, 1]."""
        return torch.tanh(self.mu(self.latent_pi(obs)))

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action for obs (obs_dim,) → (act_dim,) float32, or a batch (B, obs_dim)."""
        o = np.asarray(obs, dtype=np.float32)
        with torch.inference_mode():
            out = self.forward(torch.from_numpy(o.reshape(-1, self.meta["obs_dim"]))).numpy()
        return out[0] if o.ndim == 1 else out

    @classmethod
    def from_sb3(cls, model: Any) -> "ExportedPolicy":
        """Copy the actor of an SB3 SAC model."""
        actor = model.policy.actor
        arch = [m.out_features for m in actor.latent_pi if isinstance(m, nn.Linear)]
        act_name = {nn.ReLU: "relu", nn.Tanh: "tanh", nn.ELU: "elu"}[type(
            next(m for m in actor.latent_pi if not isinstance(m, nn.Linear)))] if len(actor.latent_pi) > 1 else "relu"
        with torch.random.fork_rng(devices=[]):  # building layers draws random weights: keep training's RNG intact
            pol = cls(int(np.prod(model.observation_space.shape)), int(np.prod(model.action_space.shape)), arch, act_name)
        pol.load_state_dict({k: v.detach().cpu().clone() for k, v in actor.state_dict().items()}, strict=True)
        pol.eval()
        return pol

    def save(self, path: str | Path, extra: dict | None = None) -> Path:
        """Write ``path`` (.pt, state_dict) and ``path.with_suffix('.json')`` (architecture, sha256, extra)."""
        path = Path(path)
        with manifest.atomic_path(path) as tmp:
            torch.save(self.state_dict(), tmp)
        meta = dict(self.meta)
        meta["weights_sha256"] = manifest.sha256_of(path)
        meta.update(extra or {})
        manifest.dump_json(meta, path.with_suffix(".json"))
        return path

    @classmethod
    def load(cls, path: str | Path) -> "ExportedPolicy":
        """Load a policy written by :meth:`save`.

        Raises:
            UserError: the file or its JSON is missing, unreadable, or they do not match (named).
        """
        path = Path(path)
        js = path.with_suffix(".json")
        if not path.is_file() or not js.is_file():
            raise UserError(f"{path}: policy file or its JSON {js.name} not found; expected a policy.pt state_dict "
                            "beside its JSON (train one with 'python -m selfevo_lite train --method ...')")
        try:
            meta = json.loads(js.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise UserError(f"{js}: unreadable policy JSON ({exc}); expected the JSON of ExportedPolicy.save") from None
        if not isinstance(meta, dict):
            raise UserError(f"{js}: expected a JSON object (the JSON of ExportedPolicy.save), got {type(meta).__name__}")
        if meta.get("weights_sha256") and meta["weights_sha256"] != manifest.sha256_of(path):
            raise UserError(f"{path}: sha256 differs from {js.name}: corrupted or replaced file")
        try:
            with torch.random.fork_rng(devices=[]):
                pol = cls(meta["obs_dim"], meta["act_dim"], meta["net_arch"], meta.get("activation", "relu"))
            pol.load_state_dict(torch.load(path, map_location="cpu", weights_only=True), strict=True)
        except Exception as exc:  # noqa: BLE001 - any damage of the pair is reported with the file's name
            raise UserError(f"{path}: not a state_dict matching {js.name} ({type(exc).__name__}: {exc})") from None
        pol.meta.update({k: v for k, v in meta.items() if k not in pol.meta})
        pol.eval()
        pol.requires_grad_(False)
        return pol


def load_policy(path: str | Path) -> tuple[ExportedPolicy, RHOConfig | None]:
    """A shipped policy and the :class:`~selfevo_lite.rho.RHOConfig` it was trained with.

    The RHO is part of the environment's dynamics for SAC, so a policy is evaluated with its own: the
    ``rho`` block of its JSON, turned into an ``RHOConfig`` here, once. ``None`` for a policy without an
    RHO (``rl``).

    Raises:
        ValueError: the policy or its JSON is missing or damaged, or a wrapped method's JSON has no
            (or a bad) ``rho`` block; the message names the file.
    """
    pol = ExportedPolicy.load(path)
    js = Path(path).with_suffix(".json")
    if "rho" not in pol.meta:
        if pol.meta.get("method") in WRAPPED:
            raise UserError(f"{js}: no 'rho' block; expected the RHOConfig the {pol.meta['method']} policy "
                             "was trained with")
        return pol, None
    try:
        return pol, rho_from_record(pol.meta["rho"])
    except (TypeError, ValueError) as exc:
        raise UserError(f"{js}: bad 'rho' block ({exc})") from None


def rho_with(base: RHOConfig, overrides: dict) -> RHOConfig:
    """``base`` with the fields in ``overrides`` replaced (validated; an unknown key is named)."""
    return from_dict(RHOConfig, {**{f.name: getattr(base, f.name) for f in dataclasses.fields(base)},
                                 **dict(overrides)})


def init_actor_towards(model: Any, raw0: np.ndarray, dims: list[int], weight_scale: float = 0.01) -> None:
    """Start the SAC actor's deterministic output near ``raw0`` on ``dims``.

    For each dimension j in ``dims``: the μ layer's row j is scaled by ``weight_scale`` and its bias set
    to atanh(raw0[j]), so tanh(μ_j(s)) ≈ raw0[j] for every state. Used by ``proposed`` to begin at
    λ ≈ λ₀ (the basic model) with η = the bc_rho η. The policy's σ is left alone: SAC explores as usual.
    """
    mu = model.policy.actor.mu
    with torch.no_grad():
        for j in dims:
            r = float(np.clip(raw0[j], -0.995, 0.995))
            mu.weight[j].mul_(weight_scale)
            mu.bias[j] = math.atanh(r)


def proposed_init_raw(wcfg: WrapperConfig, lam0: float, eta0: float) -> np.ndarray:
    """The raw action giving λ = lam0 and η = eta0 (its v_f and d_f entries are placeholders: only the λ and
    η entries are used, and they do not depend on the d_f span)."""
    amap = ActionMap(v_max=wcfg.v_max, d_lo=0.0, d_hi=1.0, eta_min=wcfg.eta_min, eta_max=wcfg.eta_max)
    return unmap_action([0.0, 0.5], lam0, eta0, amap, "proposed")


# --------------------------------------------------------------------------------------------------
# agents
# --------------------------------------------------------------------------------------------------
class Agent(Protocol):
    """What :func:`selfevo_lite.study.evaluation.run_episode` drives: ``reset()`` at each episode start, then
    ``act(obs (259,), env) -> action`` once per decision."""

    def reset(self) -> None: ...

    def act(self, obs: np.ndarray, env: gym.Env) -> np.ndarray: ...


class RuleAgent:
    """The ``rule`` baseline: IDM + MOBIL from chapter 1, acting on the scene view (``config``: another
    :class:`~selfevo_lite.sim.rule_driver.RuleDriverConfig`, e.g. a lower target speed; default the baseline's)."""

    name = "rule"

    def __init__(self, config: RuleDriverConfig | None = None) -> None:
        self.driver = RuleDriver(config)

    def reset(self) -> None:
        """Forget the previous episode (target lane, lane-change cooldown)."""
        self.driver.reset()

    def act(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return np.asarray(self.driver.act(env.unwrapped.scene()), dtype=np.float32)


class BCRhoAgent:
    """The ``bc_rho`` baseline: the wrapper ignores the action (λ ≡ 0, fixed η); this sends zeros."""

    name = "bc_rho"

    def reset(self) -> None:
        """Nothing to forget: the wrapper holds the basic model and the RHO."""

    def act(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return np.zeros(env.action_space.shape, dtype=np.float32)


class PolicyAgent:
    """A learned method acting with a deterministic policy (an :class:`ExportedPolicy` or an SB3 model)."""

    def __init__(self, name: str, policy: Any) -> None:
        self.name = name
        self.policy = policy

    def reset(self) -> None:
        """Nothing to forget: the policy is a function of the observation."""

    def act(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        if isinstance(self.policy, ExportedPolicy):
            return self.policy.act(obs)
        action, _ = self.policy.predict(obs, deterministic=True)
        return np.asarray(action, dtype=np.float32)


def default_policy_path(method: str, train_seed: int) -> Path:
    """Where the shipped final policy of a training run lives: data/runs/<method>/<seed>/policy.pt."""
    return paths.RUNS / method / str(int(train_seed)) / "policy.pt"


def policy_basic_model(method: str, meta: dict, path: str | Path | None = None) -> Any:
    """The frozen basic model a ``method`` episode drives with (None for methods without one).

    ``path``: this checkpoint (``evaluate --basic-model``); else the one a proposed policy's JSON names by
    ``basic_model_sha256`` (found among the shipped models); else the default transformer
    (``basic_model.DEFAULT_PATHS``). The book's BC+RHO drives with another one, which
    :func:`selfevo_lite.train_config.method_basic_model` (the function evaluation and episode recording call)
    passes as ``path``.

    Raises:
        UserError: ``path`` is not the model the policy was trained with, or no shipped model has its sha256.
    """
    if method not in ("bc_rho", "proposed"):
        return None
    want = meta.get("basic_model_sha256") if method == "proposed" else None
    if path is None and want:
        path = model_with_sha256(want)
    model = load_basic_model(path)
    if want and model.weights_sha256 != want:
        raise UserError(f"{path}: the policy was trained with the basic model of sha256 {want[:12]}…, this one "
                        f"is {model.weights_sha256[:12]}…; drop --basic-model to use the policy's own")
    return model


def make_agent(method: str, policy: Any = None) -> Any:
    """An agent with ``act(obs, env)``; ``policy`` is a path, an ExportedPolicy or an SB3 model."""
    check_method(method)
    if method == "rule":
        return RuleAgent()
    if method == "bc_rho":
        return BCRhoAgent()
    if policy is None:
        raise ValueError(f"make_agent: method {method!r} needs a policy (a policy.pt path or a model)")
    if isinstance(policy, (str, Path)):
        policy = ExportedPolicy.load(policy)
    return PolicyAgent(method, policy)
