#!/usr/bin/env python
"""Keep finished training runs in git while the others still train, then put them in the book all at once.

A run's resume state (its SB3 checkpoint: replay buffer, optimiser states, ≈ 0.4 GB at 200k decisions) lives
outside the repository and is lost when the machine is replaced, which happened twice (sessions 8 and 15).
A *finished* run's exports are small (policy, curves, ``run.json``: ≈ 0.7 MB), so each one is committed as
soon as it is done, into a staging folder the book does not read (``data/runs_200k/<method>/<seed>/``), and
the 135k runs in ``data/runs/`` stay the book's runs until every staged run is there:

    python scripts/stage_runs.py stage ../train_tree      # copy the tree's runs that reached --min-decisions
    python scripts/stage_runs.py status                   # which runs are staged, with their decisions
    python scripts/stage_runs.py promote                  # all 9 staged: move them to data/runs/

Files are checked against the tree's ``data/MANIFEST`` (sha256) and keep their producing command; the staged
copies get their own MANIFEST lines, which ``promote`` moves back to ``runs/…``. ``promote`` refuses unless
every (method, seed) is staged with at least ``--min-decisions`` decisions, so the book never mixes lengths.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from selfevo_lite import manifest, paths
from selfevo_lite.agents import LEARNED as METHODS
from selfevo_lite.train_config import BOOK_SEEDS as SEEDS, BOOK_STEPS as TARGET
from selfevo_lite.training import run_decisions

RUN_FILES = ("learning_curve.csv", "policy.json", "policy.pt", "run.json", "train_episodes.csv")
STAGE = "runs_200k"


def stage(tree: Path, min_decisions: int = TARGET, dest: str = STAGE, dry_run: bool = False) -> list[str]:
    """Copy every run of ``tree``'s data/runs with ≥ ``min_decisions`` decisions to data/<dest>/; returns the
    runs copied (``method/seed``). A run whose files disagree with the tree's MANIFEST is refused."""
    src = Path(tree).resolve() / "data"
    theirs = manifest.read(src / "MANIFEST")
    ours = manifest.read(paths.MANIFEST)
    copied = []
    for m in METHODS:
        for s in SEEDS:
            run = src / "runs" / m / str(s)
            d = run_decisions(run / "run.json")
            if d is None or d < min_decisions:
                continue
            rels = [f"runs/{m}/{s}/{f}" for f in RUN_FILES]
            for rel in rels:
                if rel not in theirs:
                    raise SystemExit(f"{src / rel}: not listed in {src / 'MANIFEST'}; refusing to stage it")
                if not (src / rel).is_file() or manifest.sha256_of(src / rel) != theirs[rel]["sha256"]:
                    raise SystemExit(f"{src / rel}: missing, or its sha256 differs from {src / 'MANIFEST'}")
            same = all((paths.DATA / dest / m / str(s) / f).is_file()
                       and manifest.sha256_of(paths.DATA / dest / m / str(s) / f) == theirs[f"runs/{m}/{s}/{f}"]["sha256"]
                       for f in RUN_FILES)
            if same:
                continue
            copied.append(f"{m}/{s}")
            print(("would stage " if dry_run else "stage ") + f"{m}/{s} ({d} decisions)")
            if dry_run:
                continue
            out = paths.DATA / dest / m / str(s)
            out.mkdir(parents=True, exist_ok=True)
            for f in RUN_FILES:
                shutil.copy2(run / f, out / f)
                ours[f"{dest}/{m}/{s}/{f}"] = dict(theirs[f"runs/{m}/{s}/{f}"])
    if copied and not dry_run:
        paths.MANIFEST.write_text(manifest.render(ours))
    return copied


def staged(dest: str = STAGE) -> dict[tuple[str, int], int | None]:
    """(method, seed) → decisions of each staged run (None: its run.json is unreadable)."""
    out = {}
    for m in METHODS:
        for s in SEEDS:
            rj = paths.DATA / dest / m / str(s) / "run.json"
            if rj.exists():
                out[(m, s)] = run_decisions(rj)
    return out


def promote(min_decisions: int = TARGET, src: str = STAGE) -> None:
    """Move every staged run to data/runs/ (replacing the shipped ones) with its MANIFEST lines; refuses
    unless all methods × seeds are staged with ≥ ``min_decisions`` decisions and match the MANIFEST."""
    have = staged(src)
    short = [f"{m}/{s}: " + ("not staged" if (m, s) not in have else f"{have[(m, s)]} decisions")
             for m in METHODS for s in SEEDS if (have.get((m, s)) or 0) < min_decisions]
    if short:
        raise SystemExit(f"refusing to promote data/{src}: every run needs ≥ {min_decisions} decisions\n  "
                         + "\n  ".join(short))
    ours = manifest.read(paths.MANIFEST)
    for m in METHODS:
        for s in SEEDS:
            for f in RUN_FILES:
                rel = f"{src}/{m}/{s}/{f}"
                if rel not in ours or manifest.sha256_of(paths.DATA / rel) != ours[rel]["sha256"]:
                    raise SystemExit(f"{paths.DATA / rel}: missing from {paths.MANIFEST} or its sha256 differs")
    for m in METHODS:
        for s in SEEDS:
            out = paths.RUNS / m / str(s)
            out.mkdir(parents=True, exist_ok=True)
            for f in RUN_FILES:
                rel = f"{src}/{m}/{s}/{f}"
                shutil.move(paths.DATA / rel, out / f)
                ours[f"runs/{m}/{s}/{f}"] = ours.pop(rel)
    paths.MANIFEST.write_text(manifest.render(ours))
    shutil.rmtree(paths.DATA / src)  # what is left there is its README.md


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    ps = sub.add_parser("stage", help="copy the tree's finished runs into data/" + STAGE)
    ps.add_argument("tree")
    ps.add_argument("--dry-run", action="store_true")
    sub.add_parser("status", help="list the staged runs")
    sub.add_parser("promote", help="move all staged runs to data/runs/")
    for q in sub.choices.values():
        q.add_argument("--min-decisions", type=int, default=TARGET)
    a = p.parse_args(argv)
    if a.min_decisions < 1:
        p.error("--min-decisions must be positive")
    if a.cmd == "stage":
        done = stage(Path(a.tree), a.min_decisions, dry_run=a.dry_run)
        print(f"{len(done)} run(s) {'would be ' if a.dry_run else ''}staged")
    elif a.cmd == "status":
        have = staged()
        for m in METHODS:
            for s in SEEDS:
                d = have.get((m, s))
                print(f"{m:9s} {s}  " + ("-" if (m, s) not in have else f"{d} decisions"))
        print(f"{sum((d or 0) >= a.min_decisions for d in have.values())} of {len(METHODS) * len(SEEDS)} runs "
              f"staged with ≥ {a.min_decisions} decisions")
    else:
        promote(a.min_decisions)
        print(f"promoted {len(METHODS) * len(SEEDS)} runs to data/runs/")
    problems = manifest.verify()
    if problems:
        print("\n".join(problems), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
