"""The book's two editions from one source: the student edition (``chapters/*.ipynb``, ``make book``) holds
no solution, the instructor edition (``make book-instructor``) holds every one, and the instructor guide.

Both editions are the quick book (tests/_book.py), built with execution off (``SELFEVO_BOOK_EXECUTE=off``)
from the notebooks that tests/test_notebooks.py executed in quick mode, where they exist
(``build/quick_book/chapters``), else from the committed notebooks; the solution cells of the instructor
edition are then shown unexecuted.
"""

import ast
import html
import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from selfevo_lite.exercises import list_exercises

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "chapters" / "_src"
EXERCISE_MODULES = ROOT / "selfevo_lite" / "exercises"
ALL_SOURCES = sorted(SRC.glob("[0-9][0-9]_*.py"))
#: the chapters that set exercises (each has a module ``selfevo_lite/exercises/chNN.py``); the appendix sets none
SOURCES = [p for p in ALL_SOURCES if (EXERCISE_MODULES / f"ch{p.name[:2]}.py").exists()]


def _build_module():
    spec = importlib.util.spec_from_file_location("chapter_build", SRC / "build.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


build = _build_module()


def _solution_cells(src: Path) -> list:
    return [c for c in build.edition_notebook(src, "instructor").cells
            if build.SOLUTION_TAG in c.metadata.get("tags", [])]


def _text(page: Path) -> str:
    """The visible text of an HTML page, whitespace collapsed, typographic quotes made plain."""
    s = page.read_text(encoding="utf-8")
    s = re.sub(r"<(script|style)\b.*?</\1>", " ", s, flags=re.S)
    s = html.unescape(re.sub(r"<[^>]+>", "", s))
    s = s.replace("’", "'").replace("‘", "'").replace("“", '"').replace("”", '"')
    return re.sub(r"\s+", " ", s)


def _bound(code: str) -> set[str]:
    """The names a cell binds at its top level (def, class, assignment)."""
    names = set()
    for node in ast.parse(code).body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            for target in node.targets if isinstance(node, ast.Assign) else [node.target]:
                names |= {n.id for n in ast.walk(target) if isinstance(n, ast.Name)}
    return names


def _norm(line: str) -> str:
    return re.sub(r"\s+", " ", line.strip())


def _code_lines(cell, student_code: set[str]) -> list[str]:
    """A solution code cell's distinctive lines: 20 characters or more, and in no student cell."""
    return [_norm(line) for line in cell.source.splitlines()
            if len(line.strip()) >= 20 and _norm(line) not in student_code]


def _phrases(cell) -> list[str]:
    """Runs of at least six plain words of a markdown cell (no math, code or markup), as rendered."""
    out = []
    for line in cell.source.splitlines():
        if line.lstrip().startswith(("```", ":::", ":class:", ":label:")):
            continue
        plain = re.sub(r"\$[^$]*\$|`[^`]*`|\*\*?|\[|\]\([^)]*\)", "|", line)
        for run in re.findall(r"(?:[A-Za-z][A-Za-z'-]*[,;]? ){5,}[A-Za-z][A-Za-z'-]*", plain):
            out.append(run)
    return out


@pytest.fixture(scope="module")
def editions(student_book, instructor_book) -> dict[str, Path]:
    """Both editions of the quick book, built with warnings as errors: {"student": html dir, "instructor": html dir}."""
    return {"student": student_book, "instructor": instructor_book}


def test_sources_without_an_exercise_module_set_no_exercise():
    """A chapter source outside :data:`SOURCES` (the appendix) holds no exercise or solution directive, so
    leaving it out of the checks below hides nothing."""
    others = [p for p in ALL_SOURCES if p not in SOURCES]
    assert len(SOURCES) >= 9 and others, (SOURCES, others)
    for src in others:
        assert not re.search(r"\{(exercise|solution)", src.read_text()), src.name


def test_every_chapter_with_exercises_has_solutions():
    for src in SOURCES:
        text = src.read_text()
        labels = re.findall(r"^# :label: (\S+)", text, flags=re.M)
        solved = set(re.findall(r"^# [`:]{3,}\{solution(?:-start)?\} (\S+)", text, flags=re.M))
        assert labels, f"{src.name}: no exercise directive with a label"
        assert set(labels) == solved, f"{src.name}: exercises without a solution {sorted(set(labels) - solved)}"
        solutions = "\n".join(c.source for c in _solution_cells(src) if c.cell_type == "code")
        for name in list_exercises(f"ch{src.name[:2]}"):
            assert f'assert check("{name}", solution_' in solutions, (
                f"{src.name}: no solution cell asserts that its solution to {name} passes")
        student = build.edition_notebook(src, "student")
        answers = set().union(*[_bound(c.source) for c in student.cells
                                if c.cell_type == "code" and "check(" in c.source])
        for cell in _solution_cells(src):
            if cell.cell_type == "code":
                clash = _bound(cell.source) & answers
                assert not clash, f"{src.name}: a solution cell overwrites the student's answer {sorted(clash)}"


def test_student_notebooks_have_no_solution_cells_and_instructor_ids_extend_them():
    for src in SOURCES:
        student = nbformat.read(ROOT / "chapters" / f"{src.stem}.ipynb", as_version=4)
        assert not [c for c in student.cells if build.SOLUTION_TAG in c.metadata.get("tags", [])], src.name
        teacher = build.edition_notebook(src, "instructor")
        ids = [c["id"] for c in teacher.cells]
        assert [c["id"] for c in student.cells] == [i for i in ids if i in {c["id"] for c in student.cells}]
        assert len(teacher.cells) - len(student.cells) == len(_solution_cells(src)) > 0, src.name


def test_instructor_notebook_keeps_the_executed_outputs():
    src = SRC / "01_driving_mdp.py"
    executed = build.edition_notebook(src, "student")
    first_code = next(c for c in executed.cells if c.cell_type == "code")
    first_code.outputs = [nbformat.v4.new_output("stream", name="stdout", text="executed here\n")]
    merged = build.instructor_notebook(src, executed)
    assert any(c.get("outputs") for c in merged.cells if c["id"] == first_code["id"])
    assert len(merged.cells) == len(build.edition_notebook(src, "instructor").cells)


def test_no_answer_printed_in_the_student_notebooks():
    """No student cell prints the source of an object an exercise of its chapter forbids."""
    for nb_path in sorted((ROOT / "chapters").glob("[0-9][0-9]_*.ipynb")):
        chapter = f"ch{nb_path.name[:2]}"
        if not (EXERCISE_MODULES / f"{chapter}.py").exists():
            continue
        forbidden = {spec.split(":")[1] for i in list_exercises(chapter).values() for spec in i.forbidden}
        for cell in nbformat.read(nb_path, as_version=4).cells:
            if cell.cell_type != "code":
                continue
            for target in re.findall(r"getsource\(\s*([\w.]+)", cell.source):
                assert target.split(".")[-1] not in forbidden, f"{nb_path.name} prints the source of {target}"
            for target in re.findall(r"for \w+ in \(([^)]*)\):\s*\n\s*src = inspect\.getsource", cell.source):
                named = {t.strip().split(".")[-1] for t in target.split(",")}
                assert not named & forbidden, f"{nb_path.name} prints the source of {named & forbidden}"


@pytest.mark.slow
def test_student_edition_has_no_solution_and_instructor_edition_has_all(editions):
    for src in SOURCES:
        page = f"chapters/{src.stem}.html"
        student, teacher = _text(editions["student"] / page), _text(editions["instructor"] / page)
        student_html = (editions["student"] / page).read_text(encoding="utf-8")
        assert 'class="solution' not in student_html, f"student {page}: a solution block"
        n_solutions = len(re.findall(r'class="solution dropdown admonition"',
                                     (editions["instructor"] / page).read_text(encoding="utf-8")))
        assert n_solutions == len(re.findall(r"^# :label: ", src.read_text(), flags=re.M)), (
            f"instructor {page}: {n_solutions} solution drop-downs")
        student_code = {_norm(line) for c in build.edition_notebook(src, "student").cells
                        for line in c.source.splitlines()}
        for cell in _solution_cells(src):
            lines = _code_lines(cell, student_code) if cell.cell_type == "code" else _phrases(cell)
            assert lines or cell.cell_type == "markdown", f"{src.name}: a solution cell with no line of its own"
            for line in lines:
                assert line not in student, f"student {page} shows solution text: {line!r}"
                assert line in teacher, f"instructor {page} lacks solution text: {line!r}"


@pytest.mark.slow
def test_instructor_guide_only_in_the_instructor_edition(editions):
    assert not (editions["student"] / "instructor.html").exists()
    assert "instructor.html" not in (editions["student"] / "index.html").read_text(encoding="utf-8")
    assert "instructor.html" in (editions["instructor"] / "index.html").read_text(encoding="utf-8")
    guide = _text(editions["instructor"] / "instructor.html")
    infos = {n: i for n, i in list_exercises().items() if re.match(r"ch\d\d\.", n)}
    for name, info in infos.items():
        row = re.search(re.escape(f"{name} {info.objective}") + r" (\d) (\d+) ([\d.]+) ", guide)
        assert row, f"the exercise table has no row for {name} with its objective"
        assert (int(row.group(1)), int(row.group(2)), float(row.group(3))) == (
            info.difficulty, info.minutes, info.points), f"{name}: table row {row.groups()}"
    assert f"{len(infos)} exercises {sum(i.minutes for i in infos.values())}" in guide
    for command in ("python -m selfevo_lite grade submission.ipynb --out results.json",
                    "python -m selfevo_lite grade-all submissions/ --csv grades.csv"):
        assert command in guide


def test_build_script_writes_instructor_notebooks(tmp_path):
    r = subprocess.run([sys.executable, str(SRC / "build.py"), "06", "--instructor", str(tmp_path)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    nb = json.loads(next(tmp_path.glob("06_*.ipynb")).read_text())
    assert any("solution" in c["metadata"].get("tags", []) for c in nb["cells"])
    r = subprocess.run([sys.executable, str(SRC / "build.py"), "--instructor"], capture_output=True, text=True)
    assert r.returncode == 2 and "--instructor" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("src", SOURCES, ids=lambda p: p.stem)
def test_chapter_sources_hold_no_control_characters(src):
    """A backslash lost in a generated string turns ``\\frac`` into a form feed and ``rac`` on the page:
    no chapter source holds a control character other than the tab and the newline."""
    bad = [(i, line) for i, line in enumerate(src.read_text().split("\n"), 1)  # (splitlines would split at it)
           if re.search(r"[\x00-\x08\x0b-\x1f\x7f]", line)]
    assert not bad, [f"{src.name}:{i}: {line!r}" for i, line in bad]
