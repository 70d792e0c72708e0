"""Validated configuration dataclasses, shared by every module.

Every module keeps its own config dataclass (with a docstring line per field giving units). This module
holds the two helpers they share:

* :func:`from_dict` builds a dataclass from a plain dict and raises :class:`UserError` naming any unknown key;
* :func:`check` raises :class:`UserError` with the field name, the value and what was expected.

:class:`UserError` is a ``ValueError`` that the command line reports as one line (``error: ...``, exit
status 2) instead of a traceback: a bad value or a missing or damaged file the user named, never a bug.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tempfile
from pathlib import Path
from typing import Any, Mapping, TypeVar

T = TypeVar("T")


class UserError(ValueError):
    """Bad user input: the message names the value or file and what was expected (``cli.main`` prints it
    as ``error: <message>`` and exits with status 2)."""


def from_dict(cls: type[T], values: Mapping[str, Any] | None = None, **overrides: Any) -> T:
    """Build ``cls`` from ``values`` (and keyword overrides); unknown keys raise :class:`UserError`.

    The dataclass's own ``__post_init__`` does the range checks.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    merged = dict(values or {})
    merged.update(overrides)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(merged) - names)
    if unknown:
        raise UserError(
            f"{cls.__name__}: unknown config key(s) {unknown}; valid keys are {sorted(names)}"
        )
    return cls(**merged)


def check(ok: bool, cls_name: str, field: str, value: Any, expected: str) -> None:
    """Raise :class:`UserError` unless ``ok``: "<Cls>.<field> = <value>: expected <expected>"."""
    if not ok:
        raise UserError(f"{cls_name}.{field} = {value!r}: expected {expected}")


def finite(x: Any) -> bool:
    """True for a real, finite number (bools excluded)."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def asdict(cfg: Any) -> dict[str, Any]:
    """``dataclasses.asdict`` that also turns tuples into lists (JSON-friendly)."""
    def conv(v: Any) -> Any:
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        return v
    return {k: conv(v) for k, v in dataclasses.asdict(cfg).items()}


def non_negative_int(text: str) -> int:
    """argparse ``type`` of a count (episodes, seeds, decisions): an int >= 0."""
    try:
        v = int(text)
    except ValueError:
        v = -1
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected an int >= 0")
    return v


def positive_int(text: str) -> int:
    """argparse ``type`` of a size that must be at least one (workers, a target step count): an int >= 1."""
    try:
        v = non_negative_int(text)
    except argparse.ArgumentTypeError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected an int >= 1")
    return v


def finite_float(text: str) -> float:
    """argparse ``type`` of a real number (a speed, a weight): finite, not nan or inf."""
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a finite number")
    return v


def positive_float(text: str) -> float:
    """argparse ``type`` of a quantity that must be above zero (seconds between lines, a target speed)."""
    v = finite_float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number > 0")
    return v


def _writable_folder(folder: Path) -> None:
    """ArgumentTypeError unless ``folder`` can be created (with its parents) and written into; checked by
    creating it and a scratch file in it, then removing both again, so a command that stops on a later bad
    value leaves nothing behind (the writers create their folders when they write)."""
    made = [d for d in (folder, *folder.parents) if not d.exists()]
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{str(folder)!r}: cannot write into this folder "
                                         f"({exc.strerror or exc})") from None
    finally:
        for d in made:  # deepest first
            try:
                d.rmdir()
            except OSError:
                pass


def output_file(text: str) -> Path:
    """argparse ``type`` of a file a command writes (``--out``): its folder must be writable,
    checked before any work starts, so a long run does not fail at its last step."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r}: is a folder; expected a file name")
    _writable_folder(path.parent)
    return path


def output_folder(text: str) -> Path:
    """argparse ``type`` of a folder a command writes into (``--out``, ``--run-dir``, ``--runs-root``): it
    must be creatable and writable, checked before any work starts."""
    path = Path(text)
    _writable_folder(path)
    return path


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose usage errors raise :class:`UserError` (one line, exit 2 in
    ``cli.main``) instead of printing the usage and exiting."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UserError(f"{self.prog}: {message}")
