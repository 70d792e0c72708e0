"""``data/MANIFEST``: one line per shipped file with its sha256, size and the command that made it.

Line format (whitespace separated, the command is the rest of the line)::

    <sha256>  <path relative to data/>  <size_bytes>  <command ...>

:func:`record` (re)writes the line of one file; :func:`verify` checks every listed file and returns
the problems; :func:`sha256_of` hashes a file; :func:`provenance` gives the git revision and library
versions to store beside a result.

The shipped files are written only on purpose: a command whose output lies in ``data/`` (:data:`paths.SHIPPED`)
refuses to start without ``--force`` (:func:`refuse_unforced`, :data:`FORCE_HELP`) and says where to write instead.
Files are written whole or not at all (:func:`atomic_path`, :func:`write_atomic`): a command stopped
half-way (Ctrl-C) leaves the previous file, never a truncated one.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import platform
import subprocess
import sys
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import Iterator

from selfevo_lite import paths
from selfevo_lite.config import UserError


#: the help line of every command's ``--force``
FORCE_HELP = "write into data/ (the book's shipped files, listed in data/MANIFEST), replacing what is there"


def _shown(path: Path) -> str:
    """``path`` relative to the working directory when it lies under it (as the user typed it), else absolute."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def refuse_unforced(path: str | Path, force: bool, option: str, elsewhere: str) -> None:
    """Raise :class:`UserError` when ``path`` (a file or folder a command is about to write) lies in ``data/``
    (:data:`paths.SHIPPED`; a copy that ``SELFEVO_DATA`` points at is not shipped) and ``force`` is False.

    ``option`` names the argument that chose the path (``--out``, or ``output`` for a fixed one) and
    ``elsewhere`` says where to write instead (e.g. ``--out runs_local/eval_rule.json``).
    """
    if force or not Path(path).resolve().is_relative_to(paths.SHIPPED):
        return
    raise UserError(f"{option} {_shown(Path(path))}: lies in data/, the book's shipped files (listed in "
                    f"data/MANIFEST); write elsewhere ({elsewhere}) or pass --force to replace them")


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a path of the same name in a temporary folder beside ``path`` to write to (the same name, as
    some formats store it: torch's archives do); when the block ends normally the file replaces ``path``,
    when it raises (Ctrl-C included) it is removed, so ``path`` is whole or unchanged."""
    path = Path(path)
    folder = path.parent / f".{path.name}.{os.getpid()}.tmp"
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / path.name
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
        folder.rmdir()


def write_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through :func:`atomic_path`: the file is whole or unchanged."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def sha256_of(path: str | Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read(manifest: Path | None = None) -> dict[str, dict]:
    """Parse the manifest into ``{relpath: {"sha256", "size", "command"}}``."""
    manifest = manifest or paths.MANIFEST
    out: dict[str, dict] = {}
    if not manifest.exists():
        return out
    for n, line in enumerate(manifest.read_text().splitlines(), 1):
        if not line.strip() or line.startswith("#"):
            continue
        parts = line.split(None, 3)
        if len(parts) < 3 or len(parts[0]) != 64 or not parts[2].isdigit():
            raise UserError(f"{manifest}:{n}: expected '<sha256> <path> <size> <command>', got {line!r}")
        out[parts[1]] = {"sha256": parts[0], "size": int(parts[2]),
                         "command": parts[3] if len(parts) > 3 else ""}
    return out


def render(entries: dict[str, dict]) -> str:
    """The manifest's text for ``{relpath: {"sha256", "size", "command"}}`` (header, sorted lines)."""
    lines = ["# sha256  path(relative to data/)  size_bytes  producing command"]
    lines += [f"{e['sha256']}  {k}  {e['size']}  {e['command']}" for k, e in sorted(entries.items())]
    return "\n".join(lines) + "\n"


def record(path: str | Path, command: str, manifest: Path | None = None) -> str:
    """Add or replace the manifest line of ``path`` (a file under data/); returns its sha256."""
    manifest = manifest or paths.MANIFEST
    path = Path(path).resolve()
    rel = path.relative_to(manifest.parent.resolve()).as_posix()
    digest = sha256_of(path)
    manifest.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(manifest, os.O_RDWR | os.O_CREAT, 0o644)
    try:  # an exclusive lock: evaluations running in parallel must not drop each other's lines
        fcntl.flock(fd, fcntl.LOCK_EX)
        entries = read(manifest)
        entries[rel] = {"sha256": digest, "size": path.stat().st_size, "command": " ".join(command.split())}
        data = render(entries).encode()
        os.ftruncate(fd, 0)
        os.pwrite(fd, data, 0)
    finally:
        os.close(fd)
    return digest


def record_if_shipped(path: str | Path, command: str) -> bool:
    """:func:`record` ``path`` when it lies under data/ (a shipped file); files written elsewhere (tests,
    scratch folders) are not listed. True when a line was written."""
    if Path(path).resolve().is_relative_to(paths.DATA):
        record(path, command)
        return True
    return False


def land(path: str | Path, data: bytes, command: str) -> None:
    """Write ``data`` (a file computed elsewhere, e.g. by a Ray task) to ``path`` unless it already holds
    exactly those bytes, and list it in data/MANIFEST with ``command`` when it lies under data/."""
    path = Path(path)
    if not path.exists() or path.read_bytes() != data:
        write_atomic(path, data)
    record_if_shipped(path, command)


def verify(manifest: Path | None = None) -> list[str]:
    """Problems with the shipped files: missing, wrong hash, or present but not listed."""
    manifest = manifest or paths.MANIFEST
    root = manifest.parent
    entries = read(manifest)
    problems = []
    for rel, e in entries.items():
        p = root / rel
        if not p.exists():
            problems.append(f"{rel}: listed in {manifest} but missing")
        elif sha256_of(p) != e["sha256"]:
            problems.append(f"{rel}: sha256 differs from {manifest}")
    for p in root.rglob("*"):
        if p.is_file() and p.name != "MANIFEST" and not p.name.endswith(".md"):
            rel = p.relative_to(root).as_posix()
            if rel not in entries:
                problems.append(f"{rel}: not listed in {manifest}")
    return problems


def git_revision() -> str:
    """The repository's HEAD commit (with ``-dirty`` when tracked code differs from it), or 'unknown'.

    Changes under ``data/`` do not count: they are the outputs being produced (a training run rewrites its
    shipped files at every checkpoint), and the revision names the code that produced them.
    """
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=paths.ROOT, capture_output=True,
                             text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)data"], cwd=paths.ROOT,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return (rev or "unknown") + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def provenance(command: str, seed: int | None = None, **extra) -> dict:
    """What to store beside a result: command, seed, git revision, Python and library versions."""
    versions = {}
    for pkg in ("torch", "numpy", "casadi", "highway-env", "gymnasium", "stable-baselines3", "matplotlib"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    out = {"command": command, "seed": seed, "git_revision": git_revision(),
           "python": sys.version.split()[0], "platform": platform.platform(), "versions": versions}
    out.update(extra)
    return out


def read_json(path: str | Path, what: str, keys: tuple[str, ...] = (),
              expected: str = "regenerate it with the command data/MANIFEST lists for it") -> dict:
    """The JSON object in ``path``, a file of kind ``what`` (e.g. "evaluation JSON") that has every key in
    ``keys``; a missing, damaged or unreadable file raises UserError naming it, what was expected and, for an
    unreadable one, ``expected`` (where a good copy comes from)."""
    try:
        obj = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UserError(f"{path}: unreadable {what} ({exc}); expected a JSON object ({expected})") from None
    if not isinstance(obj, dict):
        raise UserError(f"{path}: not a valid {what}: expected a JSON object, got {type(obj).__name__}")
    missing = [k for k in keys if k not in obj]
    if missing:
        raise UserError(f"{path}: not a valid {what}: it lacks {', '.join(missing)} (expected {', '.join(keys)})")
    return obj


def dump_json(obj, path: str | Path) -> None:
    """Write ``obj`` as indented JSON (sorted keys) with a trailing newline (whole or not at all)."""
    write_atomic(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())
