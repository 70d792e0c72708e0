"""The quick book that the editions and browser tests read: ``build/quick_book``, the book's configuration
with the chapters that tests/test_notebooks.py executed in quick mode (a chapter whose test failed or was
deselected is taken as committed, without outputs), built with execution off.

Each edition is built once per test process (the fixtures ``student_book`` and ``instructor_book`` in
conftest.py); the notebook tests run first in their group (conftest.py orders them), so the books show the
executed chapters.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
QUICK_BOOK = ROOT / "build" / "quick_book"
#: where tests/test_notebooks.py writes the executed student notebooks
EXECUTED = QUICK_BOOK / "chapters"
#: the HTML folder of each edition under ``build/quick_book/_build``
OUT = {"student": QUICK_BOOK / "_build" / "html", "instructor": QUICK_BOOK / "_build" / "instructor"}


def assemble() -> Path:
    """``build/quick_book``: book/ (but its build and chapters) and one notebook per chapter, the executed
    one where it is newer than the committed notebook, else the committed one."""
    for item in (ROOT / "book").iterdir():
        if item.name in ("_build", "chapters"):
            continue
        dst = QUICK_BOOK / item.name
        if item.is_dir():
            shutil.copytree(item, dst, dirs_exist_ok=True)
        else:
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(item, dst)
    EXECUTED.mkdir(parents=True, exist_ok=True)
    committed = sorted((ROOT / "chapters").glob("[0-9][0-9]_*.ipynb"))
    for nb in committed:
        done = EXECUTED / nb.name
        if not done.exists() or done.stat().st_mtime < nb.stat().st_mtime:
            shutil.copy2(nb, done)
    for stale in EXECUTED.glob("*.ipynb"):
        if not (ROOT / "chapters" / stale.name).exists():
            stale.unlink()
    return QUICK_BOOK


def build(edition: str) -> Path:
    """Build ``edition`` ('student' or 'instructor') of the quick book, warnings as errors; its HTML folder."""
    src = assemble()
    out = OUT[edition]
    env = dict(os.environ, SELFEVO_BOOK_EXECUTE="off", SELFEVO_EDITION=edition)
    env.pop("MPLBACKEND", None)
    r = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(src), str(out)],
                       capture_output=True, text=True, env=env, cwd=ROOT)
    assert r.returncode == 0, f"{edition} edition: sphinx failed (warnings are errors):\n{r.stdout}\n{r.stderr}"
    assert (out / "index.html").exists(), f"{edition} edition: no index.html in {out}"
    return out
