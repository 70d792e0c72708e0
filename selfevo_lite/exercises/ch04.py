"""Chapter 4 exercise: snap a lateral target to the η grid (paper Sec. IV.D).

| exercise | the student writes | checked against |
|---|---|---|
| ``ch04.snap_lateral`` | ``snap_lateral(d_f, l_min, l_max, n) -> δf_closest`` (floats, m) | the equations P_i = l_min + iΔx, argmin_i |P_i − d_f| |
"""

from __future__ import annotations

import numpy as np

from selfevo_lite.exercises.grader import Case, GradeError, case_rng, exercise, expect_close


def _want(d, lo, hi, n):
    """The equations, written out the slow way: every P_i, then the first minimiser."""
    grid = [lo + i * (hi - lo) / n for i in range(n + 1)]
    return grid[int(np.argmin([abs(p - d) for p in grid]))]


def _ask(student, d, lo, hi, n, what):
    got = student(d, lo, hi, n)
    try:
        val = float(np.asarray(got, dtype=float).reshape(()))
    except (TypeError, ValueError):
        raise GradeError(f"{what}: return one number (the grid point δf_closest, m), got {got!r}") from None
    want = _want(d, lo, hi, n)
    if abs(val - want) > 1e-9:
        grid = np.round([lo + i * (hi - lo) / n for i in range(n + 1)], 3).tolist()
        hint = ""
        if not any(abs(val - p) < 1e-9 for p in [lo + i * (hi - lo) / n for i in range(n + 1)]):
            hint = " — that is not a grid point at all"
        raise GradeError(f"{what}: snap_lateral({d}, {lo}, {hi}, n={n}) should be {want:g} (grid {grid}), "
                         f"got {val:g}{hint}")


@exercise("ch04.snap_lateral", doc="δf_closest: the η grid point closest to d_f",
          objective="discretise a continuous lateral target onto the η grid P_i = l_min + iΔx, with "
                    "targets outside the span and ties handled",
          difficulty=1, minutes=10,
          forbidden=("selfevo_lite.discretise:snap_lateral", "selfevo_lite.discretise:lateral_grid",
                     "selfevo_lite.discretise:snap_for_scene"))
def _cases():
    def edges(f):
        for d in (-1.9, 0.9, 1.1, 3.0, 5.4, 8.6, 9.9):
            _ask(f, d, -2.0, 10.0, 4, "3-lane road, grid on the edges, n = 4")

    def centres(f):
        for d in (0.2, 1.9, 2.1, 6.1, 7.9):
            _ask(f, d, 0.0, 8.0, 2, "grid on the lane centres, n = 2")

    def one_layer(f):
        for d in (-1.0, 3.9, 4.1, 12.0):
            _ask(f, d, -2.0, 10.0, 1, "n = 1 (η → 1): only the two ends")

    def outside(f):
        _ask(f, -7.5, -2.0, 10.0, 6, "a target left of the road snaps to l_min")
        _ask(f, 15.0, -2.0, 10.0, 6, "a target right of the road snaps to l_max")

    def random(f):
        rng = case_rng(4)
        for _ in range(60):
            lo = float(rng.uniform(-4, 2))
            hi = lo + float(rng.uniform(1, 14))
            n = int(rng.integers(1, 25))
            d = float(rng.uniform(lo - 1, hi + 1))
            _ask(f, d, lo, hi, n, f"random span [{lo:.2f}, {hi:.2f}] m")

    def tie(f):
        got = float(np.asarray(f(4.0, -2.0, 10.0, 1), dtype=float).reshape(()))
        expect_close(got, -2.0, "exactly half-way between P_0 = -2 and P_1 = 10 (a tie): the first minimiser, "
                     "P_0, as argmin would return")

    return [
        Case("road edges, n = 4", edges),
        Case("lane centres, n = 2", centres),
        Case("one layer", one_layer),
        Case("targets outside the span", outside),
        Case("60 random spans and layer counts", random, points=2.0),
        Case("a tie goes to the lower index", tie, points=0.5),
    ]
