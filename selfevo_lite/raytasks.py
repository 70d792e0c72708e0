"""Ray, the way the book's long commands use it: one task per CPU, here or on a cluster, nothing lost.

``sweep`` (training runs) and ``evaluate-all --jobs`` (evaluations) spread their work over
`Ray <https://docs.ray.io>`_ tasks of one CPU each. With no address a local Ray instance starts on this
machine and stops when the command ends; with ``--address auto`` (on a cluster's head node) or
``--address HOST:PORT`` the tasks join a running cluster.

| function | returns |
|---|---|
| :func:`check_address` | nothing; an address Ray would retry for minutes is refused in one line |
| :func:`connect` | the ``ray`` module, initialised (a local instance or the cluster) |
| :func:`map_tasks` | ``fn(item)`` for every item, computed as Ray tasks, in the items' order |

Every task runs with one BLAS thread, headless pygame and the caller's quick mode and data folders
(:data:`TASK_ENV_KEYS`), so a task computes what the same call would compute in-process. The workers of
a local instance run at the priority of the command that started them (Ray's own default is nice 15).
"""

from __future__ import annotations

import os
import socket
from typing import Any, Callable, Sequence

from selfevo_lite.config import UserError

#: environment variables a task inherits from the command that started it
TASK_ENV_KEYS = ("SELFEVO_QUICK", "SELFEVO_DATA", "SELFEVO_CKPT", "PYTHONHASHSEED", "PYTHONPATH")


def check_address(address: str) -> None:
    """Fail fast, with one line, on an address Ray would spend minutes retrying.

    ``auto`` is left to Ray (it fails at once when no instance runs); ``host:port`` must accept a TCP
    connection within 5 s; ``ray://`` needs the ``ray[client]`` extra, which the book does not install.
    """
    if address == "auto":
        return
    if address.startswith("ray://"):
        raise UserError(f"--address {address}: Ray Client addresses need `pip install 'ray[client]'`; "
                        "run the command on the cluster's head node with --address auto instead")
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise UserError(f"--address {address!r}: expected 'auto' or HOST:PORT of a Ray head node (e.g. 10.0.0.5:6379)")
    try:
        with socket.create_connection((host, int(port)), timeout=5.0):
            pass
    except OSError as exc:
        raise UserError(f"--address {address}: no Ray head node answers there ({exc.strerror or exc})") from None


def connect(address: str | None = None, cpus: int | None = None) -> Any:
    """Start a local Ray instance of ``cpus`` CPUs (``address`` None; default all) or join a cluster.

    Returns the ``ray`` module; the caller shuts it down (``ray.shutdown()``) when done.
    """
    import ray  # heavy (about 1 s): only the commands that spread work import it

    env = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "SDL_VIDEODRIVER": "offscreen"}
    env.update({k: os.environ[k] for k in TASK_ENV_KEYS if k in os.environ})
    runtime_env = {"env_vars": env}
    if address is None:
        # Ray starts its workers at nice 15 unless told otherwise, so a run of `sweep` would get a share of
        # the CPU only where nothing else wants it; 0 gives its runs the priority of a plain `train`
        # (set RAY_worker_niceness=15 yourself to keep a sweep in the background)
        os.environ.setdefault("RAY_worker_niceness", "0")
        ray.init(num_cpus=cpus or os.cpu_count(), include_dashboard=False, log_to_driver=False,
                 runtime_env=runtime_env)
        return ray
    check_address(address)
    try:
        ray.init(address=address, include_dashboard=False, log_to_driver=False, runtime_env=runtime_env)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        raise UserError(f"--address {address}: {exc}") from None
    return ray


def map_tasks(fn: Callable[[Any], Any], items: Sequence[Any], address: str | None = None, cpus: int | None = None,
              on_done: Callable[[Any, Any], None] | None = None) -> list[Any]:
    """``[fn(item) for item in items]``, each call a Ray task of one CPU; Ray is shut down on return.

    ``on_done(item, result)`` runs in this process as each task ends (in the order they end), e.g. to
    write its files. A task that raises re-raises here once every other task has ended.
    """
    if not items:
        return []
    ray = connect(address, cpus)
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(fn)
        refs = {task.remote(item): i for i, item in enumerate(items)}
        results: list[Any] = [None] * len(items)
        failure: BaseException | None = None
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            i = refs[done[0]]
            try:
                results[i] = ray.get(done[0])
            except ray.exceptions.RayTaskError as exc:
                failure = failure or exc.as_instanceof_cause()
                continue
            if on_done is not None:
                on_done(items[i], results[i])
        if failure is not None:
            raise failure
        return results
    finally:
        ray.shutdown()
