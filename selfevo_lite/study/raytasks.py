"""Ray, the way the book's long commands use it: one task per CPU, here or on a cluster, nothing lost.

``sweep`` (training runs) and ``evaluate-all --jobs`` (evaluations) spread their work over
`Ray <https://docs.ray.io>`_ tasks of one CPU each. With no address a local Ray instance starts on this
machine and stops when the command ends; with ``--address auto`` (on a cluster's head node) or
``--address HOST:PORT`` the tasks join a running cluster.

| function | returns |
|---|---|
| :func:`check_address` | nothing; an address Ray would retry for minutes is refused in one line |
| :func:`connect` | the ``ray`` module, initialised (a local instance or the cluster) |
| :func:`shutdown` | nothing; Ray disconnected, a local instance's processes stopped and reaped |
| :func:`map_tasks` | ``fn(item)`` for every item, computed as Ray tasks, in the items' order |

Every task runs with one BLAS thread, headless pygame and the caller's quick mode and data folders
(:data:`TASK_ENV_KEYS`), so a task computes what the same call would compute in-process. The workers of
a local instance run at the priority of the command that started them (Ray's own default is nice 15).

A local instance is given time to start on a busy machine: Ray waits a fixed 30 s for its node to
register, so a start that times out is cleaned up (every process it spawned stopped and reaped, the
raylet's agents, which outlive it, included) and tried once more (:data:`START_TRIES`); a second failure
is one line, :class:`RayStartError`, quoting what Ray said.
Workers get :data:`WORKER_REGISTER_TIMEOUT_S` to start (Ray's default, 60 s, is short for two loaded cores).
"""

from __future__ import annotations

import os
import socket
from typing import Any, Callable, Sequence

import psutil

from selfevo_lite.config import UserError

#: environment variables a task inherits from the command that started it
TASK_ENV_KEYS = ("SELFEVO_QUICK", "SELFEVO_DATA", "SELFEVO_CKPT", "PYTHONHASHSEED", "PYTHONPATH")
#: tries to start a local Ray instance (Ray's own wait for a new node is a fixed 30 s)
START_TRIES = 2
#: s a local instance's worker process may take to start and register (Ray's default: 60 s)
WORKER_REGISTER_TIMEOUT_S = 300
#: s the killed agents of a node that did not start may take to exit
AGENT_EXIT_WAIT_S = 30


class RayStartError(UserError):
    """A local Ray instance did not start in :data:`START_TRIES` tries; the message quotes what Ray said."""


def _said(exc: BaseException) -> str:
    """Ray's message of ``exc`` on one line (its type when it has none)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def _stop_half_started(exc: BaseException) -> None:
    """Stop and reap the processes of a local node whose start raised ``exc``.

    ``ray.init`` assigns its node only once the node is up, so ``ray.shutdown`` does not see one that
    failed half-way; the node object is still a local of the frames ``exc`` passed through.
    """
    from ray._private.node import Node

    tb = exc.__traceback__
    while tb is not None:
        node = tb.tb_frame.f_locals.get("self")
        if isinstance(node, Node):
            raylets = {str(info.process.pid) for info in node.all_processes.get("raylet", [])}
            below = _children_of(node)  # e.g. the dashboard's modules
            node.kill_all_processes(check_alive=False, allow_graceful=False, wait=True)
            # the raylet's agents outlive it (re-parented, still starting up on a busy machine)
            agents = below + [proc for proc in psutil.process_iter() if _raylet_of(proc) in raylets and proc not in below]
            for proc in agents:
                try:
                    proc.kill()
                except psutil.NoSuchProcess:
                    pass
            psutil.wait_procs(agents, timeout=AGENT_EXIT_WAIT_S)
            return
        tb = tb.tb_next


def _children_of(node: Any) -> list[psutil.Process]:
    """Every process below the processes ``node`` started."""
    out = []
    for infos in node.all_processes.values():
        for info in infos:
            try:
                out += psutil.Process(info.process.pid).children(recursive=True)
            except psutil.Error:
                pass
    return out


def _raylet_of(proc: psutil.Process) -> str | None:
    """The pid of the raylet that started ``proc`` (its ``RAY_RAYLET_PID``), None for any other process."""
    try:
        return proc.environ().get("RAY_RAYLET_PID")
    except (psutil.Error, OSError):
        return None


def _start_local(ray: Any, cpus: int | None, runtime_env: dict) -> None:
    """``ray.init`` of a local instance, tried :data:`START_TRIES` times; :class:`RayStartError` if none starts."""
    said = []
    for _ in range(START_TRIES):
        try:
            ray.init(num_cpus=cpus or os.cpu_count(), include_dashboard=False, log_to_driver=False,
                     runtime_env=runtime_env,
                     _system_config={"worker_register_timeout_seconds": WORKER_REGISTER_TIMEOUT_S})
            return
        except BaseException as exc:  # Ray raises a bare Exception when its node does not start in time
            _stop_half_started(exc)
            shutdown()
            if not isinstance(exc, Exception):  # Ctrl-C: stop here, nothing left running
                raise
            said.append(_said(exc))
    raise RayStartError(f"a local Ray instance did not start in {START_TRIES} tries (Ray said: "
                        + "; then: ".join(f"'{s}'" for s in said)
                        + "); this machine is probably too busy: run the command again when it is less "
                          "loaded, or with fewer --cpus")


def shutdown() -> None:
    """Disconnect from Ray; a local instance's processes are stopped and waited for (no zombie raylet)."""
    import ray

    ray.shutdown(wait_for_processes=True)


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

    Returns the ``ray`` module; the caller shuts it down (:func:`shutdown`) when done. A local instance
    that does not start raises :class:`RayStartError` (after :data:`START_TRIES` tries).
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
        _start_local(ray, cpus, runtime_env)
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
        shutdown()
