"""The rho-ablation and crash-rerun commands (selfevo_lite/study/ablation.py) on a small data folder.

Each test lays out a data folder of its own (``SELFEVO_DATA``) holding one shipped rl_rho policy (the
cheapest RHO policy: no basic model) and a cut of a shipped evaluation, runs the command as a user would,
and checks its JSON against the shipped result of the same episodes and its data/MANIFEST line.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from selfevo_lite import cli, manifest, paths
from selfevo_lite.study.evaluation import truncate_evaluation

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ROOT / "data"


def _data_dir(tmp_path: Path) -> Path:
    """A data folder with the shipped rl_rho seed-0 policy (policy.pt + .json)."""
    data = tmp_path / "data"
    run = data / "runs" / "rl_rho" / "0"
    run.mkdir(parents=True)
    for name in ("policy.pt", "policy.json"):
        shutil.copy(SHIPPED / "runs" / "rl_rho" / "0" / name, run / name)
    (data / "results").mkdir()
    return data


def _run(data: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "SELFEVO_DATA": str(data)}
    return subprocess.run([sys.executable, "-m", "selfevo_lite", *args], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=600)


@pytest.mark.slow  # drives each crashed table episode again in a subprocess
def test_crash_rerun_drives_the_crashed_episode_again_as_the_shipped_rerun_did(tmp_path):
    data = _data_dir(tmp_path)
    shipped_eval = json.loads((SHIPPED / "results" / "eval_rl_rho.json").read_text())
    crashed = next(r for r in shipped_eval["episode_records"] if r["crashed"] and r["train_seed"] == 0)
    ok = next(r for r in shipped_eval["episode_records"] if not r["crashed"] and r["train_seed"] == 0)
    (data / "results" / "eval_rl_rho.json").write_text(json.dumps({"episode_records": [ok, crashed]}))

    yield_trained = ["pedestrian_prediction=constant_velocity", "fallback_lateral=clearest", "pedestrian_lookahead=yield"]
    r = _run(data, "crash-rerun", "--method", "rl_rho", "--rho", "fallback_lateral=clearest", "--rho",
             "pedestrian_prediction=constant_velocity", "--rho", *yield_trained)
    assert r.returncode == 0, r.stderr[-2000:]
    out = data / "results" / "crash_rerun_rl_rho.json"
    res = json.loads(out.read_text())
    assert res["episodes"] == [[0, crashed["seed"]]]
    assert res["evaluation"] == {"file": "data/results/eval_rl_rho.json",
                                 "sha256": manifest.sha256_of(data / "results" / "eval_rl_rho.json")}
    assert res["policies"]["0"]["sha256"] == manifest.sha256_of(SHIPPED / "runs" / "rl_rho" / "0" / "policy.pt")
    assert [v["rho"] for v in res["variants"]] == [None, {}, {"fallback_lateral": "clearest"},
                                                    {"pedestrian_prediction": "constant_velocity"},
                                                    {"pedestrian_prediction": "constant_velocity",
                                                     "fallback_lateral": "clearest", "pedestrian_lookahead": "yield"}]
    # the shipped re-run drove the same episode under the same five RHOs
    shipped = json.loads((SHIPPED / "results" / "crash_rerun_rl_rho.json").read_text())
    for v_new, v_old in zip(res["variants"], shipped["variants"], strict=True):
        assert v_new["rho"] == v_old["rho"]
        old = next(x for x in v_old["runs"] if (x["train_seed"], x["seed"]) == (0, crashed["seed"]))
        assert v_new["runs"] == [old]
    line = manifest.read(data / "MANIFEST")["results/crash_rerun_rl_rho.json"]
    assert line["sha256"] == manifest.sha256_of(out)
    assert line["command"] == ("python -m selfevo_lite crash-rerun --method rl_rho --rho fallback_lateral=clearest "
                               "--rho pedestrian_prediction=constant_velocity --rho " + " ".join(yield_trained))


def test_rho_ablation_writes_the_trained_and_the_changed_rho_evaluations(tmp_path):
    data = _data_dir(tmp_path)
    part = truncate_evaluation(json.loads((SHIPPED / "results" / "parts" / "eval_rl_rho_s0.json").read_text()), 1)
    manifest.dump_json(part, data / "results" / "parts" / "eval_rl_rho_s0.json")

    # the shipped ped_yield ablation changed one field of the RHO the policies were trained with
    args = ["rho-ablation", "--methods", "rl_rho", "--episodes", "1", "--rho", "pedestrian_lookahead=yield",
            "pedestrian_prediction=constant_velocity", "fallback_lateral=clearest", "--tag", "ped_yield", "--no-progress"]
    r = _run(data, *args)
    assert r.returncode == 0, r.stderr[-2000:]
    steps = json.loads((data / "runs" / "rl_rho" / "0" / "policy.json").read_text())["num_timesteps"] // 1000
    trained_path = data / "results" / "ablation" / f"rl_rho_{steps}k_trained_rho.json"
    changed_path = data / "results" / "ablation" / f"rl_rho_{steps}k_ped_yield.json"
    trained, changed = json.loads(trained_path.read_text()), json.loads(changed_path.read_text())
    assert trained["episode_records"] == part["episode_records"]  # the table's part, not driven again
    assert changed["per_seed"][0]["rho"]["pedestrian_lookahead"] == "yield"
    assert [e["seed"] for e in changed["episode_records"]] == [1000]
    # the shipped ablation's first episode of seed 0 (same policy, same RHO change)
    shipped = json.loads((SHIPPED / "results" / "ablation" / f"rl_rho_{steps}k_ped_yield.json").read_text())
    old = next(e for e in shipped["episode_records"] if (e["train_seed"], e["seed"]) == (0, 1000))
    new = changed["episode_records"][0]
    assert (new["crashed"], new["arrived"], new["decisions"]) == (old["crashed"], old["arrived"], old["decisions"])
    assert new["return"] == pytest.approx(old["return"], rel=1e-6)
    entries = manifest.read(data / "MANIFEST")
    command = "python -m selfevo_lite " + " ".join(args)
    for path in (trained_path, changed_path):
        line = entries[path.relative_to(data).as_posix()]
        assert line["sha256"] == manifest.sha256_of(path) and line["command"] == command


def test_rho_ablation_refuses_a_table_part_of_another_policy(tmp_path):
    data = _data_dir(tmp_path)
    part = json.loads((SHIPPED / "results" / "eval_calibrated_rl_rho_fast.json").read_text())  # another RL+RHO policy
    manifest.dump_json(truncate_evaluation(part, 1), data / "results" / "parts" / "eval_rl_rho_s0.json")
    r = _run(data, "rho-ablation", "--methods", "rl_rho", "--episodes", "1", "--rho", "recheck=true",
             "--tag", "recheck")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [r.stderr.strip()]
    assert "eval_rl_rho_s0.json" in r.stderr and "another policy" in r.stderr
    assert not (data / "results" / "ablation").exists()


@pytest.mark.parametrize("argv, names", [
    (["crash-rerun", "--method", "rl_rho", "--rho", "no_such_key=1"], ["no_such_key", "unknown"]),
    (["crash-rerun", "--method", "rl_rho", "--rho", "pedestrian_lookahead=bogus"], ["pedestrian_lookahead", "bogus"]),
    (["crash-rerun", "--method", "rl_rho", "--rho", "merge_guard_mps"], ["merge_guard_mps", "key=value"]),
    (["rho-ablation", "--rho", "horizon_steps=-3", "--tag", "x"], ["horizon_steps", "-3"]),
    (["rho-ablation", "--rho", "recheck=true", "--tag", "../x"], ["--tag", "../x"]),
])
def test_bad_arguments_give_one_error_line_and_exit_2(argv, names, capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(paths, "DATA", tmp_path)  # nothing may be written, anywhere
    monkeypatch.setattr(paths, "RESULTS", tmp_path / "results")
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: ")
    for name in names:
        assert name in err
    assert list(tmp_path.iterdir()) == []
