"""The five methods of the paper's comparison (section VI.A) behind one interface.

| method | environment the agent acts in | action | learning |
|---|---|---|---|
| ``rl`` | the chapter-1 env directly | [accel, steer] ∈ [-1, 1]² (env's action space) | SAC |
| ``rule`` | the chapter-1 env directly | IDM + MOBIL (:class:`selfevo_lite.rule_driver.RuleDriver`) | none |
| ``bc_rho`` | :class:`~selfevo_lite.mixing.MixedPolicyWrapper`, λ ≡ 0, fixed η | ignored (ã only) | none |
| ``rl_rho`` | the wrapper, no basic model, λ ≡ 1 | [v_f, d_f, η] ∈ [-1, 1]³ | SAC |
| ``proposed`` | the wrapper, everything on | [v_f, d_f, λ, η] ∈ [-1, 1]⁴ | SAC |

All five share the env's ``decision_steps`` (one decision = ``decision_steps`` × 0.1 s of simulation,
identical for every method), so their returns, which the env accumulates per decision, are comparable.

* :func:`make_env` builds the env a method acts in;
* :func:`make_agent` returns an object with ``act(obs, env) -> action`` (learned methods take a
  policy: an :class:`ExportedPolicy` or an SB3 model);
* :class:`ExportedPolicy` is the SAC actor as a plain ``torch.nn.Module`` (``state_dict`` + JSON, loaded
  with ``torch.load(weights_only=True)``), so shipped policies survive SB3 version changes;
* :func:`init_actor_towards` starts the proposed method's actor at λ ≈ λ₀ (≈ 0: the basic model) and
  η = the bc_rho η — our choice, the paper does not say how the actor is initialised.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from selfevo_lite import config as C
from selfevo_lite import manifest, paths
from selfevo_lite.mixing import MixedPolicyWrapper, WrapperConfig, unmap_action, ActionMap

METHODS = ("rl", "rule", "bc_rho", "rl_rho", "proposed")
LEARNED = ("rl", "rl_rho", "proposed")
WRAPPED = ("bc_rho", "rl_rho", "proposed")
LABELS = {"rl": "RL", "rule": "Rule based", "bc_rho": "BC+RHO", "rl_rho": "RL+RHO", "proposed": "Proposed"}


def check_method(method: str, allowed: tuple[str, ...] = METHODS) -> str:
    if method not in allowed:
        raise ValueError(f"method = {method!r}: expected one of {list(allowed)}")
    return method


# --------------------------------------------------------------------------------------------------
# environments
# --------------------------------------------------------------------------------------------------
def base_env(env_config: dict | None = None) -> gym.Env:
    """The chapter-1 env (``MixedTrafficEnv``), no gymnasium wrappers, ``render_mode='rgb_array'``."""
    from selfevo_lite.env import MixedTrafficEnv

    return MixedTrafficEnv(dict(env_config or {}))


def discretise_defaults() -> dict[str, float]:
    """κ, σ, η range and the bc_rho η from :mod:`selfevo_lite.discretise`'s documented defaults."""
    from selfevo_lite import discretise as D

    out: dict[str, float] = {}
    for ours, names in {"kappa": ("KAPPA", "kappa"), "sigma": ("SIGMA", "sigma"), "eta_min": ("ETA_MIN", "eta_min"),
                        "eta_max": ("ETA_MAX", "eta_max"), "eta_fixed": ("ETA_DEFAULT", "eta_default", "ETA_FIXED")}.items():
        for n in names:
            if hasattr(D, n):
                out[ours] = float(getattr(D, n))
                break
    dc = getattr(D, "DiscretiseConfig", None)
    if dc is not None and hasattr(dc, "__dataclass_fields__"):
        inst = dc()
        for ours, n in (("kappa", "kappa"), ("sigma", "sigma"), ("eta_min", "eta_min"), ("eta_max", "eta_max"),
                        ("eta_fixed", "eta_default")):
            if hasattr(inst, n) and ours not in out:
                out[ours] = float(getattr(inst, n))
    return out


def wrapper_config(method: str, overrides: dict | None = None, v_max: float | None = None) -> WrapperConfig:
    """The :class:`WrapperConfig` of a wrapped method: discretise's defaults, then ``overrides``."""
    check_method(method, WRAPPED)
    vals: dict[str, Any] = {}
    try:
        vals.update(discretise_defaults())
        from selfevo_lite import discretise as D

        vals["lateral_span"] = D.DEFAULT_SPAN
    except ImportError:
        pass
    if method != "bc_rho":
        vals.pop("eta_fixed", None)  # learned η
    elif "eta_fixed" not in vals:
        vals["eta_fixed"] = 0.5 * (vals.get("eta_min", 0.0) + vals.get("eta_max", 1.0))
    if v_max is not None:
        vals["v_max"] = float(v_max)
    vals.update(dict(overrides or {}))
    vals["mode"] = method
    return C.from_dict(WrapperConfig, vals)


def make_env(method: str, env_config: dict | None = None, wrapper: dict | None = None,
             basic_model: Any = None, planner: Any = None, rho_config: dict | None = None) -> gym.Env:
    """The env ``method`` acts in (see the module table).

    Args:
        method: one of :data:`METHODS`.
        env_config: chapter-1 env config overrides (``decision_steps`` etc.).
        wrapper: :class:`WrapperConfig` overrides for the wrapped methods.
        basic_model: a frozen basic model (default: the shipped one, :func:`load_basic_model`).
        planner: an RHO (default: ``RecedingHorizonOptimizer(rho_config)``).
    """
    check_method(method)
    env = base_env(env_config)
    if method in ("rl", "rule"):
        return env
    from selfevo_lite import discretise, rho

    v_max = float(env.unwrapped.config.get("v_max_mps", 20.0))
    cfg = wrapper_config(method, wrapper, v_max=v_max)
    if method != "rl_rho" and basic_model is None:
        from selfevo_lite.basic_model import load_basic_model

        basic_model = load_basic_model()
    if planner is None:
        planner = _make_planner(rho, rho_config)
    return MixedPolicyWrapper(env, cfg, basic_model if method != "rl_rho" else None, planner,
                              discretise.layer_count, discretise.snap_lateral, discretise.grid_span)


def resolved_rho(method: str, overrides: dict | None = None) -> dict | None:
    """The full RHOConfig a wrapped method runs with (``overrides`` on the defaults) as a JSON dict; None
    for methods without an RHO. Stored with checkpoints and shipped policies, so that evaluation and resumed
    training use the RHO a policy was trained with."""
    if method not in WRAPPED:
        return None
    from selfevo_lite import rho

    return json.loads(json.dumps(C.asdict(C.from_dict(rho.RHOConfig, dict(overrides or {})))))


def policy_rho_config(method: str, meta: dict) -> dict | None:
    """The RHO overrides a policy was trained with, from its JSON (``meta``): its ``rho`` block (empty: the
    defaults). None for methods without an RHO or without a policy."""
    if method not in ("rl_rho", "proposed") or not meta:
        return None
    return dict(meta.get("rho") or {})


def _make_planner(rho_mod: Any, rho_config: dict | None) -> Any:
    cls = rho_mod.RecedingHorizonOptimizer
    cfg_cls = getattr(rho_mod, "RHOConfig", None) or getattr(rho_mod, "RhoConfig", None)
    if cfg_cls is not None:
        return cls(C.from_dict(cfg_cls, rho_config or {}))
    return cls(rho_config or {})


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
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(self.state_dict(), path)
        meta = dict(self.meta)
        meta["weights_sha256"] = manifest.sha256_of(path)
        meta.update(extra or {})
        manifest.dump_json(meta, path.with_suffix(".json"))
        return path

    @classmethod
    def load(cls, path: str | Path) -> "ExportedPolicy":
        """Load a policy written by :meth:`save`; ``ValueError`` naming the file on any mismatch."""
        path = Path(path)
        js = path.with_suffix(".json")
        if not path.exists() or not js.exists():
            raise ValueError(f"{path}: policy file or its JSON {js.name} not found "
                             "(train one with 'python -m selfevo_lite train --method ...')")
        meta = json.loads(js.read_text())
        if meta.get("weights_sha256") and meta["weights_sha256"] != manifest.sha256_of(path):
            raise ValueError(f"{path}: sha256 differs from {js.name}: corrupted or replaced file")
        try:
            with torch.random.fork_rng(devices=[]):
                pol = cls(meta["obs_dim"], meta["act_dim"], meta["net_arch"], meta.get("activation", "relu"))
            pol.load_state_dict(torch.load(path, map_location="cpu", weights_only=True), strict=True)
        except (KeyError, RuntimeError) as exc:
            raise ValueError(f"{path}: state_dict does not match {js.name} ({exc})") from None
        pol.meta.update({k: v for k, v in meta.items() if k not in pol.meta})
        pol.eval()
        pol.requires_grad_(False)
        return pol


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
    """The raw action giving λ = lam0 and η = eta0 (v_f and d_f entries are placeholders)."""
    amap = ActionMap(v_max=wcfg.v_max, eta_min=wcfg.eta_min, eta_max=wcfg.eta_max)
    return unmap_action([0.0, 4.0], lam0, eta0, amap, "proposed")


# --------------------------------------------------------------------------------------------------
# agents
# --------------------------------------------------------------------------------------------------
class RuleAgent:
    """The ``rule`` baseline: IDM + MOBIL from chapter 1, acting on the scene view."""

    name = "rule"

    def __init__(self) -> None:
        from selfevo_lite.rule_driver import RuleDriver

        self.driver = RuleDriver()

    def reset(self) -> None:
        """Forget the previous episode (target lane, lane-change cooldown)."""
        if hasattr(self.driver, "reset"):
            self.driver.reset()

    def act(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return np.asarray(self.driver.act(env.unwrapped.scene()), dtype=np.float32)


class BCRhoAgent:
    """The ``bc_rho`` baseline: the wrapper ignores the action (λ ≡ 0, fixed η); this sends zeros."""

    name = "bc_rho"

    def act(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return np.zeros(env.action_space.shape, dtype=np.float32)


class PolicyAgent:
    """A learned method acting with a deterministic policy (an :class:`ExportedPolicy` or an SB3 model)."""

    def __init__(self, name: str, policy: Any) -> None:
        self.name = name
        self.policy = policy

    def act(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        if isinstance(self.policy, ExportedPolicy):
            return self.policy.act(obs)
        action, _ = self.policy.predict(obs, deterministic=True)
        return np.asarray(action, dtype=np.float32)


def default_policy_path(method: str, train_seed: int) -> Path:
    """Where the shipped final policy of a training run lives: data/runs/<method>/<seed>/policy.pt."""
    return paths.RUNS / method / str(int(train_seed)) / "policy.pt"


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
