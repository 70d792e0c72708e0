"""``python -m selfevo_lite <command> ...``: the book's command line.

Each command lives in the module that owns it as ``def cli_<name>(argv: list[str]) -> int`` and is
listed in :data:`COMMANDS` as ``"module:function"``; it is imported only when called, so
``python -m selfevo_lite --help`` stays fast (it imports neither highway-env nor torch); a command's own
``--help`` imports the module that owns it.

Bad user input (a bad value, a missing or damaged file) raises
:class:`selfevo_lite.config.UserError`; :func:`main` prints it as one line, ``error: <message>``, on
stderr and returns 2. Ctrl-C stops a command with one line and status 130 (files are written whole or not
at all, :func:`selfevo_lite.manifest.write_atomic`; the resumable commands continue where they stopped).
Any other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from selfevo_lite import __version__, manifest, paths
from selfevo_lite.config import ArgumentParser, UserError

#: command -> ("module:function", one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "paths": ("selfevo_lite.cli:cli_paths", "print where the shipped data lives and whether quick mode is on"),
    "verify-data": ("selfevo_lite.cli:cli_verify_data", "check every file in data/ against data/MANIFEST"),
    "architecture": ("selfevo_lite.figures.diagram:cli_architecture", "draw the method's architecture (paper Fig. 1) to a PNG"),
    "calibrate-env": ("selfevo_lite.study.calibration:cli_calibrate_env", "rule driver and cautious rule driver in each env variant (calibrated, gated); write data/results/calibration.json"),
    "rule-eval": ("selfevo_lite.study.evaluation_cli:cli_rule_eval", "run the IDM+MOBIL rule driver for N seeded episodes; print collision/arrival rates"),
    "make-demos": ("selfevo_lite.bc.expert:cli_make_demos", "drive the scripted careful expert and write data/demos/ + data card"),
    "record-demos": ("selfevo_lite.bc.demo_recorder:cli_record_demos", "drive yourself (keyboard / joystick / G29) and record demonstrations"),
    "train-bc": ("selfevo_lite.bc.bc_training:cli_train_bc", "train the transformer basic model (or --model mlp) by BC into data/models/"),
    "train": ("selfevo_lite.train.training_cli:cli_train", "train rl / rl_rho / proposed with SAC (resumable) into data/runs/"),
    "evaluate": ("selfevo_lite.study.evaluation_cli:cli_evaluate", "evaluate one of the five methods; writes the table's JSON"),
    "sweep": ("selfevo_lite.train.sweep:cli_sweep", "train method x seed runs as Ray tasks, here or on a Ray cluster; resumes what exists"),
    "train-all": ("selfevo_lite.train.training_cli:cli_train_all", "the book's 9 training runs in stages, resuming what exists"),
    "train-status": ("selfevo_lite.train.train_status:cli_train_status", "where each training run stands (from its checkpoint) and the hours left"),
    "evaluate-all": ("selfevo_lite.study.evaluation_cli:cli_evaluate_all", "evaluate every shipped policy per seed, merge into the table JSONs"),
    "rho-ablation": ("selfevo_lite.study.ablation:cli_rho_ablation", "evaluate the shipped RHO policies with their trained RHO and with --rho overrides"),
    "crash-rerun": ("selfevo_lite.study.ablation:cli_crash_rerun", "drive the table's crashed episodes again under --rho overrides"),
    "figures": ("selfevo_lite.figures.regenerate:cli_figures", "regenerate every figure (chapters 3, 6, 7) and the results table from shipped logs"),
    "record-episodes": ("selfevo_lite.study.episode_log:cli_record_episodes", "record chapter-7 episodes (real_vehicle_test / mixed_traffic) into data/episodes/"),
    "replay3d": ("selfevo_lite.figures.replay3d:cli_replay3d", "write the self-contained meshcat 3D replay (HTML) of a recorded episode"),
    "rho-bench": ("selfevo_lite.study.rho_bench:cli_rho_bench", "time the chapter-5 RHO on recorded env scenes; write data/results/rho_bench.json (timings, convergence, fallbacks)"),
    "grade": ("selfevo_lite.exercises.submission:cli_grade", "execute a student's notebook headless and grade its exercises (Gradescope results.json)"),
    "grade-all": ("selfevo_lite.exercises.submission:cli_grade_all", "grade a folder of student notebooks into one CSV (one column per exercise, total)"),
    "student-pack": ("selfevo_lite.exercises.kit:cli_student_pack", "write the folder students get: student-edition notebooks, the package without answer keys, the data"),
    "autograder": ("selfevo_lite.exercises.kit:cli_autograder", "write a Gradescope autograder zip (setup.sh, run_autograder, references, hidden checks)"),
}


def cli_paths(argv: list[str]) -> int:
    """Print the data locations and quick mode."""
    ArgumentParser(prog="python -m selfevo_lite paths", description=cli_paths.__doc__).parse_args(argv)
    for name in ("ROOT", "DATA", "DEMOS", "MODELS", "RUNS", "RESULTS", "MANIFEST"):
        print(f"{name:9s} {getattr(paths, name)}")
    print(f"quick     {paths.quick()}")
    return 0


def cli_verify_data(argv: list[str]) -> int:
    """Check data/ against data/MANIFEST; exit 1 and list the problems if any."""
    ArgumentParser(prog="python -m selfevo_lite verify-data", description=cli_verify_data.__doc__).parse_args(argv)
    problems = manifest.verify()
    for p in problems:
        print(p)
    print("data/MANIFEST: ok" if not problems else f"{len(problems)} problem(s)")
    return 1 if problems else 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = ArgumentParser(
        prog="python -m selfevo_lite",
        description="selfevo-lite: reproduce Yang et al.'s safety-oriented self-learning driving method.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="commands:\n" + "\n".join(f"  {k:14s} {v[1]}" for k, v in COMMANDS.items())
        + "\n\n'python -m selfevo_lite <command> --help' shows a command's options.",
    )
    parser.add_argument("--version", action="version", version=f"selfevo-lite {__version__}")
    parser.add_argument("command", nargs="?", choices=sorted(COMMANDS), metavar="command")
    parser.add_argument("args", nargs=argparse.REMAINDER)
    command = None
    try:
        ns = parser.parse_args(argv[:1] if argv and not argv[0].startswith("-") else argv)
        if ns.command is None:
            parser.print_help()
            return 0
        command = ns.command
        mod, fn = COMMANDS[command][0].split(":")
        return int(getattr(importlib.import_module(mod), fn)(argv[1:]) or 0)
    except UserError as exc:
        print("error: " + " ".join(str(exc).split()), file=sys.stderr)  # one line, whatever the message holds
        return 2
    except KeyboardInterrupt:
        print(f"\ninterrupted: {command or 'python -m selfevo_lite'} stopped; the files it had finished are "
              "complete, the one it was writing was not written", file=sys.stderr)
        return 130
