"""The floor plan in ``selfevo_lite/__init__.py``: every module and subpackage listed once, and every import
inside the package pointing to the module's own floor or a floor above it."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import selfevo_lite

PKG = Path(selfevo_lite.__file__).resolve().parent


def floors() -> dict[str, int]:
    """{module or subpackage: floor} read from the table of the package's docstring."""
    out, floor = {}, None
    for line in selfevo_lite.__doc__.splitlines():
        m = re.match(r"^(\d+)\s{2,}(.+?)\s{2,}(\S.*)$", line)
        if m:
            floor, names = int(m.group(1)), m.group(3)
        elif floor is not None and re.match(r"^\s{20,}\S", line):
            names = line.strip()
        else:
            if line.startswith("======") and out:
                floor = None
            continue
        for name in names.split():
            assert name not in out, f"{name} is listed twice"
            out[name] = floor
    return out


def units() -> dict[str, list[Path]]:
    """{top-level module or subpackage: its files}."""
    out: dict[str, list[Path]] = {}
    for f in sorted(PKG.rglob("*.py")):
        rel = f.relative_to(PKG)
        if rel.parts[0] == "__init__.py":
            continue
        out.setdefault(rel.parts[0].removesuffix(".py"), []).append(f)
    return out


def imported_units(files: list[Path]) -> set[str]:
    """The package's top-level modules or subpackages that ``files`` import (anywhere in them)."""
    got = set()
    for f in files:
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "selfevo_lite":
                parts = node.module.split(".")
                got |= {a.name for a in node.names} if len(parts) == 1 else {parts[1]}
            elif isinstance(node, ast.Import):
                got |= {a.name.split(".")[1] for a in node.names if a.name.startswith("selfevo_lite.")}
    return got


def test_every_module_is_on_the_floor_plan_once():
    table, found = floors(), units()
    assert set(found) - set(table) == set(), "modules missing from the floor plan"
    assert set(table) - set(found) == set(), "the floor plan lists modules that do not exist"


def test_imports_point_to_the_same_floor_or_up():
    table, found = floors(), units()
    wrong = []
    for name, files in found.items():
        if name not in table:  # the test above names it
            continue
        for other in imported_units(files) & set(table):
            if other != name and table[other] > table[name]:
                wrong.append(f"{name} (floor {table[name]}) imports {other} (floor {table[other]})")
    assert not wrong, "\n".join(wrong)


def test_the_floor_plan_reads_the_table():
    table = floors()
    assert table["paths"] == 0 and table["env"] == 1 and table["rho"] == 3 and table["figures"] == 6
    assert len(table) > 50
