"""Reference solutions of the chapter-7 exercises (instructors; the notebook's templates are incomplete).

    from selfevo_lite.exercises.grader import check
    from chapters.solutions.ch07_solutions import sensor_signals, two_pedestrians
    check("ch07.sensor_signals", sensor_signals); check("ch07.two_pedestrians", two_pedestrians)
"""

from __future__ import annotations

import numpy as np


def sensor_signals(t, heading, speed):
    """Yaw rate r_k = (φ_k − φ_{k−1}) / (t_k − t_{k−1}) (rad/s) and a_y,k = v_k · r_k (m/s²), k = 1..K−1."""
    t, phi, v = (np.asarray(a, dtype=float) for a in (t, heading, speed))
    r = np.diff(np.unwrap(phi)) / np.diff(t)
    return r, v[1:] * r


def two_pedestrians(seed):
    """The real-vehicle road with only two sudden pedestrians: one from the left kerb, one from the right."""
    from selfevo_lite.sim.scenarios import real_vehicle_test

    rng = np.random.default_rng(seed)
    cfg = real_vehicle_test(seed)
    cfg["obstacles"] = []
    cfg["scripted"] = {
        "pedestrians": [
            {"x_m": 160.0 + float(rng.uniform(-5, 5)), "side": "left", "speed_mps": 1.4},
            {"x_m": 280.0 + float(rng.uniform(-5, 5)), "side": "right", "speed_mps": 1.2},
        ],
        "cut_in": None,
    }
    return cfg
