"""Every chapter's exercises: registered, described, solved by a reference in chapters/solutions/, and
exercised by that chapter's tests/test_exercises_chNN.py (which checks the reference passes and a wrong
answer fails with a helpful message)."""

import importlib
import re
from pathlib import Path

import pytest

from selfevo_lite.exercises import list_exercises

ROOT = Path(__file__).resolve().parent.parent
CHAPTER_MODULES = sorted(p.stem for p in (ROOT / "selfevo_lite" / "exercises").glob("ch[0-9][0-9].py"))


def test_some_chapters_have_exercises():
    assert CHAPTER_MODULES, "no selfevo_lite/exercises/chNN.py found"


@pytest.mark.parametrize("chapter", CHAPTER_MODULES)
def test_chapter_exercises_are_covered(chapter):
    names = list_exercises(chapter)
    assert names, f"selfevo_lite/exercises/{chapter}.py registers no exercise"
    test_file = ROOT / "tests" / f"test_exercises_{chapter}.py"
    assert test_file.exists(), f"{test_file.name} is missing"
    text = test_file.read_text()
    for name in names:
        assert name in text, f"{name} is never checked in {test_file.name}"
    nb = list((ROOT / "chapters").glob(f"{chapter[2:]}_*.ipynb"))
    assert nb, f"no notebook for {chapter}"
    nb_text = nb[0].read_text()
    for name in names:
        assert re.search(re.escape(name), nb_text), f"{name} is not offered in {nb[0].name}"


def test_every_exercise_declares_course_metadata():
    infos = {n: i for n, i in list_exercises().items() if re.match(r"ch\d\d\.", n)}  # not the grader's own tests
    assert len(infos) >= 13 and set(infos) >= {n for c in CHAPTER_MODULES for n in list_exercises(c)}
    for name, info in infos.items():
        assert info.name == name and len(info.objective.split()) >= 6, f"{name}: give a learning objective"
        assert info.difficulty in (1, 2, 3), f"{name}: difficulty {info.difficulty!r}"
        assert 0 < info.minutes <= 60, f"{name}: {info.minutes} minutes"
        assert info.points > 0 and info.doc, name
        for spec in info.forbidden:
            module, attr = spec.split(":")
            assert hasattr(importlib.import_module(module), attr), f"{name}: forbidden {spec} does not exist"


def test_solutions_live_apart_from_the_notebooks():
    for nb in (ROOT / "chapters").glob("[0-9][0-9]_*.ipynb"):
        assert "chapters.solutions" not in nb.read_text() and "_solutions import" not in nb.read_text(), (
            f"{nb.name} imports the reference solutions; students must not see them")
