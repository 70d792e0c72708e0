"""The course kit built from the book's repository: what students get, and what Gradescope runs.

``python -m selfevo_lite student-pack OUT`` writes the folder students receive:

| path in OUT | what it is |
|---|---|
| ``chapters/NN_*.ipynb`` | the student-edition notebooks (no cell tagged ``solution``) |
| ``selfevo_lite/`` | the package, without its answer keys (``selfevo_lite/exercises/answer_key/``) |
| ``data/`` | every file ``data/MANIFEST`` lists, the manifest and the data cards (``README.md``) |
| ``pyproject.toml``, ``requirements.lock``, ``README.md`` | how to install it and open the notebooks |

``chapters/solutions/`` and the chapter sources ``chapters/_src/`` (which hold the solution cells) do
not travel; the pack is checked for them after it is written (:func:`leaks`).

``python -m selfevo_lite autograder OUT.zip`` writes a Gradescope autograder: ``setup.sh`` (builds a
Python 3.11 virtual environment from ``requirements.lock`` and installs the package), ``run_autograder``
(grades ``/autograder/submission`` into ``/autograder/results/results.json`` with
``python -m selfevo_lite grade``), ``grade_secret`` (a random secret that seeds the hidden inputs,
:data:`~selfevo_lite.exercises.submission.SECRET_ENV`), the package with its references, hidden checks
and answer keys, and the data the notebooks read. It needs nothing outside the zip but the package
index that ``setup.sh`` installs from.

Both refuse to overwrite an existing OUT unless given ``--force``; both write through a ``.part`` name
renamed into place, so an interrupted build leaves nothing that looks complete.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import stat
import sys
import zipfile
from pathlib import Path

from selfevo_lite import paths
from selfevo_lite.config import ArgumentParser, UserError
from selfevo_lite.manifest import read as read_manifest
from selfevo_lite.manifest import refuse_unforced

#: the package's sub-folder holding the answer keys of the open-ended exercises (instructor side only)
ANSWER_KEY = Path("selfevo_lite") / "exercises" / "answer_key"
#: the tag of the cells only the instructor edition holds (chapters/_src/build.py)
SOLUTION_TAG = "solution"
#: the top-level files both the pack and the kit carry
PROJECT_FILES = ("pyproject.toml", "requirements.lock")
#: the index torch's CPU wheel comes from (requirements.lock pins the CPU build)
TORCH_INDEX = "https://download.pytorch.org/whl/cpu"

STUDENT_README = """\
# selfevo-lite: the student edition

The chapter notebooks of the book on Yang et al.'s safety-oriented self-learning driving method, with
their exercises and practice checks, the package they use and the data they read.

```bash
python3.11 -m venv .venv
.venv/bin/python -m pip install --no-deps -r requirements.lock --extra-index-url {index}
.venv/bin/python -m pip install --no-deps --no-build-isolation -e .
.venv/bin/jupyter lab chapters/
```

Each exercise ends in a cell `check("chNN.name", your_function)`: it runs the public cases and prints
what is wrong, without the expected values. It decides no grade: hand in the notebook; the grader runs
your code again, apart from your notebook, on inputs it draws for your submission.
`python -m selfevo_lite verify-data` checks the data against `data/MANIFEST`.
"""

SETUP_SH = """\
#!/usr/bin/env bash
# Gradescope runs this once, in /autograder/source, when the autograder image is built.
set -euo pipefail
SOURCE="$(cd "$(dirname "${{BASH_SOURCE[0]}}")" && pwd)"
AUTOGRADER="${{AUTOGRADER:-/autograder}}"
if ! command -v python3.11 >/dev/null; then
  apt-get update -qq
  apt-get install -y -qq python3.11 python3.11-venv
fi
python3.11 -m venv "$AUTOGRADER/venv"
"$AUTOGRADER/venv/bin/python" -m pip install --quiet --upgrade pip
"$AUTOGRADER/venv/bin/python" -m pip install --quiet --no-deps -r "$SOURCE/requirements.lock" \\
  --extra-index-url {index}
"$AUTOGRADER/venv/bin/python" -m pip install --quiet --no-deps --no-build-isolation "$SOURCE"
"$AUTOGRADER/venv/bin/python" -m pip check
cd "$SOURCE" && SELFEVO_DATA="$SOURCE/data" "$AUTOGRADER/venv/bin/python" -m selfevo_lite verify-data
"""

RUN_AUTOGRADER = """\
#!/usr/bin/env bash
# Gradescope runs this for every submission. AUTOGRADER and SELFEVO_PYTHON are only set to try the kit
# outside Gradescope (an unpacked kit in AUTOGRADER/source, a Python that has its packages).
set -uo pipefail
AUTOGRADER="${{AUTOGRADER:-/autograder}}"
SOURCE="$AUTOGRADER/source"
PYTHON="${{SELFEVO_PYTHON:-$AUTOGRADER/venv/bin/python}}"
mkdir -p "$AUTOGRADER/results"
cd "$SOURCE"
export SELFEVO_GRADE_SECRET="$(cat "$SOURCE/grade_secret")"
export SELFEVO_DATA="$SOURCE/data" PYTHONPATH="$SOURCE" OMP_NUM_THREADS=1
"$PYTHON" -m selfevo_lite grade "$AUTOGRADER/submission" --out "$AUTOGRADER/results/results.json"{chapters}
status=$?
# a submission that cannot be graded still has its results.json (0 and the reason); only a failure of
# the grader itself is a failure of the autograder
[ -s "$AUTOGRADER/results/results.json" ] && exit 0 || exit "$status"
"""

KIT_README = """\
# selfevo-lite autograder

Upload this zip as a Gradescope "zip file upload" autograder (base image: Ubuntu with Python 3.11, or
one where `setup.sh` may apt-get it). `setup.sh` installs the pinned packages of `requirements.lock`
(torch's CPU wheel from {index}) and the package; `run_autograder` grades the one notebook a student
uploads. Graded: {graded}. The hidden inputs are seeded by `grade_secret` and the submission's bytes;
build a new kit (a new secret) for every course.

To try it outside Gradescope, unpack it into `DIR/source`, put a notebook into `DIR/submission/` and
run `AUTOGRADER=DIR SELFEVO_PYTHON=<a python with requirements.lock installed> bash DIR/source/run_autograder`;
the grade is in `DIR/results/results.json`.
"""


class KitError(UserError):
    """The kit cannot be built from here, or its output is in the way."""


# ------------------------------------------------------------------------------------------- what
def _repo() -> Path:
    """The repository the kit is built from; :class:`KitError` unless it holds the book's sources."""
    root = paths.ROOT
    missing = [p for p in ("chapters/_src", "chapters/solutions", "selfevo_lite", "data/MANIFEST", *PROJECT_FILES)
               if not (root / p).exists()]
    if missing:
        raise KitError(f"{root}: not the book's repository ({', '.join(missing)} missing); the kit is built "
                       "from a full checkout, not from a student pack")
    return root


def _package_files(root: Path, with_answer_key: bool) -> list[Path]:
    """The package's files relative to ``root`` (no bytecode; the answer keys only if asked)."""
    out = []
    for p in sorted((root / "selfevo_lite").rglob("*")):
        rel = p.relative_to(root)
        if not p.is_file() or "__pycache__" in rel.parts or p.suffix in (".pyc", ".pyo"):
            continue
        if not with_answer_key and rel.is_relative_to(ANSWER_KEY):
            continue
        out.append(rel)
    return out


def _data_files(root: Path) -> list[Path]:
    """The shipped data: every file ``data/MANIFEST`` lists, the manifest and the data cards."""
    data = root / "data"
    listed = [Path("data") / rel for rel in read_manifest(data / "MANIFEST")]
    missing = [str(p) for p in listed if not (root / p).is_file()]
    if missing:
        raise KitError(f"data/MANIFEST lists {len(missing)} file(s) that are not there ({', '.join(missing[:3])}"
                       f"{', …' if len(missing) > 3 else ''}); run python -m selfevo_lite verify-data")
    cards = [p.relative_to(root) for p in sorted(data.rglob("README.md"))]
    return sorted(set(listed + cards + [Path("data") / "MANIFEST"]))


def _notebooks(root: Path) -> list[Path]:
    found = sorted((root / "chapters").glob("[0-9][0-9]_*.ipynb"))
    if not found:
        raise KitError(f"{root / 'chapters'}: no chapter notebooks; run python chapters/_src/build.py")
    return [p.relative_to(root) for p in found]


def student_files(root: Path) -> list[Path]:
    """Every file of the student pack, relative to ``root``."""
    return _notebooks(root) + _package_files(root, with_answer_key=False) + _data_files(root) + [
        Path(p) for p in PROJECT_FILES]


def kit_files(root: Path) -> list[Path]:
    """Every file of the repository the autograder carries, relative to ``root``."""
    return _package_files(root, with_answer_key=True) + _data_files(root) + [Path(p) for p in PROJECT_FILES]


# ------------------------------------------------------------------------------------------ checks
_SOLUTION_DEF = re.compile(r"^\s*(def|class)\s+solution_\w+|^\s*solution_\w+\s*=", re.M)


def leaks(folder: Path) -> list[str]:
    """What in a student pack at ``folder`` should not be there: the solutions folder, the chapter
    sources, the answer keys, a notebook cell tagged ``solution`` or defining ``solution_…``."""
    problems = [f"{rel} is in the pack" for rel in ("chapters/solutions", "chapters/_src", str(ANSWER_KEY))
                if (folder / rel).exists()]
    for nb_path in sorted((folder / "chapters").glob("*.ipynb")):
        nb = json.loads(nb_path.read_text(encoding="utf-8"))
        for i, cell in enumerate(nb.get("cells", []), 1):
            source = "".join(cell.get("source", "")) if isinstance(cell.get("source"), list) else cell.get("source", "")
            if SOLUTION_TAG in cell.get("metadata", {}).get("tags", []):
                problems.append(f"{nb_path.name}: cell {i} is tagged {SOLUTION_TAG!r}")
            elif cell.get("cell_type") == "code" and _SOLUTION_DEF.search(source):
                problems.append(f"{nb_path.name}: cell {i} defines a solution_… name")
    for p in sorted(folder.rglob("*_solutions.py")):
        problems.append(f"{p.relative_to(folder)} is in the pack")
    return problems


# ------------------------------------------------------------------------------------------ writing
def _free(out: Path, force: bool) -> None:
    """Checked before any work: ``out`` does not exist (or ``force``), and its folder is writable."""
    if out.exists() and not force:
        raise KitError(f"{out}: exists; pass --force to replace it")
    parent = out.resolve().parent
    if not parent.is_dir():
        raise KitError(f"{out}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise KitError(f"{out}: cannot write into {parent}")


def _replace(part: Path, out: Path) -> None:
    if out.is_dir() and not out.is_symlink():
        shutil.rmtree(out)
    elif out.exists() or out.is_symlink():
        out.unlink()
    os.replace(part, out)


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    elif p.exists() or p.is_symlink():
        p.unlink()


def build_student_pack(out: Path, force: bool = False) -> list[Path]:
    """Write the student pack into the folder ``out``; the files written (relative to ``out``)."""
    root = _repo()
    _free(out, force)
    files = student_files(root)
    part = out.with_name(out.name + ".part")
    _remove(part)
    try:
        for rel in files:
            (part / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(root / rel, part / rel)
        (part / "README.md").write_text(STUDENT_README.format(index=TORCH_INDEX), encoding="utf-8")
        problems = leaks(part)
        if problems:  # a solution cell that lost its tag, say: nothing is written
            raise KitError(f"the student pack would hold solutions: {'; '.join(problems[:5])}")
        _replace(part, out)
    finally:
        _remove(part)
    return files + [Path("README.md")]


def _zip_text(z: zipfile.ZipFile, name: str, text: str, executable: bool = False) -> None:
    info = zipfile.ZipInfo(name, date_time=(2024, 8, 17, 0, 0, 0))
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = ((0o755 if executable else 0o644) | stat.S_IFREG) << 16
    z.writestr(info, text)


def build_autograder(out: Path, chapters: list[str], force: bool = False, secret: str | None = None) -> list[str]:
    """Write the Gradescope autograder zip ``out`` grading ``chapters`` (empty: the chapters each
    submission names); the names it holds."""
    root = _repo()
    _free(out, force)
    files = kit_files(root)
    chapter_args = "".join(f" --chapter {c}" for c in chapters)
    graded = ", ".join(chapters) if chapters else "the chapters each notebook checks or its file name starts with"
    part = out.with_name(out.name + ".part")
    _remove(part)
    try:
        with zipfile.ZipFile(part, "w", compression=zipfile.ZIP_DEFLATED) as z:
            _zip_text(z, "setup.sh", SETUP_SH.format(index=TORCH_INDEX), executable=True)
            _zip_text(z, "run_autograder", RUN_AUTOGRADER.format(chapters=chapter_args), executable=True)
            _zip_text(z, "grade_secret", (secret or secrets.token_hex(32)) + "\n")
            _zip_text(z, "README.md", KIT_README.format(index=TORCH_INDEX, graded=graded))
            for rel in files:
                z.write(root / rel, rel.as_posix())
            names = z.namelist()
        _replace(part, out)
    finally:
        _remove(part)
    return names


# ------------------------------------------------------------------------------------------ commands
#: the exit status of a command stopped by Ctrl-C (128 + SIGINT)
EXIT_INTERRUPTED = 130


def _stopped(out: Path) -> int:
    print(f"interrupted: {out} not written", file=sys.stderr)
    return EXIT_INTERRUPTED


def cli_student_pack(argv: list[str]) -> int:
    """Write the folder students get: the student-edition notebooks, the package without answer keys,
    the shipped data. The solutions and the chapter sources stay behind."""
    parser = ArgumentParser(prog="python -m selfevo_lite student-pack", description=cli_student_pack.__doc__)
    parser.add_argument("out", type=Path, help="the folder to write (must not exist; see --force)")
    parser.add_argument("--force", action="store_true", help="replace OUT if it exists (and allow OUT in data/)")
    args = parser.parse_args(argv)
    refuse_unforced(args.out, args.force, "OUT", "e.g. runs_local/student_pack")
    if args.out.exists() and not args.out.is_dir():
        raise KitError(f"{args.out}: is a file; expected a folder to write the student pack into")
    try:
        files = build_student_pack(args.out, force=args.force)
    except KeyboardInterrupt:
        return _stopped(args.out)
    print(f"wrote {args.out}: {sum(1 for f in files if f.suffix == '.ipynb')} notebooks, {len(files)} files")
    return 0


def cli_autograder(argv: list[str]) -> int:
    """Write a Gradescope autograder zip (setup.sh, run_autograder, a grading secret, the package with its
    references and hidden checks, the data) that installs and runs from the zip alone."""
    from selfevo_lite.exercises.submission import exercises_of

    parser = ArgumentParser(prog="python -m selfevo_lite autograder", description=cli_autograder.__doc__)
    parser.add_argument("out", type=Path, help="the zip to write, OUT.zip (must not exist; see --force)")
    parser.add_argument("--chapter", action="append", default=[], metavar="chNN",
                        help="grade every submission on these chapters' exercises (repeatable); default: the "
                             "chapters each notebook checks or its file name starts with")
    parser.add_argument("--force", action="store_true", help="replace OUT.zip if it exists (and allow OUT.zip in data/)")
    args = parser.parse_args(argv)
    refuse_unforced(args.out, args.force, "OUT", "e.g. runs_local/autograder.zip")
    if args.out.suffix != ".zip":
        raise KitError(f"{args.out}: expected a file name ending in .zip (Gradescope takes a zip)")
    if args.out.is_dir():
        raise KitError(f"{args.out}: is a folder; expected a zip file name")
    chapters = sorted({c.strip() for arg in args.chapter for c in arg.split(",") if c.strip()})
    if chapters and not exercises_of(set(chapters)):
        raise KitError(f"--chapter {', '.join(chapters)}: these chapters have no graded exercises")
    try:
        names = build_autograder(args.out, chapters, force=args.force)
    except KeyboardInterrupt:
        return _stopped(args.out)
    print(f"wrote {args.out}: {len(names)} files; upload it as the assignment's Gradescope autograder")
    return 0
