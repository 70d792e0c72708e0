"""The claims table's verdicts: the rule of selfevo_lite.claims on hand-built samples."""

from __future__ import annotations

import pytest

from selfevo_lite.claims import (FAILS, HOLDS, NOT_SEPARABLE, UNTESTABLE, Claim, Sample, claims_markdown,
                                 compare_means, compare_rates, paper_rows, reproduction_claims)


def sample(method, collisions, episodes=300, speeds=None, lam=None):
    """A sample with per-seed ``collisions`` (one entry and seed None: a method without training seeds) and
    per-seed mean ``speeds`` (m/s; the episodes spread ±0.5 around it)."""
    seeds = (None,) if len(collisions) == 1 else tuple(range(len(collisions)))
    speeds = speeds or [10.0] * len(collisions)
    sp = tuple(tuple(v + (0.5 if i % 2 else -0.5) for i in range(episodes)) for v in speeds)
    return Sample(method, seeds, episodes, tuple(collisions), tuple(episodes - c for c in collisions), sp,
                  tuple(tuple(640.0 for _ in range(episodes)) for _ in collisions),
                  tuple(lam or [None] * len(collisions)), "test")


def test_a_rate_claim_against_a_method_without_seeds_needs_every_seed_to_separate():
    bc = sample("bc_rho", [0])
    _, v, _ = compare_rates(sample("proposed", [22, 10, 10]), bc, -1)  # "collides less": every seed more
    assert v == FAILS
    _, v, why = compare_rates(sample("proposed", [22, 10, 0]), bc, -1)  # pooled separate, one seed does not
    assert v == NOT_SEPARABLE and "seeds do not" in why
    _, v, _ = compare_rates(sample("rl", [60, 60, 60]), bc, 1)  # "collides more"
    assert v == HOLDS


def test_two_learned_methods_are_compared_seed_by_seed():
    # the pooled episodes separate; three seeds with this spread do not, and the reason says how many would
    res, v, why = compare_rates(sample("proposed", [22, 10, 10]), sample("rl", [47, 42, 96]), -1)
    assert v == NOT_SEPARABLE and "seeds per method" in why and "Fisher p" in res
    _, v, _ = compare_rates(sample("proposed", [10, 11, 12]), sample("rl", [60, 61, 62]), -1)
    assert v == HOLDS
    _, v, why = compare_rates(sample("proposed", [10, 10, 10]), sample("rl_rho", [10, 10, 10]), -1)
    assert v == NOT_SEPARABLE and "no separation" in why


def test_speed_claims_use_the_per_seed_means():
    _, v, _ = compare_means(sample("rl", [0, 0, 0], speeds=[14.0, 14.1, 13.9]),
                            sample("proposed", [0, 0, 0], speeds=[9.0, 9.2, 9.1]), "speed", 1)
    assert v == HOLDS
    _, v, _ = compare_means(sample("rl", [0, 0, 0], speeds=[10.0, 11.5, 11.6]),
                            sample("proposed", [0, 0, 0], speeds=[12.8, 12.6, 12.9]), "speed", 1)
    assert v == NOT_SEPARABLE  # the episodes separate against the claim; three seeds with this spread do not
    _, v, _ = compare_means(sample("rl", [0, 0, 0], speeds=[9.0, 9.1, 9.2]),
                            sample("proposed", [0, 0, 0], speeds=[12.8, 12.9, 13.0]), "speed", 1)
    assert v == FAILS


def test_the_claims_table_splits_compound_claims_and_names_its_tests():
    S = {"proposed": sample("proposed", [22, 10, 10], lam=[0.93, 0.95, 0.71]), "rl": sample("rl", [47, 42, 96]),
         "rl_rho": sample("rl_rho", [13, 11, 18]), "bc_rho": sample("bc_rho", [0]), "rule": sample("rule", [7])}
    cl = reproduction_claims(S)
    numbers = [c.number for c in cl]
    assert numbers == ["1a", "1b", "1c", "1d", "2", "3", "4", "5a", "5b", "9"]
    by = {c.number: c for c in cl}
    assert by["1c"].verdict == FAILS and by["2"].verdict == FAILS and by["3"].verdict == UNTESTABLE
    assert by["1b"].verdict == NOT_SEPARABLE and by["5b"].verdict == HOLDS and by["9"].verdict == FAILS
    assert by["1c"].sample == "3 seeds × 300 vs 300 episodes"
    md = "\n".join(claims_markdown(cl))
    assert md.count("\n| 1") == 4 and "Fisher p" in md and "Newcombe" in md and "[0.0, 11.4] %" in md


def test_the_papers_own_rows_separate_none_of_its_ranking():
    rows = {r.method: r for r in paper_rows()}
    assert rows["proposed"].ci95[1] == pytest.approx(0.1135, abs=5e-5)
    assert all(r.p_vs_proposed > 0.05 for r in rows.values() if r.p_vs_proposed is not None)


def test_a_claim_takes_only_the_four_verdicts():
    with pytest.raises(ValueError):
        Claim("1", "x", "VI", "t", "s", "r", "probably", "why")
    assert Claim("1", "x", "VI", "t", "s", "r", HOLDS, "why").holds is True
