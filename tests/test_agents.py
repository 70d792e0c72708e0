"""The five methods behind one interface: each runs a short episode with the real env and RHO."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _fakes_ch03 import FakeBasicModel  # noqa: E402

from selfevo_lite import agents, paths  # noqa: E402
from selfevo_lite.bc.basic_model import load_basic_model  # noqa: E402
from selfevo_lite.config import UserError  # noqa: E402
from selfevo_lite.study.evaluation import run_episode  # noqa: E402

torch.set_num_threads(1)
ENV = {"decision_steps": 5, "duration_s": 6.0, "vehicles_count": 4, "pedestrians_count": 1}


def basic_model():
    """The shipped basic model when it exists (the real thing), else a fixed linear stand-in."""
    if (paths.MODELS / "basic_model.pt").exists():
        return load_basic_model()
    return FakeBasicModel()


@pytest.mark.parametrize("method", agents.METHODS)
def test_every_method_runs_one_short_episode(method):
    env = agents.make_env(method, ENV, basic_model=basic_model() if method in ("bc_rho", "proposed") else None)
    if method in agents.LEARNED:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(0)
            pol = agents.ExportedPolicy(259, env.action_space.shape[0], (16, 16))
        agent = agents.make_agent(method, pol)
    else:
        agent = agents.make_agent(method)
    ep = run_episode(env, agent, seed=1000, trace=True)
    assert ep["decisions"] >= 1 and np.isfinite(ep["return"])
    assert ep["sim_time_s"] <= ENV["duration_s"] + 1e-9
    if method in agents.WRAPPED:
        assert ep["fallback_rate"] is not None and 0 <= ep["lambda_mean"] <= 1
        row = ep["trace"][0]
        assert row["rho_status"] == "optimal" or row["rho_status"].startswith("fallback_")  # the RHO's PlanResult.status
        assert row["rho_solve_ms"] > 0
    else:
        assert ep["lambda_mean"] is None


def test_method_checks_and_action_spaces():
    with pytest.raises(ValueError, match="method"):
        agents.make_env("sac", ENV)
    with pytest.raises(ValueError, match="policy"):
        agents.make_agent("proposed")
    assert agents.make_env("rl", ENV).action_space.shape == (2,)
    assert agents.LABELS["bc_rho"] == "BC+RHO" and set(agents.LEARNED) < set(agents.METHODS)


def test_exported_policy_round_trip(tmp_path):
    pol = agents.ExportedPolicy(259, 4, (8, 8))
    pol.save(tmp_path / "p.pt", extra={"method": "proposed"})
    back = agents.ExportedPolicy.load(tmp_path / "p.pt")
    obs = np.random.default_rng(0).normal(size=259).astype(np.float32)
    assert np.allclose(back.act(obs), pol.act(obs)) and back.act(obs).shape == (4,)
    assert np.all(np.abs(back.act(obs)) <= 1.0)
    assert back.meta["method"] == "proposed"
    with pytest.raises(UserError, match="missing.pt: policy file or its JSON missing.json not found"):
        agents.ExportedPolicy.load(tmp_path / "missing.pt")
    (tmp_path / "p.json").write_text("{not json")
    with pytest.raises(UserError, match="p.json: unreadable policy JSON"):
        agents.ExportedPolicy.load(tmp_path / "p.pt")


def test_make_env_wires_every_scenario_like_the_mixed_traffic_env():
    """One make_env for every method and scenario: the η grid spans the outer lane centres on both."""
    from _fakes_ch03 import FakePlanner

    for scenario in (None, "real_vehicle_test"):
        env = agents.make_env("proposed", {"decision_steps": 5}, basic_model=FakeBasicModel(), planner=FakePlanner(),
                              scenario=scenario, seed=0)
        env.reset(seed=0)
        sc = env.unwrapped.scene()
        amap = env.action_map(sc)
        assert (amap.d_lo, amap.d_hi) == (min(sc.lane_centers), max(sc.lane_centers))
        assert env.cfg.kappa == 1.0 and (env.cfg.eta_min, env.cfg.eta_max) == (1.0, 12.0)
    assert agents.make_env("rule", scenario="mixed_traffic").scenario_name == "mixed_traffic"
