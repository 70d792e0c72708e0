"""The results table's statistics (selfevo_lite.study.stats) and the claims' tests of significance
(selfevo_lite.study.significance)."""

from __future__ import annotations

import math
import subprocess
import sys

import scipy.stats

from selfevo_lite.study.significance import boschloo_p, fisher_p, seeds_needed, welch
from selfevo_lite.study.stats import (FAILS, HOLDS, UNSEPARATED, mean_ci, newcombe, pooled_mean_ci, separation, speed_ci,
                                t_quantile_975, verdict, wilson, zero_event_upper)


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


def test_exact_tests_and_intervals_match_known_values():
    # one-sided Fisher of 12/300 against 0/100 (the book's table before every method ran on 300 episodes)
    assert math.isclose(fisher_p(12, 300, 0, 100, "greater"), 0.0299, abs_tol=5e-4)
    assert fisher_p(12, 300, 0, 100, "less") > 0.99
    assert fisher_p(12, 300, 0, 100) > fisher_p(12, 300, 0, 100, "greater")  # two-sided is larger
    assert boschloo_p(12, 300, 0, 100, "greater") <= fisher_p(12, 300, 0, 100, "greater")  # more powerful
    assert boschloo_p(0, 30, 0, 30) == 1.0
    # the paper's 0/30: Wilson [0, 11.35 %]; the exact one-sided 95 % bound 9.50 %, 0.99 % after 0/300
    assert math.isclose(wilson(0, 30)[1], 0.1135, abs_tol=5e-5)
    assert math.isclose(zero_event_upper(30), 0.0950, abs_tol=5e-5)
    assert math.isclose(zero_event_upper(300), 0.00994, abs_tol=5e-6)
    # Newcombe (1998), Table II, example (a): 56/70 − 48/80, method 10: [0.0524, 0.3339]
    lo, hi = newcombe(56, 70, 48, 80)
    assert math.isclose(lo, 0.0524, abs_tol=1e-4) and math.isclose(hi, 0.3339, abs_tol=1e-4)
    lo, hi = newcombe(0, 300, 0, 300)
    assert lo < 0 < hi  # no events on either side: the interval still has width


def test_welch_and_the_seeds_a_separation_needs():
    x, y = [10.0, 11.5, 11.6], [12.8, 12.6, 12.9]
    w = welch(x, y)
    ref = scipy.stats.ttest_ind(x, y, equal_var=False)
    assert math.isclose(w.t, ref.statistic) and math.isclose(w.p, ref.pvalue)
    assert w.ci95[0] < w.diff < w.ci95[1] < 0.5 and w.n == (3, 3)
    one = welch([0.93, 0.95, 0.71], [0.5])  # against a constant: a one-sample t-test
    assert math.isclose(one.p, scipy.stats.ttest_1samp([0.93, 0.95, 0.71], 0.5).pvalue)
    assert math.isnan(welch([1.0, 1.0], [1.0, 1.0]).p)
    # Cohen's d = 1 at 5 % and 80 % power: 17 per group; a larger difference needs fewer
    assert seeds_needed(1.0, 1.0, 1.0) == 17
    assert seeds_needed(2.0, 1.0, 1.0) < 17 and seeds_needed(0.0, 1.0, 1.0) is None


def test_summarising_a_run_does_not_load_scipy_stats():
    """evaluate and train summarise every run with selfevo_lite.study.stats; importing them must not pay for
    scipy.stats (over a second per process), which only the claims' tests of significance need."""
    code = ("import sys, selfevo_lite.train.training; "  # training imports evaluation
            "print(sorted(m for m in sys.modules if m.startswith('scipy.stats')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]", r.stdout
