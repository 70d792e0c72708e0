"""The process that runs a submission's graded code for the grader (``python -I -S``, a fresh interpreter).

:mod:`selfevo_lite.exercises.isolated` starts it, sends it the program of one exercise
(:func:`selfevo_lite.exercises.program.graded_program`) and then, one case at a time, the inputs to
call the graded object with; this process answers with what the object returned, encoded as plain data
(:func:`encode`). It never sees a reference answer or a verdict, and nothing it does reaches the
grader process but those answers.

Before the program runs, every reference the exercise forbids is disabled here *wherever it can be
reached*: a Python function's code object is replaced, so an alias, a container, a closure or a
default argument holding it calls the stub too; builtin functions and classes are replaced in every
loaded module. An audit hook (which cannot be removed) then refuses to open the source or bytecode
files of the modules that hold those references and anything under ``chapters/`` (the instructor
solutions and the chapter sources with their solution cells), and refuses to import ``chapters``:
reading, reloading or importing a reference counts as not implemented.

Frames on the pipe: a 4-byte big-endian length, then a pickle. Parent → here: trusted pickles.
Here → parent: pickles of plain data only (tuples, lists, dicts, str, bytes, numbers), which the
parent loads with an unpickler that refuses every class.
"""

from __future__ import annotations

import builtins
import dataclasses
import importlib
import io
import os
import pickle
import struct
import sys
import traceback
import types
from pathlib import Path
from typing import Any

#: the file name the submission's program is compiled under (tracebacks name its lines)
SUBMISSION_FILE = "<submission>"


class ShortcutError(Exception):
    """The graded code called a reference the exercise forbids."""


# ------------------------------------------------------------------------------------------ framing
def read_frame(stream) -> bytes | None:
    head = stream.read(4)
    if len(head) < 4:
        return None
    (n,) = struct.unpack(">I", head)
    data = stream.read(n)
    return data if len(data) == n else None


def write_frame(stream, data: bytes) -> None:
    stream.write(struct.pack(">I", len(data)) + data)
    stream.flush()


# ------------------------------------------------------------------------------------------- codec
def encode(value: Any, symbols: list | None = None, depth: int = 0) -> tuple:
    """``value`` as tagged plain data. CasADi expressions become a serialised function of ``symbols``
    (the symbolic arguments the graded function was called with), so the grader can rebuild them in
    its own symbols. Unknown objects become ``("opaque", type name, repr)``."""
    if depth > 50:
        return ("opaque", type(value).__name__, "nested too deeply")
    if value is None or isinstance(value, (bool, int, float, complex, str, bytes)):
        return ("prim", value)
    np = sys.modules.get("numpy")
    if np is not None:
        if isinstance(value, np.ndarray) and value.dtype.kind in "biufc":
            return ("nd", value.dtype.str, value.shape, value.tobytes())
        if isinstance(value, np.generic) and value.dtype.kind in "biufc":
            return ("np", value.dtype.str, value.tobytes())
    torch = sys.modules.get("torch")
    if torch is not None and isinstance(value, torch.Tensor):
        try:
            arr = value.detach().cpu().numpy()
        except (TypeError, RuntimeError):
            arr = value.detach().cpu().double().numpy()
        return ("torch", encode(arr))
    ca = sys.modules.get("casadi")
    if ca is not None and isinstance(value, (ca.SX, ca.MX, ca.DM)):
        if isinstance(value, ca.DM):
            return ("nd", "<f8", value.shape, np.asarray(value, dtype=float).tobytes())
        try:
            fn = ca.Function("graded", list(symbols or []), [value])
            return ("casadi", fn.serialize())
        except Exception as exc:  # an expression of symbols the grader did not hand in
            return ("opaque", type(value).__name__, f"a CasADi expression the grader cannot rebuild ({exc})")
    if isinstance(value, (list, tuple, set, frozenset)):
        tag = {list: "list", tuple: "tuple", set: "set", frozenset: "set"}.get(type(value), "list")
        return (tag, [encode(v, symbols, depth + 1) for v in value])
    if isinstance(value, dict):
        return ("dict", [(encode(k, symbols, depth + 1), encode(v, symbols, depth + 1)) for k, v in value.items()])
    if dataclasses.is_dataclass(value) and not isinstance(value, type) and type(value).__module__.startswith("selfevo_lite."):
        cls = type(value)
        return ("dataclass", cls.__module__, cls.__qualname__,
                [(f.name, encode(getattr(value, f.name), symbols, depth + 1)) for f in dataclasses.fields(value)])
    try:
        text = repr(value)[:200]
    except Exception:
        text = "?"
    return ("opaque", type(value).__name__, text)


# ------------------------------------------------------------------------------------------- guards
def _raiser_code(message: str) -> types.CodeType:
    ns: dict = {}
    exec(compile(f"def stub(*args, **kwargs):\n    raise __import__({__name__!r}, fromlist=['x']).ShortcutError({message!r})\n",
                 "<forbidden>", "exec"), ns)
    return ns["stub"].__code__


def _stub_function(message: str):
    def stub(*args, **kwargs):
        raise ShortcutError(message)
    return stub


def disable(specs: list[str], exercise: str) -> list[Path]:
    """Disable each ``"module:attribute"`` of ``specs`` everywhere in this process; the source files of
    their modules (which :func:`guard` then refuses to open)."""
    files: list[Path] = []
    for spec in specs:
        mod_name, attr = spec.split(":")
        try:
            module = importlib.import_module(mod_name)
            original = getattr(module, attr)
        except (ImportError, AttributeError):
            continue
        message = (f"implement this yourself: your code uses {mod_name}.{attr}, which {exercise} forbids "
                   "(it is the package's own answer or a library shortcut); write the computation out")
        if getattr(module, "__file__", None):
            files.append(Path(module.__file__).resolve())
        src_file = getattr(getattr(original, "__code__", None), "co_filename", None)
        if src_file and os.path.exists(src_file):
            files.append(Path(src_file).resolve())
        stub: Any
        if isinstance(original, types.FunctionType):
            code = original.__code__
            if not code.co_freevars:
                original.__code__ = _raiser_code(message)  # every alias, container and closure sees it
            stub = original if not code.co_freevars else _stub_function(message)
        elif isinstance(original, type):
            def refuse(self, *args, _m=message, **kwargs):
                raise ShortcutError(_m)
            try:
                original.__init__ = refuse
                original.__new__ = staticmethod(lambda cls, *a, _m=message, **k: (_ for _ in ()).throw(ShortcutError(_m)))
            except TypeError:  # a builtin type: replaced by name below
                pass
            stub = original
        else:  # a builtin function: replace it in every loaded module
            stub = _stub_function(message)
        for name, mod in list(sys.modules.items()):
            namespace = getattr(mod, "__dict__", None)
            if isinstance(namespace, dict):
                for key in [k for k, v in list(namespace.items()) if v is original]:
                    namespace[key] = stub
    return files


def guard(blocked_files: list[Path], chapters_dir: Path | None) -> None:
    """From now on refuse to open ``blocked_files`` (and their bytecode) and anything under
    ``chapters_dir``, and to import ``chapters``."""
    stems = {(p.parent, p.stem) for p in blocked_files}
    chapters = str(chapters_dir.resolve()) + os.sep if chapters_dir else None

    def blocked(path: str) -> bool:
        try:
            p = Path(os.fsdecode(path)).resolve()
        except (TypeError, ValueError, OSError):
            return False
        if chapters and (str(p) + os.sep).startswith(chapters):
            return True
        folder = p.parent.parent if p.parent.name == "__pycache__" else p.parent
        return (folder, p.name.split(".")[0]) in stems

    def hook(event: str, args: tuple) -> None:
        if event == "open" and args and isinstance(args[0], (str, bytes, os.PathLike)) and blocked(args[0]):
            raise PermissionError(f"the grader does not let graded code read {os.fsdecode(args[0])}")
        if event == "import" and args and isinstance(args[0], str) and (
                args[0] == "chapters" or args[0].startswith("chapters.")):
            raise ImportError("the grader does not let graded code import the chapters' solutions")

    sys.addaudithook(hook)


class _NoIPython:
    """``get_ipython()`` in the grader process: every magic does nothing."""

    def __getattr__(self, name):
        return lambda *args, **kwargs: None


def _where(exc: BaseException) -> str:
    frames = traceback.extract_tb(exc.__traceback__)
    mine = [f for f in frames if f.filename == SUBMISSION_FILE] or frames[-1:]
    return f" (line {mine[-1].lineno} of {mine[-1].name})" if mine else ""


def _symbols(args: tuple) -> tuple[tuple, list]:
    """Rebuild the symbolic placeholders the grader sent (``("__casadi_sym__", i, rows, cols)``)."""
    out, syms = [], []
    for a in args:
        if isinstance(a, tuple) and len(a) == 4 and a[0] == "__casadi_sym__":
            import casadi as ca

            s = ca.SX.sym(f"arg{a[1]}", a[2], a[3])
            syms.append(s)
            out.append(s)
        else:
            out.append(a)
    return tuple(out), syms


# --------------------------------------------------------------------------------------------- main
def serve(inp, out) -> None:
    """Load one program and answer calls until the grader closes the pipe."""
    msg = pickle.loads(read_frame(inp))
    files = disable(msg["forbidden"], msg["exercise"])
    guard(files, Path(msg["chapters_dir"]) if msg.get("chapters_dir") else None)
    ns: dict = {"__name__": "__submission__", "__builtins__": builtins, "get_ipython": _NoIPython}
    try:
        exec(compile(msg["program"], SUBMISSION_FILE, "exec"), ns)
        graded = ns["__graded__"]
    except BaseException as exc:  # the program raised before there was anything to grade
        write_frame(out, pickle.dumps(("load_failed", f"{type(exc).__name__}: {exc}{_where(exc)}")))
        return
    write_frame(out, pickle.dumps(("loaded", callable(graded), None if callable(graded) else encode(graded))))
    while True:
        frame = read_frame(inp)
        if frame is None:
            return
        args, kwargs = pickle.loads(frame)
        args, syms = _symbols(args)
        try:
            result = graded(*args, **kwargs)
            reply = ("ok", encode(result, syms))
        except ShortcutError as exc:
            reply = ("shortcut", str(exc))
        except BaseException as exc:  # the student's code raised
            reply = ("raised", type(exc).__name__, str(exc)[:2000], _where(exc))
        try:
            data = pickle.dumps(reply)
        except Exception as exc:  # pragma: no cover - encode returns plain data
            data = pickle.dumps(("raised", type(exc).__name__, "the answer cannot be sent to the grader", ""))
        write_frame(out, data)


def main() -> None:
    inp = os.fdopen(os.dup(0), "rb")
    out = os.fdopen(os.dup(1), "wb")
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.dup2(2, 1)  # what the submission prints goes to stderr, never into the answers
    sys.stdin = io.TextIOWrapper(io.FileIO(0, closefd=False))
    serve(inp, out)


if __name__ == "__main__":
    main()
