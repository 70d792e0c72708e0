"""The paper's reward (section III.C, "Reward Design").

    r_d = c_d · (x_{t+1} − x_t)        driving reward (longitudinal progress, m)
    r_v = c_v · v_t / v_max            speed reward
    r_c = c_c  if a collision occurs   collision penalty (we also count leaving the road)
    r_s = c_s  if the target is reached  success reward
    r   = r_d + r_v + r_c + r_s

with c_d = 1.5, c_v = 0.5, c_c = −5.0, c_s = 10.0. In the env, one "time step" t → t+1 is one
decision period (``decision_steps`` × 0.1 s); ``x`` is the ego's centre along the road (m) at the start
and end of the period and ``v_t`` its speed (m/s) at the end.
"""

from __future__ import annotations

from dataclasses import dataclass

from selfevo_lite.config import check, finite


@dataclass(frozen=True)
class RewardConfig:
    """Reward coefficients (paper values by default).

    | field | unit | meaning |
    |---|---|---|
    | c_d | 1/m | driving reward per metre of progress along x |
    | c_v | – | speed reward at v = v_max |
    | c_c | – | collision penalty (≤ 0) |
    | c_s | – | success reward (≥ 0) |
    """

    c_d: float = 1.5
    c_v: float = 0.5
    c_c: float = -5.0
    c_s: float = 10.0

    def __post_init__(self) -> None:
        for name in ("c_d", "c_v", "c_c", "c_s"):
            check(finite(getattr(self, name)), "RewardConfig", name, getattr(self, name), "a finite number")
        check(self.c_c <= 0, "RewardConfig", "c_c", self.c_c, "a penalty <= 0")
        check(self.c_s >= 0, "RewardConfig", "c_s", self.c_s, "a reward >= 0")


def reward_terms(
    x_prev: float,
    x_next: float,
    speed: float,
    v_max: float,
    crashed: bool,
    arrived: bool,
    cfg: RewardConfig = RewardConfig(),
) -> dict[str, float]:
    """The four reward terms and their sum.

    Args:
        x_prev, x_next: ego x (m) at the start and the end of the step.
        speed: v_t (m/s) at the end of the step.
        v_max: the speed normaliser v_max (m/s), > 0.
        crashed: a collision (or leaving the road) happened in the step.
        arrived: the destination was reached in the step.
        cfg: coefficients.

    Returns:
        ``{"r_d", "r_v", "r_c", "r_s", "total"}`` as floats.
    """
    if not v_max > 0:
        raise ValueError(f"reward_terms: v_max = {v_max!r}: expected > 0")
    r_d = cfg.c_d * (float(x_next) - float(x_prev))  # r_d = c_d (x_{t+1} - x_t)
    r_v = cfg.c_v * float(speed) / float(v_max)  # r_v = c_v v_t / v_max
    r_c = cfg.c_c if crashed else 0.0  # r_c = c_c on collision
    r_s = cfg.c_s if arrived else 0.0  # r_s = c_s on success
    return {"r_d": r_d, "r_v": r_v, "r_c": float(r_c), "r_s": float(r_s), "total": r_d + r_v + r_c + r_s}


def discounted_return_estimate(ret: float, decisions: int, arrived: bool, crashed: bool, gamma: float,
                               cfg: RewardConfig = RewardConfig()) -> float:
    """An estimate of Σ_t γ^t r_t, the objective SAC maximises, of an episode of which only the undiscounted
    return is recorded (an evaluation's ``episode_records``).

    The terminal term (c_s on arrival, c_c on a collision) is paid at the last of the ``decisions`` and
    discounted by γ^(N−1); the rest of ``ret`` is taken as paid evenly over the N decisions, which is exact
    for a steady speed and close for an episode whose speed changes little: (ret − terminal)/N ·
    (1 − γ^N)/(1 − γ). ``gamma`` in (0, 1) per decision; ``decisions`` ≥ 1.
    """
    if not (0.0 < gamma < 1.0) or decisions < 1:
        raise ValueError(f"discounted_return_estimate: gamma = {gamma!r}, decisions = {decisions!r}: expected "
                         "0 < gamma < 1 and decisions >= 1")
    n = int(decisions)
    terminal = (cfg.c_s if arrived else 0.0) + (cfg.c_c if crashed else 0.0)
    return (float(ret) - terminal) / n * (1.0 - gamma ** n) / (1.0 - gamma) + terminal * gamma ** (n - 1)
