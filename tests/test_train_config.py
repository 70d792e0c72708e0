"""TrainConfig, its YAML files, the book's seeds."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import yaml

from selfevo_lite import agents, paths
from selfevo_lite.cli import main
from selfevo_lite.config import asdict
from selfevo_lite.sim.env_config import env_variant
from selfevo_lite.study.evaluation import evaluate
from selfevo_lite.train_config import (CONFIG_DIR, EVAL_SEED_LIMIT, PRESETS, TrainConfig, load_train_config,
                                       quick_overrides, recorded_config, train_episode_seed)

ROOT = paths.ROOT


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
        assert recorded_config(json.loads(run.read_text())["config"]) == cfg, run


@pytest.mark.parametrize("method", agents.LEARNED)
def test_every_preset_is_a_valid_config_and_default_is_the_book(method):
    assert asdict(load_train_config(method, preset="default")) == asdict(load_train_config(method))
    for name, vals in PRESETS.items():
        cfg = load_train_config(method, preset=name)
        assert isinstance(cfg, TrainConfig)
        for k, v in vals.items():
            if k != "rho":
                assert getattr(cfg, k) == v, (name, k)
    fast = load_train_config("proposed", preset="fast")
    assert (fast.batch_size, fast.train_freq) != (TrainConfig().batch_size, TrainConfig().train_freq)
    # --set lies over the preset
    assert load_train_config(method, preset="fast", batch_size=64).batch_size == 64


def test_a_preset_rho_block_merges_into_the_rho_methods_only(monkeypatch):
    monkeypatch.setitem(PRESETS, "soft", {"rho": {"soft_constraints": True}})
    assert load_train_config("proposed", preset="soft").rho == {"soft_constraints": True}
    assert load_train_config("rl", preset="soft").rho == {}
    assert agents.rho_config("rl_rho", load_train_config("rl_rho", preset="soft").rho).soft_constraints


@pytest.mark.parametrize("argv", [["train", "--method", "rl"], ["train-all"], ["sweep"]])
def test_a_bad_preset_is_one_line_and_exit_2(argv, capsys):
    assert main(argv + ["--preset", "quick"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--preset" in err[0] and "'quick'" in err[0] and "fast" in err[0], err
    with pytest.raises(ValueError, match="--preset 'quick'"):
        load_train_config("rl", preset="quick")


@pytest.mark.slow
def test_train_preset_fast_reaches_the_trainer(tmp_path):
    """A tiny ``train --preset fast`` run records the preset's values in run.json (quick mode shrinks the rest)."""
    assert main(["train", "--method", "rl", "--preset", "fast", "--steps", "40", "--run-dir", str(tmp_path / "run"),
                 "--ckpt-dir", str(tmp_path / "ckpt"), "--no-progress"]) == 0
    cfg = json.loads((tmp_path / "run" / "run.json").read_text())["config"]
    sizes = (quick_overrides() if paths.quick() else {}) | {"total_steps": 40}
    want = asdict(load_train_config("rl", preset="fast", **sizes))
    assert cfg == want
    assert cfg["train_freq"] == PRESETS["fast"]["train_freq"] != TrainConfig().train_freq


@pytest.mark.slow
def test_train_bench_quick_prints_the_keys():
    """Smoke run of bench/train_bench.py: proposed with both presets and the reference, a few decisions each."""
    res = subprocess.run([sys.executable, "bench/train_bench.py", "--quick", "--methods", "proposed", "--decisions",
                          "4", "--warmup", "0", "--learning-starts", "16"], cwd=ROOT, capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    for k in ("ours_decisions_per_s", "reference_decisions_per_s", "ratio", "fast_preset_speedup", "split_ms",
              "outside_sac_ms", "sac_bound_fraction", "goals", "estimates"):
        assert k in out, k
    assert set(out["goals"]) == {"ratio", "sac_bound_fraction", "fast_preset_speedup"}
    assert all(isinstance(g["met"], bool) for g in out["goals"].values())
    assert set(out["proposed"]) >= {"default", "fast"} and out["reference"]["timed_decisions"] >= 4
    assert out["proposed"]["fast"]["sac_updates"] < out["proposed"]["fast"]["timed_decisions"]
    assert out["ratio"] == pytest.approx(out["ours_decisions_per_s"] / out["reference_decisions_per_s"], rel=1e-2)


def test_train_bench_refuses_a_shipped_out_without_force_before_timing():
    """--out into data/ without --force: one error line, exit 2, before anything is timed, the file unchanged."""
    shipped = ROOT / "data" / "results" / "train_bench.json"
    before = shipped.read_bytes()
    res = subprocess.run([sys.executable, "bench/train_bench.py", "--quick", "--out", str(shipped)], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2
    assert res.stderr.startswith("error: --out") and "--force" in res.stderr and "Traceback" not in res.stderr
    assert res.stdout == "" and shipped.read_bytes() == before


def test_env_blocks_are_laid_over_the_book_env(tmp_path):
    """A YAML or --set env block names only the keys it changes; the book's env keeps the rest (rl_rho's
    config has no env block of its own), the calibrated scenario's keys included."""
    book = TrainConfig().env
    assert {k: book[k] for k in env_variant("calibrated")} == env_variant("calibrated")
    assert load_train_config("rl_rho", env={"duration_s": 6.0}).env == {**book, "duration_s": 6.0}
    cfg = tmp_path / "c.yaml"
    cfg.write_text("env: {duration_s: 7.0}\n")
    assert load_train_config("rl_rho", cfg).env == {**book, "duration_s": 7.0}
    assert load_train_config("rl_rho", cfg, env={"vehicles_count": 3}).env == {**book, "duration_s": 7.0,
                                                                          "vehicles_count": 3}
    with pytest.raises(ValueError, match="env = 3"):
        load_train_config("rl_rho", env=3)


def test_train_env_variant_is_the_same_as_its_keys_in_set(monkeypatch):
    """``train --env calibrated`` trains with the variant's keys in the env block, as ``--set env={...}``
    with the same keys does; an env given with --set wins over the variant's."""
    from selfevo_lite.train import training_cli

    seen = []
    monkeypatch.setattr(training_cli, "train", lambda *a, overrides=None, **kw: seen.append(overrides) or
                        {"timing": {"decisions": 0, "wall_s": 0, "decisions_per_s": 0}, "num_timesteps": 0, "episodes": 0})
    assert main(["train", "--method", "rl", "--env", "calibrated", "--no-progress"]) == 0
    assert main(["train", "--method", "rl", "--no-progress", "--set",
                 "env={pedestrian_close_share: 0.3, pedestrian_at_fault_only: true}"]) == 0
    assert seen[0] == seen[1] == {"env": env_variant("calibrated")}
    assert main(["train", "--method", "rl", "--env", "calibrated", "--no-progress", "--set", "env={pedestrian_close_share: 0.1}"]) == 0
    assert seen[2]["env"]["pedestrian_close_share"] == 0.1 and seen[2]["env"]["pedestrian_at_fault_only"] is True
    assert main(["train", "--method", "rl", "--env", "hard"]) == 2
