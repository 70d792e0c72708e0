"""Helpers of the command-line tests: run a command that must refuse, and check that it refused before any work."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest

from selfevo_lite.cli import main
from selfevo_lite.study import evaluation_cli
from selfevo_lite.train import sweep, training, training_cli

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data"


def data_files() -> dict[str, tuple[int, int]]:
    """(size, mtime) of every file in data/: what a refused command must leave as it was."""
    return {p.relative_to(DATA).as_posix(): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in DATA.rglob("*") if p.is_file()}


@pytest.fixture()
def no_work(monkeypatch):
    """Fail the test if a command gets as far as evaluating, training or starting Ray."""
    def started(*_a, **_k):
        raise AssertionError("the command started its work before refusing its input")
    monkeypatch.setattr(evaluation_cli, "evaluate", started)
    monkeypatch.setattr(evaluation_cli, "evaluate_scenario", started)
    monkeypatch.setattr(training_cli, "train", started)
    monkeypatch.setattr(training.Trainer, "run", started)
    monkeypatch.setattr(sweep, "connect", started)


def refused(argv: list[str], capsys) -> str:
    """Run ``argv``; check exit 2 and one ``error:`` line on stderr; return that line."""
    rc = main(argv)
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert rc == 2 and len(err) == 1 and err[0].startswith("error: "), (rc, err)
    return err[0]


def sigint_default() -> None:
    """``preexec_fn`` of a child that a test presses Ctrl-C on: SIGINT at its default disposition, as a
    terminal's process has it. A background job of a non-interactive shell starts with SIGINT ignored,
    and a child inherits that; Python then never raises KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)

