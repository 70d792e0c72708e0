"""method_setup.MethodSetup: how a method is driven, resolved once from a policy, the book or a training config."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from selfevo_lite import agents, paths
from selfevo_lite.bc.basic_model import load_basic_model
from selfevo_lite.config import UserError
from selfevo_lite.method_setup import MethodSetup, SetupChanges, run_rho, scoring_env_config
from selfevo_lite.rho import RHOConfig
from selfevo_lite.sim.env_config import env_variant
from selfevo_lite.train.training import Trainer
from selfevo_lite.train_config import book_basic_model, book_env_config, book_rho, load_train_config, quick_overrides

POLICY = agents.default_policy_path("proposed", 0)


def _shipped():
    policy, trained = agents.load_policy(POLICY)
    return policy.meta, trained


def test_a_shipped_policy_drives_with_its_own_rho_env_and_basic_model_scored_with_the_papers_reward():
    meta, trained = _shipped()
    s = MethodSetup.of_policy("proposed", meta, trained, policy=POLICY)
    assert s.rho == trained and s.rho is not None
    assert s.env == scoring_env_config(meta["env"]) == meta["env"]  # no reward block: the paper's reward already
    assert scoring_env_config({**meta["env"], "reward": {"c_c": -2000.0}}) == {**meta["env"], "reward": {}}
    assert s.wrapper == meta.get("wrapper", {})
    assert s.basic_model.weights_sha256 == meta["basic_model_sha256"]
    rec = s.record()
    assert rec["rho"] == agents.rho_record(trained) and rec["basic_model_sha256"] == meta["basic_model_sha256"]
    assert rec["policy"] == str(POLICY) and json.loads(json.dumps(rec)) == rec  # JSON as it is


def test_rho_changes_go_on_the_defaults_or_on_the_trained_rho():
    meta, trained = _shipped()
    on_defaults = MethodSetup.of_policy("proposed", meta, trained, SetupChanges(rho={"static_detour": False}),
                                        resolve_basic_model=False)
    on_trained = MethodSetup.of_policy("proposed", meta, trained,
                                       SetupChanges(rho={"static_detour": False}, rho_on_trained=True),
                                       resolve_basic_model=False)
    assert on_defaults.rho == replace(RHOConfig(), static_detour=False)
    assert on_trained.rho == replace(trained, static_detour=False)
    assert on_defaults.basic_model is None  # left unresolved, as for an env that exists already
    with pytest.raises(UserError):
        MethodSetup.of_policy("proposed", meta, trained, SetupChanges(rho={"no_such_field": 1}))


def test_methods_without_an_rho_have_none_and_a_variant_lays_its_keys_on_top():
    assert run_rho("rl", None, {"static_detour": False}) is None
    s = MethodSetup.book("rule", "gated")
    assert s.rho is None and s.basic_model is None
    assert s.env == {**book_env_config(), **env_variant("gated")}
    assert s.make_env().unwrapped.env_cfg.decision_steps == book_env_config()["decision_steps"]
    with pytest.raises(UserError, match="method"):
        MethodSetup.book("nonsense")


def test_the_books_bc_rho_drives_the_books_rho_and_basic_model():
    s = MethodSetup.book("bc_rho")
    assert s.rho == book_rho()
    assert s.basic_model.weights_sha256 == load_basic_model(book_basic_model()).weights_sha256


def test_a_training_run_records_the_rho_its_env_drives_with(tmp_path):
    cfg = load_train_config("proposed", **quick_overrides(), rho={"static_detour": False})
    tr = Trainer(cfg, seed=0, run_dir=tmp_path / "run", ckpt_dir=tmp_path / "ckpt", progress=False)
    assert tr.rho is tr.setup.rho and tr.rho == replace(RHOConfig(), static_detour=False)
    env = tr.env_factory(cfg)
    assert env.planner.cfg is tr.rho  # the optimiser of the env the run trains in
    assert tr.setup.basic_model == paths.ROOT / cfg.basic_model  # a checkpoint, loaded with each env


def test_a_policy_file_is_read_once_and_another_rho_swaps_in():
    meta, trained = _shipped()
    s = MethodSetup.of_policy_file("proposed", POLICY)
    want = MethodSetup.of_policy("proposed", meta, trained, policy=POLICY)
    assert (s.method, s.env, s.wrapper, s.rho, s.policy) == (want.method, want.env, want.wrapper, want.rho, want.policy)
    assert s.basic_model.weights_sha256 == want.basic_model.weights_sha256
    off = s.with_rho(static_detour=not trained.static_detour)
    assert off.rho == replace(trained, static_detour=not trained.static_detour) and s.rho == trained  # a new setup
    other = s.with_rho(RHOConfig(terminal_brake_mps2=0.0))
    assert other.rho == RHOConfig(terminal_brake_mps2=0.0) and other.env == s.env and other.policy == POLICY
    assert s.with_rho(RHOConfig(), margin_lon_m=2.5).rho == RHOConfig(margin_lon_m=2.5)
    with pytest.raises(UserError):
        s.with_rho(no_such_field=1)
    rule = MethodSetup.book("rule")
    assert rule.with_rho().rho is None
    for swap in ({"static_detour": False}, {"rho": RHOConfig()}):
        with pytest.raises(ValueError, match="without an RHO"):
            rule.with_rho(**swap)
