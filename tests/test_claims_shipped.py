"""The verdicts chapter 6 and data/results/results.md state are the ones the shipped evaluations give:
the claims are tested again here from the files under data/results (:func:`results_table.report_claims`),
results.md must hold exactly that table, and chapter 6's reading of the verdicts must name them."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from selfevo_lite import paths
from selfevo_lite.figures import plots, plots_ch6, results_table
from selfevo_lite.study import claims, consistency
from selfevo_lite.study.claims import FAILS, HOLDS, NOT_SEPARABLE, UNTESTABLE

ROOT = Path(__file__).resolve().parent.parent
CHAPTER = ROOT / "chapters" / "_src" / "06_experiments.py"

#: the verdict chapter 6's "Reading the verdicts" gives each claim, with the words it gives it in
PROSE = {
    "1a": (NOT_SEPARABLE, "Against RL the pooled episodes separate in the paper's direction, but RL's seeds"),
    "1b": (NOT_SEPARABLE, "against the rule driver the difference is within the noise"),
    "1c": (FAILS, "every one of its seeds collides more: the claim does not hold"),
    "1d": (NOT_SEPARABLE, "Against RL+RHO it collides exactly as often"),
    "2": (FAILS, "The RHO does not make the method safe: every seed collides"),
    "3": (UNTESTABLE, "the return cannot rank two methods that arrive"),
    "4": (NOT_SEPARABLE, "RL is not faster than the proposed method here (the episodes separate the other way, the seeds do not)"),
    "5a": (HOLDS, "it does pay for its speed in safety against both baselines without learning"),
    "5b": (HOLDS, "it does pay for its speed in safety against both baselines without learning"),
    "6": (UNTESTABLE, "Return (3), curves (6, 7)"),
    "7": (UNTESTABLE, "Return (3), curves (6, 7)"),
    "8": (HOLDS, "Before its first gradient step the proposed actor drives as BC+RHO does"),
    "9": (FAILS, "it leans on its own action where the basic model is the safer driver"),
    "10": (UNTESTABLE, "claim 10 is untestable here"),
}


@pytest.fixture(scope="module")
def shipped_claims():
    if not (paths.RESULTS / "parts").exists():
        pytest.skip("no shipped evaluations")
    return results_table.report_claims(plots.load_runs())


def test_results_md_holds_the_claims_the_files_give(shipped_claims):
    md = (paths.RESULTS / "results.md").read_text()
    table = "\n".join(claims.claims_markdown(shipped_claims))
    assert table in md, "results.md is stale: regenerate it with `python -m selfevo_lite figures`"


def test_chapter_6_names_the_verdicts_the_files_give(shipped_claims):
    got = {c.number: c.verdict for c in shipped_claims}
    assert got == {k: v for k, (v, _) in PROSE.items()}, "the claims changed: rewrite chapter 6's reading of them"
    text = re.sub(r"\s+", " ", " ".join(ln[2:] if ln.startswith("# ") else ln
                                        for ln in CHAPTER.read_text().splitlines()))
    missing = [k for k, (_, words) in PROSE.items() if words not in text]
    assert not missing, f"chapter 6 no longer says what it says of claims {missing}"


def test_chapter_6_reads_the_eta_rows_the_traced_files_give():
    """The η paragraph's words: BC+RHO never switches its lateral target, the learned RHO methods switch a
    few times per 100 m, and their mean peak lateral acceleration is over a hundred times BC+RHO's."""
    traced = plots_ch6.load_traced()
    if not {"bc_rho", "rl_rho", "proposed"} <= set(traced):
        pytest.skip("no shipped traced evaluations")
    switches = {m: [v for v in map(consistency.target_switches_per_100m, traced[m]["traces"]) if v is not None]
                for m in ("bc_rho", "rl_rho", "proposed")}
    peak = {m: consistency.comfort_summary(traced[m])["peak_abs_lat_accel_mps2"]["mean"] for m in switches}
    assert switches["bc_rho"] and max(switches["bc_rho"]) == 0
    for m in ("rl_rho", "proposed"):
        assert 1 <= sum(switches[m]) / len(switches[m]) < 10, (m, switches[m])
        assert peak[m] > 100 * peak["bc_rho"], peak
    text = re.sub(r"\s+", " ", " ".join(ln[2:] if ln.startswith("# ") else ln
                                        for ln in CHAPTER.read_text().splitlines()))
    assert "never switches" in text and "over a hundred times BC+RHO's" in text
