"""The shipped files in data/ are written only with --force: without it a command refuses at once, says where
to write instead and leaves data/ and data/MANIFEST as they were, so verify-data still catches a changed file."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _cli import ROOT, data_files, no_work, refused  # noqa: E402,F401  (no_work: a fixture)

from selfevo_lite import config, manifest, paths  # noqa: E402
from selfevo_lite.cli import main  # noqa: E402


@pytest.mark.parametrize("argv, option", [
    (["evaluate", "--method", "rule", "--episodes", "1", "--out", "data/results/eval_rule.json"], "--out"),
    (["evaluate-all", "--methods", "rule"], "output data/results"),
    (["train", "--method", "rl", "--run-dir", "data/runs/rl/0"], "--run-dir"),
    (["train-all"], "output data/runs"),
    (["sweep", "--allow-dirty", "--methods", "rl"], "output data/runs"),
    (["figures"], "output data/results"),
    (["calibrate-env", "--episodes", "1"], "--out data/results/calibration.json"),
    (["make-demos", "--out", "data/demos/expert_demos.npz"], "--out"),
    (["train-bc", "--out", "data/models/basic_model.pt"], "--out"),
    (["record-episodes", "--scenario", "real_vehicle_test", "--methods", "rule"], "output data/episodes"),
    (["rho-bench"], "--out data/results/rho_bench.json"),
    (["rho-ablation", "--rho", "pedestrian_lookahead=yield", "--tag", "t"], "output data/results/ablation"),
    (["crash-rerun", "--rho", "pedestrian_lookahead=yield"], "output data/results/crash_rerun_proposed.json"),
    (["architecture", "--out", "data/results/architecture.png"], "--out"),
    (["grade", "chapters/01_driving_mdp.ipynb", "--out", "data/results/results.json"], "--out"),
    (["grade-all", "chapters", "--csv", "data/results/grades.csv"], "--csv"),
    (["grade-all", "chapters", "--csv", "runs_local/grades.csv", "--json-dir", "data/results"], "--json-dir"),
    (["student-pack", "data/pack"], "OUT"),
    (["autograder", "data/autograder.zip"], "OUT"),
], ids=lambda x: x[0] if isinstance(x, list) else None)
def test_writing_into_data_needs_force_and_says_where_to_write_instead(argv, option, capsys, monkeypatch, no_work):
    monkeypatch.chdir(ROOT)
    before = data_files()
    line = refused(argv, capsys)
    assert line.startswith(f"error: {option}") and "lies in data/" in line and "--force" in line, line
    assert "runs_local/" in line or "SELFEVO_DATA" in line, line  # where to write instead
    assert data_files() == before


def test_force_and_a_copy_of_the_data_are_let_through(tmp_path):
    shipped = paths.SHIPPED / "results" / "eval_rule.json"
    with pytest.raises(config.UserError, match="pass --force"):
        manifest.refuse_unforced(shipped, False, "--out", "e.g. --out runs_local/eval_rule.json")
    manifest.refuse_unforced(shipped, True, "--out", "")
    manifest.refuse_unforced(tmp_path / "data" / "results" / "eval_rule.json", False, "--out", "")  # SELFEVO_DATA copy


@pytest.fixture()
def shipped_copy(tmp_path, monkeypatch) -> tuple[Path, Path]:
    """(data folder, its results/eval_rule.json): a one-file copy of data/ with its MANIFEST line, that
    ``paths`` takes for the shipped data."""
    data = tmp_path / "data"
    (data / "results").mkdir(parents=True)
    shipped = data / "results" / "eval_rule.json"
    shipped.write_text('{"method": "rule"}\n')
    manifest.record(shipped, "python -m selfevo_lite evaluate --method rule", data / "MANIFEST")
    for name, value in (("SHIPPED", data.resolve()), ("DATA", data.resolve()), ("MANIFEST", data / "MANIFEST")):
        monkeypatch.setattr(paths, name, value)
    return data, shipped


def test_a_refused_write_leaves_the_manifest_able_to_catch_a_changed_file(shipped_copy, capsys):
    """evaluate without --force does not re-bless a file; a shipped file changed by hand is still reported."""
    data, shipped = shipped_copy
    refused(["evaluate", "--method", "rule", "--episodes", "1", "--out", str(shipped)], capsys)
    assert manifest.verify(data / "MANIFEST") == []
    shipped.write_text('{"method": "rule", "edited": true}\n')
    assert manifest.verify(data / "MANIFEST") == ["results/eval_rule.json: sha256 differs from " + str(data / "MANIFEST")]
    assert main(["verify-data"]) == 1 and "sha256 differs" in capsys.readouterr().out


def test_with_force_the_file_is_written_and_its_manifest_line_follows(shipped_copy, capsys):
    """evaluate --force into the shipped folder writes the result and records its new sha256 and command."""
    data, shipped = shipped_copy
    argv = ["evaluate", "--method", "rule", "--episodes", "1", "--no-progress", "--out", str(shipped), "--force"]
    assert main(argv) == 0, capsys.readouterr().err
    line = manifest.read(data / "MANIFEST")["results/eval_rule.json"]
    assert line["sha256"] == manifest.sha256_of(shipped) and line["command"].endswith("--force")
    assert manifest.verify(data / "MANIFEST") == [] and '"episodes_total": 1' in shipped.read_text()
