"""The floor plan in ``selfevo_lite/__init__.py``: every top-level module and wing (subpackage) listed once,
every import inside the package pointing to the importer's own floor or a floor above it, and every wing's
``__init__`` naming each of its modules."""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

import selfevo_lite

PKG = Path(selfevo_lite.__file__).resolve().parent
WINGS = sorted(p.parent.name for p in PKG.glob("*/__init__.py"))


def floors(doc: str | None = None) -> dict[str, int]:
    """{top-level module or wing: floor} read from the table of the package's docstring."""
    out, floor = {}, None
    for line in (doc if doc is not None else selfevo_lite.__doc__).splitlines():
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
    """{top-level module or wing: its files}."""
    out: dict[str, list[Path]] = {}
    for f in sorted(PKG.rglob("*.py")):
        rel = f.relative_to(PKG)
        if rel.parts[0] == "__init__.py":
            continue
        out.setdefault(rel.parts[0].removesuffix(".py"), []).append(f)
    return out


def imported_units(files: list[Path]) -> set[str]:
    """The package's top-level modules or wings that ``files`` import (anywhere in them)."""
    got = set()
    for f in files:
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "selfevo_lite":
                parts = node.module.split(".")
                got |= {a.name for a in node.names} if len(parts) == 1 else {parts[1]}
            elif isinstance(node, ast.Import):
                got |= {a.name.split(".")[1] for a in node.names if a.name.startswith("selfevo_lite.")}
    return got


def wrong_imports(table: dict[str, int], found: dict[str, list[Path]]) -> list[str]:
    wrong = []
    for name, files in found.items():
        if name not in table:  # the test of the listing names it
            continue
        for other in imported_units(files) & set(table):
            if other != name and table[other] > table[name]:
                wrong.append(f"{name} (floor {table[name]}) imports {other} (floor {table[other]})")
    return wrong


def test_every_module_and_wing_is_on_the_floor_plan_once():
    table, found = floors(), units()
    assert set(found) - set(table) == set(), "modules missing from the floor plan"
    assert set(table) - set(found) == set(), "the floor plan lists modules that do not exist"


def test_imports_point_to_the_same_floor_or_up():
    assert wrong_imports(floors(), units()) == []


def test_a_wrong_placement_is_found():
    """Move ``config`` to a floor below every other: each wing that reads it is then named."""
    table = dict(floors(), config=99)
    wrong = wrong_imports(table, units())
    assert any(w.startswith("sim ") for w in wrong) and any(w.startswith("rho ") for w in wrong)


def test_at_most_twelve_modules_at_the_top():
    top = [n for n, files in units().items() if files == [PKG / f"{n}.py"]]
    assert len(top) <= 12, sorted(top)


def test_sim_and_rho_do_not_know_each_other():
    found = units()
    assert "rho" not in imported_units(found["sim"])
    assert "sim" not in imported_units(found["rho"])


@pytest.mark.parametrize("wing", WINGS)
def test_each_wing_names_its_modules(wing):
    doc = importlib.import_module(f"selfevo_lite.{wing}").__doc__ or ""
    modules = sorted(p.stem for p in (PKG / wing).glob("*.py") if p.stem != "__init__")
    missing = [m for m in modules if not re.search(rf"``{m}``|\.{wing}\.{m}`", doc)]
    assert missing == [], f"selfevo_lite/{wing}/__init__.py does not name {missing}"


def test_the_floor_plan_reads_the_table():
    table = floors()
    assert table["paths"] == 0 and table["sim"] == 1 and table["rho"] == 3 and table["figures"] == 7
    assert set(WINGS) <= set(table) and len(WINGS) == 7
