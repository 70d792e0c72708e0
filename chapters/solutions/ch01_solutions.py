"""Reference solutions of the chapter-1 exercises (instructors; the notebook's templates are incomplete).

    from selfevo_lite.exercises.grader import check
    from chapters.solutions.ch01_solutions import reward_terms, ray_index
    check("ch01.reward_terms", reward_terms); check("ch01.lidar_ray", ray_index)
"""

from __future__ import annotations

import math


def reward_terms(x_prev, x_next, speed, v_max, crashed, arrived, cfg):
    """r_d = c_d (x_{t+1} − x_t), r_v = c_v v_t / v_max, r_c = c_c if crashed, r_s = c_s if arrived."""
    r_d = cfg.c_d * (x_next - x_prev)
    r_v = cfg.c_v * speed / v_max
    r_c = cfg.c_c if crashed else 0.0
    r_s = cfg.c_s if arrived else 0.0
    return {"r_d": r_d, "r_v": r_v, "r_c": r_c, "r_s": r_s, "total": r_d + r_v + r_c + r_s}


def ray_index(ego_x, ego_y, ego_heading, px, py):
    """The nearest of 240 rays; ray 0 along the heading, clockwise (= towards +y in the road frame)."""
    angle = math.atan2(py - ego_y, px - ego_x) - ego_heading  # clockwise already: y is to the right
    return int(round((angle % (2 * math.pi)) / (2 * math.pi / 240))) % 240
