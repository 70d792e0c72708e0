"""Chapter 6: the tests of significance of the claims (scipy.stats); the summaries and intervals they
start from are in :mod:`selfevo_lite.study.stats`.

| function | returns |
|---|---|
| :func:`fisher_p` (k1, n1, k2, n2), :func:`boschloo_p` | exact two-proportion tests, two- or one-sided |
| :func:`welch` (x, y) | :class:`Welch`: t-test of two means: difference, its 95 % interval, t, df, two-sided p |
| :func:`seeds_needed` (diff, sd_a, sd_b) | seeds per method for Welch's test to separate a difference with 80 % power |

Rates are tested with exact tests because the samples are small and the counts near zero, where the
normal approximation fails; means with Welch's t because the methods' spreads differ (BC+RHO's
returns barely vary, RL's do).
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

from scipy import stats as _sp


def fisher_p(k1: int, n1: int, k2: int, n2: int, alternative: str = "two-sided") -> float:
    """Fisher's exact test of k1/n1 against k2/n2 (``scipy.stats.fisher_exact`` on the 2×2 table);
    ``alternative`` 'greater' asks whether the first rate is higher, 'less' lower."""
    return float(_sp.fisher_exact([[k1, n1 - k1], [k2, n2 - k2]], alternative=alternative).pvalue)


def boschloo_p(k1: int, n1: int, k2: int, n2: int, alternative: str = "two-sided") -> float:
    """Boschloo's exact test (unconditional, uniformly more powerful than Fisher's) of k1/n1 against
    k2/n2 (``scipy.stats.boschloo_exact``); ``alternative`` as in :func:`fisher_p`."""
    if k1 + k2 == 0 or k1 + k2 == n1 + n2:  # nothing to test: every episode alike
        return 1.0
    return float(_sp.boschloo_exact([[k1, k2], [n1 - k1, n2 - k2]], alternative=alternative).pvalue)


@dataclass(frozen=True)
class Welch:
    """Welch's t-test of mean(x) − mean(y): ``diff`` and its 95 % interval ``ci95``, ``t``, Welch–
    Satterthwaite ``df`` and the two-sided ``p`` (NaN where a side has fewer than 2 values or no spread)."""

    diff: float
    ci95: tuple[float, float]
    t: float
    df: float
    p: float
    n: tuple[int, int]


def welch(x: list[float], y: list[float]) -> Welch:
    """:class:`Welch` of the values ``x`` against ``y`` (e.g. the per-seed mean speeds of two methods).
    A side with one value enters as a constant (its variance 0: a method without training seeds)."""
    x, y = [float(v) for v in x], [float(v) for v in y]
    nx, ny = len(x), len(y)
    mx, my = sum(x) / nx, sum(y) / ny
    vx = statistics.variance(x) / nx if nx > 1 else 0.0
    vy = statistics.variance(y) / ny if ny > 1 else 0.0
    se2 = vx + vy
    d = mx - my
    if se2 <= 0:
        return Welch(d, (math.nan, math.nan), math.nan, math.nan, math.nan, (nx, ny))
    df = se2 ** 2 / ((vx ** 2 / (nx - 1) if nx > 1 else 0.0) + (vy ** 2 / (ny - 1) if ny > 1 else 0.0))
    t = d / math.sqrt(se2)
    q = float(_sp.t.ppf(0.975, df))
    h = q * math.sqrt(se2)
    return Welch(d, (d - h, d + h), t, df, float(2 * _sp.t.sf(abs(t), df)), (nx, ny))


def seeds_needed(diff: float, sd_a: float, sd_b: float, power: float = 0.8, limit: int = 1000) -> int | None:
    """The fewest training seeds per method (equal numbers) for a two-sided Welch test at 5 % to separate
    a true difference ``diff`` between methods whose per-seed values spread with standard deviations
    ``sd_a``, ``sd_b``, with probability ``power`` (noncentral t); None beyond ``limit`` or for a zero
    difference. A pilot estimate (Colas et al. 2018): the spreads come from the few seeds there are."""
    if diff == 0 or not math.isfinite(diff):
        return None
    var = sd_a ** 2 + sd_b ** 2
    if var <= 0:
        return 2
    for n in range(2, limit + 1):
        se = math.sqrt(var / n)
        df = (var / n) ** 2 / ((sd_a ** 2 / n) ** 2 / (n - 1) + (sd_b ** 2 / n) ** 2 / (n - 1))
        q = float(_sp.t.ppf(0.975, df))
        nc = abs(diff) / se
        if float(_sp.nct.sf(q, df, nc) + _sp.nct.cdf(-q, df, nc)) >= power:
            return n
    return None
