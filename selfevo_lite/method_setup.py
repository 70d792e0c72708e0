"""How one method is driven: the one typed answer that evaluation, training and episode recording build.

A :class:`MethodSetup` holds what an episode of a method needs besides its agent: the env config, the
wrapper config, the RHO (or none) and the basic model, resolved once from a policy's JSON and the command's
changes (:meth:`MethodSetup.of_policy`) or from a training config (:meth:`MethodSetup.of_train_config`). Its
:meth:`~MethodSetup.make_env` builds the env (:func:`selfevo_lite.agents.make_env`, the only place the
wrapper is wired) and :meth:`~MethodSetup.record` is what a result JSON stores of it, so the RHO a run
drives with is the RHO it records.

| name | returns |
|---|---|
| :class:`MethodSetup` | method, env config, wrapper config, RHO, basic model, policy path |
| :class:`SetupChanges` | what a command changes in every policy's setup (env, wrapper, variant, RHO, basic model, scenario) |
| :meth:`MethodSetup.of_policy` | the setup of a policy of a method (its JSON and trained RHO) with a command's changes |
| :meth:`MethodSetup.of_policy_file` | the same, read from a ``policy.pt`` path (what a chapter holds) |
| :meth:`MethodSetup.with_rho` | the same setup with another RHO, or with changes on its own (an ablation in a chapter) |
| :meth:`MethodSetup.book` | the book's setup of a method without a policy file (rule, bc_rho), in an env variant |
| :meth:`MethodSetup.of_train_config` | the setup a training run of a :class:`~selfevo_lite.train_config.TrainConfig` drives with |
| :func:`scoring_env_config` | a policy's env config with the paper's reward (what every evaluation scores with) |
| :func:`run_rho` | the RHO an evaluation runs a method with: the policy's own, or changes on the defaults or on it |
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import gymnasium as gym

from selfevo_lite import agents, paths
from selfevo_lite.bc.basic_model import load_basic_model
from selfevo_lite.rho import RHOConfig
from selfevo_lite.sim.env_config import env_variant
from selfevo_lite.train_config import TrainConfig, book_env_config, method_basic_model, method_rho


def run_rho(method: str, trained: RHOConfig | None, changes: dict | None = None,
            on_trained: bool = False) -> RHOConfig | None:
    """The RHO an episode of ``method`` runs with: the policy's own (``trained``; for bc_rho the book's,
    :func:`~selfevo_lite.train_config.method_rho`), or ``changes`` on the defaults, or with ``on_trained``
    on the policy's own. None without an RHO."""
    if method not in agents.WRAPPED:
        return None
    base = method_rho(method, trained)
    if changes is None:
        return base
    return agents.rho_with(base if on_trained else RHOConfig(), changes)


def scoring_env_config(policy_env: dict) -> dict:
    """The env config an evaluation drives a policy in: the policy's own (its scenario, sensors, action
    range), with the paper's reward (``reward: {}``, :class:`selfevo_lite.sim.reward.RewardConfig`'s defaults)
    whatever reward coefficients it was trained with, so that the returns of every evaluation compare.
    A policy trained with a collision penalty of ‑2000, say, is scored with c_c = ‑5 like the others; its
    evaluation records the coefficients it was trained with as ``trained_reward`` per training seed. (An
    env config without a ``reward`` block has the paper's reward already and stays as it is.)"""
    return {**policy_env, "reward": {}} if "reward" in policy_env else dict(policy_env)


@dataclass(frozen=True)
class SetupChanges:
    """What a command changes in the setup of every policy it drives (:meth:`MethodSetup.of_policy`;
    ``evaluate``'s options). Nothing given: each policy as it was trained.

    | field | what |
    |---|---|
    | env | an env config instead of each policy's own (scored with the paper's reward either way) |
    | wrapper | a :class:`~selfevo_lite.mixing.WrapperConfig` override dict instead of each policy's own |
    | variant | the keys of this env variant (:data:`~selfevo_lite.sim.env_config.ENV_VARIANTS`) on top |
    | rho | :class:`~selfevo_lite.rho.RHOConfig` changes: on the defaults, or with ``rho_on_trained`` on each policy's own RHO |
    | rho_on_trained | see ``rho`` |
    | basic_model | the checkpoint bc_rho and proposed drive with, instead of a policy's own (by its sha256) or the book's |
    | scenario | run every episode on this chapter-7 scenario (a key of :data:`~selfevo_lite.sim.scenarios.SCENARIOS` or a function seed → config) |
    """

    env: dict | None = None
    wrapper: dict | None = None
    variant: str | None = None
    rho: dict | None = None
    rho_on_trained: bool = False
    basic_model: str | Path | None = None
    scenario: Any = None


@dataclass(frozen=True, eq=False)
class MethodSetup:
    """How one method is driven.

    | field | what |
    |---|---|
    | method | one of :data:`selfevo_lite.agents.METHODS` |
    | env | the env config (keys of :class:`~selfevo_lite.sim.env_config.EnvConfig`) |
    | wrapper | :class:`~selfevo_lite.mixing.WrapperConfig` overrides (chapter 3; unused by rl and rule) |
    | rho | the :class:`~selfevo_lite.rho.RHOConfig` of its RHO; None for methods without one |
    | basic_model | the frozen basic model (an object), or the path of its checkpoint (loaded by each
      :meth:`make_env`), or None: the shipped default for the methods that mix with one |
    | policy | the ``policy.pt`` it drives, or None |
    """

    method: str
    env: dict
    wrapper: dict
    rho: RHOConfig | None
    basic_model: Any = None
    policy: Path | None = None

    @classmethod
    def of_policy(cls, method: str, meta: dict, trained: RHOConfig | None, changes: SetupChanges | None = None, *,
                  policy: Path | None = None, resolve_basic_model: bool = True) -> "MethodSetup":
        """The setup of a policy of ``method`` whose JSON is ``meta`` and that was trained with the RHO
        ``trained`` (``{}`` and None for methods without a policy file), with ``changes``: its own env config
        scored with the paper's reward (:func:`scoring_env_config`) unless ``changes.env`` is given, with the
        keys of ``changes.variant`` on top; its own wrapper config unless ``changes.wrapper`` is given; the
        RHO of :func:`run_rho`; the basic model of :func:`~selfevo_lite.train_config.method_basic_model`
        (``changes.basic_model``: a checkpoint instead), left unresolved with ``resolve_basic_model=False``
        (for an env that exists already)."""
        c = changes or SetupChanges()
        e_cfg = c.env if c.env is not None else scoring_env_config(meta.get("env", book_env_config()))
        if c.variant is not None:
            e_cfg = {**e_cfg, **env_variant(c.variant)}
        bm = method_basic_model(method, meta, c.basic_model) if resolve_basic_model else None
        return cls(method, e_cfg, c.wrapper if c.wrapper is not None else meta.get("wrapper", {}),
                   run_rho(method, trained, c.rho, c.rho_on_trained), bm, policy)

    @classmethod
    def of_policy_file(cls, method: str, path: str | Path, changes: SetupChanges | None = None) -> "MethodSetup":
        """:meth:`of_policy` of the ``policy.pt`` at ``path`` (its JSON beside it, and the RHO it records)."""
        policy, trained = agents.load_policy(path)
        return cls.of_policy(method, policy.meta, trained, changes, policy=Path(path))

    def with_rho(self, rho: RHOConfig | None = None, **changes: Any) -> "MethodSetup":
        """This setup driving with ``rho`` instead of its own RHO, with ``changes`` (:class:`RHOConfig`
        fields) on top: ``setup.with_rho(static_detour=False)`` changes one field of the RHO it has. A
        method without an RHO keeps none and refuses another one."""
        if self.rho is None and (rho is not None or changes):
            raise ValueError(f"{self.method} drives without an RHO: no RHO to swap or change")
        base = rho if rho is not None else self.rho
        return replace(self, rho=agents.rho_with(base, changes) if changes else base)

    @classmethod
    def book(cls, method: str, variant: str | None = None) -> "MethodSetup":
        """The book's setup of a method without a policy file (rule, bc_rho; the learned methods' setups
        come with their policies, :meth:`of_policy`): the book's env (``variant``'s keys on top), the
        method's RHO and basic model."""
        return cls.of_policy(agents.check_method(method), {}, None, SetupChanges(variant=variant))

    @classmethod
    def of_train_config(cls, cfg: TrainConfig) -> "MethodSetup":
        """The setup a training run of ``cfg`` drives with: its env and wrapper blocks, its RHO (``cfg.rho``
        on the defaults) and, for the proposed method, its basic model's checkpoint (loaded with each env,
        as a run builds its training and its evaluation env)."""
        bm = paths.ROOT / cfg.basic_model if cfg.basic_model and cfg.method == "proposed" else None
        return cls(cfg.method, dict(cfg.env), dict(cfg.wrapper), agents.rho_config(cfg.method, cfg.rho), bm)

    def make_env(self, scenario: Any = None, seed: int = 0, planner: Any = None, record: bool = True) -> gym.Env:
        """The env this method acts in (:func:`selfevo_lite.agents.make_env`): the mixed-traffic env, or the
        chapter-7 ``scenario`` reset once with ``seed``; ``planner``: an RHO instead of one of :attr:`rho`."""
        bm = load_basic_model(self.basic_model) if isinstance(self.basic_model, (str, Path)) else self.basic_model
        return agents.make_env(self.method, self.env, self.wrapper, basic_model=bm, planner=planner, rho=self.rho,
                               scenario=scenario, seed=seed, record=record)

    def record(self) -> dict:
        """What a result JSON stores of this setup: method, env, wrapper, the full RHOConfig (or None), the
        basic model's sha256 where it is loaded, the policy path."""
        sha = getattr(self.basic_model, "weights_sha256", None)
        return {"method": self.method, "env": dict(self.env), "wrapper": dict(self.wrapper),
                "rho": agents.rho_record(self.rho), "basic_model_sha256": sha,
                "policy": str(self.policy) if self.policy is not None else None}
