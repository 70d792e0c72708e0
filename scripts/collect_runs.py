#!/usr/bin/env python
"""Copy what a clean training work tree produced under ``data/`` back into this repository.

``scripts/train_queue.py`` trains in a separate git work tree (so ``run.json`` records a clean revision).
This copies every file under the tree's ``data/`` that is new or differs from ours, and takes the tree's
``data/MANIFEST`` line for each copied file (our other lines stay). Files listed nowhere are refused.

    python scripts/collect_runs.py ../train_tree            # copy and update data/MANIFEST
    python scripts/collect_runs.py ../train_tree --dry-run  # list what would change
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from selfevo_lite import manifest, paths


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("tree")
    p.add_argument("--dry-run", action="store_true")
    a = p.parse_args(argv)
    src = Path(a.tree).resolve() / "data"
    theirs = manifest.read(src / "MANIFEST")
    ours = manifest.read(paths.MANIFEST)
    changed = []
    for f in sorted(src.rglob("*")):
        if not f.is_file() or f.name == "MANIFEST":
            continue
        rel = f.relative_to(src).as_posix()
        dst = paths.DATA / rel
        if dst.exists() and manifest.sha256_of(dst) == manifest.sha256_of(f):
            continue
        if rel not in theirs and not f.name.endswith(".md"):
            raise SystemExit(f"{f}: not listed in {src / 'MANIFEST'}; refusing to copy an unrecorded file")
        if rel in theirs and theirs[rel]["sha256"] != manifest.sha256_of(f):
            raise SystemExit(f"{f}: sha256 differs from its line in {src / 'MANIFEST'}")
        changed.append(rel)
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
