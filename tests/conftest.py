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
