"""Every chapter notebook: committed without outputs, up to date with its source, and executed headless
in quick mode (SELFEVO_QUICK=1) under a timeout. A failure shows the failing cell and its traceback.

The kernel runs with ``MPLBACKEND=Agg``, as in many readers' shells and CI setups: each chapter's first
cell (``%matplotlib inline``) must still put its figures into the page, so every executed chapter is
checked for image/png outputs.

The test executes the instructor edition of each chapter (the student notebook's cells in the same
order, plus the solution cells after each check), so every solution runs too. Executed copies of the
student notebooks (the solution cells dropped) are written to ``build/quick_book/chapters/`` so the
editions and browser tests can build the book from them (tests/_book.py) without executing anything twice.
"""

import importlib.util
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest
from nbclient.exceptions import CellExecutionError, CellTimeoutError

import _book  # tests/_book.py: the quick book's folders
from selfevo_lite.exercises.kernel_client import PolledNotebookClient

ROOT = Path(__file__).resolve().parent.parent
CHAPTERS = sorted((ROOT / "chapters").glob("[0-9][0-9]_*.ipynb"))
EXECUTED = _book.EXECUTED
CELL_TIMEOUT_S = int(os.environ.get("SELFEVO_NB_CELL_TIMEOUT", "300"))
_spec = importlib.util.spec_from_file_location("chapter_build", ROOT / "chapters" / "_src" / "build.py")
build = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(build)


def test_there_are_chapters():
    assert CHAPTERS, "no chapters/NN_*.ipynb found"
    assert CHAPTERS[0].name == "00_introduction.ipynb"


@pytest.mark.parametrize("path", CHAPTERS, ids=[p.stem for p in CHAPTERS])
def test_committed_without_outputs(path):
    nb = json.loads(path.read_text())
    dirty = [i for i, c in enumerate(nb["cells"])
             if c["cell_type"] == "code" and (c.get("outputs") or c.get("execution_count"))]
    assert not dirty, f"{path.name}: cells {dirty} have outputs; regenerate with chapters/_src/build.py"


@pytest.mark.parametrize("path", CHAPTERS, ids=[p.stem for p in CHAPTERS])
def test_first_code_cell_selects_the_inline_backend(path):
    nb = nbformat.read(path, as_version=4)
    first = next(c for c in nb.cells if c.cell_type == "code")
    assert first.source.splitlines()[0] == "%matplotlib inline", \
        f"{path.name}: the first code cell must start with %matplotlib inline (figures show whatever MPLBACKEND says)"


def test_notebooks_match_their_sources():
    r = subprocess.run([sys.executable, str(ROOT / "chapters/_src/build.py"), "--check"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.notebook
@pytest.mark.slow
@pytest.mark.parametrize("path", CHAPTERS, ids=[p.stem for p in CHAPTERS])
def test_notebook_executes_in_quick_mode(path, monkeypatch):
    monkeypatch.setenv("SELFEVO_QUICK", "1")
    # a reader's environment may name a file-only backend; the chapter must show its figures anyway
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("SDL_VIDEODRIVER", "offscreen")
    nb = build.instructor_notebook(ROOT / "chapters" / "_src" / (path.stem + ".py"))
    client = PolledNotebookClient(nb, timeout=CELL_TIMEOUT_S, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}})
    t0 = time.perf_counter()
    try:
        client.execute()
    except CellTimeoutError as exc:
        pytest.fail(f"{path.name}: a cell ran longer than {CELL_TIMEOUT_S} s in quick mode\n{exc}")
    except CellExecutionError as exc:
        pytest.fail(f"{path.name}: a cell failed in quick mode\n{exc}")
    EXECUTED.mkdir(parents=True, exist_ok=True)
    nb.metadata["selfevo_quick_exec_s"] = round(time.perf_counter() - t0, 1)
    nb.cells = [c for c in nb.cells if build.SOLUTION_TAG not in c.metadata.get("tags", [])]
    nbformat.write(nb, EXECUTED / path.name)
    pngs = [i for i, c in enumerate(nb.cells) if c.cell_type == "code"
            for o in c.get("outputs", []) if "image/png" in o.get("data", {})]
    assert pngs, f"{path.name}: executed with MPLBACKEND=Agg, it shows no figure (no image/png output)"
