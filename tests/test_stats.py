"""The results table's statistics."""

from __future__ import annotations

import math

from selfevo_lite.stats import (FAILS, HOLDS, UNSEPARATED, mean_ci, pooled_mean_ci, separation, speed_ci, t_quantile_975,
                                verdict, wilson)


def test_statistics():
    s = mean_ci([1.0, 2.0, 3.0, 4.0])
    assert s["mean"] == 2.5 and math.isclose(s["std"], 1.2909944, rel_tol=1e-6)
    assert math.isclose(s["ci95"][1] - 2.5, 3.1824 * 1.2909944 / 2, rel_tol=1e-4)
    assert math.isclose(t_quantile_975(30), 2.0423, abs_tol=2e-3)
    assert math.isclose(t_quantile_975(10), 2.2281, abs_tol=5e-3)
    lo, hi = wilson(0, 30)
    assert lo == 0.0 and 0.10 < hi < 0.12


def test_pooled_interval_is_the_interval_of_the_union():
    a, b = [640.0, 641.5, 642.0, 639.0, 643.0], [600.0, 642.0, 641.0, 644.0, 630.0]
    ga, gb = mean_ci(a), mean_ci(b)
    pooled = pooled_mean_ci([(ga["mean"], ga["std"], 5), (gb["mean"], gb["std"], 5)])
    union = mean_ci(a + b)
    assert pooled["n"] == 10 and math.isclose(pooled["mean"], union["mean"]) and math.isclose(pooled["std"], union["std"])
    assert all(math.isclose(p, u) for p, u in zip(pooled["ci95"], union["ci95"]))
    assert pooled_mean_ci([])["mean"] is None


def test_verdicts_need_separated_intervals():
    assert separation([2, 3], [0, 1]) == 1 and separation([0, 1], [2, 3]) == -1 and separation([0, 2], [1, 3]) == 0
    assert separation([None, None], [0, 1]) == 0
    assert verdict([1, 1]) == HOLDS and verdict([1, 0]) == UNSEPARATED and verdict([1, -1]) == FAILS and verdict([]) == UNSEPARATED
    lo, hi = speed_ci({"mean": 10.0, "std": 2.0}, 25)
    assert math.isclose(hi - 10.0, t_quantile_975(24) * 2.0 / 5.0) and math.isclose(10.0 - lo, hi - 10.0)
