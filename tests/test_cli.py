"""The command line (selfevo_lite.cli): every command's help, the version, one error line for bad input,
outputs refused before any work."""

import subprocess
import sys
from pathlib import Path

import pytest

from selfevo_lite import __version__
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
            "print([m for m in ('highway_env', 'torch', 'ray', 'selfevo_lite.sim.env') if m in sys.modules])")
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


def _one_error_line(capsys, argv):
    """Run the CLI in-process on bad input: exit status 2 and one line 'error: ...' on stderr (returned)."""
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err, err
    return err


def test_user_errors_are_one_line_and_exit_2(tmp_path, capsys):
    js = ["--out", str(tmp_path / "x.json"), "--no-progress"]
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
    err = _one_error_line(capsys, ["evaluate", "--merge", str(tmp_path / "part.json"), "--out", str(tmp_path / "m.json")])
    assert "part.json: not a valid evaluation JSON" in err and "JSON object" in err
    (tmp_path / "part.json").write_text('{"method": "rule", "seed": 1000}')
    err = _one_error_line(capsys, ["evaluate", "--merge", str(tmp_path / "part.json"), "--out", str(tmp_path / "m.json")])
    assert "part.json: not a valid evaluation JSON" in err and "lacks episodes, episode_records" in err
    # a bad config value, a bad count
    err = _one_error_line(capsys, ["train", "--method", "rl", "--set", "gamma=1.5", "--no-progress"])
    assert "TrainConfig.gamma = 1.5" in err and "(0, 1)" in err
    err = _one_error_line(capsys, ["train", "--method", "rl", "--set", "net_arch=[1, 2", "--no-progress"])
    assert "net_arch=[1, 2" in err and "not valid YAML" in err
    err = _one_error_line(capsys, ["train-status", "--workers", "0"])
    assert "--workers" in err and "int >= 1" in err


@pytest.mark.parametrize("argv", [
    ["evaluate", "--method", "rule", "--episodes", "1", "--out", "/proc/selfevo_test/x.json"],
    ["figures", "--out", "/proc/selfevo_test"],
    ["calibrate-env", "--episodes", "1", "--out", "/proc/selfevo_test.json"],
], ids=["evaluate", "figures", "calibrate-env"])
def test_an_unwritable_output_is_refused_before_any_work(argv, capsys):
    """An output path whose folder cannot be written is a one-line error at once (exit 2), not a
    traceback after the evaluation or figures have been computed."""
    from selfevo_lite.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "cannot write into this folder" in err[0], err
