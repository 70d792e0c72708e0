"""Turn the percent-format chapter sources in ``chapters/_src/NN_slug.py`` into ``chapters/NN_slug.ipynb``.

Cell markers (one per line): ``# %% [markdown]`` starts a markdown cell whose lines are ``# ``-prefixed
comments; ``# %%`` starts a code cell. Optional tags: ``# %% tags=["hide-input"]``.
Notebooks are written WITHOUT outputs (the built book holds the executed pages).

    .venv/bin/python chapters/_src/build.py            # all chapters
    .venv/bin/python chapters/_src/build.py 01 04      # some
    .venv/bin/python chapters/_src/build.py --check    # exit 1 if any .ipynb is out of date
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


def render(src: Path) -> str:
    nb = parse(src.read_text())
    for i, c in enumerate(nb.cells):  # stable ids so rebuilding gives identical files
        c["id"] = f"{src.stem[:2]}-{i:03d}"
    return nbformat.writes(nb) + "\n"


def main(argv: list[str]) -> int:
    check = "--check" in argv
    wanted = [a for a in argv if not a.startswith("--")]
    stale = []
    for src in sorted(SRC.glob("[0-9][0-9]_*.py")):
        if wanted and not any(src.name.startswith(w) for w in wanted):
            continue
        out = OUT / (src.stem + ".ipynb")
        text = render(src)
        if check:
            if not out.exists() or out.read_text() != text:
                stale.append(out.name)
        else:
            out.write_text(text)
            print(f"wrote {out.relative_to(OUT.parent)}")
    if stale:
        print("out of date (run chapters/_src/build.py):", ", ".join(stale))
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
