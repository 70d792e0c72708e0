"""A config dataclass as command-line options: one option per field, its help the field's own docstring.

``train --learning-rate 1e-4 --batch-size 128 --rho.static_detour false`` sets the fields of
:class:`~selfevo_lite.train_config.TrainConfig` and of :class:`~selfevo_lite.rho.RHOConfig` directly, and
``train --help`` lists every field with its unit and default, as the config's source documents it: a
field's docstring (the string literal under it) or its row in the class docstring's ``| field | ... |``
table. Values are read as YAML, as ``--set KEY=VALUE`` reads them (``null``, ``[64, 64]``, ``auto``), and a
numeric field's ``1e-4`` as a number; the dataclass's own ``__post_init__`` checks them.

| function | returns |
|---|---|
| :func:`field_docs` | {field: its documentation} of a dataclass |
| :func:`add_field_options` | adds one option per field to a parser (an argument group); the dests it used |
| :func:`field_values` | {field: value} of the options that were given |
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import re
import textwrap
from typing import Any

import yaml



def field_docs(cls: type) -> dict[str, str]:
    """{field name: documentation} of dataclass ``cls``: the docstring under each field in its source, else
    its row in the class docstring's markdown table whose header starts ``| field |`` (its ``meaning``
    cell, and its ``unit`` in brackets where the table has one)."""
    out: dict[str, str] = {}
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):
        tree = None
    if tree is not None:
        body = tree.body[0].body
        for node, nxt in zip(body, body[1:]):
            if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(nxt, ast.Expr)
                    and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
                out[node.target.id] = " ".join(nxt.value.value.split())
    names, header = {f.name for f in dataclasses.fields(cls)}, None
    for line in (cls.__doc__ or "").splitlines():
        parts = line.strip().strip("|").split("|")
        if header and len(parts) > len(header):  # a '|' inside the last cell (|δ_f|, ||u||²)
            parts = parts[:len(header) - 1] + ["|".join(parts[len(header) - 1:])]
        cells = [c.strip() for c in parts]
        if cells and cells[0] == "field":
            header = cells
        elif header and len(cells) == len(header) and cells[0] in names and cells[0] not in out:
            row = dict(zip(header, cells))
            text = row.get("meaning") or row.get("what") or cells[-1]
            unit = row.get("unit", "")
            out[cells[0]] = f"{text} [{unit}]" if unit and unit != "–" else text
    return out


def _yaml_value(text: str) -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise argparse.ArgumentTypeError(f"{text!r} is not valid YAML ({' '.join(str(exc).split())})") from None


def _reader(default: Any):
    """The value reader of a field whose default is ``default``: YAML, and for a numeric field a number
    YAML 1.1 reads as a string (``1e-4``) as that number."""
    numeric = isinstance(default, (int, float)) and not isinstance(default, bool)

    def read(text: str) -> Any:
        value = _yaml_value(text)
        if numeric and isinstance(value, str):
            try:
                value = float(value)
            except ValueError:
                return value  # the dataclass names what it expected
            if isinstance(default, int) and value.is_integer():
                value = int(value)
        return value

    read.__name__ = "value"  # argparse names the type in its messages
    return read


def add_field_options(parser: argparse.ArgumentParser, cls: type, *, prefix: str = "--", dest_prefix: str,
                      skip: tuple[str, ...] = (), title: str | None = None) -> dict[str, str]:
    """Add one option per field of dataclass ``cls`` (but ``skip``) to ``parser``, in an argument group
    ``title``: ``--learning-rate`` for ``learning_rate`` with the default prefix, ``--rho.static_detour``
    with ``prefix="--rho."`` (the field's own spelling after a dotted prefix). Each option's value is read as
    YAML and defaults to "not given"; its help is the field's documentation and default. Returns
    {dest: field name} for :func:`field_values`."""
    group = parser.add_argument_group(title or f"{cls.__name__} fields", "values read as YAML; "
                                      "each one overrides that field of the config")
    docs, dests = field_docs(cls), {}
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        flag = prefix + (f.name if prefix.endswith(".") else f.name.replace("_", "-"))
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        dest = f"{dest_prefix}{f.name}"
        help_text = re.sub(r"%", "%%", f"{docs.get(f.name, '')} (default: {default!r})".strip())
        group.add_argument(flag, dest=dest, type=_reader(default), default=argparse.SUPPRESS, metavar="VALUE",
                           help=help_text)
        dests[dest] = f.name
    return dests


def field_values(ns: argparse.Namespace, dests: dict[str, str]) -> dict[str, Any]:
    """{field: value} of the options of :func:`add_field_options` given on the command line."""
    return {field: getattr(ns, dest) for dest, field in dests.items() if hasattr(ns, dest)}
