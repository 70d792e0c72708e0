"""The paper's reward terms, standalone and inside the env."""

import gymnasium as gym
import numpy as np
import pytest

import selfevo_lite.sim.env  # noqa: F401  (registers selfevo_lite/MixedTraffic-v0)
from selfevo_lite.sim.reward import RewardConfig, discounted_return_estimate, reward_terms


def test_paper_coefficients():
    c = RewardConfig()
    assert (c.c_d, c.c_v, c.c_c, c.c_s) == (1.5, 0.5, -5.0, 10.0)


def test_terms_match_equations():
    t = reward_terms(10.0, 11.2, 8.0, 20.0, crashed=False, arrived=False)
    assert t["r_d"] == pytest.approx(1.5 * 1.2)
    assert t["r_v"] == pytest.approx(0.5 * 8.0 / 20.0)
    assert t["r_c"] == 0.0 and t["r_s"] == 0.0
    assert t["total"] == pytest.approx(1.8 + 0.2)
    t = reward_terms(10.0, 10.5, 0.0, 20.0, crashed=True, arrived=False)
    assert t["r_c"] == -5.0 and t["total"] == pytest.approx(0.75 - 5.0)
    t = reward_terms(0.0, 1.0, 20.0, 20.0, crashed=False, arrived=True, cfg=RewardConfig(c_s=3.0))
    assert t["r_s"] == 3.0 and t["total"] == pytest.approx(1.5 + 0.5 + 3.0)
    assert set(t) == {"r_d", "r_v", "r_c", "r_s", "total"}


def test_bad_config():
    with pytest.raises(ValueError, match="c_c"):
        RewardConfig(c_c=1.0)
    with pytest.raises(ValueError, match="c_d"):
        RewardConfig(c_d=float("nan"))
    with pytest.raises(ValueError, match="v_max"):
        reward_terms(0, 1, 1, 0.0, False, False)


def test_env_reward_is_sum_of_terms_over_decision_period():
    env = gym.make("selfevo_lite/MixedTraffic-v0", config=dict(vehicles_count=0, pedestrians_count=0, decision_steps=3))
    _, info = env.reset(seed=4)
    x0 = info["x"]
    _, r, term, trunc, info = env.step(np.array([0.5, 0.0]))
    t = info["rewards"]
    assert t["r_d"] == pytest.approx(1.5 * (info["x"] - x0))
    assert t["r_v"] == pytest.approx(0.5 * info["speed"] / 20.0)
    assert r == pytest.approx(t["total"]) == pytest.approx(t["r_d"] + t["r_v"])
    assert info["time_s"] == pytest.approx(0.3)
    # reward coefficients are configurable through the env config
    env2 = gym.make("selfevo_lite/MixedTraffic-v0", config=dict(vehicles_count=0, pedestrians_count=0,
                                                                reward={"c_d": 0.0, "c_v": 1.0}))
    env2.reset(seed=4)
    _, r2, *_ , info2 = env2.step(np.array([0.0, 0.0]))
    assert r2 == pytest.approx(info2["speed"] / 20.0)
    with pytest.raises(ValueError, match="c_x"):
        gym.make("selfevo_lite/MixedTraffic-v0", config=dict(reward={"c_x": 1.0}))


def test_discounted_return_estimate_is_exact_for_even_pay_and_a_terminal_term():
    g, cfg = 0.99, RewardConfig()
    # an arrival after 60 decisions paying 10 each, plus c_s at the last one
    rewards = [10.0] * 60
    rewards[-1] += cfg.c_s
    exact = sum(r * g ** t for t, r in enumerate(rewards))
    assert discounted_return_estimate(sum(rewards), 60, True, False, g) == pytest.approx(exact, rel=1e-12)
    # a collision after 20 decisions paying 7 each, c_c at the last one
    rewards = [7.0] * 20
    rewards[-1] += cfg.c_c
    exact = sum(r * g ** t for t, r in enumerate(rewards))
    assert discounted_return_estimate(sum(rewards), 20, False, True, g) == pytest.approx(exact, rel=1e-12)
    # the same metres collected sooner are worth more once discounted
    assert discounted_return_estimate(640.0, 60, True, False, g) > discounted_return_estimate(640.0, 110, True, False, g)
    with pytest.raises(ValueError, match="gamma"):
        discounted_return_estimate(640.0, 60, True, False, 1.0)
