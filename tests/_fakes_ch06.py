"""Tiny training configs and a fake-RHO env factory for the chapter-6 plumbing tests."""

from __future__ import annotations

import torch
from _fakes_ch03 import FakeBasicModel, FakePlanner

from selfevo_lite import agents
from selfevo_lite.train_config import load_train_config

torch.set_num_threads(1)
ENV = {"decision_steps": 5, "duration_s": 12.0, "vehicles_count": 4, "pedestrians_count": 1}
TINY = dict(learning_starts=20, batch_size=16, buffer_size=1000, net_arch=(16, 16), eval_every=40,
            eval_episodes=1, checkpoint_every=30, env=ENV)


def fake_factory(cfg):
    """The method's env with the fake basic model and the fake RHO (``rl``: the plain env)."""
    if cfg.method == "rl":
        return agents.make_env("rl", cfg.env)
    return agents.make_env(cfg.method, cfg.env, cfg.wrapper, basic_model=FakeBasicModel(), planner=FakePlanner())


def tiny_cfg(method="proposed", **kw):
    vals = dict(TINY)
    vals.update(kw)
    return load_train_config(method, **vals)


def actor_params(trainer):
    return torch.cat([p.detach().flatten() for p in trainer.model.policy.parameters()])
