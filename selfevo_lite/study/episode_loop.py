"""The one decision loop: an agent drives one episode, and observers read each decision.

Evaluation (:func:`selfevo_lite.study.evaluation.run_episode`: the episode's statistics, its metrics meter, its
trace) and episode recording (:func:`selfevo_lite.study.episode_log.record_episode`: frames, plans, decision rows)
drive through :func:`drive_episode`; what each of them keeps is an :class:`EpisodeObserver` reading the
same per-decision record, :class:`Step`.

| name | what it is |
|---|---|
| :class:`Step` | one decision as every observer reads it: index, action, observation, reward, ends, info, the wrapper's :class:`~selfevo_lite.mixing.Decision` |
| :class:`EpisodeObserver` | the hooks: ``on_reset``, ``before_step``, ``on_step``, ``on_close`` (each a no-op by default) |
| :func:`drive_episode` | reset with a seed, act until the episode ends (or ``max_decisions``); the last :class:`Step` |
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import gymnasium as gym
import numpy as np

from selfevo_lite.mixing import DECISION_KEY, Decision


@dataclass(frozen=True)
class Step:
    """One decision of an episode.

    | field | what |
    |---|---|
    | index | the decision's index in the episode, from 0 |
    | action | what the agent sent to ``env.step`` (its raw action) |
    | obs | the observation after the decision |
    | reward | its reward |
    | terminated, truncated | gymnasium's ends |
    | info | the env's info dict after it |
    | decision | the wrapper's :class:`~selfevo_lite.mixing.Decision` (λ, η, n, ã, a, a_mix, the RHO); None without a wrapper |
    """

    index: int
    action: np.ndarray
    obs: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    info: dict
    decision: Decision | None


class EpisodeObserver:
    """What an observer of :func:`drive_episode` may hook into (every hook a no-op here)."""

    def on_reset(self, env: gym.Env, obs: np.ndarray) -> None:
        """After ``env.reset`` and the agent's reset, before the first decision."""

    def before_step(self, env: gym.Env) -> None:
        """Before each decision's ``env.step``."""

    def on_step(self, env: gym.Env, step: Step) -> None:
        """After each decision."""

    def on_close(self, env: gym.Env) -> None:
        """Once the loop has ended, also when it ended with an exception."""


def drive_episode(env: gym.Env, agent: Any, seed: int, observers: Sequence[EpisodeObserver] = (),
                  max_decisions: int | None = None) -> Step:
    """Reset ``env`` with ``seed`` and the agent (``reset()``, ``act(obs, env)``), then act until the episode
    terminates or is truncated, or after ``max_decisions``; each observer sees every hook in its order.
    Returns the last :class:`Step`."""
    obs, _ = env.reset(seed=int(seed))
    agent.reset()
    try:
        for o in observers:
            o.on_reset(env, obs)
        i = 0
        while True:
            for o in observers:
                o.before_step(env)
            action = agent.act(obs, env)
            obs, r, term, trunc, info = env.step(action)
            step = Step(i, action, obs, float(r), bool(term), bool(trunc), info, info.get(DECISION_KEY))
            for o in observers:
                o.on_step(env, step)
            i += 1
            if term or trunc or (max_decisions is not None and i >= max_decisions):
                return step
    finally:
        for o in observers:
            o.on_close(env)
