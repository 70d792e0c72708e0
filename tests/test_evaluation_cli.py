"""The evaluation commands (selfevo_lite.study.evaluation_cli): evaluate on a scenario, policy paths,
evaluate-all's recorded paths."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from selfevo_lite import paths
from selfevo_lite.study.evaluation_cli import cli_evaluate

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow  # evaluate in a subprocess, as a reader types it
def test_evaluate_on_a_scenario_writes_the_chapter6_schema(tmp_path):
    out = tmp_path / "rvt.json"
    r = subprocess.run([sys.executable, "-m", "selfevo_lite", "evaluate", "--method", "rule", "--scenario",
                        "real_vehicle_test", "--episodes", "1", "--seed", "0", "--out", str(out), "--no-progress"],
                       capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr

    res = json.loads(out.read_text())
    assert res["scenario"] == "real_vehicle_test" and res["method"] == "rule"
    for key in ("cumulative_reward", "avg_speed", "collision_rate", "success_rate", "episodes", "seed"):
        assert key in res, f"evaluate --scenario JSON lacks {key!r}"
    bad = subprocess.run([sys.executable, "-m", "selfevo_lite", "evaluate", "--method", "rule", "--scenario",
                          "nowhere", "--episodes", "1", "--out", str(tmp_path / "x.json")],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert bad.returncode == 2 and "real_vehicle_test" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.slow  # evaluate in a subprocess, as a reader types it
def test_evaluate_takes_a_relative_policy_path_and_names_a_missing_one(tmp_path):
    pol = "data/runs/proposed/0/policy.pt"
    if not (ROOT / pol).exists():
        pytest.fail(f"{pol} is not shipped")
    out = tmp_path / "p.json"
    r = subprocess.run([sys.executable, "-m", "selfevo_lite", "evaluate", "--method", "proposed", "--policy", pol,
                        "--episodes", "1", "--seed", "1000", "--out", str(out), "--no-progress"],
                       capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    bad = subprocess.run([sys.executable, "-m", "selfevo_lite", "evaluate", "--method", "proposed", "--policy",
                          "nowhere/policy.pt", "--episodes", "1", "--out", str(tmp_path / "x.json")],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.strip().count("\n") == 0 and "nowhere/policy.pt" in bad.stderr and "not found" in bad.stderr


def test_evaluate_all_records_paths_relative_to_the_working_directory(tmp_path, monkeypatch):
    """evaluate-all's commands (and so data/MANIFEST) name data/... as run from the repository root, not
    the folders of the machine it ran on; a path outside the working directory stays as given."""
    from selfevo_lite.study import evaluation_cli

    root = tmp_path / "repo"
    (root / "data" / "runs" / "rl" / "0").mkdir(parents=True)
    (root / "data" / "runs" / "rl" / "0" / "policy.pt").write_text("actor")
    monkeypatch.setattr(paths, "RUNS", root / "data" / "runs")
    monkeypatch.setattr(paths, "RESULTS", root / "data" / "results")
    calls = []
    monkeypatch.setattr(evaluation_cli, "cli_evaluate", lambda argv: calls.append(argv) or 0)
    monkeypatch.chdir(root)
    assert evaluation_cli.cli_evaluate_all(["--methods", "rl", "--seeds", "0", "--episodes", "3"]) == 0
    evaluate, merge = calls
    assert evaluate[evaluate.index("--policy") + 1] == "data/runs/rl/0/policy.pt"
    assert evaluate[evaluate.index("--out") + 1] == "data/results/parts/eval_rl_s0.json"
    assert merge[:2] == ["--merge", "data/results/parts/eval_rl_s0.json"]
    assert merge[merge.index("--out") + 1] == "data/results/eval_rl.json"
    assert evaluation_cli._cli_path(tmp_path / "elsewhere.json") == str(tmp_path / "elsewhere.json")



def test_json_is_the_same_option_as_out(tmp_path):
    """The shipped files' recorded commands spell evaluate's --out as --json: both write the same evaluation."""
    got = {}
    for spelling in ("--out", "--json"):
        out = tmp_path / f"{spelling.strip('-')}.json"
        assert cli_evaluate(["--method", "rule", "--episodes", "1", "--seed", "1000", spelling, str(out),
                             "--no-progress"]) == 0
        got[spelling] = json.loads(out.read_text())
    for key in ("episodes", "decisions", "cumulative_reward", "collisions", "success_rate"):  # all but the wall times
        assert got["--out"][key] == got["--json"][key], key
    assert got["--out"]["provenance"]["command"].endswith(f"--out {tmp_path / 'out.json'} --no-progress")
