"""Chapter-4 grader: passes on the reference solution, fails helpfully on wrong ones."""

import numpy as np

from selfevo_lite.exercises.grader import check
from _solutions import failure_messages as _msgs, load_solutions  # noqa: E402

sol = load_solutions("ch04")


def test_reference_solution_passes():
    v = check("ch04.snap_lateral", sol.snap_lateral, verbose=False)
    assert v.passed, v.report()


def test_package_answer_is_refused():
    from selfevo_lite import discretise
    from selfevo_lite.discretise import lateral_grid, snap_lateral

    def via_module(d, lo, hi, n):
        return discretise.snap_lateral(d, lo, hi, n)

    def via_grid(d, lo, hi, n):  # the grid from the package, only the argmin written
        grid = lateral_grid(lo, hi, n)
        return float(grid[np.argmin(np.abs(grid - d))])

    for shortcut in (snap_lateral, via_module, via_grid):
        v = check("ch04.snap_lateral", shortcut, verbose=False)
        assert v.score == 0 and "implement this yourself" in _msgs(v), v.report()
    assert discretise.snap_lateral is snap_lateral


def test_rounding_without_clipping_fails():
    def no_clip(d, lo, hi, n):  # forgets that targets outside the span snap to its ends
        dx = (hi - lo) / n
        return lo + round((d - lo) / dx) * dx

    v = check("ch04.snap_lateral", no_clip, verbose=False)
    assert not v.passed
    assert "outside" in " ".join(name for name, ok, _ in v.results if not ok)
    assert "not a grid point" in _msgs(v)


def test_grid_with_n_points_fails():
    def n_points(d, lo, hi, n):  # P_0..P_{n-1}: one point short
        grid = np.linspace(lo, hi, n)
        return float(grid[np.argmin(np.abs(grid - d))]) if n > 1 else lo

    v = check("ch04.snap_lateral", n_points, verbose=False)
    assert not v.passed and "should be" in _msgs(v)


def test_template_fails_cleanly():
    def template(d, lo, hi, n):
        raise NotImplementedError("snap d_f to the grid")

    v = check("ch04.snap_lateral", template, verbose=False)
    assert v.score == 0 and "NotImplementedError" in v.report()
