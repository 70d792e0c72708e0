"""Turn the percent-format chapter sources in ``chapters/_src/NN_slug.py`` into ``chapters/NN_slug.ipynb``.

Cell markers (one per line): ``# %% [markdown]`` starts a markdown cell whose lines are ``# ``-prefixed
comments; ``# %%`` starts a code cell. Optional tags: ``# %% tags=["hide-input"]``.
Notebooks are written WITHOUT outputs (the built book holds the executed pages).

Two editions come from one source. Cells tagged ``solution`` (``# %% tags=["solution"]`` or
``# %% [markdown] tags=["solution"]``) hold the answers: the **student** edition (``chapters/*.ipynb``,
what students open in Jupyter) leaves them out; the **instructor** edition keeps them. Cell ids are
numbered over all cells, so a student notebook's ids are a subset of its instructor notebook's ids
(:func:`instructor_notebook` uses that to carry executed outputs over).

    .venv/bin/python chapters/_src/build.py            # all chapters, student edition, into chapters/
    .venv/bin/python chapters/_src/build.py 01 04      # some
    .venv/bin/python chapters/_src/build.py --check    # exit 1 if any .ipynb is out of date
    .venv/bin/python chapters/_src/build.py --instructor DIR   # instructor notebooks into DIR
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import nbformat

SRC = Path(__file__).resolve().parent
OUT = SRC.parent
MARK = re.compile(r"^# %%(?P<md> \[markdown\])?(?:\s+tags=(?P<tags>\[.*\]))?\s*$")
#: the tag of a cell that only the instructor edition contains
SOLUTION_TAG = "solution"
EDITIONS = ("student", "instructor")


def parse(text: str) -> nbformat.NotebookNode:
    nb = nbformat.v4.new_notebook()
    nb.metadata = {
        "kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
        "language_info": {"name": "python"},
    }
    cells: list[tuple[str, list[str], list[str]]] = []
    kind, tags, buf = None, [], []
    for line in text.splitlines():
        m = MARK.match(line)
        if m:
            if kind is not None:
                cells.append((kind, tags, buf))
            kind = "markdown" if m.group("md") else "code"
            tags = ast.literal_eval(m.group("tags")) if m.group("tags") else []
            buf = []
        elif kind is not None:
            buf.append(line)
    if kind is not None:
        cells.append((kind, tags, buf))
    for kind, tags, lines in cells:
        while lines and not lines[-1].strip():
            lines.pop()
        while lines and not lines[0].strip():
            lines.pop(0)
        if kind == "markdown":
            body = "\n".join(l[2:] if l.startswith("# ") else ("" if l.strip() == "#" else l) for l in lines)
            cell = nbformat.v4.new_markdown_cell(body)
        else:
            cell = nbformat.v4.new_code_cell("\n".join(lines))
        if tags:
            cell.metadata["tags"] = list(tags)
        nb.cells.append(cell)
    return nb


def edition_notebook(src: Path, edition: str = "student") -> nbformat.NotebookNode:
    """The notebook of ``src`` in ``edition`` ("student": without the cells tagged ``solution``)."""
    if edition not in EDITIONS:
        raise ValueError(f"edition {edition!r}: expected one of {EDITIONS}")
    nb = parse(src.read_text())
    for i, c in enumerate(nb.cells):  # stable ids, numbered over both editions' cells
        c["id"] = f"{src.stem[:2]}-{i:03d}"
    if edition == "student":
        nb.cells = [c for c in nb.cells if SOLUTION_TAG not in c.metadata.get("tags", [])]
    return nb


def render(src: Path, edition: str = "student") -> str:
    return nbformat.writes(edition_notebook(src, edition)) + "\n"


def instructor_notebook(src: Path, executed: nbformat.NotebookNode | None = None) -> nbformat.NotebookNode:
    """The instructor notebook of ``src``; with ``executed`` (an executed student notebook of the same
    source), every cell the two share (same id and source) comes with its outputs, so only the solution
    cells are left without."""
    nb = edition_notebook(src, "instructor")
    if executed is not None:
        done = {c.get("id"): c for c in executed.cells}
        nb.cells = [done[c["id"]] if c["id"] in done and done[c["id"]].source == c.source else c
                    for c in nb.cells]
        nb.metadata.update({k: v for k, v in executed.metadata.items() if k not in nb.metadata})
    return nb


def main(argv: list[str]) -> int:
    check = "--check" in argv
    out_dir, edition = OUT, "student"
    if "--instructor" in argv:
        i = argv.index("--instructor")
        if i + 1 >= len(argv) or argv[i + 1].startswith("--"):
            print("--instructor: expected the folder to write the instructor notebooks to", file=sys.stderr)
            return 2
        out_dir, edition = Path(argv[i + 1]), "instructor"
        argv = argv[:i] + argv[i + 2:]
        out_dir.mkdir(parents=True, exist_ok=True)
    wanted = [a for a in argv if not a.startswith("--")]
    stale = []
    for src in sorted(SRC.glob("[0-9][0-9]_*.py")):
        if wanted and not any(src.name.startswith(w) for w in wanted):
            continue
        out = out_dir / (src.stem + ".ipynb")
        text = render(src, edition)
        if check:
            if not out.exists() or out.read_text() != text:
                stale.append(out.name)
        else:
            out.write_text(text)
            print(f"wrote {out.relative_to(OUT.parent) if out.is_relative_to(OUT.parent) else out}")
    if stale:
        print("out of date (run chapters/_src/build.py):", ", ".join(stale))
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
