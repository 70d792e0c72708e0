"""TrainConfig, its YAML files, the book's seeds."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _fakes_ch03 import FakeBasicModel, FakePlanner  # noqa: E402
from _fakes_ch06 import ENV, actor_params, fake_factory, tiny_cfg  # noqa: E402

from selfevo_lite import agents  # noqa: E402
from selfevo_lite.evaluation import evaluate  # noqa: E402
from selfevo_lite.train_config import EVAL_SEED_LIMIT, load_train_config, train_episode_seed  # noqa: E402


def test_config_validation_names_the_field(tmp_path):
    with pytest.raises(ValueError, match="gamma"):
        load_train_config("proposed", gamma=1.5)
    with pytest.raises(ValueError, match="unknown config key"):
        load_train_config("proposed", gammma=0.9)
    with pytest.raises(ValueError, match="method"):
        load_train_config("rule")
    bad = tmp_path / "bad.yaml"
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="bad.yaml"):
        load_train_config("rl", bad)
    with pytest.raises(ValueError, match="eval_seed"):
        load_train_config("rl", eval_seed=EVAL_SEED_LIMIT)


def test_train_and_eval_seeds_are_disjoint():
    cfg = load_train_config("proposed")
    evals = set(range(cfg.eval_seed, cfg.eval_seed + cfg.eval_episodes)) | set(range(1000, 1100))
    trains = {train_episode_seed(s, i) for s in range(3) for i in range(5000)}
    assert not evals & trains
    with pytest.raises(ValueError, match="seed"):
        evaluate("rule", 1, seed=EVAL_SEED_LIMIT)
