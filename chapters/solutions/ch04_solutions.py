"""Reference solution of the chapter-4 exercise (instructors; the notebook's template is incomplete).

    from selfevo_lite.exercises.grader import check
    from chapters.solutions.ch04_solutions import snap_lateral
    check("ch04.snap_lateral", snap_lateral)
"""

from __future__ import annotations

import numpy as np


def snap_lateral(d_f, l_min, l_max, n):
    """δf_closest = argmin_{P_i} |P_i − d_f| with P_i = l_min + iΔx, Δx = (l_max − l_min)/n, i = 0..n (m)."""
    dx = (l_max - l_min) / n
    grid = l_min + dx * np.arange(n + 1)  # P_0 .. P_n
    return float(grid[np.argmin(np.abs(grid - d_f))])  # argmin: the first minimiser on a tie
