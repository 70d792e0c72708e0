"""Shared test settings: headless, quick mode, one thread, the repo on sys.path."""

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
os.environ.setdefault("SELFEVO_QUICK", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

try:
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover
    pass


import pytest  # noqa: E402

import _book  # noqa: E402  (tests/_book.py: conftest.py's folder is on sys.path)


@pytest.fixture(autouse=True)
def _exercise_feedback_edition(request, monkeypatch):
    """The chapters' exercise tests read the instructor edition's feedback (which names expected values);
    tests/test_grader.py checks the student edition's."""
    if request.module.__name__.rsplit(".", 1)[-1].startswith("test_exercises_"):
        monkeypatch.setenv("SELFEVO_EDITION", "instructor")


#: xdist groups (``make test`` runs on two workers with ``--dist loadgroup``): the files of a group run on one
#: worker, in the order of :data:`ORDER`. ``book``: the notebook tests write the executed chapters
#: (``build/quick_book/chapters``) that the editions and browser tests build the book from; ``ray``: the sweep
#: tests start local Ray instances, one at a time; each grading file grades its notebooks once, in a fixture of
#: the module, which two workers would each build.
GROUPS = {"test_notebooks.py": "book", "test_editions.py": "book", "test_book_browser.py": "book",
          "test_sweep.py": "ray", "test_grade_cheats.py": "grade_cheats",
          "test_grade_submission.py": "grade_submission", "test_kit.py": "kit"}
#: the order of a group's files: the chapters are executed before the book is built from them
ORDER = {name: i for i, name in enumerate(GROUPS)}
#: the groups handed out first, longest first, so that the two workers end close together
FIRST = ("book", "ray")


def pytest_collection_modifyitems(config, items):
    for item in items:
        group = GROUPS.get(item.path.name)
        if group:
            item.add_marker(pytest.mark.xdist_group(group))
    rank = {g: i for i, g in enumerate(FIRST)}
    if getattr(config.option, "dist", "no") != "no":  # groups first, each in its order
        items.sort(key=lambda it: (rank.get(GROUPS.get(it.path.name), len(FIRST)), ORDER.get(it.path.name, 0)))
    else:  # one process: the book's files last, in their order (stable: every other file keeps its place)
        items.sort(key=lambda it: (GROUPS.get(it.path.name) == "book", ORDER.get(it.path.name, 0)))


@pytest.fixture(scope="session")
def student_book() -> Path:
    """The student edition of the quick book (tests/_book.py), built once per test process: its HTML folder."""
    return _book.build("student")


@pytest.fixture(scope="session")
def instructor_book() -> Path:
    """The instructor edition of the quick book, built once per test process: its HTML folder."""
    return _book.build("instructor")
