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


@pytest.fixture(autouse=True)
def _exercise_feedback_edition(request, monkeypatch):
    """The chapters' exercise tests read the instructor edition's feedback (which names expected values);
    tests/test_grader.py checks the student edition's."""
    if request.module.__name__.rsplit(".", 1)[-1].startswith("test_exercises_"):
        monkeypatch.setenv("SELFEVO_EDITION", "instructor")


#: xdist groups (``make test`` runs on two workers with ``--dist loadgroup``): the files of a group run on one
#: worker, in collection order. ``book``: the notebook tests write the executed chapters
#: (``build/quick_book/chapters``) that the editions and browser tests build from; ``ray``: the sweep tests
#: start local Ray instances, one at a time.
GROUPS = {"test_editions.py": "book", "test_notebooks.py": "book", "test_zz_book_browser.py": "book",
          "test_sweep.py": "ray"}
#: the groups handed out first, longest first, so that the two workers end close together
FIRST = ("book", "ray")


def pytest_collection_modifyitems(config, items):
    for item in items:
        group = GROUPS.get(item.path.name)
        if group:
            item.add_marker(pytest.mark.xdist_group(group))
    if getattr(config.option, "dist", "no") != "no":
        rank = {g: i for i, g in enumerate(FIRST)}
        items.sort(key=lambda it: rank.get(GROUPS.get(it.path.name), len(FIRST)))  # stable: files keep their order
