"""A small grader in the spirit of Tedrake's ``underactuated/exercises/grader.py``.

* An exercise is a list of :class:`Case` objects; each case calls the student's object with fixed,
  seeded inputs and raises :class:`GradeError` with a message that says what was expected and what came
  back (never a bare ``assert``).
* Each case runs under a time limit (``signal.alarm`` where available).
* :func:`check` runs every case, prints a readable verdict and returns a :class:`Verdict` (score,
  messages) so tests can inspect it.

Register exercises in a chapter module::

    @exercise("ch01.reward_terms", doc="the paper's four reward terms")
    def _cases():
        return [Case("driving term", lambda f: ...), ...]
"""

from __future__ import annotations

import importlib
import math
import signal
import threading
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np


class GradeError(Exception):
    """A case failed; the message is shown to the student."""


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
    """The result of :func:`check`."""

    exercise: str
    score: float
    max_score: float
    results: list[tuple[str, bool, str]] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return self.score == self.max_score

    def report(self) -> str:
        lines = [f"{self.exercise}: {self.score:g}/{self.max_score:g} points"]
        for name, ok, msg in self.results:
            lines.append(f"  [{'pass' if ok else 'FAIL'}] {name}" + (f": {msg}" if msg else ""))
        return "\n".join(lines)

    def _repr_pretty_(self, p, cycle):  # IPython shows the report
        p.text(self.report())

    def __str__(self) -> str:
        return self.report()


_REGISTRY: dict[str, tuple[Callable[[], list[Case]], str]] = {}


def exercise(name: str, doc: str = "") -> Callable:
    """Decorator registering a function that returns the :class:`Case` list of exercise ``name``."""
    if "." not in name:
        raise ValueError(f"exercise names look like 'ch01.reward_terms', got {name!r}")

    def deco(fn: Callable[[], list[Case]]):
        _REGISTRY[name] = (fn, doc)
        return fn

    return deco


def _load(name: str) -> Callable[[], list[Case]]:
    chapter = name.split(".", 1)[0]
    if name not in _REGISTRY and not any(k.startswith(chapter + ".") for k in _REGISTRY):
        try:
            importlib.import_module(f"selfevo_lite.exercises.{chapter}")
        except ModuleNotFoundError as exc:
            raise KeyError(f"no exercises for chapter {chapter!r} ({exc})") from None
    if name not in _REGISTRY:
        known = sorted(k for k in _REGISTRY if k.startswith(chapter + "."))
        raise KeyError(f"unknown exercise {name!r}; chapter {chapter} has {known}")
    return _REGISTRY[name][0]


def list_exercises(chapter: str | None = None) -> dict[str, str]:
    """``{name: description}`` of the registered exercises (loads the chapter's module)."""
    if chapter:
        importlib.import_module(f"selfevo_lite.exercises.{chapter}")
    return {k: v[1] for k, v in sorted(_REGISTRY.items()) if chapter is None or k.startswith(chapter + ".")}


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


def check(name: str, student: Any, verbose: bool = True) -> Verdict:
    """Grade ``student`` (a function or class) on exercise ``name``; print and return the verdict."""
    cases = _load(name)()
    verdict = Verdict(name, 0.0, sum(c.points for c in cases))
    for case in cases:
        try:
            _run_with_limit(lambda: case.run(student), case.time_limit_s)
        except GradeError as exc:
            verdict.results.append((case.name, False, str(exc)))
        except _Timeout:
            verdict.results.append((case.name, False, f"took longer than {case.time_limit_s:g} s"))
        except Exception as exc:  # the student's code raised: show where
            tb = traceback.extract_tb(exc.__traceback__)[-1]
            verdict.results.append(
                (case.name, False, f"your code raised {type(exc).__name__}: {exc} (line {tb.lineno} of {tb.name})")
            )
        else:
            verdict.score += case.points
            verdict.results.append((case.name, True, ""))
    if verbose:
        print(verdict.report())
    return verdict


def _fmt(x: Any) -> str:
    a = np.asarray(x)
    if a.ndim == 0:
        return f"{a.item()!r}"
    return np.array2string(a, precision=4, threshold=12)


def expect_close(got: Any, want: Any, what: str, atol: float = 1e-6, rtol: float = 1e-6) -> None:
    """Raise :class:`GradeError` unless ``got`` ≈ ``want`` (shape and values)."""
    try:
        g = np.asarray(got, dtype=float)
    except (TypeError, ValueError):
        raise GradeError(f"{what}: expected a number/array like {_fmt(want)}, got {got!r}") from None
    w = np.asarray(want, dtype=float)
    if g.shape != w.shape:
        raise GradeError(f"{what}: expected shape {w.shape}, got shape {g.shape} ({_fmt(g)})")
    if not np.all(np.isfinite(g)) and np.all(np.isfinite(w)):
        raise GradeError(f"{what}: got non-finite values {_fmt(g)}, expected {_fmt(w)}")
    if not np.allclose(g, w, atol=atol, rtol=rtol):
        err = float(np.max(np.abs(g - w)))
        raise GradeError(f"{what}: expected {_fmt(w)}, got {_fmt(g)} (max error {err:.3g}, tolerance {atol:g})")


def expect_equal(got: Any, want: Any, what: str) -> None:
    """Raise :class:`GradeError` unless ``got == want``."""
    same = got == want
    if isinstance(same, np.ndarray):
        same = bool(np.all(same))
    if isinstance(got, float) and isinstance(want, float) and math.isnan(got) and math.isnan(want):
        same = True
    if not same:
        raise GradeError(f"{what}: expected {want!r}, got {got!r}")
