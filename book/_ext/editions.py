"""The book's two editions, and the course tables of the instructor guide (a small Sphinx extension).

* ``selfevo_edition`` (conf.py sets it from ``SELFEVO_EDITION``): ``student`` or ``instructor``.
* **Student edition:** the chapters are the committed ``chapters/*.ipynb``, which hold no solution cells
  (``chapters/_src/build.py`` leaves the cells tagged ``solution`` out); conf.py excludes the
  instructor guide ``instructor.md``.
* **Instructor edition:** when a chapter is read, its notebook is replaced by the instructor notebook
  of the same source (:func:`build.instructor_notebook`: every cell, solution cells included); cells the
  notebook on disk already has executed keep their outputs. The index gets a toctree entry for the
  instructor guide.
* Directives for the instructor guide, filled from :func:`selfevo_lite.exercises.list_exercises` (no
  number in them is typed by hand):

  - ``{exercise-table}``: every graded exercise, per chapter: objective, difficulty, minutes, points.
  - ``{course-plan}``: one line per class, ``title :: exercise ids (comma-separated) :: what runs``;
    the table adds each class's exercise minutes and points.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import nbformat
from docutils import nodes
from docutils.parsers.rst import Directive
from sphinx.application import Sphinx
from sphinx.errors import ConfigError

import selfevo_lite
from selfevo_lite.exercises import list_exercises

EDITIONS = ("student", "instructor")
INSTRUCTOR_TOCTREE = """

```{toctree}
:maxdepth: 1
:caption: Instructors

instructor
```
"""


def chapter_sources(confdir: Path) -> Path:
    """``chapters/_src`` of the repository that holds the book's folder ``confdir`` (the first one found
    walking up, so a copy of the book inside the repository finds it too), else of the repository the
    imported ``selfevo_lite`` package lives in (a copy of the book elsewhere)."""
    package_repo = Path(selfevo_lite.__file__).resolve().parents[1]
    for d in (confdir, *confdir.parents, package_repo):
        if (d / "chapters" / "_src" / "build.py").exists():
            return d / "chapters" / "_src"
    raise ConfigError(f"no chapters/_src/build.py above {confdir} or in {package_repo}: the instructor "
                      "edition is built from the chapter sources")


def _load_build(src_dir: Path):
    spec = importlib.util.spec_from_file_location("selfevo_chapter_build", src_dir / "build.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _on_source_read(app: Sphinx, docname: str, source: list[str]) -> None:
    if app.config.selfevo_edition != "instructor":
        return
    if docname == app.config.root_doc:
        source[0] += INSTRUCTOR_TOCTREE
        return
    if not docname.startswith("chapters/"):
        return
    src_dir = chapter_sources(Path(app.confdir))
    src = src_dir / (Path(docname).name + ".py")
    if not src.exists():
        return
    build = _load_build(src_dir)
    executed = nbformat.reads(source[0], as_version=4)
    source[0] = nbformat.writes(build.instructor_notebook(src, executed))


def _check_edition(app: Sphinx, config) -> None:
    if config.selfevo_edition not in EDITIONS:
        raise ConfigError(f"SELFEVO_EDITION = {config.selfevo_edition!r}: expected one of {EDITIONS}")


# ------------------------------------------------------------------------------------------- tables
def _table(header: list[str], rows: list[list[str]], widths: list[int]) -> nodes.table:
    table = nodes.table(classes=["selfevo-course-table", "colwidths-given"])
    group = nodes.tgroup(cols=len(header))
    table += group
    for w in widths:
        group += nodes.colspec(colwidth=w)

    def row(cells: list[str]) -> nodes.row:
        r = nodes.row()
        for text in cells:
            entry = nodes.entry()
            entry += nodes.paragraph(text=text)
            r += entry
        return r

    head = nodes.thead()
    head += row(header)
    body = nodes.tbody()
    for cells in rows:
        body += row(cells)
    group += head
    group += body
    return table


def _chapter_exercises() -> dict[str, dict]:
    """The chapters' graded exercises (names ``chNN.*``), by name."""
    return {n: i for n, i in list_exercises().items() if n[:2] == "ch" and n[2:4].isdigit() and n[4] == "."}


class ExerciseTable(Directive):
    """Every chapter's graded exercises with objective, difficulty, minutes and points."""

    has_content = False

    def run(self):
        infos = _chapter_exercises()
        rows = [[i.name, i.objective, str(i.difficulty), str(i.minutes), f"{i.points:g}"] for i in infos.values()]
        n_min = sum(i.minutes for i in infos.values())
        n_pts = sum(i.points for i in infos.values())
        rows.append([f"{len(infos)} exercises", "", "", str(n_min), f"{n_pts:g}"])
        return [_table(["exercise", "objective", "difficulty", "minutes", "points"], rows, [24, 46, 12, 10, 8])]


class CoursePlan(Directive):
    """A course plan: ``title :: exercise ids :: what runs`` per line; minutes and points are summed."""

    has_content = True

    def run(self):
        infos = _chapter_exercises()
        rows, used = [], set()
        for line in self.content:
            if not line.strip():
                continue
            parts = [p.strip() for p in line.split("::")]
            if len(parts) != 3:
                raise self.error(f"course-plan line {line!r}: expected 'title :: exercise ids :: what runs'")
            title, ids, runs = parts
            names = [n.strip() for n in ids.split(",") if n.strip()]
            unknown = [n for n in names if n not in infos]
            if unknown:
                raise self.error(f"course-plan line {title!r}: unknown exercises {unknown}; known: {sorted(infos)}")
            used.update(names)
            rows.append([title, ", ".join(names) or "–", str(sum(infos[n].minutes for n in names)),
                         f"{sum(infos[n].points for n in names):g}", runs])
        missing = sorted(set(infos) - used)
        if missing:
            raise self.error(f"the course plan assigns no class to {missing}")
        return [_table(["class", "exercises", "minutes", "points", "what runs, and how long"], rows,
                       [18, 24, 10, 9, 39])]


def setup(app: Sphinx) -> dict:
    app.add_config_value("selfevo_edition", "student", "env", types=[str])
    app.connect("config-inited", _check_edition)
    app.connect("source-read", _on_source_read)
    app.add_directive("exercise-table", ExerciseTable)
    app.add_directive("course-plan", CoursePlan)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
