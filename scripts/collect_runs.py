#!/usr/bin/env python
"""Copy what a clean training work tree produced under ``data/`` back into this repository.

``scripts/train_queue.py`` trains in a separate git work tree (so ``run.json`` records a clean revision).
This copies every file under the tree's ``data/`` that the tree *produced* (modified or new against the
tree's own git HEAD, so files that changed here since the tree was checked out are not reverted) and that
differs from ours, and takes the tree's ``data/MANIFEST`` line for each copied file (our other lines stay).
Files listed nowhere are refused. ``--only PREFIX ...`` restricts the copy to paths under data/ that start
with one of the prefixes (e.g. ``results/eval_bc_rho``). A training run (``runs/<method>/<seed>/``) whose
``run.json`` in the tree has fewer decisions than ours is refused as a whole (a run trained again from zero
must not replace a longer shipped one before it passes it); ``--allow-shorter`` copies it anyway.

    python scripts/collect_runs.py ../train_tree            # copy and update data/MANIFEST
    python scripts/collect_runs.py ../train_tree --dry-run  # list what would change
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

from selfevo_lite import manifest, paths
from selfevo_lite.training import run_decisions


def _shorter_runs(src: Path, changed: list[str]) -> list[tuple[str, int, int]]:
    """(run folder, decisions in the tree, decisions shipped) for each changed run the tree has fewer of."""
    runs = sorted({"/".join(rel.split("/")[:3]) for rel in changed if rel.startswith("runs/") and rel.count("/") >= 3})
    out = []
    for run in runs:
        theirs, ours = run_decisions(src / run / "run.json"), run_decisions(paths.DATA / run / "run.json")
        if ours is not None and (theirs is None or theirs < ours):
            out.append((run, theirs, ours))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("tree")
    p.add_argument("--dry-run", action="store_true")
    p.add_argument("--only", nargs="+", default=None, metavar="PREFIX", help="paths under data/ to consider")
    p.add_argument("--allow-shorter", action="store_true",
                   help="copy a run even if it has fewer decisions than the shipped one")
    a = p.parse_args(argv)
    src = Path(a.tree).resolve() / "data"
    status = subprocess.run(["git", "-C", str(src.parent), "status", "--porcelain", "--untracked-files=all", "--", "data"],
                            capture_output=True, text=True, check=True).stdout
    produced = {line[3:].strip().strip('"') for line in status.splitlines() if line[:2].strip() in ("M", "??", "A", "AM", "MM")}
    produced = {r[len("data/"):] for r in produced if r.startswith("data/")}
    theirs = manifest.read(src / "MANIFEST")
    ours = manifest.read(paths.MANIFEST)
    changed = []
    for f in sorted(src.rglob("*")):
        if not f.is_file() or f.name == "MANIFEST":
            continue
        rel = f.relative_to(src).as_posix()
        if rel not in produced or (a.only and not any(rel.startswith(o) for o in a.only)):
            continue
        dst = paths.DATA / rel
        if dst.exists() and manifest.sha256_of(dst) == manifest.sha256_of(f):
            continue
        if rel not in theirs and not f.name.endswith(".md"):
            raise SystemExit(f"{f}: not listed in {src / 'MANIFEST'}; refusing to copy an unrecorded file")
        if rel in theirs and theirs[rel]["sha256"] != manifest.sha256_of(f):
            raise SystemExit(f"{f}: sha256 differs from its line in {src / 'MANIFEST'}")
        changed.append(rel)
    shorter = [] if a.allow_shorter else _shorter_runs(src, changed)
    if shorter:
        raise SystemExit("refusing to replace longer shipped runs (--allow-shorter to do it anyway):\n"
                         + "\n".join(f"  {run}: {t} decisions in the tree, {o} shipped" for run, t, o in shorter))
    for rel in changed:
        print(("would copy " if a.dry_run else "copy ") + rel)
        if a.dry_run:
            continue
        (paths.DATA / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src / rel, paths.DATA / rel)
        if rel in theirs:
            ours[rel] = theirs[rel]
    if not a.dry_run and changed:
        paths.MANIFEST.write_text(manifest.render(ours))
        problems = manifest.verify()
        if problems:
            print("\n".join(problems), file=sys.stderr)
            return 1
    print(f"{len(changed)} file(s) {'would change' if a.dry_run else 'copied'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
