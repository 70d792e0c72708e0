"""Grade one exercise of a submission out of the student's reach.

The grader process (this one) holds the cases, the references and the verdicts. The submission's code
that the graded object needs (:func:`~selfevo_lite.exercises.program.graded_program`) runs in a fresh
interpreter (:mod:`selfevo_lite.exercises.sandbox`, started ``python -I -S`` in an empty folder, with
the grader's own environment and module path, so files, variables and modules the student's kernel
wrote do not reach it). Each case calls a :class:`RemoteObject` standing for the student's object:
the call's inputs go to the sandbox, the answer comes back as plain data, and the case compares it
here with the grader's own reference. The hidden inputs are drawn afresh per submission
(:func:`~selfevo_lite.exercises.grader.hidden_inputs`).
"""

from __future__ import annotations

import io
import os
import pickle
import subprocess
import sys
import tempfile
from typing import Any

import numpy as np

from selfevo_lite import paths
from selfevo_lite.exercises import grader
from selfevo_lite.exercises.grader import GradeError, ShortcutError, Verdict
from selfevo_lite.exercises.sandbox import read_frame, write_frame

#: how long the sandbox may take to import and define the graded object (s)
LOAD_LIMIT_S = 120.0


class StudentRaised(Exception):
    """The student's code raised in the sandbox: ``str()`` is the message the verdict shows."""


class Opaque:
    """An answer the sandbox could not send as data (an object of the student's own class, say)."""

    def __init__(self, type_name: str, text: str):
        self.type_name, self.text = type_name, text

    def __repr__(self) -> str:
        return f"<{self.type_name} {self.text}>"


class _PlainUnpickler(pickle.Unpickler):
    """Loads plain data only: no class, no function, so an answer cannot run code in the grader."""

    def find_class(self, module, name):
        raise pickle.UnpicklingError(f"the sandbox sent a {module}.{name}; only plain data is accepted")


def decode(tagged: Any, symbolic_args: tuple = ()) -> Any:
    """The value :func:`selfevo_lite.exercises.sandbox.encode` encoded."""
    tag = tagged[0]
    if tag == "prim":
        return tagged[1]
    if tag == "nd":
        _, dtype, shape, data = tagged
        return np.frombuffer(data, dtype=np.dtype(dtype)).reshape(shape).copy()
    if tag == "np":
        return np.frombuffer(tagged[2], dtype=np.dtype(tagged[1]))[0]
    if tag == "torch":
        import torch

        return torch.from_numpy(np.ascontiguousarray(decode(tagged[1])))
    if tag == "casadi":
        import casadi as ca

        return ca.Function.deserialize(tagged[1])(*symbolic_args)
    if tag in ("list", "tuple", "set"):
        items = [decode(v, symbolic_args) for v in tagged[1]]
        return {"list": list, "tuple": tuple, "set": set}[tag](items)
    if tag == "dict":
        return {decode(k, symbolic_args): decode(v, symbolic_args) for k, v in tagged[1]}
    if tag == "dataclass":
        _, module, qualname, fields = tagged
        import importlib

        cls: Any = importlib.import_module(module) if module.startswith("selfevo_lite.") else None
        for part in qualname.split("."):
            cls = getattr(cls, part, None)
        if isinstance(cls, type):
            try:
                return cls(**{k: decode(v, symbolic_args) for k, v in fields})
            except Exception as exc:
                return Opaque(qualname, f"(not rebuilt: {exc})")
        return Opaque(qualname, "")
    return Opaque(str(tagged[1]), str(tagged[2]) if len(tagged) > 2 else "")


class _ArgumentPickler(pickle.Pickler):
    """Pickles the inputs of a call; an object carrying ``_grader_recipe = (factory, args)`` (a prepared
    planner, say) is rebuilt in the sandbox by calling the factory there."""

    def reducer_override(self, obj):
        recipe = getattr(obj, "_grader_recipe", None) if not isinstance(obj, type) else None
        if recipe is not None:
            return recipe
        return NotImplemented


class Sandbox:
    """One sandbox process holding one exercise's program; restarted after a case ran out of time."""

    def __init__(self, program: str, exercise: str, forbidden: tuple[str, ...]):
        self.program, self.exercise, self.forbidden = program, exercise, forbidden
        self.proc: subprocess.Popen | None = None
        self.callable = True
        self.value: Any = None
        self._tmp: tempfile.TemporaryDirectory | None = None

    # ---------------------------------------------------------------------------------- process
    def _env(self) -> dict[str, str]:
        keep = ("PATH", "HOME", "LANG", "LC_ALL", "TMPDIR", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
        env = {k: os.environ[k] for k in keep if k in os.environ}
        env.update({"SELFEVO_QUICK": "1", "MPLBACKEND": "Agg", "SDL_VIDEODRIVER": "offscreen",
                    "PYTHONHASHSEED": "0", "OMP_NUM_THREADS": env.get("OMP_NUM_THREADS", "1")})
        return env

    def start(self) -> None:
        self._tmp = tempfile.TemporaryDirectory(prefix="selfevo_sandbox_")
        path = [str(paths.ROOT)] + [p for p in sys.path if p and os.path.isabs(p) and p != str(paths.ROOT)]
        boot = (f"import sys; sys.path[:] = {path!r}; "
                "from selfevo_lite.exercises.sandbox import main; main()")
        self.proc = subprocess.Popen([sys.executable, "-I", "-S", "-c", boot], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, cwd=self._tmp.name,
                                     env=self._env(), start_new_session=True)
        chapters = paths.ROOT / "chapters"
        self._send(pickle.dumps({"program": self.program, "exercise": self.exercise,
                                 "forbidden": list(self.forbidden),
                                 "chapters_dir": str(chapters) if chapters.is_dir() else None}))
        reply = self._receive()
        if reply[0] == "load_failed":
            raise StudentRaised(f"your notebook's code that this exercise needs raised {reply[1]} when the "
                                "grader ran it on its own (define the graded object, and what it uses, at the "
                                "top level of the notebook's cells)")
        _, self.callable, value = reply
        self.value = None if self.callable else decode(value)

    def stop(self) -> None:
        if self.proc is not None:
            try:
                self.proc.kill()
                self.proc.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):  # pragma: no cover
                pass
            for stream in (self.proc.stdin, self.proc.stdout):
                try:
                    stream.close()
                except OSError:  # pragma: no cover
                    pass
            self.proc = None
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def _send(self, data: bytes) -> None:
        try:
            write_frame(self.proc.stdin, data)
        except (BrokenPipeError, OSError):
            raise StudentRaised("the grader's process for your code stopped (did it exit or crash?)") from None

    def _receive(self) -> tuple:
        data = read_frame(self.proc.stdout)
        if data is None:
            raise StudentRaised("the grader's process for your code stopped (did it call exit(), or crash?)")
        try:
            return _PlainUnpickler(io.BytesIO(data)).load()
        except Exception as exc:
            raise StudentRaised(f"the answer could not be read ({exc})") from None

    # ------------------------------------------------------------------------------------- calls
    def call(self, args: tuple, kwargs: dict) -> Any:
        if self.proc is None:
            self.start()
        symbolic, sent = [], []
        ca = sys.modules.get("casadi")
        for i, a in enumerate(args):
            if ca is not None and isinstance(a, (ca.SX, ca.MX)):
                symbolic.append(a)
                sent.append(("__casadi_sym__", i, int(a.shape[0]), int(a.shape[1])))
            else:
                sent.append(a)
        buf = io.BytesIO()
        try:
            _ArgumentPickler(buf).dump((tuple(sent), kwargs))
        except Exception as exc:
            raise GradeError(f"internal: the grader cannot send this case's inputs ({exc})") from None
        try:
            self._send(buf.getvalue())
            reply = self._receive()
        except BaseException:  # a time limit (or Ctrl-C) while the sandbox computes: start afresh next time
            self.stop()
            raise
        if reply[0] == "ok":
            return decode(reply[1], tuple(symbolic))
        if reply[0] == "shortcut":
            raise ShortcutError(reply[1])
        raise StudentRaised(f"your code raised {reply[1]}: {reply[2]}{reply[3]}")


class RemoteObject:
    """Stands for the student's graded function in the grader process: calling it runs the student's
    code in the :class:`Sandbox`."""

    def __init__(self, sandbox: Sandbox):
        self._sandbox = sandbox

    def __call__(self, *args, **kwargs):
        return self._sandbox.call(args, kwargs)

    def __repr__(self) -> str:
        return f"<the graded object of {self._sandbox.exercise}>"


def grade_exercise(name: str, program: str, seed: int) -> Verdict:
    """The verdict on exercise ``name`` of the submission whose graded code is ``program``, on the
    hidden inputs of ``seed``."""
    entry = grader._entry(name)
    sandbox = Sandbox(program, name, entry.forbidden)
    try:
        try:
            sandbox.start()
        except StudentRaised as exc:
            with grader.hidden_inputs(seed, name):
                cases = entry.cases()
            return Verdict(name, 0.0, sum(c.points for c in cases),
                           [(c.name, False, str(exc)) for c in cases], [c.points for c in cases])
        graded = RemoteObject(sandbox) if sandbox.callable else sandbox.value
        with grader.hidden_inputs(seed, name):
            return grader.run_cases(name, graded, entry.cases())
    finally:
        sandbox.stop()
