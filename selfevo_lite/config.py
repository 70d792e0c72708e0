"""Validated configuration dataclasses, shared by every module.

Every module keeps its own config dataclass (with a docstring line per field giving units). This module
holds the two helpers they share:

* :func:`from_dict` builds a dataclass from a plain dict and raises ``ValueError`` naming any unknown key;
* :func:`check` raises ``ValueError`` with the field name, the value and what was expected.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping, TypeVar

T = TypeVar("T")


def from_dict(cls: type[T], values: Mapping[str, Any] | None = None, **overrides: Any) -> T:
    """Build ``cls`` from ``values`` (and keyword overrides); unknown keys raise ``ValueError``.

    The dataclass's own ``__post_init__`` does the range checks.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    merged = dict(values or {})
    merged.update(overrides)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(merged) - names)
    if unknown:
        raise ValueError(
            f"{cls.__name__}: unknown config key(s) {unknown}; valid keys are {sorted(names)}"
        )
    return cls(**merged)


def check(ok: bool, cls_name: str, field: str, value: Any, expected: str) -> None:
    """Raise ``ValueError`` unless ``ok``: "<Cls>.<field> = <value>: expected <expected>"."""
    if not ok:
        raise ValueError(f"{cls_name}.{field} = {value!r}: expected {expected}")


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
