"""Chapter 3: the mixing equation, the action map and the actor-approximator wrapper."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _fakes_ch03 import FakeBasicModel, FakePlanner, FakePlannerCfg  # noqa: E402

from selfevo_lite import agents, mixing  # noqa: E402
from selfevo_lite.scene import EgoView, Participant, Scene  # noqa: E402

ENV = {"decision_steps": 5, "duration_s": 8.0, "vehicles_count": 3, "pedestrians_count": 1}


def test_mix_is_the_paper_equation():
    rng = np.random.default_rng(0)
    at, a = rng.normal(size=(7, 2)), rng.normal(size=(7, 2))
    lam = rng.uniform(size=7)
    want = at * (1 - lam[:, None]) + a * lam[:, None]  # a_mix = ã(1 − λ) + aλ
    assert np.allclose(mixing.mix(at, a, lam), want)
    assert np.allclose(mixing.mix(at, a, 0.0), at) and np.allclose(mixing.mix(at, a, 1.0), a)
    assert np.allclose(mixing.mix([10.0, 4.0], [20.0, 0.0], 0.25), [12.5, 3.0])
    t = mixing.mix(torch.tensor(at), torch.tensor(a), torch.tensor(lam))
    assert isinstance(t, torch.Tensor) and np.allclose(t.numpy(), want, atol=1e-6)
    for bad in (-0.1, 1.5, np.nan):
        with pytest.raises(ValueError, match="lam"):
            mixing.mix(at[0], a[0], bad)
    with pytest.raises(ValueError, match="shape"):
        mixing.mix(np.zeros(2), np.zeros(3), 0.5)


def test_action_map_bounds_and_inverse():
    amap = mixing.ActionMap(v_max=20.0, d_lo=0.0, d_hi=8.0, eta_min=1.0, eta_max=12.0)
    a, lam, eta = mixing.map_action([-1, -1, -1, -1], amap)
    assert np.allclose(a, [0.0, 0.0]) and lam == 0.0 and eta == 1.0
    a, lam, eta = mixing.map_action([1, 1, 1, 1], amap)
    assert np.allclose(a, [20.0, 8.0]) and lam == 1.0 and eta == 12.0
    a, lam, eta = mixing.map_action([0, 0, 0, 0], amap)
    assert np.allclose(a, [10.0, 4.0]) and lam == 0.5 and eta == 6.5
    a, lam, eta = mixing.map_action([5, -5, 3, -3], amap)  # clipped
    assert np.allclose(a, [20.0, 0.0]) and lam == 1.0 and eta == 1.0
    a, lam, eta = mixing.map_action([0.5, 0, 0.2], amap, "rl_rho")
    assert lam == 1.0 and np.isclose(a[0], 15.0) and np.isclose(eta, 1 + 0.6 * 11)
    assert mixing.map_action([1, 1, 1, 1], amap, "bc_rho")[1] == 0.0
    rng = np.random.default_rng(1)
    for _ in range(20):
        raw = rng.uniform(-1, 1, 4)
        a, lam, eta = mixing.map_action(raw, amap)
        assert np.allclose(mixing.unmap_action(a, lam, eta, amap), raw)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        mixing.map_action([0, 0, 0, 0], amap, "rl_rho")
    with pytest.raises(ValueError, match="mode"):
        mixing.map_action([0, 0, 0, 0], amap, "sac")
    with pytest.raises(ValueError, match="d_hi"):
        mixing.ActionMap(v_max=20.0, d_lo=3.0, d_hi=1.0, eta_min=1.0, eta_max=12.0)


def test_wrapper_config_validation():
    grid = dict(eta_min=1.0, eta_max=12.0, kappa=1.0, sigma=0.0)
    with pytest.raises(ValueError, match="mode"):
        mixing.WrapperConfig(mode="rl", **grid)
    with pytest.raises(ValueError, match="eta_fixed"):
        mixing.WrapperConfig(mode="bc_rho", **grid)
    with pytest.raises(ValueError, match="lateral_span"):
        mixing.WrapperConfig(mode="proposed", lateral_span="lanes", **grid)
    with pytest.raises(TypeError, match="kappa"):  # κ, σ and the η range are discretise's: no default here
        mixing.WrapperConfig(mode="proposed", eta_min=1.0, eta_max=12.0, sigma=0.0)
    w = agents.wrapper_config("bc_rho")
    assert w.eta_fixed == 2.0 and (w.eta_min, w.eta_max) == (1.0, 12.0)  # discretise's documented defaults
    assert agents.wrapper_config("proposed").eta_fixed is None


@pytest.mark.parametrize("mode,dim", [("proposed", 4), ("rl_rho", 3), ("bc_rho", 4)])
def test_wrapper_step_info_and_planner_inputs(mode, dim):
    planner = FakePlanner()
    env = agents.make_env(mode, ENV, basic_model=FakeBasicModel(), planner=planner)
    assert env.action_space.shape == (dim,)
    obs, _ = env.reset(seed=3)
    bm_a = FakeBasicModel().predict(obs)
    raw = np.full(dim, 0.5)
    obs2, r, term, trunc, info = env.step(raw)
    assert obs2.shape == (259,) and np.isfinite(r)
    dec = info[mixing.DECISION_KEY]
    assert isinstance(dec, mixing.Decision) and dec.rho_status == "fake" and dec.context in mixing.CONTEXTS
    assert dec.raw.shape == (dim,) and dec.a.shape == dec.a_mix.shape == dec.a_tilde.shape == (2,)
    lam = {"proposed": 0.75, "rl_rho": 1.0, "bc_rho": 0.0}[mode]
    assert dec.lam == lam
    if mode != "rl_rho":
        assert np.allclose(dec.a_tilde, bm_a, atol=1e-5)
        want = mixing.mix(bm_a, dec.a, lam)
        want[0] = np.clip(want[0], 0, 20)
        assert np.allclose(dec.a_mix, want, atol=1e-5)
    if mode == "bc_rho":
        assert dec.eta == 2.0 and dec.n == 2
    # the planner got [v_f, δf_closest] with δf_closest on the η grid between the outer lane centres
    v_f, d = planner.calls[-1]
    assert np.isclose(v_f, dec.a_mix[0]) and np.isclose(d, dec.d_closest)
    grid = np.linspace(0.0, 8.0, dec.n + 1)
    assert np.min(np.abs(grid - d)) < 1e-9
    assert np.argmin(np.abs(grid - dec.a_mix[1])) == np.argmin(np.abs(grid - d))
    assert env.unwrapped.steps == 5  # one decision = decision_steps sim steps


def test_the_fake_and_the_real_planner_are_planner_like():
    from selfevo_lite.rho import RecedingHorizonOptimizer

    assert isinstance(FakePlanner(), mixing.PlannerLike)
    assert isinstance(RecedingHorizonOptimizer(), mixing.PlannerLike)
    assert not isinstance(object(), mixing.PlannerLike)


def test_scene_context():
    ego = EgoView(x=50.0, y=0.0, heading=0.0, speed=10.0)
    ped = Participant("pedestrian", 1, 70.0, -3.0, 0.6, 0.6, 1.57, 1.0)
    car = Participant("vehicle", 2, 60.0, 0.5, 5.0, 2.0, 0.0, 8.0)
    far = Participant("vehicle", 3, 150.0, 0.0, 5.0, 2.0, 0.0, 8.0)
    assert mixing.scene_context(Scene(0.0, ego, (ped, car))) == "pedestrian"
    assert mixing.scene_context(Scene(0.0, ego, (car,))) == "vehicle"
    assert mixing.scene_context(Scene(0.0, ego, (far,))) == "free"


class _RecheckPlanner(FakePlanner):
    """FakePlanner with an RHO-like cfg.recheck and a plan_still_safe that fails at chosen sim steps."""

    def __init__(self, fail_at=()):
        super().__init__()
        self.cfg = FakePlannerCfg(recheck=True)
        self.fail_at, self.checks = set(fail_at), []

    def plan_still_safe(self, scene, rest):
        self.checks.append((round(scene.time_s, 3), len(rest)))
        return round(scene.time_s * 10) not in self.fail_at


def test_recheck_replans_inside_a_decision_when_the_rest_of_the_plan_fails():
    # re-check on: sim steps 1..4 check the rest of the plan; a failed check at t = 0.2 s re-solves once
    # (same target) and the rest of the decision runs the new plan's rows from its first
    planner = _RecheckPlanner(fail_at={2})
    env = agents.make_env("proposed", ENV, basic_model=FakeBasicModel(), planner=planner)
    env.reset(seed=3)
    dec = env.step(np.full(4, 0.5))[4][mixing.DECISION_KEY]
    assert planner.checks == [(0.1, 19), (0.2, 18), (0.3, 19), (0.4, 18)]
    assert len(planner.calls) == 2 and planner.calls[0] == planner.calls[1]
    assert dec.rho_replans == 1 and dec.rho_replan_status == ("fake",)
    assert env.unwrapped.steps == 5
    # no failure: one solve, no re-plan; without cfg.recheck: no checks at all (open loop, as before)
    planner = _RecheckPlanner()
    env = agents.make_env("proposed", ENV, basic_model=FakeBasicModel(), planner=planner)
    env.reset(seed=3)
    assert env.step(np.full(4, 0.5))[4][mixing.DECISION_KEY].rho_replans == 0 and len(planner.calls) == 1
    plain = FakePlanner()
    env = agents.make_env("proposed", ENV, basic_model=FakeBasicModel(), planner=plain)
    env.reset(seed=3)
    assert env.step(np.full(4, 0.5))[4][mixing.DECISION_KEY].rho_replans == 0 and len(plain.calls) == 1
