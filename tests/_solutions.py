"""Shared by the tests/test_exercises_chNN.py files: load a chapter's reference solutions (they live in
chapters/solutions/, apart from the package, so they are loaded by path) and read a verdict's messages."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def load_solutions(chapter: str):
    """The module ``chapters/solutions/<chapter>_solutions.py`` (e.g. chapter='ch01')."""
    path = ROOT / "chapters" / "solutions" / f"{chapter}_solutions.py"
    spec = importlib.util.spec_from_file_location(f"{chapter}_solutions", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def failure_messages(verdict) -> str:
    """Every failed case's message of a grader verdict, joined by spaces."""
    return " ".join(m for _, ok, m in verdict.results if not ok)
