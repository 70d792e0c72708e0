"""TrainConfig, its YAML files, the book's seeds."""

from __future__ import annotations

import json

import pytest
import yaml

from selfevo_lite import agents, paths
from selfevo_lite.config import asdict
from selfevo_lite.evaluation import evaluate
from selfevo_lite.train_config import CONFIG_DIR, EVAL_SEED_LIMIT, TrainConfig, load_train_config, train_episode_seed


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


@pytest.mark.parametrize("method", agents.LEARNED)
def test_yaml_holds_only_what_differs_and_reruns_train_the_shipped_runs(method):
    """TrainConfig's defaults are the single source: each YAML sets only fields that differ from them, and
    the loaded config equals the one every shipped run of the method recorded (a rerun trains the same)."""
    vals = yaml.safe_load((CONFIG_DIR / f"{method}.yaml").read_text()) or {}
    defaults = asdict(TrainConfig(method=method))
    assert all(defaults[k] != v for k, v in vals.items()), vals
    cfg = asdict(load_train_config(method))
    runs = sorted((paths.RUNS / method).glob("*/run.json"))
    assert runs, f"no shipped {method} run"
    for run in runs:
        assert json.loads(run.read_text())["config"] == cfg, run
