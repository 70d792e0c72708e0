"""A small grader in the spirit of Tedrake's ``underactuated/exercises/grader.py``.

* An exercise is a list of :class:`Case` objects; each case calls the student's object with fixed,
  seeded inputs and raises :class:`GradeError` with a message that says what was expected and what came
  back (never a bare ``assert``).
* Each case runs under a time limit (``signal.alarm`` where available).
* While an exercise is checked, the package's own answer to it and the library shortcuts it lists as
  ``forbidden`` are replaced by stubs (:func:`forbid`): the student's code that calls one fails that case
  with "implement this yourself"; the grader's own comparisons still reach the real functions.
* :func:`check` runs every public case, prints a readable verdict and returns a :class:`Verdict` (score,
  messages) so tests can inspect it. It is the notebooks' practice check and decides no grade:
  ``python -m selfevo_lite grade`` runs the cases again in its own process on inputs drawn per
  submission (:func:`hidden_inputs`, :func:`case_rng`; :mod:`selfevo_lite.exercises.isolated`).

Register exercises in a chapter module::

    @exercise("ch01.reward_terms", doc="the paper's four reward terms",
              objective="write a reward from its equations", difficulty=1, minutes=10,
              forbidden=("selfevo_lite.sim.reward:reward_terms",))
    def _cases():
        return [Case("driving term", lambda f: ...), ...]
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import math
import os
import signal
import sys
import sysconfig
import threading
import traceback
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

class GradeError(Exception):
    """A case failed; the message is shown to the student."""


class ShortcutError(GradeError):
    """The student's code called the package's own answer (or a library shortcut) the exercise forbids."""


class _Timeout(Exception):
    pass


@dataclass
class Case:
    """One graded case: ``run(student)`` raises :class:`GradeError` on a wrong answer."""

    name: str
    run: Callable[[Any], None]
    points: float = 1.0
    time_limit_s: float = 20.0


@dataclass
class Verdict:
    """The result of :func:`check`: ``results`` holds ``(case name, passed, message, points)``."""

    exercise: str
    score: float
    max_score: float
    results: list[tuple[str, bool, str]] = field(default_factory=list)
    points: list[float] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return self.score == self.max_score

    def report(self) -> str:
        lines = [f"{self.exercise}: {self.score:g}/{self.max_score:g} points"]
        for name, ok, msg in self.results:
            lines.append(f"  [{'pass' if ok else 'FAIL'}] {name}" + (f": {msg}" if msg else ""))
        return "\n".join(lines)

    def record(self) -> dict:
        """The machine-readable verdict: exercise, score, max_score and one entry per case."""
        return {"exercise": self.exercise, "score": self.score, "max_score": self.max_score,
                "cases": [{"name": n, "passed": ok, "message": m, "points": p}
                          for (n, ok, m), p in zip(self.results, self.points)]}

    def _repr_pretty_(self, p, cycle):  # IPython shows the report
        p.text(self.report())

    def __str__(self) -> str:
        return self.report()


@dataclass(frozen=True)
class ExerciseInfo:
    """Course metadata of one exercise, as :func:`list_exercises` returns it.

    ``difficulty`` runs 1 (apply one equation) … 3 (design something that must work in the simulator);
    ``minutes`` is the expected working time of a student who has read the chapter; ``points`` the
    exercise's maximum score; ``forbidden`` the ``"module:attribute"`` names replaced by stubs while it
    is checked.
    """

    name: str
    doc: str
    objective: str
    difficulty: int
    minutes: int
    points: float
    forbidden: tuple[str, ...]


@dataclass(frozen=True)
class _Entry:
    cases: Callable[[], list[Case]]
    doc: str
    objective: str
    difficulty: int
    minutes: int
    forbidden: tuple[str, ...]


_REGISTRY: dict[str, _Entry] = {}


def exercise(name: str, doc: str = "", *, objective: str, difficulty: int, minutes: int,
             forbidden: tuple[str, ...] = ()) -> Callable:
    """Decorator registering a function that returns the :class:`Case` list of exercise ``name``.

    Args:
        name: ``"chNN.short_name"``.
        doc: one line: what the student writes.
        objective: the learning objective, one sentence ("after it the student can …").
        difficulty: 1, 2 or 3.
        minutes: expected working time (min, > 0).
        forbidden: ``"module:attribute"`` names of the package's own answer and of library shortcuts;
            while the exercise is checked each is replaced by a stub (see :func:`forbid`).
    """
    if "." not in name:
        raise ValueError(f"exercise names look like 'ch01.reward_terms', got {name!r}")
    if difficulty not in (1, 2, 3):
        raise ValueError(f"{name}: difficulty = {difficulty!r}: expected 1, 2 or 3")
    if not (isinstance(minutes, int) and minutes > 0):
        raise ValueError(f"{name}: minutes = {minutes!r}: expected a positive whole number of minutes")
    if not objective.strip():
        raise ValueError(f"{name}: give the exercise's learning objective")
    for spec in forbidden:
        if spec.count(":") != 1:
            raise ValueError(f"{name}: forbidden entry {spec!r}: expected 'module:attribute'")

    def deco(fn: Callable[[], list[Case]]):
        _REGISTRY[name] = _Entry(fn, doc, objective, difficulty, minutes, tuple(forbidden))
        return fn

    return deco


def _entry(name: str) -> _Entry:
    chapter = name.split(".", 1)[0]
    if name not in _REGISTRY and not any(k.startswith(chapter + ".") for k in _REGISTRY):
        try:
            importlib.import_module(f"selfevo_lite.exercises.{chapter}")
        except ModuleNotFoundError as exc:
            raise KeyError(f"no exercises for chapter {chapter!r} ({exc})") from None
    if name not in _REGISTRY:
        known = sorted(k for k in _REGISTRY if k.startswith(chapter + "."))
        raise KeyError(f"unknown exercise {name!r}; chapter {chapter} has {known}")
    return _REGISTRY[name]


def list_exercises(chapter: str | None = None) -> dict[str, ExerciseInfo]:
    """``{name: ExerciseInfo}`` of the registered exercises, by name (loads the chapter's module, or all
    chapters' modules when ``chapter`` is None)."""
    if chapter:
        importlib.import_module(f"selfevo_lite.exercises.{chapter}")
    else:
        for p in sorted(Path(__file__).parent.glob("ch[0-9][0-9].py")):
            importlib.import_module(f"selfevo_lite.exercises.{p.stem}")
    out = {}
    for k, e in sorted(_REGISTRY.items()):
        if chapter is None or k.startswith(chapter + "."):
            points = float(sum(c.points for c in e.cases()))
            out[k] = ExerciseInfo(k, e.doc, e.objective, e.difficulty, e.minutes, points, e.forbidden)
    return out


# ------------------------------------------------------------------------------------------ shortcuts
_LIBRARY_DIRS = tuple(sorted({os.path.realpath(sysconfig.get_paths()[k]) + os.sep
                              for k in ("stdlib", "platstdlib", "purelib", "platlib")}))


def _is_library(filename: str) -> bool:
    return filename.startswith("<frozen") or os.path.realpath(filename).startswith(_LIBRARY_DIRS)


def _called_by_grader(frame) -> bool:
    """Whether the innermost frame that is neither the package nor an installed library belongs to the
    grader (``selfevo_lite.exercises``): then a stub hands the call to the real function. A frame of the
    student's code (a notebook cell, a script) comes first when the student called the shortcut."""
    while frame is not None:
        name = frame.f_globals.get("__name__") or ""
        if name.startswith("selfevo_lite.exercises"):
            return True
        if not (name == "selfevo_lite" or name.startswith("selfevo_lite.") or _is_library(frame.f_code.co_filename)):
            return False
        frame = frame.f_back
    return False


def _shortcut_message(spec: str, exercise_name: str) -> str:
    mod, attr = spec.split(":")
    return (f"implement this yourself: your code uses {mod}.{attr}, which {exercise_name} forbids "
            "(it is the package's own answer or a library shortcut); write the computation out")


def _stub(original: Any, spec: str, exercise_name: str, strict: bool = False) -> Any:
    """A stand-in for ``original`` that raises :class:`ShortcutError` when the student's code calls it
    (``strict``: whoever calls it) and otherwise calls the real thing."""
    msg = _shortcut_message(spec, exercise_name)

    def allowed() -> bool:
        return not strict and _called_by_grader(sys._getframe(2))

    if isinstance(original, type):
        def __init__(self, *args, **kwargs):
            if not allowed():
                raise ShortcutError(msg)
            original.__init__(self, *args, **kwargs)

        return type(original.__name__, (original,), {"__init__": __init__, "__module__": original.__module__})

    def stub(*args, **kwargs):
        if not allowed():
            raise ShortcutError(msg)
        return original(*args, **kwargs)

    stub.__name__ = getattr(original, "__name__", "stub")
    stub.__doc__ = msg
    return stub


def _unwrapped(obj: Any) -> Iterator[Any]:
    """``obj`` and what it wraps: functools.partial's func, bound methods' __func__, ``__wrapped__``."""
    seen = set()
    while obj is not None and id(obj) not in seen:
        seen.add(id(obj))
        yield obj
        if isinstance(obj, functools.partial):
            obj = obj.func
        elif hasattr(obj, "__func__"):
            obj = obj.__func__
        else:
            obj = getattr(obj, "__wrapped__", None)


def _is_same(obj: Any, original: Any) -> bool:
    code = getattr(original, "__code__", None)
    return obj is original or (code is not None and getattr(obj, "__code__", None) is code)


@contextlib.contextmanager
def forbid(specs: tuple[str, ...], student: Any, exercise_name: str) -> Iterator[Any]:
    """Replace the ``"module:attribute"`` objects ``specs`` by stubs while the block runs; restore them
    after, even on error. Yields the object to grade: ``student`` itself, or a stub that always raises
    when ``student`` *is* one of the forbidden objects (handed in directly, wrapped in a partial, or a
    function sharing its code).

    Patched are: every loaded module of the same top-level package holding the object (re-exports
    included), and the student's function's globals, closure cells and default arguments holding it
    (``from selfevo_lite.sim.reward import reward_terms as ref`` at the top of a notebook).
    """
    undo: list[Callable[[], None]] = []
    graded = student
    try:
        originals = []
        for spec in specs:
            mod_name, attr = spec.split(":")
            try:
                original = getattr(importlib.import_module(mod_name), attr)
            except (ImportError, AttributeError):
                continue  # an optional library that is not installed cannot be a shortcut either
            originals.append((spec, original, _stub(original, spec, exercise_name)))
        for spec, original, stub in originals:
            if any(_is_same(o, original) for o in _unwrapped(student)):
                graded = _stub(original, spec, exercise_name, strict=True)
            top = spec.split(".", 1)[0].split(":", 1)[0]
            for name, module in list(sys.modules.items()):
                if module is None or not (name == top or name.startswith(top + ".")):
                    continue
                namespace = getattr(module, "__dict__", None)
                if not isinstance(namespace, dict):
                    continue
                for key in [k for k, v in list(namespace.items()) if v is original]:
                    setattr(module, key, stub)
                    undo.append(functools.partial(setattr, module, key, original))
        for fn in _unwrapped(student):
            _patch_function(fn, originals, undo)
        yield graded
    finally:
        for step in reversed(undo):
            step()


def _patch_function(fn: Any, originals: list, undo: list) -> None:
    """Point the globals, closure cells and defaults of ``fn`` that hold a forbidden object at its stub."""
    g = getattr(fn, "__globals__", None)
    if isinstance(g, dict):
        for _, original, stub in originals:
            for key in [k for k, v in list(g.items()) if v is original]:
                g[key] = stub
                undo.append(functools.partial(g.__setitem__, key, original))
    for cell in getattr(fn, "__closure__", None) or ():
        try:
            value = cell.cell_contents
        except ValueError:  # an empty cell
            continue
        for _, original, stub in originals:
            if value is original:
                cell.cell_contents = stub
                undo.append(functools.partial(setattr, cell, "cell_contents", original))
    defaults = getattr(fn, "__defaults__", None)
    if defaults:
        swapped = tuple(next((s for _, o, s in originals if d is o), d) for d in defaults)
        if any(a is not b for a, b in zip(swapped, defaults)):
            fn.__defaults__ = swapped
            undo.append(functools.partial(setattr, fn, "__defaults__", defaults))


# ------------------------------------------------------------------------------------------- checking
def _run_with_limit(fn: Callable[[], None], limit_s: float) -> None:
    use_alarm = hasattr(signal, "SIGALRM") and threading.current_thread() is threading.main_thread()
    if not use_alarm:
        fn()
        return

    def handler(signum, frame):
        raise _Timeout()

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, limit_s)
    try:
        fn()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def run_cases(name: str, graded: Any, cases: list[Case]) -> Verdict:
    """Run ``cases`` of exercise ``name`` on ``graded``, each under its time limit; the verdict."""
    verdict = Verdict(name, 0.0, sum(c.points for c in cases))
    for case in cases:
        try:
            _run_with_limit(lambda: case.run(graded), case.time_limit_s)
        except GradeError as exc:
            verdict.results.append((case.name, False, str(exc)))
        except _Timeout:
            verdict.results.append((case.name, False, f"took longer than {case.time_limit_s:g} s"))
        except Exception as exc:  # the student's code raised: show where
            if type(exc).__name__ == "StudentRaised":  # raised in the sandbox; the message says where
                msg = str(exc)
            else:
                tb = traceback.extract_tb(exc.__traceback__)[-1]
                msg = f"your code raised {type(exc).__name__}: {exc} (line {tb.lineno} of {tb.name})"
            verdict.results.append((case.name, False, msg))
        else:
            verdict.score += case.points
            verdict.results.append((case.name, True, ""))
        verdict.points.append(case.points)
    return verdict


def check(name: str, student: Any, verbose: bool = True) -> Verdict:
    """Grade ``student`` (a function or class) on exercise ``name`` with the public cases; print and
    return the verdict.

    This is the notebooks' practice check: it runs in the student's own process, so it is only as
    trustworthy as that process. ``python -m selfevo_lite grade`` does not read it: it grades the
    submission's code again in a separate process, on hidden inputs
    (:mod:`selfevo_lite.exercises.isolated`).
    """
    entry = _entry(name)
    with forbid(entry.forbidden, student, name) as graded:
        verdict = run_cases(name, graded, entry.cases())
    if verbose:
        print(verdict.report())
    return verdict


# -------------------------------------------------------------------------------------- hidden inputs
_HIDDEN: list[tuple[int, str]] = []


@contextlib.contextmanager
def hidden_inputs(seed: int, exercise: str) -> Iterator[None]:
    """While active, :func:`case_rng` draws the grade-time inputs of ``seed`` (one per submission)
    instead of the notebooks' public, fixed ones, and :func:`hidden` is True."""
    _HIDDEN.append((int(seed), exercise))
    try:
        yield
    finally:
        _HIDDEN.pop()


def hidden() -> bool:
    """Whether the cases are being drawn for a grade (hidden inputs) rather than for practice."""
    return bool(_HIDDEN)


def case_rng(base: int) -> np.random.Generator:
    """The random generator of a case: ``default_rng(base)`` for the public check; under
    :func:`hidden_inputs`, one seeded by the submission's seed, the exercise and ``base``."""
    if not _HIDDEN:
        return np.random.default_rng(base)
    seed, exercise = _HIDDEN[-1]
    return np.random.default_rng([seed, zlib.crc32(exercise.encode()), int(base)])


# ------------------------------------------------------------------------------------------ feedback
#: the environment variable naming the book's edition; ``instructor`` lets feedback print expected values
EDITION_ENV = "SELFEVO_EDITION"


def instructor_feedback() -> bool:
    """Whether feedback may print the expected answer: only in the instructor edition
    (``SELFEVO_EDITION=instructor``). The student edition says what is wrong (sign, axis, off-by-one,
    units, a missing factor) without the expected value."""
    return os.environ.get(EDITION_ENV, "student") == "instructor"


def answer(text: str) -> str:
    """``text`` (a part of a message that gives the answer away: an expected value, a formula, a recipe)
    in the instructor edition; "" in the student edition."""
    return text if instructor_feedback() else ""


def diagnosis(got: Any, want: Any) -> str:
    """What is wrong with ``got`` against ``want``, without saying what ``want`` is: "" if nothing
    specific is recognised."""
    try:
        g, w = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    except (TypeError, ValueError):
        return ""
    if g.shape != w.shape:
        if g.ndim == w.ndim >= 2 and g.shape == w.shape[::-1]:
            return "the axes are swapped (transposed)"
        if g.ndim == w.ndim and sum(a != b for a, b in zip(g.shape, w.shape)) == 1:
            k = next(i for i, (a, b) in enumerate(zip(g.shape, w.shape)) if a != b)
            return (f"off by one along axis {k}" if abs(g.shape[k] - w.shape[k]) == 1
                    else f"the length along axis {k} is wrong")
        return "the shape is wrong"
    if not (np.all(np.isfinite(g)) and np.all(np.isfinite(w))):
        return ""
    if np.any(w != 0) and np.allclose(g, -w, rtol=1e-6, atol=1e-9):
        return "the sign is flipped"
    if g.size == 1 and float(w).is_integer() and abs(float(g) - float(w)) == 1:
        return "off by one"
    nz = np.abs(w) > 1e-12
    if nz.any() and np.all(np.abs(g[~nz]) < 1e-9):
        ratio = g[nz] / w[nz]
        if np.allclose(ratio, ratio.flat[0], rtol=1e-6) and not math.isclose(float(ratio.flat[0]), 1.0, rel_tol=1e-6):
            r = abs(float(ratio.flat[0]))
            for factor, what in ((180 / math.pi, "degrees instead of radians"), (math.pi / 180, "radians instead of degrees"),
                                 (3.6, "km/h instead of m/s"), (1 / 3.6, "m/s instead of km/h")):
                if math.isclose(r, factor, rel_tol=1e-6):
                    return f"the units are wrong ({what}?)"
            if g.size > 1:
                return "off by a constant factor (a missing or extra coefficient, or a unit?)" + (
                    ", and the sign is flipped" if ratio.flat[0] < 0 else "")
    if g.ndim >= 1 and g.size > 2:
        for axis in range(g.ndim):
            for shift in (1, -1):
                if np.allclose(np.roll(g, shift, axis=axis).take(range(1, g.shape[axis] - 1), axis=axis),
                               w.take(range(1, w.shape[axis] - 1), axis=axis), rtol=1e-6, atol=1e-9):
                    return f"shifted by one along axis {axis} (off by one)"
    if g.ndim == 2 and g.shape[0] == g.shape[1] and np.allclose(g.T, w, rtol=1e-6, atol=1e-9):
        return "the axes are swapped (transposed)"
    return ""


def _fmt(x: Any) -> str:
    a = np.asarray(x)
    if a.ndim == 0:
        return f"{a.item()!r}"
    return np.array2string(a, precision=4, threshold=12)


def expect_close(got: Any, want: Any, what: str, atol: float = 1e-6, rtol: float = 1e-6) -> None:
    """Raise :class:`GradeError` unless ``got`` ≈ ``want`` (shape and values). The message names what is
    wrong (:func:`diagnosis`); only the instructor edition prints the expected value."""
    try:
        g = np.asarray(got, dtype=float)
    except (TypeError, ValueError):
        raise GradeError(f"{what}: expected a number/array" + answer(f" like {_fmt(want)}") + f", got {got!r}") from None
    w = np.asarray(want, dtype=float)
    why = diagnosis(g, w)
    why = f" — {why}" if why else ""
    if g.shape != w.shape:
        raise GradeError(f"{what}: expected shape {w.shape}, got shape {g.shape}" + answer(f" ({_fmt(g)})") + why)
    if not np.all(np.isfinite(g)) and np.all(np.isfinite(w)):
        raise GradeError(f"{what}: got non-finite values {_fmt(g)}" + answer(f", expected {_fmt(w)}"))
    if not np.allclose(g, w, atol=atol, rtol=rtol):
        err = float(np.max(np.abs(g - w)))
        if instructor_feedback():
            raise GradeError(f"{what}: expected {_fmt(w)}, got {_fmt(g)} (max error {err:.3g}, tolerance {atol:g})" + why)
        wrong = int(np.sum(~np.isclose(g, w, atol=atol, rtol=rtol)))
        raise GradeError(f"{what}: your value {_fmt(g)} is not the expected one"
                         + (f" ({wrong} of {g.size} entries wrong)" if g.size > 1 else "") + why)


def expect_equal(got: Any, want: Any, what: str) -> None:
    """Raise :class:`GradeError` unless ``got == want``; only the instructor edition prints ``want``."""
    same = got == want
    if isinstance(same, np.ndarray):
        same = bool(np.all(same))
    if isinstance(got, float) and isinstance(want, float) and math.isnan(got) and math.isnan(want):
        same = True
    if not same:
        if instructor_feedback():
            raise GradeError(f"{what}: expected {want!r}, got {got!r}")
        why = diagnosis(got, want) if not isinstance(want, (str, bool)) else ""
        raise GradeError(f"{what}: got {got!r}, which is not the expected answer" + (f" — {why}" if why else ""))
