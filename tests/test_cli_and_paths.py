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
    code = ("import sys\nfrom selfevo_lite.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print([m for m in ('highway_env', 'torch', 'gymnasium') if m in sys.modules])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0 and r.stdout.strip().splitlines()[-1] == "[]", r.stdout + r.stderr


def test_every_command_has_help():
    for name in COMMANDS:
        r = subprocess.run([sys.executable, "-m", "selfevo_lite", name, "--help"],
                           capture_output=True, text=True, cwd=ROOT, timeout=120)
        assert r.returncode == 0, f"'{name} --help' failed:\n{r.stderr}"
        assert "usage" in r.stdout.lower()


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
    assert "part.json: not an evaluation JSON" in err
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


def test_collect_runs_copies_only_what_the_tree_produced(tmp_path, monkeypatch):
    """scripts/collect_runs.py: files the tree changed or added (against its own HEAD) come back with
    their MANIFEST lines; a file that changed here since the tree was checked out is not reverted."""
    import importlib.util
    import subprocess

    from selfevo_lite import manifest, paths

    spec = importlib.util.spec_from_file_location("collect_runs", paths.ROOT / "scripts" / "collect_runs.py")
    cr = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cr)
    tree, ours = tmp_path / "tree", tmp_path / "ours"
    for d in (tree, ours):
        (d / "data" / "results").mkdir(parents=True)
        for name, text in (("a.json", "a0"), ("b.json", "b0")):
            (d / "data" / "results" / name).write_text(text)
            manifest.record(d / "data" / "results" / name, "make " + name, d / "data" / "MANIFEST")
    git = ["git", "-C", str(tree), "-c", "user.email=t@t", "-c", "user.name=t"]
    subprocess.run(git + ["init", "-q"], check=True)
    subprocess.run(git + ["add", "-A"], check=True)
    subprocess.run(git + ["commit", "-qm", "x"], check=True)
    (ours / "data" / "results" / "b.json").write_text("b1 (made here after the tree's checkout)")
    manifest.record(ours / "data" / "results" / "b.json", "make b again", ours / "data" / "MANIFEST")
    (tree / "data" / "results" / "a.json").write_text("a1 (trained in the tree)")
    (tree / "data" / "results" / "c.json").write_text("c1")
    for name in ("a.json", "c.json"):
        manifest.record(tree / "data" / "results" / name, "tree " + name, tree / "data" / "MANIFEST")
    monkeypatch.setattr(paths, "DATA", ours / "data")
    monkeypatch.setattr(paths, "MANIFEST", ours / "data" / "MANIFEST")
    assert cr.main([str(tree), "--only", "results/c"]) == 0
    assert (ours / "data" / "results" / "c.json").read_text() == "c1"
    assert (ours / "data" / "results" / "a.json").read_text() == "a0"
    assert cr.main([str(tree)]) == 0
    assert (ours / "data" / "results" / "a.json").read_text() == "a1 (trained in the tree)"
    assert (ours / "data" / "results" / "b.json").read_text().startswith("b1")  # not reverted
    m = manifest.read(ours / "data" / "MANIFEST")
    assert m["results/a.json"]["command"] == "tree a.json" and m["results/b.json"]["command"] == "make b again"
    assert manifest.verify(ours / "data" / "MANIFEST") == []
    # a run trained again from zero does not replace a longer shipped one, unless asked
    for d, steps in ((ours, 135_000), (tree, 20_000)):
        run = d / "data" / "runs" / "rl" / "0"
        run.mkdir(parents=True)
        (run / "run.json").write_text(json.dumps({"num_timesteps": steps}))
        (run / "policy.pt").write_text(f"actor at {steps}")
        for name in ("run.json", "policy.pt"):
            manifest.record(run / name, "train", d / "data" / "MANIFEST")
    with pytest.raises(SystemExit, match=r"runs/rl/0: 20000 decisions in the tree, 135000 shipped"):
        cr.main([str(tree)])
    assert (ours / "data" / "runs" / "rl" / "0" / "policy.pt").read_text() == "actor at 135000"
    assert cr.main([str(tree), "--allow-shorter"]) == 0
    assert (ours / "data" / "runs" / "rl" / "0" / "policy.pt").read_text() == "actor at 20000"
    assert manifest.verify(ours / "data" / "MANIFEST") == []


def test_train_queue_starts_one_task_per_run_for_the_stages_a_checkpoint_passed(tmp_path):
    """scripts/train_queue.py: a resumed queue keeps, of the stages a run's checkpoint already passed, only
    the last (it rewrites that stage's exports) and every stage beyond; an unreadable checkpoint counts 0."""
    import importlib.util
    import json

    from selfevo_lite.training import CKPT_FORMAT

    spec = importlib.util.spec_from_file_location("train_queue", paths.ROOT / "scripts" / "train_queue.py")
    tq = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tq)
    ck = tmp_path / "proposed" / "0" / "ckpt"
    ck.mkdir(parents=True)
    (ck / "state.json").write_text(json.dumps({"format": CKPT_FORMAT, "num_timesteps": 20014}))
    (tmp_path / "rl" / "1" / "ckpt").mkdir(parents=True)
    (tmp_path / "rl" / "1" / "ckpt" / "state.json").write_text("{broken")
    done = {(m, s): tq.checkpoint_decisions(tmp_path, m, s) for m, s in [("proposed", 0), ("rl", 1), ("rl", 2)]}
    assert done == {("proposed", 0): 20014, ("rl", 1): 0, ("rl", 2): 0}
    tasks = [(m, s, t) for t in (10000, 15000, 20000, 25000) for m, s in [("proposed", 0), ("rl", 1)]]
    left = tq.pending_tasks(tasks, done)
    assert [t for m, s, t in left if m == "proposed"] == [20000, 25000]
    assert [t for m, s, t in left if m == "rl"] == [10000, 15000, 20000, 25000]
    assert left == sorted(left, key=tasks.index), "stage order must survive"


def test_train_queue_run_order_trains_one_run_to_its_end_before_the_next():
    """scripts/train_queue.py --order run: all stages of a run come before the next run's (so with W workers at
    most W runs are unfinished); the default stage order starts no run's stage k+1 before every run's stage k."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("train_queue", paths.ROOT / "scripts" / "train_queue.py")
    tq = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tq)
    methods, seeds, stages = ["proposed", "rl"], [0, 1], [5000, 10000, 15000]
    run = tq.task_order(methods, seeds, stages, "run")
    assert run[:3] == [("proposed", 0, 5000), ("proposed", 0, 10000), ("proposed", 0, 15000)]
    assert [(m, s) for m, s, _ in run[::3]] == [("proposed", 0), ("rl", 0), ("proposed", 1), ("rl", 1)]
    stage = tq.task_order(methods, seeds, stages, "stage")
    assert [t for _, _, t in stage] == [5000] * 4 + [10000] * 4 + [15000] * 4
    assert sorted(run) == sorted(stage), "both orders hold the same tasks"
    done = {("proposed", 0): 12000}
    assert tq.pending_tasks(run, done)[:2] == [("proposed", 0, 10000), ("proposed", 0, 15000)]
    # a run finished and committed in data/runs_200k/ is not trained again; one staged short of the end is
    left = tq.drop_staged(run, {("proposed", 0): 15010, ("rl", 0): 10000, ("rl", 1): None})
    assert [(m, s) for m, s, _ in left[::3]] == [("rl", 0), ("proposed", 1), ("rl", 1)] and len(left) == 9


def test_stage_runs_keeps_finished_runs_apart_until_all_are_there(tmp_path, monkeypatch):
    """scripts/stage_runs.py: a run of the tree with enough decisions is copied into data/runs_200k/ with its
    MANIFEST lines (checked against the tree's); promote refuses until every method × seed is staged, then
    replaces data/runs/ and moves the MANIFEST lines back."""
    import importlib.util

    from selfevo_lite import manifest

    spec = importlib.util.spec_from_file_location("stage_runs", paths.ROOT / "scripts" / "stage_runs.py")
    sr = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(sr)
    tree, ours = tmp_path / "tree" / "data", tmp_path / "ours" / "data"

    def make_run(data, m, s, steps, tag):
        run = data / "runs" / m / str(s)
        run.mkdir(parents=True, exist_ok=True)
        for f in sr.RUN_FILES:
            text = json.dumps({"num_timesteps": steps}) if f == "run.json" else f"{tag} {m} {s} {f}"
            (run / f).write_text(text)
            manifest.record(run / f, f"train --method {m} --seed {s} --steps {steps}", data / "MANIFEST")

    for m in sr.METHODS:
        for s in sr.SEEDS:
            make_run(ours, m, s, 135_000, "old")
    make_run(tree, "proposed", 0, 200_010, "new")
    make_run(tree, "rl", 1, 150_000, "half")
    monkeypatch.setattr(paths, "DATA", ours)
    monkeypatch.setattr(paths, "RUNS", ours / "runs")
    monkeypatch.setattr(paths, "MANIFEST", ours / "MANIFEST")
    assert sr.stage(tree.parent) == ["proposed/0"]
    assert sr.stage(tree.parent) == []  # already there
    assert (ours / "runs_200k" / "proposed" / "0" / "policy.pt").read_text() == "new proposed 0 policy.pt"
    assert (ours / "runs" / "proposed" / "0" / "policy.pt").read_text() == "old proposed 0 policy.pt"
    m = manifest.read(ours / "MANIFEST")
    assert m["runs_200k/proposed/0/run.json"]["command"] == "train --method proposed --seed 0 --steps 200010"
    assert manifest.verify(ours / "MANIFEST") == []
    assert sr.staged() == {("proposed", 0): 200_010}
    with pytest.raises(SystemExit, match=r"rl/1: not staged"):
        sr.promote()
    (tree / "runs" / "rl" / "1" / "run.json").write_text(json.dumps({"num_timesteps": 200_000}))
    with pytest.raises(SystemExit, match=r"runs/rl/1/run.json: missing, or its sha256 differs"):
        sr.stage(tree.parent)
    for m_ in sr.METHODS:
        for s in sr.SEEDS:
            make_run(tree, m_, s, 200_000 + s, "new")
    assert len(sr.stage(tree.parent)) == 9  # proposed/0 changed too
    (ours / "runs_200k" / "rl" / "2" / "policy.pt").write_text("damaged")
    with pytest.raises(SystemExit, match=r"runs_200k/rl/2/policy.pt: missing from .* or its sha256 differs"):
        sr.promote()
    assert sr.stage(tree.parent) == ["rl/2"]  # a damaged staged copy is staged again
    sr.promote()
    assert (ours / "runs" / "rl" / "2" / "policy.pt").read_text() == "new rl 2 policy.pt"
    assert not (ours / "runs_200k").exists()
    m = manifest.read(ours / "MANIFEST")
    assert not any(k.startswith("runs_200k/") for k in m)
    assert m["runs/rl/2/run.json"]["command"] == "train --method rl --seed 2 --steps 200002"
    assert manifest.verify(ours / "MANIFEST") == []


def test_reevaluate_runs_in_a_clean_worktree_of_head_and_refuses_otherwise(tmp_path):
    """scripts/reevaluate.sh (DRY=1 prints its commands): it refuses uncommitted data/code and a tree that is
    not a clean worktree of HEAD, makes the tree when missing, and runs the evaluation, both ablations and
    both crash re-runs with the same RHO change before collecting the tree's files back."""
    repo = tmp_path / "repo"
    (repo / "scripts").mkdir(parents=True)
    (repo / "data").mkdir()
    (repo / "data" / "MANIFEST").write_text("")
    (repo / "scripts" / "reevaluate.sh").write_bytes((ROOT / "scripts" / "reevaluate.sh").read_bytes())
    (repo / "scripts" / "reevaluate.sh").chmod(0o755)
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-c", "commit.gpgsign=false"]
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    subprocess.run(git + ["-C", str(repo), "add", "-A"], check=True)
    subprocess.run(git + ["-C", str(repo), "commit", "-qm", "x"], check=True)

    def run(tree, **env):
        import os
        e = dict(os.environ, DRY="1", PY=sys.executable, **env)
        return subprocess.run(["bash", str(repo / "scripts" / "reevaluate.sh"), str(tree)], capture_output=True,
                              text=True, env=e, timeout=60)

    tree = tmp_path / "eval_tree"
    r = run(tree, NEW_RHO="pedestrian_lookahead=yield margin_lon_m=2.0")
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "git worktree add --detach" in out and not tree.exists()  # a dry run makes nothing
    order = [out.index(s) for s in ("evaluate_parallel.sh", "rho_ablation.sh", "crash_rerun.py", "collect_runs.py")]
    assert order == sorted(order), out
    for m in ("proposed", "rl_rho"):
        assert f"METHODS={m}" in out and f"--method {m} --set \"pedestrian_lookahead=yield;margin_lon_m=2.0\"" in out
    assert "NEW_RHO=pedestrian_lookahead=yield margin_lon_m=2.0" in out

    (repo / "data" / "new.json").write_text("{}")  # uncommitted data: the tree would not have it
    r = run(tree)
    assert r.returncode == 2 and "commit data/" in r.stderr
    (repo / "data" / "new.json").unlink()

    subprocess.run(git + ["-C", str(repo), "worktree", "add", "-q", "--detach", str(tree), "HEAD"], check=True)
    assert run(tree).returncode == 0  # an existing clean tree at HEAD is used as it is
    (tree / "data" / "MANIFEST").write_text("changed\n")
    r = run(tree)
    assert r.returncode == 2 and "has changes" in r.stderr
    subprocess.run(["git", "-C", str(tree), "checkout", "-q", "--", "."], check=True)
    (repo / "data" / "MANIFEST").write_text("next\n")
    subprocess.run(git + ["-C", str(repo), "commit", "-qam", "y"], check=True)
    r = run(tree)
    assert r.returncode == 2 and "not at this tree's HEAD" in r.stderr


def test_evaluate_all_records_paths_relative_to_the_working_directory(tmp_path, monkeypatch):
    """evaluate-all's commands (and so data/MANIFEST) name data/... as run from the repository root, not
    the folders of the machine it ran on; a path outside the working directory stays as given."""
    from selfevo_lite import evaluation

    root = tmp_path / "repo"
    (root / "data" / "runs" / "rl" / "0").mkdir(parents=True)
    (root / "data" / "runs" / "rl" / "0" / "policy.pt").write_text("actor")
    monkeypatch.setattr(paths, "RUNS", root / "data" / "runs")
    monkeypatch.setattr(paths, "RESULTS", root / "data" / "results")
    calls = []
    monkeypatch.setattr(evaluation, "cli_evaluate", lambda argv: calls.append(argv) or 0)
    monkeypatch.chdir(root)
    assert evaluation.cli_evaluate_all(["--methods", "rl", "--seeds", "0", "--episodes", "3"]) == 0
    evaluate, merge = calls
    assert evaluate[evaluate.index("--policy") + 1] == "data/runs/rl/0/policy.pt"
    assert evaluate[evaluate.index("--json") + 1] == "data/results/parts/eval_rl_s0.json"
    assert merge[:2] == ["--merge", "data/results/parts/eval_rl_s0.json"]
    assert merge[merge.index("--json") + 1] == "data/results/eval_rl.json"
    assert evaluation._cli_path(tmp_path / "elsewhere.json") == str(tmp_path / "elsewhere.json")
