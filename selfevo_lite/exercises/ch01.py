"""Chapter 1 exercises: the paper's reward terms, and which lidar ray sees a point.

| exercise | the student writes | checked against |
|---|---|---|
| ``ch01.reward_terms`` | ``reward_terms(x_prev, x_next, speed, v_max, crashed, arrived, cfg) -> dict`` | :func:`selfevo_lite.sim.reward.reward_terms` |
| ``ch01.lidar_ray`` | ``ray_index(ego_x, ego_y, ego_heading, px, py) -> int`` (240 rays, ray 0 ahead, clockwise) | :func:`selfevo_lite.sim.state.ray_index_of_point` |
"""

from __future__ import annotations

import math

import numpy as np

from selfevo_lite.exercises.grader import (
    Case,
    GradeError,
    answer,
    case_rng,
    exercise,
    expect_close,
    hidden,
    instructor_feedback,
)

KEYS = {"r_d", "r_v", "r_c", "r_s", "total"}


# ------------------------------------------------------------------------------------------- reward
def _call_reward(f, *args, cfg=None):
    from selfevo_lite.sim.reward import RewardConfig

    out = f(*args, cfg if cfg is not None else RewardConfig())
    if not isinstance(out, dict):
        raise GradeError(f"return a dict with keys {sorted(KEYS)}, got {type(out).__name__}")
    if set(out) != KEYS:
        raise GradeError(f"the dict must have exactly the keys {sorted(KEYS)}, got {sorted(out)}")
    return out


def _compare(f, args, what, cfg=None):
    from selfevo_lite.sim.reward import RewardConfig, reward_terms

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
            raise GradeError(f"{exc}" + answer(f" — {hints[k]}")) from None


@exercise("ch01.reward_terms", doc="the paper's four reward terms r_d, r_v, r_c, r_s and their total",
          objective="turn the paper's reward equations into code, reading every coefficient from the config",
          difficulty=1, minutes=10, forbidden=("selfevo_lite.sim.reward:reward_terms",))
def _reward_cases():
    from selfevo_lite.sim.reward import RewardConfig

    def randomised(f):
        rng = case_rng(1)
        for i in range(20):
            x0 = float(rng.uniform(0, 400))
            args = (x0, x0 + float(rng.uniform(-0.5, 3.0)), float(rng.uniform(0, 20)), 20.0,
                    bool(rng.integers(2)), bool(rng.integers(2)))
            _compare(f, args, f"random case {i} {args}")

    def step(public, base, x0=None, dx=None, v=None, crashed=False, arrived=False):
        """The public step, or (hidden inputs) one drawn around the same edge case."""
        if not hidden():
            return public
        rng = case_rng(base)
        x0 = float(rng.uniform(0, 400)) if x0 is None else x0
        dx = float(rng.uniform(-0.5, 3.0)) if dx is None else dx
        v = float(rng.uniform(0.5, 20.0)) if v is None else v
        return (x0, x0 + dx, v, float(rng.choice([20.0, 25.0, 30.0])), crashed, arrived)

    def own_cfg():
        if not hidden():
            return RewardConfig(c_d=2.0, c_v=1.0, c_c=-3.0, c_s=7.0)
        rng = case_rng(104)
        return RewardConfig(c_d=float(rng.uniform(0.5, 3)), c_v=float(rng.uniform(0.2, 2)),
                            c_c=float(-rng.uniform(1, 20)), c_s=float(rng.uniform(1, 20)))

    return [
        Case("driving term r_d", lambda f: _compare(f, step((100.0, 101.2, 0.0, 20.0, False, False), 100, v=0.0),
                                                    "moved along x at v = 0")),
        Case("speed term r_v", lambda f: _compare(f, step((50.0, 50.0, 8.0, 20.0, False, False), 101, dx=0.0),
                                                  "standing x, moving")),
        Case("collision penalty r_c", lambda f: _compare(f, step((10.0, 10.9, 9.0, 20.0, True, False), 102,
                                                                 crashed=True), "a crash")),
        Case("success reward r_s", lambda f: _compare(f, step((425.0, 426.0, 10.0, 20.0, False, True), 103,
                                                              arrived=True), "arrival")),
        Case("coefficients come from cfg", lambda f: _compare(
            f, step((0.0, 2.0, 10.0, 25.0, True, True), 105, crashed=True, arrived=True), "a config of its own",
            cfg=own_cfg())),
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
    msg = (f"point ({px}, {py}) seen from the ego at ({ex}, {ey}) with heading {h:.3f} rad: "
           + (f"expected ray {want}, got {got}" if instructor_feedback() else f"not ray {got}"))
    if got == (-want) % 240 and want not in (0, 120):
        return msg + (" — you count counter-clockwise (the sign of the angle is flipped). In the road frame y "
                      "grows to the ego's RIGHT")
    from selfevo_lite.sim.state import ray_index_of_point

    if got == ray_index_of_point(ex, ey, 0.0, px, py) and h != 0.0:
        return msg + " — did you forget to subtract the ego's heading? Ray 0 points along the ego's heading"
    ang = (math.atan2(py - ey, px - ex) - h) % (2 * math.pi) / (2 * math.pi / 240)
    if got == int(math.floor(ang)) % 240 and got != want:
        return msg + " — off by one ray: " + (answer("round to the NEAREST ray (rays are at k·1.5°), don't floor") or "how do you turn the angle into a whole ray?")
    if got == int(round(math.degrees(math.atan2(py - ey, px - ex) - h))) % 240:
        return msg + " — the units are wrong: " + (answer("the angle must be in units of the ray spacing 2π/240 rad (1.5°), not degrees") or "in what unit is your angle when you turn it into a ray?")
    return msg


def _check_points(f, pts, what):
    from selfevo_lite.sim.state import ray_index_of_point

    for args in pts:
        got, want = _ray(f, *args), ray_index_of_point(*args)
        if got != want:
            raise GradeError(f"{what}: " + _diagnose(got, want, args))


@exercise("ch01.lidar_ray", doc="which of the 240 lidar rays (ray 0 ahead, clockwise) sees a point",
          objective="reason in the road frame: relative angles, the clockwise convention (+y to the right), "
                    "wrapping and rounding to the nearest ray",
          difficulty=2, minutes=15,
          forbidden=("selfevo_lite.sim.state:ray_index_of_point", "selfevo_lite.sim.state:ray_angles"))
def _lidar_cases():
    def randomised(f):
        rng = case_rng(3)
        pts = []
        for _ in range(40):
            ex, ey, h = float(rng.uniform(0, 400)), float(rng.uniform(-2, 10)), float(rng.uniform(-0.6, 0.6))
            r, a = float(rng.uniform(1, 50)), float(rng.uniform(0, 2 * math.pi))
            k = int(round(a / (2 * math.pi / 240)))
            a = (k + float(rng.uniform(-0.4, 0.4))) * 2 * math.pi / 240 + h  # keep clear of rounding ties
            pts.append((ex, ey, h, ex + r * math.cos(a), ey + r * math.sin(a)))
        _check_points(f, pts, "random points")

    def ego(base, heading=0.0):
        """The public ego at the origin, or (hidden inputs) one drawn anywhere on the road."""
        if not hidden():
            return 0.0, 0.0, heading
        rng = case_rng(base)
        return float(rng.uniform(0, 400)), float(rng.uniform(-2, 10)), heading

    def around(base, rel, heading=0.0, turned=False):
        """Points at (distance, angle from the heading in rad) ``rel`` from an ego (drawn when hidden)."""
        rng = case_rng(base + 50)
        ex, ey, h = ego(base, heading)
        if hidden() and turned:
            h = float(rng.uniform(-1.5, 1.5))
        pts = []
        for r, a in rel:
            r = float(rng.uniform(2, 40)) if hidden() else r
            pts.append((ex, ey, h, ex + r * math.cos(a + h), ey + r * math.sin(a + h)))
        return pts

    quarter = math.pi / 2
    nudge = (lambda: -float(case_rng(230).uniform(0.1, 0.7)) * math.radians(1.5)) if hidden() else (lambda: -0.01)
    return [
        Case("straight ahead is ray 0", lambda f: _check_points(f, around(200, [(10.0, 0.0)]), "ahead")),
        Case("right (+y) is ray 60, behind 120, left (−y) 180",
             lambda f: _check_points(f, around(210, [(5.0, quarter), (5.0, math.pi), (5.0, -quarter)]),
                                     "the four directions")),
        Case("the ego's position and heading matter",
             lambda f: _check_points(f, [(100.0, 4.0, 0.3, 110.0, 4.0), (50.0, 8.0, math.pi / 2, 50.0, 20.0),
                                         (50.0, 8.0, -0.2, 40.0, 8.0)] if not hidden() else
                                     around(220, [(10.0, 0.7), (12.0, 2.0), (8.0, -2.6)], turned=True),
                                     "a moved, turned ego")),
        Case("nearest ray, wrapping at 240",
             lambda f: _check_points(f, around(230, [(10.0, nudge()), (10.0, math.radians(1.0))]),
                                     "just left of ahead, and 1° right")),
        Case("40 random points", randomised),
    ]
