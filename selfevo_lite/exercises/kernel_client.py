"""The notebook client that executes chapters and submissions: nbclient's, with its waits for kernel
messages cut into short polls.

nbclient waits for a cell's reply with one poll of the shell socket that lasts the whole cell timeout, and
for its outputs with one poll of the iopub socket without end. The asyncio sockets of pyzmq learn of a new
message through an edge-triggered file descriptor; where that wake-up is missed (seen on a busy 2-core
machine after a cell that opens ipywidgets comms), the reply sits in the socket until the poll times out
and its final check finds it: the notebook goes on correctly, but 300 s late, and an output that arrives
after the 4 s iopub grace is dropped. :class:`PolledNotebookClient` makes every wait a series of polls of at
most :data:`POLL_SLICE_S`, each ending in that same check, so a missed wake-up costs at most one slice.

==========================  ==============================================================================
name                        what it is
==========================  ==============================================================================
:data:`POLL_SLICE_S`        the longest single poll of a kernel socket, s
:func:`sliced_get_msg`      a channel's ``get_msg(timeout)`` as polls of ≤ ``slice_s``; same result, same
                            ``queue.Empty`` at the same deadline
:class:`PolledNotebookClient`  ``nbclient.NotebookClient`` whose shell and iopub channels poll in slices
==========================  ==============================================================================
"""

from __future__ import annotations

import time
from queue import Empty
from typing import Any, Awaitable, Callable

from nbclient import NotebookClient

#: the longest single poll of a kernel socket, s: the most a missed wake-up can delay a message
POLL_SLICE_S = 1.0


def sliced_get_msg(get_msg: Callable[..., Awaitable[dict]], slice_s: float = POLL_SLICE_S
                   ) -> Callable[..., Awaitable[dict]]:
    """``get_msg(timeout=None)`` of a jupyter_client async channel, waiting in polls of at most ``slice_s``
    seconds: the first message that is ready, or ``queue.Empty`` once ``timeout`` seconds (None: never)
    have passed without one."""
    if slice_s <= 0:
        raise ValueError(f"slice_s = {slice_s} s: must be > 0")

    async def get(timeout: float | None = None) -> dict:
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                return await get_msg(timeout=slice_s if left is None else min(slice_s, left))
            except Empty:
                if left is not None and left <= slice_s:
                    raise

    return get


class PolledNotebookClient(NotebookClient):
    """``nbclient.NotebookClient`` (same arguments and behaviour) whose waits for the kernel's shell and
    iopub messages are polls of at most :data:`POLL_SLICE_S` each (see the module docstring)."""

    async def async_start_new_kernel_client(self) -> Any:
        kc = await super().async_start_new_kernel_client()
        for channel in (kc.shell_channel, kc.iopub_channel):
            channel.get_msg = sliced_get_msg(channel.get_msg)
        return kc
