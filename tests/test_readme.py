"""The README's headline table shows what data/results/results.json says (it is copied from results.md,
which ``python -m selfevo_lite figures`` writes): a re-evaluation that changes a number fails here until
the README is updated."""

import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LABELS = {"RL": "rl", "Rule based": "rule", "BC+RHO": "bc_rho", "RL+RHO": "rl_rho", "Proposed": "proposed"}
ROW = re.compile(r"^\| (?P<label>[^|]+?) \| (?P<paper>[^|]+) \| (?P<first30>[^|]+) \| (?P<full>[^|]+) \|$")


def _cell(res: dict, with_n: bool) -> str:
    txt = (f"{res['cumulative_reward']['mean']:.2f} / {res['avg_speed']['mean']:.2f} / "
           f"{100 * res['collision_rate']:.1f} %")
    return txt + (f" ({res['episodes_total']})" if with_n else "")


def test_readme_table_matches_the_results():
    views = json.loads((ROOT / "data" / "results" / "results.json").read_text())["views"]
    rows = {}
    for line in (ROOT / "README.md").read_text().splitlines():
        m = ROW.match(line.strip())
        if m and m["label"] in LABELS:
            rows[m["label"]] = m
    assert sorted(rows) == sorted(LABELS), f"README table rows: {sorted(rows)}"
    for label, m in rows.items():
        method = LABELS[label]
        assert m["first30"].strip() == _cell(views["first30"][method], False), (label, "30 runs")
        assert m["full"].strip() == _cell(views["full"][method], True), (label, "every episode")
