"""The results table's statistics."""

from __future__ import annotations

import math

from selfevo_lite.stats import mean_ci, t_quantile_975, wilson


def test_statistics():
    s = mean_ci([1.0, 2.0, 3.0, 4.0])
    assert s["mean"] == 2.5 and math.isclose(s["std"], 1.2909944, rel_tol=1e-6)
    assert math.isclose(s["ci95"][1] - 2.5, 3.1824 * 1.2909944 / 2, rel_tol=1e-4)
    assert math.isclose(t_quantile_975(30), 2.0423, abs_tol=2e-3)
    assert math.isclose(t_quantile_975(10), 2.2281, abs_tol=5e-3)
    lo, hi = wilson(0, 30)
    assert lo == 0.0 and 0.10 < hi < 0.12
