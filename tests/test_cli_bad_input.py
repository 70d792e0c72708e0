"""Bad input to the commands: one ``error:`` line, exit 2, nothing written, before any work starts; Ctrl-C:
one line, exit 130, no half-written file."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _cli import ROOT, data_files, no_work, refused, sigint_default  # noqa: E402,F401  (no_work: a fixture)

from selfevo_lite import manifest
from selfevo_lite.cli import main  # noqa: E402
from selfevo_lite.study import evaluation_cli  # noqa: E402

PROPOSED = str(ROOT / "data" / "runs" / "proposed" / "0" / "policy.pt")


BAD_INPUT = {  # id: (argv with {tmp} for a scratch folder, a piece of the error line)
    "rule-eval --episodes 0": (["rule-eval", "--episodes", "0"], "expected an int >= 1"),
    "rule-eval --episodes -3": (["rule-eval", "--episodes", "-3"], "expected an int >= 1"),
    "rule-eval --seed -1": (["rule-eval", "--seed", "-1"], "--seed: '-1': expected an int >= 0"),
    "rule-eval --target-speed nan": (["rule-eval", "--target-speed", "nan"], "expected a finite number"),
    "evaluate a proposed policy as rl": (["evaluate", "--method", "rl", "--policy", PROPOSED, "--json", "{tmp}/e.json"],
                                         "a policy of 'proposed', not of --method rl"),
    "evaluate --policy for rule": (["evaluate", "--method", "rule", "--policy", PROPOSED, "--json", "{tmp}/e.json"],
                                   "rule has no trained policy"),
    "evaluate --rho without an RHO": (["evaluate", "--method", "rl", "--rho", "horizon_steps=5", "--json", "{tmp}/e.json"],
                                      "rl drives without an RHO"),
    "evaluate --rho for rule": (["evaluate", "--method", "rule", "--rho", "--json", "{tmp}/e.json"],
                                "rule drives without an RHO"),
    "evaluate --rho unknown key": (["evaluate", "--method", "proposed", "--rho", "nosuchkey=1", "--json", "{tmp}/e.json"],
                                   "unknown config key(s) ['nosuchkey']"),
    "train --run-dir unwritable": (["train", "--method", "rl", "--steps", "10", "--run-dir", "{tmp}/file/run"],
                                   "--run-dir: '{tmp}/file/run': cannot write into this folder"),
    "train --ckpt-dir unwritable": (["train", "--method", "rl", "--steps", "10", "--ckpt-dir", "{tmp}/file/ckpt"],
                                    "cannot write into this folder"),
    "train --set unknown env key": (["train", "--method", "rl", "--run-dir", "{tmp}/run", "--set", "env={nosuchkey: 1}"],
                                    "EnvConfig: unknown config key(s) ['nosuchkey']"),
    "train --set rho for rl": (["train", "--method", "rl", "--run-dir", "{tmp}/run", "--set", "rho={horizon_steps: 5}"],
                               "rl trains without an RHO"),
    "sweep --set rho with rl": (["sweep", "--allow-dirty", "--runs-root", "{tmp}/runs", "--ckpt-root", "{tmp}/ckpt",
                                 "--methods", "proposed", "rl", "--set", "rho={horizon_steps: 5}"],
                                "rl trains without an RHO"),
    "evaluate into a new folder, bad --episodes": (["evaluate", "--json", "{tmp}/new/deeper/e.json", "--method", "rule",
                                                    "--episodes", "-1"], "expected an int >= 0"),
    "sweep --set unknown key": (["sweep", "--allow-dirty", "--runs-root", "{tmp}/runs", "--ckpt-root", "{tmp}/ckpt",
                                 "--set", "nosuchkey=1"], "TrainConfig: unknown config key(s) ['nosuchkey']"),
    "sweep --set unknown rho key": (["sweep", "--allow-dirty", "--runs-root", "{tmp}/runs", "--ckpt-root", "{tmp}/ckpt",
                                     "--methods", "proposed", "--set", "rho={nosuchkey: 1}"],
                                    "RHOConfig: unknown config key(s) ['nosuchkey']"),
    "sweep --runs-root unwritable": (["sweep", "--allow-dirty", "--runs-root", "{tmp}/file/runs"],
                                     "--runs-root: '{tmp}/file/runs': cannot write into this folder"),
    "sweep --poll 0": (["sweep", "--poll", "0"], "expected a number > 0"),
    "make-demos --episodes 0": (["make-demos", "--episodes", "0"], "expected an int >= 1"),
    "train-bc --threads 0": (["train-bc", "--threads", "0"], "expected an int >= 1"),
    "rho-ablation --episodes 0": (["rho-ablation", "--rho", "pedestrian_lookahead=yield", "--tag", "t", "--episodes", "0"],
                                  "expected an int >= 1"),
    "replay3d --stride 0": (["replay3d", "x.json.gz", "--out", "{tmp}/r.html", "--stride", "0"], "expected an int >= 1"),
    "train-status --root a file": (["train-status", "--root", "{tmp}/file"], "not a folder"),
    "verify-data extra": (["verify-data", "extra"], "unrecognized arguments: extra"),
    "no such command": (["nosuchcommand"], "invalid choice: 'nosuchcommand'"),
}


@pytest.mark.parametrize("case", list(BAD_INPUT))
def test_bad_input_is_one_line_exit_2_and_writes_nothing(case, tmp_path, capsys, no_work):
    argv, message = BAD_INPUT[case]
    (tmp_path / "file").write_text("a file, so no folder can be made below it (even by root)")
    before, listed = data_files(), sorted(tmp_path.rglob("*"))
    line = refused([a.replace("{tmp}", str(tmp_path)) for a in argv], capsys)
    assert message.replace("{tmp}", str(tmp_path)) in line, line
    assert data_files() == before and sorted(tmp_path.rglob("*")) == listed


def test_ctrl_c_is_one_line_exit_130_and_leaves_no_output(tmp_path, capsys, monkeypatch):
    def interrupted(*_a, **_k):
        raise KeyboardInterrupt
    monkeypatch.setattr(evaluation_cli, "evaluate", interrupted)
    out = tmp_path / "eval_rule.json"
    assert main(["evaluate", "--method", "rule", "--episodes", "1", "--json", str(out)]) == 130
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("interrupted: evaluate stopped"), err
    assert not out.exists()


def test_a_file_is_written_whole_or_not_at_all(tmp_path, monkeypatch):
    out = tmp_path / "result.json"
    manifest.dump_json({"n": 1}, out)
    real_replace = os.replace

    def ctrl_c(*_a):
        raise KeyboardInterrupt
    monkeypatch.setattr(os, "replace", ctrl_c)
    with pytest.raises(KeyboardInterrupt):
        manifest.dump_json({"n": 2, "more": list(range(1000))}, out)
    monkeypatch.setattr(os, "replace", real_replace)
    assert out.read_text() == '{\n  "n": 1\n}\n' and sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]


@pytest.mark.slow
def test_ctrl_c_in_a_running_evaluation(tmp_path):
    """A real SIGINT while episodes are driven: exit 130, one line, no traceback, no JSON."""
    out = tmp_path / "eval_rule.json"
    env = dict(os.environ, SELFEVO_QUICK="1", PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "selfevo_lite", "evaluate", "--method", "rule", "--episodes", "200",
                             "--json", str(out)], cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True,
                            preexec_fn=sigint_default)
    seen = proc.stderr.read(1)  # the progress bar's first character: the episodes are being driven
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    err = seen + proc.stderr.read()
    assert proc.wait(timeout=120) == 130, err
    lines = [line for line in err.replace("\r", "\n").splitlines() if line.strip() and "ep/s" not in line
             and "evaluate rule" not in line]
    assert "Traceback" not in err and len(lines) == 1 and lines[0].startswith("interrupted: evaluate"), err
    assert not out.exists()
