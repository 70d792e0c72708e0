"""The CLI entry point, data paths, quick mode, config helpers and the manifest."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from selfevo_lite import __version__, config, manifest, paths
from selfevo_lite.cli import COMMANDS, main

ROOT = Path(__file__).resolve().parent.parent


def test_help_lists_every_command():
    r = subprocess.run([sys.executable, "-m", "selfevo_lite", "--help"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    for name in COMMANDS:
        assert name in r.stdout


def test_help_imports_neither_highway_env_nor_torch():
    """gymnasium's registry is imported (the package registers its env), the env and the heavy libraries are not."""
    code = ("import sys\nfrom selfevo_lite.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print([m for m in ('highway_env', 'torch', 'ray', 'selfevo_lite.env') if m in sys.modules])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0 and r.stdout.strip().splitlines()[-1] == "[]", r.stdout + r.stderr


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_command_has_help(name, capsys):
    """Each command's ``--help`` prints its usage and exits 0 (in this process: the commands' modules are
    imported once for all of them; the subprocess test above covers the entry point)."""
    with pytest.raises(SystemExit) as exc:
        main([name, "--help"])
    assert exc.value.code == 0, f"'{name} --help' exited {exc.value.code}"
    assert "usage" in capsys.readouterr().out.lower()


def test_version():
    r = subprocess.run([sys.executable, "-m", "selfevo_lite", "--version"], capture_output=True, text=True)
    assert __version__ in r.stdout


def test_quick_mode(monkeypatch):
    monkeypatch.setenv("SELFEVO_QUICK", "1")
    assert paths.quick() and paths.scale(1000, 10) == 10
    monkeypatch.setenv("SELFEVO_QUICK", "0")
    assert not paths.quick() and paths.scale(1000, 10) == 1000
    with pytest.raises(ValueError):
        paths.scale(-1, 1)


def test_paths_point_into_repo():
    assert paths.DATA == (ROOT / "data").resolve()
    assert paths.MANIFEST.parent == paths.DATA


@dataclasses.dataclass
class _Cfg:
    a: float = 1.0

    def __post_init__(self):
        config.check(config.finite(self.a) and self.a > 0, "_Cfg", "a", self.a, "a positive number")


def test_config_from_dict_rejects_unknown_and_bad():
    assert config.from_dict(_Cfg, {"a": 2.0}).a == 2.0
    with pytest.raises(ValueError, match="unknown config key"):
        config.from_dict(_Cfg, {"b": 1})
    with pytest.raises(ValueError, match=r"_Cfg.a = -1.*positive"):
        config.from_dict(_Cfg, {"a": -1})


def test_manifest_roundtrip(tmp_path):
    man = tmp_path / "MANIFEST"
    f = tmp_path / "x" / "file.bin"
    f.parent.mkdir()
    f.write_bytes(b"hello")
    digest = manifest.record(f, "python -m selfevo_lite something --seed 0", manifest=man)
    assert manifest.read(man)["x/file.bin"]["sha256"] == digest
    assert manifest.verify(man) == []
    f.write_bytes(b"changed")
    assert any("sha256 differs" in p for p in manifest.verify(man))
    (tmp_path / "y.bin").write_bytes(b"?")
    assert any("not listed" in p for p in manifest.verify(man))


def test_shipped_data_matches_manifest():
    problems = manifest.verify()
    assert not problems, "data/ and data/MANIFEST disagree:\n" + "\n".join(problems)


def test_provenance_has_versions():
    p = manifest.provenance("cmd", seed=3)
    assert p["seed"] == 3 and p["versions"]["torch"].startswith("2.13.0")


def test_evaluate_on_a_scenario_writes_the_chapter6_schema(tmp_path):
    out = tmp_path / "rvt.json"
    r = subprocess.run([sys.executable, "-m", "selfevo_lite", "evaluate", "--method", "rule", "--scenario",
                        "real_vehicle_test", "--episodes", "1", "--seed", "0", "--json", str(out), "--no-progress"],
                       capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    import json

    res = json.loads(out.read_text())
    assert res["scenario"] == "real_vehicle_test" and res["method"] == "rule"
    for key in ("cumulative_reward", "avg_speed", "collision_rate", "success_rate", "episodes", "seed"):
        assert key in res, f"evaluate --scenario JSON lacks {key!r}"
    bad = subprocess.run([sys.executable, "-m", "selfevo_lite", "evaluate", "--method", "rule", "--scenario",
                          "nowhere", "--episodes", "1", "--json", str(tmp_path / "x.json")],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert bad.returncode == 2 and "real_vehicle_test" in bad.stderr and "Traceback" not in bad.stderr


def test_evaluate_takes_a_relative_policy_path_and_names_a_missing_one(tmp_path):
    pol = "data/runs/proposed/0/policy.pt"
    if not (ROOT / pol).exists():
        pytest.fail(f"{pol} is not shipped")
    out = tmp_path / "p.json"
    r = subprocess.run([sys.executable, "-m", "selfevo_lite", "evaluate", "--method", "proposed", "--policy", pol,
                        "--episodes", "1", "--seed", "1000", "--json", str(out), "--no-progress"],
                       capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    bad = subprocess.run([sys.executable, "-m", "selfevo_lite", "evaluate", "--method", "proposed", "--policy",
                          "nowhere/policy.pt", "--episodes", "1", "--json", str(tmp_path / "x.json")],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.strip().count("\n") == 0 and "nowhere/policy.pt" in bad.stderr and "not found" in bad.stderr


def _one_error_line(capsys, argv):
    """Run the CLI in-process on bad input: exit status 2 and one line 'error: ...' on stderr (returned)."""
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err, err
    return err


def test_user_errors_are_one_line_and_exit_2(tmp_path, capsys):
    js = ["--json", str(tmp_path / "x.json"), "--no-progress"]
    err = _one_error_line(capsys, ["evaluate", "--method", "rule", "--episodes", "-3"] + js)
    assert "--episodes" in err and "'-3'" in err and "int >= 0" in err
    err = _one_error_line(capsys, ["evaluate", "--method", "rule", "--episodes", "0"] + js)
    assert "episodes = 0" in err and ">= 1" in err
    err = _one_error_line(capsys, ["evaluate", "--method", "proposed", "--policy", str(tmp_path / "none.pt")] + js)
    assert "none.pt" in err and "not found" in err
    # a damaged policy.pt or policy.json, named
    src = ROOT / "data" / "runs" / "proposed" / "0" / "policy.pt"
    pol = tmp_path / "policy.pt"
    pol.write_bytes(b"junk")
    pol.with_suffix(".json").write_text(src.with_suffix(".json").read_text())
    err = _one_error_line(capsys, ["evaluate", "--method", "proposed", "--policy", str(pol)] + js)
    assert str(pol) in err and "sha256 differs" in err
    pol.with_suffix(".json").write_text("{not json")
    err = _one_error_line(capsys, ["evaluate", "--method", "proposed", "--policy", str(pol)] + js)
    assert "policy.json: unreadable policy JSON" in err
    (tmp_path / "part.json").write_text("[1, 2]")
    err = _one_error_line(capsys, ["evaluate", "--merge", str(tmp_path / "part.json"), "--json", str(tmp_path / "m.json")])
    assert "part.json: not a valid evaluation JSON" in err and "JSON object" in err
    (tmp_path / "part.json").write_text('{"method": "rule", "seed": 1000}')
    err = _one_error_line(capsys, ["evaluate", "--merge", str(tmp_path / "part.json"), "--json", str(tmp_path / "m.json")])
    assert "part.json: not a valid evaluation JSON" in err and "lacks episodes, episode_records" in err
    # a bad config value, a bad count
    err = _one_error_line(capsys, ["train", "--method", "rl", "--set", "gamma=1.5", "--no-progress"])
    assert "TrainConfig.gamma = 1.5" in err and "(0, 1)" in err
    err = _one_error_line(capsys, ["train", "--method", "rl", "--set", "net_arch=[1, 2", "--no-progress"])
    assert "net_arch=[1, 2" in err and "not valid YAML" in err
    err = _one_error_line(capsys, ["train-status", "--workers", "0"])
    assert "--workers" in err and "int >= 1" in err


def test_git_revision_is_dirty_for_code_changes_not_for_data_outputs(tmp_path, monkeypatch):
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-C", str(tmp_path)]
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "run.json").write_text("{}")
    (tmp_path / "code.py").write_text("x = 1\n")
    subprocess.run(git + ["init", "-q"], check=True)
    subprocess.run(git + ["add", "."], check=True)
    subprocess.run(git + ["commit", "-qm", "init"], check=True)
    monkeypatch.setattr(paths, "ROOT", tmp_path)
    clean = manifest.git_revision()
    assert len(clean) == 40 and not clean.endswith("-dirty")
    (tmp_path / "data" / "run.json").write_text('{"step": 1}')  # a training run rewriting its outputs
    assert manifest.git_revision() == clean
    (tmp_path / "code.py").write_text("x = 2\n")
    assert manifest.git_revision() == clean + "-dirty"


def test_manifest_record_keeps_every_line_when_processes_write_at_once(tmp_path):
    """Parallel evaluations each add a line: the lock must keep all of them (no lost update)."""
    (tmp_path / "data").mkdir()
    files = []
    for i in range(24):
        f = tmp_path / "data" / f"f{i}.json"
        f.write_text(str(i))
        files.append(str(f))
    code = ("import sys; from pathlib import Path; from selfevo_lite import manifest\n"
            "for f in sys.argv[2:]: manifest.record(f, 'cmd ' + Path(f).name, Path(sys.argv[1]))\n")
    man = str(tmp_path / "data" / "MANIFEST")
    procs = [subprocess.Popen([sys.executable, "-c", code, man] + files[k::4]) for k in range(4)]
    assert all(p.wait() == 0 for p in procs)
    entries = manifest.read(Path(man))
    assert sorted(entries) == sorted(f"f{i}.json" for i in range(24))
    assert entries["f7.json"]["command"] == "cmd f7.json"


def test_evaluate_all_records_paths_relative_to_the_working_directory(tmp_path, monkeypatch):
    """evaluate-all's commands (and so data/MANIFEST) name data/... as run from the repository root, not
    the folders of the machine it ran on; a path outside the working directory stays as given."""
    from selfevo_lite import evaluation_cli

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
    assert evaluate[evaluate.index("--json") + 1] == "data/results/parts/eval_rl_s0.json"
    assert merge[:2] == ["--merge", "data/results/parts/eval_rl_s0.json"]
    assert merge[merge.index("--json") + 1] == "data/results/eval_rl.json"
    assert evaluation_cli._cli_path(tmp_path / "elsewhere.json") == str(tmp_path / "elsewhere.json")


def test_a_damaged_manifest_or_result_file_is_a_one_line_error(tmp_path, monkeypatch, capsys):
    """verify-data on a garbled MANIFEST line and figures on a damaged evaluation JSON: exit 2, one line
    naming the file."""
    from selfevo_lite import plots
    from selfevo_lite.cli import main

    man = tmp_path / "MANIFEST"
    man.write_text("garbage line\n")
    monkeypatch.setattr(paths, "MANIFEST", man)
    assert main(["verify-data"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "MANIFEST:1" in err[0], err
    bad = tmp_path / "eval_rule.json"
    bad.write_text("{")
    with pytest.raises(config.UserError, match="eval_rule.json: unreadable evaluation JSON"):
        manifest.read_json(bad, "evaluation JSON")
    with pytest.raises(config.UserError, match="eval_rule.json"):
        plots.load_results(tmp_path)


@pytest.mark.parametrize("argv", [
    ["evaluate", "--method", "rule", "--episodes", "1", "--json", "/proc/selfevo_test/x.json"],
    ["figures", "--out", "/proc/selfevo_test"],
    ["calibrate-env", "--episodes", "1", "--json", "/proc/selfevo_test.json"],
], ids=["evaluate", "figures", "calibrate-env"])
def test_an_unwritable_output_is_refused_before_any_work(argv, capsys):
    """An output path whose folder cannot be written is a one-line error at once (exit 2), not a
    traceback after the evaluation or figures have been computed."""
    from selfevo_lite.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "cannot write into this folder" in err[0], err


def test_output_path_types_check_the_folder_and_leave_nothing_behind(tmp_path):
    import argparse

    out = config.output_file(str(tmp_path / "new" / "deeper" / "x.json"))
    assert out == tmp_path / "new" / "deeper" / "x.json" and list(tmp_path.iterdir()) == []  # made, written, removed
    with pytest.raises(argparse.ArgumentTypeError, match="is a folder"):
        config.output_file(str(tmp_path))
    assert config.output_folder(str(tmp_path / "figs")) == tmp_path / "figs" and list(tmp_path.iterdir()) == []
    (tmp_path / "kept").mkdir()
    config.output_folder(str(tmp_path / "kept"))
    assert (tmp_path / "kept").is_dir() and list((tmp_path / "kept").iterdir()) == []  # a folder that was there stays
    (tmp_path / "file").write_text("x")
    with pytest.raises(argparse.ArgumentTypeError, match="cannot write into this folder"):
        config.output_folder(str(tmp_path / "file" / "below"))
