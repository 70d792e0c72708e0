"""The claims table's verdicts: the rule of selfevo_lite.study.claims on hand-built samples."""

from __future__ import annotations

import pytest

from selfevo_lite.study.stats import summarise

from selfevo_lite.study.claims import (FAILS, HOLDS, NOT_SEPARABLE, UNTESTABLE, Claim, Sample, claims_markdown,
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


def test_claim_2_is_refuted_by_one_collision_and_holds_only_with_the_adversarial_variant():
    from selfevo_lite.study.claims import safety_claim

    c = safety_claim(sample("proposed", [2, 0, 0]))
    assert c.verdict == FAILS and "1 of 3 training seeds" in c.reason
    assert safety_claim(sample("proposed", [2, 1, 3])).reason.startswith("every training seed's policy collides")
    c = safety_claim(sample("proposed", [0, 0, 0], episodes=100))
    assert c.verdict == NOT_SEPARABLE and "adversarial" in c.reason and "[Wilson 0.0, 1.3]" in c.result
    c = safety_claim(sample("proposed", [0, 0, 0], episodes=100), sample("proposed", [0, 0, 0], episodes=50))
    assert c.verdict == HOLDS and c.sample == "3 seeds × 100 + 3 seeds × 50 adversarial"
    c = safety_claim(sample("proposed", [0, 0, 0], episodes=100), sample("proposed", [0, 1, 0], episodes=50))
    assert c.verdict == FAILS and "worst moment" in c.reason


def test_claim_9_reads_its_verdict_and_reason_from_the_sample():
    S = {"proposed": sample("proposed", [0, 0, 0], lam=[0.20, 0.25, 0.22]), "bc_rho": sample("bc_rho", [0])}
    c9 = next(c for c in reproduction_claims(S) if c.number == "9")
    assert c9.verdict == HOLDS and "λ < ½" in c9.reason and "safer driver" not in c9.reason
    S["proposed"] = sample("proposed", [5, 6, 7], lam=[0.9, 0.92, 0.95])
    c9 = next(c for c in reproduction_claims(S) if c.number == "9")
    assert c9.verdict == FAILS and "safer driver" in c9.reason


def _evaluation(method, collisions_per_seed, episodes, seeds=(0, 1, 2)):
    """A minimal evaluation JSON: ``collisions_per_seed[i]`` of the first episodes of seed i collide."""
    recs, per_seed = [], []
    for s, c in zip(seeds, collisions_per_seed):
        for i in range(episodes):
            recs.append({"seed": 1000 + i, "train_seed": s, "crashed": i < c, "arrived": i >= c,
                         "avg_speed": 10.0 + 0.1 * (i % 3), "return": 640.0, "step_outs": [], "decisions": 80,
                         "wall_s": 1.0})
        per_seed.append({"train_seed": s, "lambda_mean": None})
    return {**summarise(method, recs), "method": method, "train_seeds": [s for s in seeds if s is not None],
            "episodes": episodes, "seed": 1000, "per_seed": per_seed, "episode_records": recs}


def _write_safety_layer_files(root):
    import json

    from selfevo_lite.study.claims import SAFETY_LAYER_FILES, SAMPLE_FILES

    files = {SAFETY_LAYER_FILES["proposed"]: _evaluation("proposed", [0, 0, 0], 20),
             SAFETY_LAYER_FILES["rl_rho"]: _evaluation("rl_rho", [1, 0, 0], 20),
             SAFETY_LAYER_FILES["bc_rho"]: _evaluation("bc_rho", [0], 60, seeds=(None,)),
             SAMPLE_FILES["rule"]: _evaluation("rule", [3], 60, seeds=(None,))}
    for rel, ev in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(json.dumps(ev))


def _write_adversarial(root):
    import json

    from selfevo_lite.study.claims import ADVERSARIAL_FILES

    adv = root / ADVERSARIAL_FILES["proposed"]
    adv.parent.mkdir(parents=True)
    adv.write_text(json.dumps(_evaluation("proposed", [0, 0, 0], 10)))


def test_the_safety_layer_claims_read_the_layer_files_and_the_adversarial_variant(tmp_path):
    from selfevo_lite.study.claims import SAFETY_LAYER_FILES, safety_layer_claims

    _write_safety_layer_files(tmp_path)
    with pytest.raises(FileNotFoundError, match="adversarial"):
        safety_layer_claims(tmp_path)  # claim 2's test is not there: no table without it
    _write_adversarial(tmp_path)
    by = {c.number: c for c in safety_layer_claims(tmp_path)}
    assert set(by) == {"1b", "1c", "1d", "2", "3"}  # no RL evaluation here: its claims are left out
    assert by["2"].verdict == HOLDS and "0/30 collisions" in by["2"].result
    assert by["1c"].sample == "3 seeds × 20 vs 60 episodes" and by["1c"].verdict == NOT_SEPARABLE
    (tmp_path / SAFETY_LAYER_FILES["bc_rho"]).unlink()
    with pytest.raises(FileNotFoundError, match="bc_rho_reachable"):
        safety_layer_claims(tmp_path)


def test_results_md_gets_the_safety_layer_claims_when_asked(tmp_path):
    from selfevo_lite.figures import results_table

    _write_safety_layer_files(tmp_path)
    _write_adversarial(tmp_path)
    md, data = results_table.results_table({}, {}, refs={}, results_dir=tmp_path)
    assert "## The claims with the safety layer" not in md and "claims_safety_layer" not in data
    md, data = results_table.results_table({}, {}, refs={}, results_dir=tmp_path, safety_layer=True)
    after = md.split("## The claims with the safety layer")[1]
    assert "| 2 | an actor approximator based on RHO ensures" in after and "**holds**" in after
    assert "Wilson 95 % | Fisher p against 0/30" not in after  # the paper's rows are printed once, above
    assert [c["number"] for c in data["claims_safety_layer"]] == ["1b", "1c", "1d", "2", "3"]


def test_agreement_lines_name_each_quantity_its_interval_and_the_side():
    from selfevo_lite.figures import results_table
    ag = {"rows": [{"label": "speed", "a": 10.0, "a_ci95": [9.5, 10.5], "b": 7.7, "b_ci95": [7.5, 7.9],
                    "unit": "m/s", "separation": 1},
                   {"label": "collision rate", "a": 4.0, "a_ci95": [2.3, 6.9], "b": 5.0, "b_ci95": [3.0, 8.0],
                    "unit": "%", "separation": 0}]}
    lines = results_table.agreement_lines(ag)
    assert len(lines) == 2
    assert lines[0].split() == ["speed", "10.00", "[", "9.50,", "10.50]", "vs", "7.70", "[", "7.50,", "7.90]", "m/s", "higher"]
    assert lines[1].endswith("overlap") and "collision rate" in lines[1]
