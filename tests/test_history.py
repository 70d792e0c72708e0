"""The repository teaches the method, not the story of its making.

Every tracked text file (``git ls-files`` from the repository root) is scanned for three kinds of
development history:

* a numbered session: the word "session" or "sessions" followed by a number, after a space or a hyphen
  (any case; :data:`SESSION`);
* an absolute path of a build machine (the roots in :data:`MACHINE_PATH`): the book runs from any
  checkout, so a reader's instructions name paths relative to the repository;
* a commit hash in prose: a word of 7–40 hexadecimal characters with at least one digit and one
  letter, in Markdown files, Markdown cells of notebooks and comments/docstrings of code.

A line that carries the marker ``history-test: allowed`` is skipped (the one legitimate use: a person
recording demonstrations in one sitting). Every violation is reported as ``path:line: rule: text``.
"""

from __future__ import annotations

import ast
import io
import json
import re
import subprocess
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MARKER = "history-test: allowed"

SESSION = re.compile(r"\bsessions?[ \-]\d", re.IGNORECASE)
MACHINE_PATH = re.compile(r"(?<![\w.])/(?:work|root|home)/|/tmp/selfevo")
# The self-test's examples are assembled from pieces so that this file itself reads clean to a grep.
S, W = "sess" + "ion", "/wo" + "rk/"
HEX_WORD = re.compile(r"(?<![\w\-])[0-9a-fA-F]{7,40}(?![\w\-])")

# Binary artefacts and data tables: not text a reader reads as prose.
BINARY_SUFFIXES = {".npz", ".pt", ".png", ".gz", ".jpg", ".jpeg", ".gif", ".pdf", ".zip", ".pkl", ".csv"}
# Text files whose hashes (and command lines) are records, not prose: each is listed with its reason.
THIS_FILE = "tests/test_history.py"  # the rules' own examples and their self-test
PROVENANCE_RECORDS = {
    # sha256 of every shipped file and the exact command that produced it (`verify-data` reads it)
    "data/MANIFEST",
    # pinned wheels: `pip install --no-deps -r requirements.lock` checks the versions named there
    "requirements.lock",
}


def _is_provenance(path: str) -> bool:
    """Shipped results and run logs under data/ (JSON) record the command and git revision that produced
    them; they are read by code, not by a reader, and rewriting them would falsify them."""
    return path in PROVENANCE_RECORDS or (path.startswith("data/") and path.endswith(".json"))


def tracked_text_files() -> list[str]:
    """Paths (relative to the repository root) of every tracked file that is text, not a data artefact."""
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, check=True, capture_output=True).stdout
    paths = []
    for path in out.decode().split("\0"):
        if not path or Path(path).suffix.lower() in BINARY_SUFFIXES:
            continue
        full = ROOT / path
        if not full.is_file():
            continue
        if b"\0" in full.read_bytes()[:8192]:
            continue
        paths.append(path)
    return paths


def _is_hex_hash(word: str) -> bool:
    return any(c.isdigit() for c in word) and any(c.isalpha() for c in word)


def _python_prose_lines(text: str) -> dict[int, str]:
    """Line number → the comment and docstring text on that line of a Python source."""
    prose: dict[int, list[str]] = {}
    try:
        for tok in tokenize.generate_tokens(io.StringIO(text).readline):
            if tok.type == tokenize.COMMENT:
                prose.setdefault(tok.start[0], []).append(tok.string)
    except (tokenize.TokenError, SyntaxError):
        pass
    try:
        tree = ast.parse(text)
    except SyntaxError:
        tree = None
    if tree is not None:
        for node in ast.walk(tree):
            if (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
                    and isinstance(node.value.value, str)):
                lines = text.splitlines()
                for n in range(node.lineno, (node.end_lineno or node.lineno) + 1):
                    prose.setdefault(n, []).append(lines[n - 1])
    return {n: " ".join(parts) for n, parts in prose.items()}


def _comment_lines(text: str) -> dict[int, str]:
    """Line number → the part after ``#`` (shell, YAML, TOML, Makefile, notebook code)."""
    return {n: line.split("#", 1)[1] for n, line in enumerate(text.splitlines(), 1) if "#" in line}


def _notebook_prose_lines(text: str) -> dict[int, str]:
    """Line number of the raw .ipynb → its Markdown-cell text or code-cell comment."""
    raw = text.splitlines()
    prose: dict[int, str] = {}
    cursor = 0
    for cell in json.loads(text).get("cells", []):
        source = cell.get("source", [])
        source = source.splitlines(keepends=True) if isinstance(source, str) else source
        for line in source:
            encoded = json.dumps(line, ensure_ascii=False)[1:-1]
            for n in range(cursor, len(raw)):
                if encoded in raw[n]:
                    cursor = n
                    break
            if cell.get("cell_type") == "markdown":
                prose[cursor + 1] = line
            elif "#" in line:
                prose[cursor + 1] = line.split("#", 1)[1]
    return prose


def prose_lines(path: str, text: str) -> dict[int, str]:
    """Line number → the prose on that line, where the commit-hash rule applies."""
    suffix = Path(path).suffix.lower()
    if suffix == ".md":
        return dict(enumerate(text.splitlines(), 1))
    if suffix == ".py":
        return _python_prose_lines(text)
    if suffix == ".ipynb":
        return _notebook_prose_lines(text)
    if suffix == ".json":
        return {}
    return _comment_lines(text)


def violations(path: str, text: str) -> list[str]:
    """Every history violation in one file, as ``path:line: rule: text``."""
    found = []
    lines = text.splitlines()
    provenance = _is_provenance(path)
    for n, line in enumerate(lines, 1):
        if MARKER in line:
            continue
        if SESSION.search(line):
            found.append((n, f"{path}:{n}: numbered session: {line.strip()[:160]}"))
        if not provenance and MACHINE_PATH.search(line):
            found.append((n, f"{path}:{n}: machine path: {line.strip()[:160]}"))
    if not provenance:
        for n, prose in sorted(prose_lines(path, text).items()):
            if n <= len(lines) and MARKER in lines[n - 1]:
                continue
            hashes = [w for w in HEX_WORD.findall(prose) if _is_hex_hash(w)]
            if hashes:
                found.append((n, f"{path}:{n}: commit hash {', '.join(hashes)}: {lines[n - 1].strip()[:160]}"))
    return [message for _, message in sorted(found, key=lambda item: item[0])]


def test_rules_catch_history() -> None:
    """Each rule fires on an example and keeps quiet on its near miss."""
    md = f"Trained in {S} 8.\nsee `git show 21012c0`\nCKPT={W}ckpt\nfive {S}s of 30 min\n"
    assert [v.split(": ")[1].split(" ")[0] for v in violations("x.md", md)] == ["numbered", "commit", "machine"]
    assert violations("x.md", f"a {S}-5 block\n")
    assert violations("x.md", f"{S.title()}s 1–2 had one row\n")
    assert not violations("x.md", f"a recording {S} 3 " + MARKER + "\n")
    assert not violations("x.md", "a decade of deadbeef and 1234567 steps\n")  # no letter+digit mix
    code = 'x = "3f2a9c1"  # plain value\n"""Docstring naming 3f2a9c1."""\n'
    assert violations("m.py", code) == ['m.py:2: commit hash 3f2a9c1: """Docstring naming 3f2a9c1."""']
    assert not violations("data/results/eval_rl.json", '{"command": "--merge ' + W + 'x", "rev": "3f2a9c1"}\n')
    assert violations("data/results/eval_rl.json", '{"note": "' + S + ' 8"}\n')


def test_no_development_history_in_tracked_text() -> None:
    found = []
    for path in tracked_text_files():
        if path == THIS_FILE:
            continue
        try:
            text = (ROOT / path).read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        found.extend(violations(path, text))
    if found:
        pytest.fail(f"{len(found)} history line(s) in tracked text:\n" + "\n".join(found), pytrace=False)
