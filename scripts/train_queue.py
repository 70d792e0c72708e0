#!/usr/bin/env python
"""Run the book's 9 trainings on several cores at once, in balanced stages, from a clean git work tree.

Each task is one ``python -m selfevo_lite train --resume`` process that takes one run (method, seed) to
the next stage target; ``--workers`` tasks run at once, never two of the same run. With ``--order stage``
(the default) tasks start in stage order (a run starts stage k+1 only when every run has started stage k),
so a session that ends early leaves balanced, partial curves; with ``--order run`` the runs are trained to
their last stage one after another, ``--workers`` at a time, so only that many runs are unfinished at any
moment (their checkpoints are what a lost machine takes with it). Either way
the next session resumes from the checkpoints (``SELFEVO_CKPT``, default ``runs_local/``).

Running from a clean work tree (``--tree``, e.g. ``git worktree add ../train_tree main``) keeps the git
revision recorded in each ``run.json`` free of ``-dirty``; copy ``data/runs`` and the new ``data/MANIFEST``
lines back with ``scripts/collect_runs.py`` afterwards.

    python scripts/train_queue.py --tree ../train_tree --stages 10000 15000 20000 25000 --workers 2

A first-session (pickle) checkpoint is converted with ``scripts/migrate_legacy_ckpt.py`` before its
run resumes. Prints one line per task start and end (time, run, target, return code, wall time) to stdout.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

from selfevo_lite.training import read_checkpoint_state

METHODS = ("proposed", "rl_rho", "rl")
SEEDS = (0, 1, 2)


def live_runs() -> set[tuple[str, int]]:
    """(method, seed) of every ``selfevo_lite train`` process on this machine (also ones started elsewhere)."""
    out = set()
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            args = (proc / "cmdline").read_bytes().decode(errors="replace").split("\0")
        except OSError:
            continue
        if "selfevo_lite" in args and "train" in args and "--method" in args and "--seed" in args:
            try:
                out.add((args[args.index("--method") + 1], int(args[args.index("--seed") + 1])))
            except (IndexError, ValueError):
                pass
    return out


def checkpoint_decisions(ckpt_root: Path, method: str, seed: int) -> int:
    """Decisions in a run's checkpoint (``state.json``'s ``num_timesteps``); 0 without a readable one (the
    training process then names the problem itself)."""
    try:
        return int(read_checkpoint_state(ckpt_root / method / str(seed) / "ckpt")["num_timesteps"])
    except (ValueError, KeyError, TypeError):
        return 0


def pending_tasks(tasks: list[tuple[str, int, int]], done: dict[tuple[str, int], int]) -> list[tuple[str, int, int]]:
    """The tasks left to start: of a run's stages its checkpoint already passed (``done[(method, seed)]``
    decisions) only the last stays, a ~10 s no-op that rewrites that stage's exports, so a resumed queue does
    not start one process per finished stage."""
    keep = []
    for m, s, t in tasks:
        d = done.get((m, s), 0)
        if t <= d and any(x[:2] == (m, s) and t < x[2] <= d for x in tasks):
            continue
        keep.append((m, s, t))
    return keep


def task_order(methods: list[str], seeds: list[int], stages: list[int], order: str = "stage") -> list[tuple[str, int, int]]:
    """The (method, seed, target) tasks in start order: stage-major (``stage``) or run-major (``run``: all of
    one run's stages, then the next run's, in the order seeds × methods as given)."""
    if order == "run":
        return [(m, s, t) for s in seeds for m in methods for t in stages]
    return [(m, s, t) for t in stages for s in seeds for m in methods]


def drop_staged(tasks: list[tuple[str, int, int]], staged: dict[tuple[str, int], int | None]) -> list[tuple[str, int, int]]:
    """The tasks of runs not already finished and committed: a run staged in ``data/runs_200k/`` with at least
    its last stage's decisions (``staged[(method, seed)]``, see ``scripts/stage_runs.py``) needs no training,
    also when its checkpoint is gone with a replaced machine."""
    last = {}
    for m, s, t in tasks:
        last[(m, s)] = max(t, last.get((m, s), 0))
    return [x for x in tasks if (staged.get(x[:2]) or 0) < last[x[:2]]]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tree", required=True, help="work tree to train in (its selfevo_lite and data/ are used)")
    p.add_argument("--python", default=str(Path(__file__).resolve().parents[1] / ".venv/bin/python"))
    p.add_argument("--stages", type=int, nargs="+", required=True, help="decision targets, increasing")
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    p.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--order", choices=("stage", "run"), default="stage",
                   help="stage: every run reaches stage k before any starts stage k+1 (balanced partial curves); "
                        "run: one run after another, --workers at a time, so at most --workers runs are "
                        "unfinished and a lost checkpoint folder costs only those")
    p.add_argument("--retrain-staged", action="store_true",
                   help="also train the runs already finished and committed in data/runs_200k/ (skipped by default)")
    p.add_argument("--nice", type=int, default=5)
    p.add_argument("--rho-change", action="store_true",
                   help="pass --rho-change to every task (continue checkpoints trained with another RHO)")
    p.add_argument("--log-dir", default=None, help="per-task logs (default: $SELFEVO_CKPT/queue_logs)")
    a = p.parse_args(argv)
    if sorted(a.stages) != a.stages or a.stages[0] < 1:
        p.error("--stages must be increasing positive decision counts")
    if a.workers < 1:
        p.error("--workers must be >= 1")
    tree = Path(a.tree).resolve()
    if not (tree / "selfevo_lite" / "__init__.py").exists():
        p.error(f"--tree {tree}: no selfevo_lite package there")
    ckpt_root = Path(os.environ.get("SELFEVO_CKPT", tree / "runs_local"))
    log_dir = Path(a.log_dir) if a.log_dir else ckpt_root / "queue_logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", MPLBACKEND="Agg",
               SDL_VIDEODRIVER="offscreen", SELFEVO_CKPT=str(ckpt_root))
    env.pop("SELFEVO_QUICK", None)
    tasks = task_order(a.methods, a.seeds, a.stages, a.order)
    tasks = pending_tasks(tasks, {(m, s): checkpoint_decisions(ckpt_root, m, s) for m in a.methods for s in a.seeds})
    if not a.retrain_staged:
        from stage_runs import staged  # scripts/stage_runs.py, beside this file

        have = staged()
        keep = drop_staged(tasks, have)
        for run in sorted({x[:2] for x in tasks} - {x[:2] for x in keep}):
            print(f"skip  {run[0]} {run[1]}: finished and committed in data/runs_200k/ ({have[run]} decisions)")
        tasks = keep
    running: dict[tuple[str, int], tuple[subprocess.Popen, int, float]] = {}
    failed = 0
    while tasks or running:
        for run, (proc, target, t0) in list(running.items()):
            if proc.poll() is not None:
                del running[run]
                failed += proc.returncode != 0
                print(f"{time.strftime('%H:%M:%S')} done  {run[0]} {run[1]} -> {target}: rc {proc.returncode}, "
                      f"{time.time() - t0:.0f} s", flush=True)
                if proc.returncode != 0:  # drop this run's later stages
                    tasks = [x for x in tasks if (x[0], x[1]) != run]
        busy = live_runs() | set(running)  # a run trained by another process is never started twice
        while len(busy) < a.workers:  # tasks are in stage order, so a run's stages come in turn
            pick = next((x for x in tasks if (x[0], x[1]) not in busy), None)
            if pick is None:
                break
            tasks.remove(pick)
            m, s, t = pick
            train = [a.python, "-m", "selfevo_lite", "train", "--method", m, "--seed", str(s), "--steps", str(t),
                     "--resume", "--no-progress"] + (["--rho-change"] if a.rho_change else [])
            ck = ckpt_root / m / str(s) / "ckpt"
            migrate = f"if [ -e {ck}/state.pkl ]; then {a.python} scripts/migrate_legacy_ckpt.py {ck} || exit 3; fi; "
            cmd = ["nice", "-n", str(a.nice), "bash", "-c", migrate + 'exec "$@"', "train"] + train
            log = open(log_dir / f"{m}_{s}.log", "a")
            log.write(f"\n# {time.strftime('%Y-%m-%dT%H:%M:%S')} {' '.join(cmd)}\n")
            log.flush()
            busy.add((m, s))
            running[(m, s)] = (subprocess.Popen(cmd, cwd=tree, env=env, stdout=log, stderr=subprocess.STDOUT), t,
                               time.time())
            print(f"{time.strftime('%H:%M:%S')} start {m} {s} -> {t}", flush=True)
        time.sleep(5)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
