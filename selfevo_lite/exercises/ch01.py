"""Chapter 1 exercises: the paper's reward terms, and which lidar ray sees a point.

| exercise | the student writes | checked against |
|---|---|---|
| ``ch01.reward_terms`` | ``reward_terms(x_prev, x_next, speed, v_max, crashed, arrived, cfg) -> dict`` | :func:`selfevo_lite.reward.reward_terms` |
| ``ch01.lidar_ray`` | ``ray_index(ego_x, ego_y, ego_heading, px, py) -> int`` (240 rays, ray 0 ahead, clockwise) | :func:`selfevo_lite.state.ray_index_of_point` |
"""

from __future__ import annotations

import math

import numpy as np

from selfevo_lite.exercises.grader import Case, GradeError, exercise, expect_close

KEYS = {"r_d", "r_v", "r_c", "r_s", "total"}


# ------------------------------------------------------------------------------------------- reward
def _call_reward(f, *args, cfg=None):
    from selfevo_lite.reward import RewardConfig

    out = f(*args, cfg if cfg is not None else RewardConfig())
    if not isinstance(out, dict):
        raise GradeError(f"return a dict with keys {sorted(KEYS)}, got {type(out).__name__}")
    if set(out) != KEYS:
        raise GradeError(f"the dict must have exactly the keys {sorted(KEYS)}, got {sorted(out)}")
    return out


def _compare(f, args, what, cfg=None):
    from selfevo_lite.reward import RewardConfig, reward_terms

    cfg = cfg or RewardConfig()
    got = _call_reward(f, *args, cfg=cfg)
    want = reward_terms(*args, cfg=cfg)
    hints = {
        "r_d": "r_d = c_d · (x_{t+1} − x_t): progress along x times c_d",
        "r_v": "r_v = c_v · v_t / v_max",
        "r_c": "r_c = c_c (a negative number) when crashed, else 0",
        "r_s": "r_s = c_s when arrived, else 0",
        "total": "total = r_d + r_v + r_c + r_s",
    }
    for k in ("r_d", "r_v", "r_c", "r_s", "total"):
        try:
            expect_close(got[k], want[k], f"{what}: {k}", atol=1e-9)
        except GradeError as exc:
            raise GradeError(f"{exc} — {hints[k]}") from None


@exercise("ch01.reward_terms", doc="the paper's four reward terms r_d, r_v, r_c, r_s and their total",
          objective="turn the paper's reward equations into code, reading every coefficient from the config",
          difficulty=1, minutes=10, forbidden=("selfevo_lite.reward:reward_terms",))
def _reward_cases():
    from selfevo_lite.reward import RewardConfig

    def randomised(f):
        rng = np.random.default_rng(1)
        for i in range(20):
            x0 = float(rng.uniform(0, 400))
            args = (x0, x0 + float(rng.uniform(-0.5, 3.0)), float(rng.uniform(0, 20)), 20.0,
                    bool(rng.integers(2)), bool(rng.integers(2)))
            _compare(f, args, f"random case {i} {args}")

    return [
        Case("driving term r_d", lambda f: _compare(f, (100.0, 101.2, 0.0, 20.0, False, False), "moved 1.2 m at v=0")),
        Case("speed term r_v", lambda f: _compare(f, (50.0, 50.0, 8.0, 20.0, False, False), "standing x, v=8 m/s")),
        Case("collision penalty r_c", lambda f: _compare(f, (10.0, 10.9, 9.0, 20.0, True, False), "a crash")),
        Case("success reward r_s", lambda f: _compare(f, (425.0, 426.0, 10.0, 20.0, False, True), "arrival")),
        Case("coefficients come from cfg", lambda f: _compare(
            f, (0.0, 2.0, 10.0, 25.0, True, True), "cfg = RewardConfig(2, 1, -3, 7)",
            cfg=RewardConfig(c_d=2.0, c_v=1.0, c_c=-3.0, c_s=7.0))),
        Case("20 random steps", randomised),
    ]


# ------------------------------------------------------------------------------------------ lidar ray
def _ray(f, *args) -> int:
    out = f(*args)
    if isinstance(out, (np.ndarray,)) and out.size == 1:
        out = out.item()
    if isinstance(out, bool) or not isinstance(out, (int, np.integer)) and not (
            isinstance(out, float) and out.is_integer()):
        raise GradeError(f"return the ray index as an int in 0..239, got {out!r}")
    out = int(out)
    if not 0 <= out < 240:
        raise GradeError(f"ray indices run 0..239 (wrap the angle with % 240), got {out}")
    return out


def _diagnose(got: int, want: int, args) -> str:
    ex, ey, h, px, py = args
    msg = f"point ({px}, {py}) seen from the ego at ({ex}, {ey}) with heading {h:.3f} rad: expected ray {want}, got {got}"
    if got == (-want) % 240 and want not in (0, 120):
        return msg + (" — you count counter-clockwise. In the road frame y grows to the ego's RIGHT, so the "
                      "angle atan2(dy, dx) is already clockwise: a point at +y must be ray 60")
    from selfevo_lite.state import ray_index_of_point

    if got == ray_index_of_point(ex, ey, 0.0, px, py) and h != 0.0:
        return msg + " — did you forget to subtract the ego's heading? Ray 0 points along the ego's heading"
    ang = (math.atan2(py - ey, px - ex) - h) % (2 * math.pi) / (2 * math.pi / 240)
    if got == int(math.floor(ang)) % 240 and got != want:
        return msg + " — round to the NEAREST ray (rays are at k·1.5°), don't floor"
    if got == int(round(math.degrees(math.atan2(py - ey, px - ex) - h))) % 240:
        return msg + " — the angle must be in units of the ray spacing 2π/240 rad (1.5°), not degrees"
    return msg


def _check_points(f, pts, what):
    from selfevo_lite.state import ray_index_of_point

    for args in pts:
        got, want = _ray(f, *args), ray_index_of_point(*args)
        if got != want:
            raise GradeError(f"{what}: " + _diagnose(got, want, args))


@exercise("ch01.lidar_ray", doc="which of the 240 lidar rays (ray 0 ahead, clockwise) sees a point",
          objective="reason in the road frame: relative angles, the clockwise convention (+y to the right), "
                    "wrapping and rounding to the nearest ray",
          difficulty=2, minutes=15,
          forbidden=("selfevo_lite.state:ray_index_of_point", "selfevo_lite.state:ray_angles"))
def _lidar_cases():
    def randomised(f):
        rng = np.random.default_rng(3)
        pts = []
        for _ in range(40):
            ex, ey, h = float(rng.uniform(0, 400)), float(rng.uniform(-2, 10)), float(rng.uniform(-0.6, 0.6))
            r, a = float(rng.uniform(1, 50)), float(rng.uniform(0, 2 * math.pi))
            k = int(round(a / (2 * math.pi / 240)))
            a = (k + float(rng.uniform(-0.4, 0.4))) * 2 * math.pi / 240 + h  # keep clear of rounding ties
            pts.append((ex, ey, h, ex + r * math.cos(a), ey + r * math.sin(a)))
        _check_points(f, pts, "random points")

    return [
        Case("straight ahead is ray 0", lambda f: _check_points(f, [(0.0, 0.0, 0.0, 10.0, 0.0)], "ahead")),
        Case("right (+y) is ray 60, behind 120, left (−y) 180",
             lambda f: _check_points(f, [(0.0, 0.0, 0.0, 0.0, 5.0), (0.0, 0.0, 0.0, -5.0, 0.0),
                                         (0.0, 0.0, 0.0, 0.0, -5.0)], "the four directions")),
        Case("the ego's position and heading matter",
             lambda f: _check_points(f, [(100.0, 4.0, 0.3, 110.0, 4.0), (50.0, 8.0, math.pi / 2, 50.0, 20.0),
                                         (50.0, 8.0, -0.2, 40.0, 8.0)], "a moved, turned ego")),
        Case("nearest ray, wrapping at 240",
             lambda f: _check_points(f, [(0.0, 0.0, 0.0, 10.0, -0.1), (0.0, 0.0, 0.0, 10.0, 10 * math.tan(math.radians(1.0)))],
                                     "just left of ahead, and 1° right")),
        Case("40 random points", randomised),
    ]
