"""Grade a student's notebook headless and write the grades as files (Gradescope's ``results.json``, a CSV).

``python -m selfevo_lite grade SUBMISSION.ipynb --out results.json`` first executes the notebook with
nbclient in its own kernel, in quick mode (``SELFEVO_QUICK=1``, ``MPLBACKEND=Agg``), under a per-cell time
limit: the notebook must run. Then, for each exercise whose check cell ran, the code its graded object
needs is run again in a separate sandbox process, and this process calls it on hidden inputs drawn per
submission and compares the answers with its own references (:mod:`selfevo_lite.exercises.isolated`).
What the kernel printed, wrote, patched or reported decides no score. ``python -m selfevo_lite grade-all
DIR --csv grades.csv`` grades every ``*.ipynb`` of a folder into one table.

Which exercises a submission is graded on: those of the chapters given with ``--chapter``; without it,
those of every chapter that the notebook's code names in a ``check("chNN.…", …)`` call or that its file
name starts with (``01_…`` → ch01), so a deleted exercise cell still counts. An exercise whose check cell
did not run to its end (the notebook raised, hung, lost its kernel or lost the cell) scores 0 with a line
"not graded: …" saying why; the grader itself never fails on a submission.
"""

from __future__ import annotations

import argparse
import asyncio
import csv
import hashlib
import io
import json
import os
import re
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from selfevo_lite import manifest, paths
from selfevo_lite.config import ArgumentParser, UserError, output_file, output_folder
from selfevo_lite.exercises.grader import list_exercises
from selfevo_lite.exercises.isolated import grade_exercise
from selfevo_lite.exercises.program import ProgramError, calls_check, graded_program

#: per-cell time limit (s), the same as the book's notebook test (tests/test_notebooks.py)
CELL_TIMEOUT_S = int(os.environ.get("SELFEVO_NB_CELL_TIMEOUT", "300"))
#: how long the kernel may take to start (s)
KERNEL_STARTUP_S = 120

#: environment variable holding the instructor's secret that seeds the hidden inputs
SECRET_ENV = "SELFEVO_GRADE_SECRET"

_CHECK_CALL = re.compile(r"""check\(\s*["'](ch\d\d\.\w+)["']""")
_CHAPTER_FILE = re.compile(r"^(\d\d)_")


@dataclass
class ExerciseGrade:
    """One exercise of one submission: the verdict's score, or 0 with ``output`` "not graded: …"."""

    name: str
    score: float
    max_score: float
    output: str
    graded: bool


@dataclass
class SubmissionGrade:
    """Every expected exercise of one submission, and what stopped its execution (``problem``, or "")."""

    path: Path
    exercises: list[ExerciseGrade] = field(default_factory=list)
    execution_time_s: float = 0.0
    problem: str = ""

    @property
    def score(self) -> float:
        return float(sum(e.score for e in self.exercises))

    @property
    def max_score(self) -> float:
        return float(sum(e.max_score for e in self.exercises))

    def gradescope(self) -> dict:
        """Gradescope's autograder ``results.json``: one test per exercise (its case report as output)."""
        summary = f"{self.path.name}: {self.score:g}/{self.max_score:g} points"
        return {
            "score": self.score,
            "execution_time": int(round(self.execution_time_s)),
            "output": summary + (f"\n{self.problem}" if self.problem else ""),
            "stdout_visibility": "hidden",
            "extra_data": {"max_score": self.max_score, "submission": self.path.name},
            "tests": [{"name": e.name, "number": str(i), "score": e.score, "max_score": e.max_score,
                       "status": "passed" if e.graded and e.score == e.max_score else "failed",
                       "output": e.output} for i, e in enumerate(self.exercises, 1)],
        }

    def report(self) -> str:
        lines = [f"{e.name:24s} {e.score:g}/{e.max_score:g}" + ("" if e.graded else f"  {e.output}")
                 for e in self.exercises]
        return "\n".join(lines + [f"{'total':24s} {self.score:g}/{self.max_score:g}"])


class SubmissionError(UserError):
    """A submission or option the grader cannot work with (one line: file and what was expected)."""


# ------------------------------------------------------------------------------------------- reading
def read_notebook(path: Path):
    """The notebook at ``path`` (nbformat v4), or :class:`SubmissionError`."""
    import nbformat  # the notebook stack is only needed by the grade commands

    try:
        return nbformat.read(str(path), as_version=4)
    except FileNotFoundError:
        raise SubmissionError(f"{path}: no such file; expected a Jupyter notebook (.ipynb)") from None
    except Exception as exc:  # nbformat raises several kinds on a broken file
        raise SubmissionError(f"{path}: not a readable Jupyter notebook ({type(exc).__name__}: {exc})") from None


def _check_cells(nb) -> dict[str, int]:
    """``{exercise: index of the first code cell calling check on it}`` (0-based cell index): the first
    whose top-level code makes the call, else the first that names it (a comment, a docstring)."""
    named: dict[str, int] = {}
    calling: dict[str, int] = {}
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            for name in _CHECK_CALL.findall(cell.source):
                named.setdefault(name, i)
                if name not in calling and calls_check(cell.source, name):
                    calling[name] = i
    return {**named, **calling}


def inferred_chapters(nb, path: Path) -> set[str]:
    """The chapters a submission belongs to: named in its check calls, or its file name's ``NN_`` prefix."""
    chapters = {name.split(".")[0] for name in _check_cells(nb)}
    m = _CHAPTER_FILE.match(path.name)
    if m:
        chapters.add(f"ch{m.group(1)}")
    return chapters


def exercises_of(chapters: set[str]) -> dict[str, float]:
    """``{exercise: points}`` of the given chapters (a chapter without exercises contributes none)."""
    bad = sorted(c for c in chapters if not re.fullmatch(r"ch\d\d", c))
    if bad:
        raise SubmissionError(f"--chapter {', '.join(bad)}: expected chapter ids like ch01")
    return {n: info.points for n, info in list_exercises().items() if n.split(".")[0] in chapters}


# ------------------------------------------------------------------------------------------- running
def _kernel_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != SECRET_ENV}
    env.update({"SELFEVO_QUICK": "1", "MPLBACKEND": "Agg",
                "SDL_VIDEODRIVER": "offscreen", "PYTHONHASHSEED": "0"})
    # the kernel imports this very package, wherever the submission lies
    env["PYTHONPATH"] = os.pathsep.join([str(paths.ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def _first_line(source: str) -> str:
    line = next((ln.strip() for ln in source.splitlines() if ln.strip()), "")
    return line if len(line) <= 60 else line[:57] + "…"


def _cell_error(cell) -> str:
    for out in cell.get("outputs", []):
        if out.get("output_type") == "error":
            return f"{out.get('ename')}: {out.get('evalue')}"
    return ""


def _execute(nb, path: Path, timeout_s: float) -> tuple[str, int | None]:
    """Run ``nb`` in place; ``(problem, index of the cell where execution stopped or None)``."""
    # the notebook stack (nbclient, zmq) is only needed by the grade commands
    from nbclient.exceptions import CellTimeoutError, DeadKernelError

    from selfevo_lite.exercises.kernel_client import PolledNotebookClient

    client = PolledNotebookClient(nb, timeout=timeout_s, startup_timeout=KERNEL_STARTUP_S, kernel_name="python3",
                            allow_errors=True, resources={"metadata": {"path": str(path.parent)}})
    current: list[int] = []

    def on_cell_start(cell, cell_index):
        current.append(cell_index)

    client.on_cell_start = on_cell_start
    loop = _GraderLoop()
    try:
        loop.run_until_complete(client.async_execute(env=_kernel_env()))
    except CellTimeoutError:
        i = current[-1] if current else 0
        return (f"execution stopped: cell {i + 1} ({_first_line(nb.cells[i].source)!r}) ran longer than "
                f"{timeout_s:g} s (an endless loop?)"), i
    except DeadKernelError:
        i = current[-1] if current else 0
        return f"execution stopped: the kernel died in cell {i + 1} ({_first_line(nb.cells[i].source)!r})", i
    except Exception as exc:  # a kernel that does not start, a broken cell structure, …
        i = current[-1] if current else None
        return f"execution stopped: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}", i
    finally:
        loop.close()
    return "", None


class _GraderLoop(asyncio.SelectorEventLoop):
    """The event loop the notebook client runs in. The client installs its own Ctrl-C handler (it shuts
    the kernel down, so the running cell fails and execution ends as if the notebook had raised); this
    loop also records the Ctrl-C in :data:`INTERRUPTS`, so that the stop is never taken for a grade."""

    def add_signal_handler(self, sig, callback, *args):
        if sig == signal.SIGINT:
            def record_then(*a):
                INTERRUPTS.hit = True
                callback(*a)
            return super().add_signal_handler(sig, record_then, *args)
        return super().add_signal_handler(sig, callback, *args)


def _not_graded(name: str, nb, cells: dict[str, int], stopped: int | None, problem: str) -> str | None:
    """Why exercise ``name`` cannot be graded from this run of the notebook, or None when it can: its
    check cell ran to its end in the student's kernel."""
    j = cells.get(name)
    if j is None:
        return (f'not graded: no cell calls check("{name}", …) (was the exercise cell deleted or renamed?)'
                + (f"; {problem}" if problem else ""))
    if stopped is not None and j > stopped:
        return f"not graded: {problem}, before this exercise's check in cell {j + 1}"
    if stopped == j:
        return f"not graded: {problem}"
    err = _cell_error(nb.cells[j])
    if err:
        return f"not graded: cell {j + 1}, which checks it, raised {err} in your notebook"
    return None


def submission_seed(path: Path, secret: str | None = None, companions: tuple[Path, ...] = ()) -> int:
    """The seed of a submission's hidden inputs: from its bytes, those of the other files uploaded with
    it (``companions``) and the instructor's secret (the environment variable :data:`SECRET_ENV`; the
    autograder kit carries one), so a student can neither predict the inputs nor get the same ones
    after changing the notebook — nor upload a table of answers beside it for inputs drawn from a
    secret that leaked: the table changes the seed."""
    secret = os.environ.get(SECRET_ENV, "") if secret is None else secret
    h = hashlib.sha256(secret.encode() + b"\0" + path.read_bytes())
    for p in sorted(companions):
        if p.is_file() and p.resolve() != path.resolve():
            h.update(b"\0" + p.name.encode() + b"\0" + p.read_bytes())
    return int.from_bytes(h.digest()[:8], "big") >> 1


def _graded_verdict(name: str, nb, j: int, seed: int):
    sources = [c.source for c in nb.cells[: j + 1] if c.cell_type == "code"]
    try:
        program = graded_program(sources, name)
    except ProgramError as exc:
        return None, f"not graded: {exc}"
    return grade_exercise(name, program, seed), ""


def grade_notebook(path: Path, expected: dict[str, float] | None = None,
                   timeout_s: float = CELL_TIMEOUT_S, secret: str | None = None,
                   companions: tuple[Path, ...] = ()) -> SubmissionGrade:
    """Execute the notebook at ``path`` in its own kernel, then grade each expected exercise
    (``{exercise: points}``; default: its inferred chapters' exercises) whose check cell ran: the code
    the graded object needs runs in a separate sandbox process and the grader compares its answers on
    hidden inputs (seeded by :func:`submission_seed`) with its own references. Nothing the kernel
    printed, wrote or reported decides a score."""
    nb = read_notebook(path)
    if expected is None:
        expected = exercises_of(inferred_chapters(nb, path))
    cells = _check_cells(nb)
    seed = submission_seed(path, secret, companions)
    t0 = time.perf_counter()
    problem, stopped = _execute(nb, path, timeout_s)
    INTERRUPTS.raise_if_hit()
    grade = SubmissionGrade(path, problem=problem)
    for name in sorted(expected):
        reason = _not_graded(name, nb, cells, stopped, problem)
        verdict = None
        if reason is None:
            verdict, reason = _graded_verdict(name, nb, cells[name], seed)
        INTERRUPTS.raise_if_hit()
        if verdict is not None:
            score = min(float(verdict.score), float(expected[name]))
            grade.exercises.append(ExerciseGrade(name, score, float(expected[name]), verdict.report(), True))
        else:
            grade.exercises.append(ExerciseGrade(name, 0.0, float(expected[name]), reason, False))
    grade.execution_time_s = time.perf_counter() - t0
    return grade


# ------------------------------------------------------------------------------------------- writing
def _write_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a ``.part`` file renamed into place: an interrupted write
    leaves no half-written file under the final name."""
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(path.name + ".part")
    try:
        part.write_text(text, encoding="utf-8")
        os.replace(part, path)
    finally:
        part.unlink(missing_ok=True)
    return path


def write_results_json(grade: SubmissionGrade, path: Path) -> Path:
    """Write Gradescope's ``results.json`` for one submission."""
    return _write_atomic(path, json.dumps(grade.gradescope(), indent=2, ensure_ascii=False) + "\n")


def write_csv(grades: list[SubmissionGrade], exercises: list[str], path: Path) -> Path:
    """One row per submission: file name, one score column per exercise, total, maximum, problem."""
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(["submission", *exercises, "total", "max_total", "problem"])
    for g in grades:
        by = {e.name: e for e in g.exercises}
        w.writerow([g.path.name, *(f"{by[n].score:g}" if n in by else "" for n in exercises),
                    f"{g.score:g}", f"{g.max_score:g}", g.problem])
    return _write_atomic(path, buf.getvalue())


def ungraded(path: Path, expected: dict[str, float], reason: str) -> SubmissionGrade:
    """The grade of a submission that could not be graded at all: 0 on every expected exercise, with
    ``reason`` (a missing, unreadable or duplicate upload, say)."""
    return SubmissionGrade(path, [ExerciseGrade(n, 0.0, pts, f"not graded: {reason}", False)
                                  for n, pts in sorted(expected.items())], problem=f"not graded: {reason}")


# ------------------------------------------------------------------------------------------- Ctrl-C
class _Interrupts:
    """While active, Ctrl-C (SIGINT) raises :class:`KeyboardInterrupt` in the main thread and is
    remembered, so that a library which swallows the exception (the notebook client turns it into a
    failed cell) cannot turn the stop into a grade: :meth:`raise_if_hit` re-raises it before anything
    is written."""

    def __init__(self) -> None:
        self.hit = False
        self._old = None

    def _handler(self, signum, frame):
        self.hit = True
        raise KeyboardInterrupt

    def raise_if_hit(self) -> None:
        if self.hit:
            raise KeyboardInterrupt

    def __enter__(self) -> "_Interrupts":
        self.hit = False
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None
        if self.hit and exc_type is None:
            raise KeyboardInterrupt


INTERRUPTS = _Interrupts()
#: the exit status of a command stopped by Ctrl-C (128 + SIGINT)
EXIT_INTERRUPTED = 130


def _stopped(what: str) -> int:
    print(f"interrupted: {what}", file=sys.stderr)
    return EXIT_INTERRUPTED


# ------------------------------------------------------------------------------------------- commands
def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--timeout", type=float, default=CELL_TIMEOUT_S, metavar="S",
                        help=f"per-cell time limit in seconds (default {CELL_TIMEOUT_S}, as the book's notebook test)")
    parser.add_argument("--chapter", action="append", default=[], metavar="chNN",
                        help="grade these chapters' exercises (repeatable); default: the chapters the notebook "
                             "checks or its file name starts with")
    parser.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)


def _expected(chapters: list[str]) -> dict[str, float] | None:
    if not chapters:
        return None
    wanted = {c.strip() for arg in chapters for c in arg.split(",") if c.strip()}
    expected = exercises_of(wanted)
    if not expected:
        raise SubmissionError(f"--chapter {', '.join(sorted(wanted))}: these chapters have no graded exercises")
    return expected


def _positive(timeout: float) -> float:
    if not timeout > 0:
        raise SubmissionError(f"--timeout {timeout:g}: expected a positive number of seconds")
    return timeout


def find_submission(path: Path) -> Path:
    """The notebook to grade: ``path`` itself, or the one ``*.ipynb`` anywhere in the folder ``path``
    (Gradescope's ``/autograder/submission``); :class:`SubmissionError` for none or several."""
    if not path.is_dir():
        return path
    found = sorted(p for p in path.rglob("*.ipynb")
                   if not any(part.startswith(".") for part in p.relative_to(path).parts))
    if not found:
        raise SubmissionError(f"{path}: no Jupyter notebook (.ipynb) in the submission; upload your chapter notebook")
    if len(found) > 1:
        names = ", ".join(str(p.relative_to(path)) for p in found)
        raise SubmissionError(f"{path}: {len(found)} notebooks uploaded ({names}); upload exactly one")
    return found[0]


def _expected_without_reading(path: Path, expected: dict[str, float] | None) -> dict[str, float]:
    """What a submission that cannot be read is graded on: ``--chapter``, else its file name's chapter."""
    if expected is not None:
        return expected
    m = _CHAPTER_FILE.match(path.name)
    return exercises_of({f"ch{m.group(1)}"}) if m else {}


def cli_grade(argv: list[str]) -> int:
    """Execute one student's notebook headless and grade its exercises (Gradescope results.json).

    A submission that cannot be graded (missing, unreadable, no notebook or several in a submission
    folder, no exercise to grade) prints one ``error:`` line and exits 2; with ``--out`` it still writes
    results.json, scoring 0 with the reason. Ctrl-C exits 130 and writes no results.json.
    """
    parser = ArgumentParser(prog="python -m selfevo_lite grade", description=cli_grade.__doc__)
    parser.add_argument("submission", type=Path,
                        help="the student's notebook (.ipynb), or a folder holding exactly one")
    parser.add_argument("--out", "--json", dest="out", type=output_file, default=None, metavar="results.json",
                        help="write Gradescope's autograder results.json here (--json is the same option)")
    _common(parser)
    args = parser.parse_args(argv)
    if args.out:
        manifest.refuse_unforced(args.out, args.force, "--out", "e.g. --out runs_local/results.json")
    timeout = _positive(args.timeout)
    expected = _expected(args.chapter)
    try:
        with INTERRUPTS:
            try:
                path = find_submission(args.submission)
                nb = read_notebook(path)
                if expected is None and not exercises_of(inferred_chapters(nb, path)):
                    raise SubmissionError(f"{path}: cannot tell which exercises it is graded on (no "
                                          "check(\"chNN.…\") call, no NN_ file-name prefix); pass --chapter chNN")
            except SubmissionError as exc:
                INTERRUPTS.raise_if_hit()
                if args.out:
                    p = args.submission if args.submission.suffix == ".ipynb" else args.submission / "submission.ipynb"
                    write_results_json(ungraded(p, _expected_without_reading(p, expected), str(exc)), args.out)
                raise
            uploaded = tuple(p for p in args.submission.rglob("*") if p.is_file()) if args.submission.is_dir() else ()
            grade = grade_notebook(path, expected, timeout, companions=uploaded)
            INTERRUPTS.raise_if_hit()
            if args.out:
                write_results_json(grade, args.out)
    except KeyboardInterrupt:
        return _stopped("no grade written")
    print(grade.report())
    if grade.problem:
        print(grade.problem)
    if args.out:
        print(f"wrote {args.out}")
    return 0


def cli_grade_all(argv: list[str]) -> int:
    """Grade every notebook of a folder into one CSV (one column per exercise, and the total).

    Ctrl-C exits 130: the CSV is not written, nor the results of the submission being graded (those of
    the submissions graded before it stay, each complete).
    """
    parser = ArgumentParser(prog="python -m selfevo_lite grade-all", description=cli_grade_all.__doc__)
    parser.add_argument("folder", type=Path, help="a folder of student notebooks (*.ipynb)")
    parser.add_argument("--csv", type=output_file, required=True, metavar="grades.csv", help="write the table here")
    parser.add_argument("--json-dir", type=output_folder, default=None, metavar="DIR",
                        help="also write each submission's Gradescope results as DIR/<notebook name>.json")
    _common(parser)
    args = parser.parse_args(argv)
    manifest.refuse_unforced(args.csv, args.force, "--csv", "e.g. --csv runs_local/grades.csv")
    if args.json_dir:
        manifest.refuse_unforced(args.json_dir, args.force, "--json-dir", "e.g. --json-dir runs_local/results")
    timeout = _positive(args.timeout)
    if not args.folder.is_dir():
        raise SubmissionError(f"{args.folder}: not a folder; expected a folder of student notebooks")
    subs = sorted(p for p in args.folder.glob("*.ipynb") if not p.name.startswith("."))
    if not subs:
        raise SubmissionError(f"{args.folder}: no *.ipynb submissions in it")
    expected = _expected(args.chapter)
    if expected is None:  # one assignment for everyone: the union of what the submissions show
        chapters: set[str] = set()
        for p in subs:
            try:
                chapters |= inferred_chapters(read_notebook(p), p)
            except SubmissionError:
                continue
        expected = exercises_of(chapters)
        if not expected:
            raise SubmissionError(f"{args.folder}: cannot tell which exercises the submissions are graded "
                                  "on; pass --chapter chNN")
    grades = []
    try:
        with INTERRUPTS:
            for p in subs:
                try:
                    g = grade_notebook(p, expected, timeout)
                except SubmissionError as exc:  # an unreadable file: every exercise not graded
                    g = ungraded(p, expected, str(exc))
                INTERRUPTS.raise_if_hit()
                grades.append(g)
                print(f"{p.name}: {g.score:g}/{g.max_score:g}" + (f"  ({g.problem})" if g.problem else ""))
                if args.json_dir:
                    write_results_json(g, args.json_dir / f"{p.stem}.json")
            INTERRUPTS.raise_if_hit()
            write_csv(grades, sorted(expected), args.csv)
    except KeyboardInterrupt:
        return _stopped(f"{len(grades)} of {len(subs)} submissions graded; {args.csv} not written")
    print(f"wrote {args.csv}")
    return 0
