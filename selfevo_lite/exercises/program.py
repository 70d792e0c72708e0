"""What the grader process runs of a submission: the graded object's definition and what it needs.

For an exercise checked in a notebook as ``check("ch01.reward_terms", reward_terms)``, :func:`graded_program`
returns the top-level statements of the code cells before that call which the expression
``reward_terms`` needs, followed by ``__graded__ = reward_terms``. "Needs" follows names: the statement
that last binds a needed name before the check (``def``, ``class``, an assignment, an import, a ``for``
or ``with`` target), the statements that may change a needed object (``refs["f"] = …``,
``refs.update(…)``, any expression statement that reads it, such as ``exec(src, ns)``), and, recursively, the global names those statements read (found with
:mod:`symtable`, so a function's local variables are not mistaken for globals). Everything else of the
notebook — plots, training runs, monkeypatching cells, other exercises — is left out.

IPython syntax (``%magic``, ``!shell``) is turned into Python first, as the kernel does; the grader
process defines ``get_ipython()`` as an object whose every method does nothing.
"""

from __future__ import annotations

import ast
import symtable
from dataclasses import dataclass

#: the name the program binds the graded object to
GRADED = "__graded__"


class ProgramError(ValueError):
    """The notebook holds no usable check call for the exercise (message for the student)."""


@dataclass(frozen=True)
class _Statement:
    source: str
    binds: frozenset[str]
    mutates: frozenset[str]
    reads: frozenset[str]
    star_import: bool
    expression: bool


def _python(cell_source: str) -> str:
    """A cell's source as plain Python (IPython's magics and shell escapes transformed)."""
    try:
        from IPython.core.inputtransformer2 import TransformerManager
    except ImportError:  # pragma: no cover - the notebook stack brings IPython
        return cell_source
    return TransformerManager().transform_cell(cell_source)


def _targets(node: ast.AST) -> tuple[set[str], set[str]]:
    """(names bound, names whose object is mutated) by an assignment target."""
    bound, mutated = set(), set()
    if isinstance(node, ast.Name):
        bound.add(node.id)
    elif isinstance(node, (ast.Tuple, ast.List)):
        for elt in node.elts:
            b, m = _targets(elt)
            bound |= b
            mutated |= m
    elif isinstance(node, ast.Starred):
        return _targets(node.value)
    elif isinstance(node, (ast.Attribute, ast.Subscript)):
        base = node.value
        while isinstance(base, (ast.Attribute, ast.Subscript)):
            base = base.value
        if isinstance(base, ast.Name):
            mutated.add(base.id)
    return bound, mutated


def _globals_read(source: str) -> set[str]:
    """Global names a statement reads, its nested functions and classes included."""
    table = symtable.symtable(source, "<cell>", "exec")
    names: set[str] = set()

    def walk(t: symtable.SymbolTable, top: bool) -> None:
        for sym in t.get_symbols():
            if top and sym.is_referenced():
                names.add(sym.get_name())
            elif not top and sym.is_global() and sym.is_referenced():
                names.add(sym.get_name())
        for child in t.get_children():
            walk(child, False)

    walk(table, True)
    return names


def _statement(node: ast.stmt, source: str) -> _Statement:
    text = ast.get_source_segment(source, node, padded=False) or ast.unparse(node)
    bound: set[str] = set()
    mutated: set[str] = set()
    star = False
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        bound.add(node.name)
    elif isinstance(node, (ast.Import, ast.ImportFrom)):
        for alias in node.names:
            if alias.name == "*":
                star = True
            else:
                bound.add(alias.asname or alias.name.split(".")[0])
    elif isinstance(node, ast.Expr) and isinstance(node.value, ast.Call):
        func = node.value.func  # refs.update(...), handlers.append(...): a call on a named object
        if isinstance(func, ast.Attribute):
            _, mutated = _targets(func)
    # anything bound or mutated at the statement's own level (also inside if/for/while/with/try bodies)
    for sub in ast.walk(node):
        if sub is not node and isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)):
            continue
        if isinstance(sub, ast.Assign):
            for t in sub.targets:
                b, m = _targets(t)
                bound |= b
                mutated |= m
        elif isinstance(sub, (ast.AnnAssign, ast.AugAssign)):
            b, m = _targets(sub.target)
            bound |= b
            mutated |= m
            if isinstance(sub, ast.AugAssign):
                mutated |= b
        elif isinstance(sub, (ast.For, ast.AsyncFor)):
            b, m = _targets(sub.target)
            bound |= b
            mutated |= m
        elif isinstance(sub, ast.withitem) and sub.optional_vars is not None:
            bound |= _targets(sub.optional_vars)[0]
        elif isinstance(sub, ast.NamedExpr):
            bound |= _targets(sub.target)[0]
        elif isinstance(sub, ast.Global):
            bound |= set(sub.names)
    try:
        reads = _globals_read(text)
    except SyntaxError:
        reads = set()
    return _Statement(text, frozenset(bound), frozenset(mutated), frozenset(reads), star,
                      isinstance(node, ast.Expr))


def _check_call(node: ast.AST, exercise: str) -> ast.Call | None:
    for sub in ast.walk(node):
        if (isinstance(sub, ast.Call) and len(sub.args) >= 2 and isinstance(sub.args[0], ast.Constant)
                and sub.args[0].value == exercise
                and (isinstance(sub.func, ast.Name) and sub.func.id == "check"
                     or isinstance(sub.func, ast.Attribute) and sub.func.attr == "check")):
            return sub
    return None


def calls_check(cell_source: str, exercise: str) -> bool:
    """Whether a top-level statement of this code cell calls ``check`` on ``exercise`` (a mention in a
    comment or a docstring does not count), by the rule :func:`graded_program` follows."""
    try:
        tree = ast.parse(_python(cell_source))
    except SyntaxError:
        return False
    return any(_check_call(node, exercise) is not None for node in tree.body)


def graded_program(cell_sources: list[str], exercise: str) -> str:
    """The program that defines the object checked on ``exercise`` in these code cells (in order) and
    binds it to :data:`GRADED`; :class:`ProgramError` if no cell checks it."""
    statements: list[_Statement] = []
    for src in cell_sources:
        code = _python(src)
        try:
            tree = ast.parse(code)
        except SyntaxError:
            continue  # a cell that does not parse defines nothing (and the kernel could not run it either)
        for node in tree.body:
            call = _check_call(node, exercise)
            if call is None:
                statements.append(_statement(node, code))
                continue
            expr = ast.get_source_segment(code, call.args[1]) or ast.unparse(call.args[1])
            return _slice(statements, expr)
    raise ProgramError(f'no top-level code cell calls check("{exercise}", …) with the object to grade')


def _slice(statements: list[_Statement], expr: str) -> str:
    needed = set(_globals_read(f"{GRADED} = ({expr})")) - {GRADED}
    keep: list[str] = []
    for st in reversed(statements):
        if st.star_import or st.binds & needed or st.mutates & needed or (st.expression and st.reads & needed):
            keep.append(st.source)
            needed = (needed - (st.binds - st.mutates)) | st.reads
    return "\n".join(reversed(keep)) + f"\n{GRADED} = ({expr})\n"
