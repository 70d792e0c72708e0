"""The five methods behind one interface: each runs a short episode with the real env and RHO."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _fakes_ch03 import FakeBasicModel  # noqa: E402

from selfevo_lite import agents as A  # noqa: E402
from selfevo_lite import experiments as E  # noqa: E402
from selfevo_lite import paths  # noqa: E402

torch.set_num_threads(1)
ENV = {"decision_steps": 5, "duration_s": 6.0, "vehicles_count": 4, "pedestrians_count": 1}


def basic_model():
    """The shipped basic model when it exists (the real thing), else a fixed linear stand-in."""
    if (paths.MODELS / "basic_model.pt").exists():
        from selfevo_lite.basic_model import load_basic_model

        return load_basic_model()
    return FakeBasicModel()


@pytest.mark.parametrize("method", A.METHODS)
def test_every_method_runs_one_short_episode(method):
    env = A.make_env(method, ENV, basic_model=basic_model() if method in ("bc_rho", "proposed") else None)
    if method in A.LEARNED:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(0)
            pol = A.ExportedPolicy(259, env.action_space.shape[0], (16, 16))
        agent = A.make_agent(method, pol)
    else:
        agent = A.make_agent(method)
    ep = E.run_episode(env, agent, seed=1000, trace=True)
    assert ep["decisions"] >= 1 and np.isfinite(ep["return"])
    assert ep["sim_time_s"] <= ENV["duration_s"] + 1e-9
    if method in A.WRAPPED:
        assert ep["fallback_rate"] is not None and 0 <= ep["lambda_mean"] <= 1
        row = ep["trace"][0]
        assert row["rho_status"] == "optimal" or row["rho_status"].startswith("fallback_")  # the RHO's PlanResult.status
        assert row["rho_solve_ms"] > 0
    else:
        assert ep["lambda_mean"] is None


def test_method_checks_and_action_spaces():
    with pytest.raises(ValueError, match="method"):
        A.make_env("sac", ENV)
    with pytest.raises(ValueError, match="policy"):
        A.make_agent("proposed")
    assert A.make_env("rl", ENV).action_space.shape == (2,)
    assert A.LABELS["bc_rho"] == "BC+RHO" and set(A.LEARNED) < set(A.METHODS)


def test_exported_policy_round_trip(tmp_path):
    pol = A.ExportedPolicy(259, 4, (8, 8))
    pol.save(tmp_path / "p.pt", extra={"method": "proposed"})
    back = A.ExportedPolicy.load(tmp_path / "p.pt")
    obs = np.random.default_rng(0).normal(size=259).astype(np.float32)
    assert np.allclose(back.act(obs), pol.act(obs)) and back.act(obs).shape == (4,)
    assert np.all(np.abs(back.act(obs)) <= 1.0)
    assert back.meta["method"] == "proposed"
    with pytest.raises(ValueError, match="not found"):
        A.ExportedPolicy.load(tmp_path / "missing.pt")
