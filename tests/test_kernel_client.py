"""The sliced kernel-socket polls of selfevo_lite.exercises.kernel_client: the same message or the same
``queue.Empty`` at the same deadline as one long poll, and a message whose wake-up was missed found within
one slice."""

import asyncio
import time
from queue import Empty

import pytest

from selfevo_lite.exercises.kernel_client import sliced_get_msg


class MissedWakeUp:
    """A channel whose message becomes ready at ``ready_at`` s but whose poll is only woken at its
    timeout (the missed edge-triggered wake-up): ``get_msg(timeout)`` sleeps the whole timeout, then
    returns the message if it is ready by then."""

    def __init__(self, ready_at: float | None):
        self.t0, self.ready_at, self.timeouts = time.monotonic(), ready_at, []

    async def get_msg(self, timeout=None):
        self.timeouts.append(timeout)
        await asyncio.sleep(timeout)
        if self.ready_at is not None and time.monotonic() - self.t0 >= self.ready_at:
            return {"msg_type": "execute_reply"}
        raise Empty


def test_a_missed_wake_up_costs_at_most_one_slice():
    ch = MissedWakeUp(ready_at=0.05)
    msg = asyncio.run(sliced_get_msg(ch.get_msg, slice_s=0.1)(timeout=300.0))
    assert msg["msg_type"] == "execute_reply" and ch.timeouts == [0.1]  # one long poll would have slept 300 s


def test_no_message_is_empty_at_the_deadline_not_before():
    ch = MissedWakeUp(ready_at=None)
    t0 = time.monotonic()
    with pytest.raises(Empty):
        asyncio.run(sliced_get_msg(ch.get_msg, slice_s=0.1)(timeout=0.35))
    assert time.monotonic() - t0 >= 0.35  # not before the deadline
    assert ch.timeouts[0] == 0.1 and max(ch.timeouts) <= 0.1 and sum(ch.timeouts) <= 0.35 + 1e-9


def test_without_a_timeout_it_polls_until_a_message_comes():
    ch = MissedWakeUp(ready_at=0.25)
    msg = asyncio.run(sliced_get_msg(ch.get_msg, slice_s=0.1)(timeout=None))
    assert msg["msg_type"] == "execute_reply" and len(ch.timeouts) >= 3 and set(ch.timeouts) == {0.1}


def test_a_slice_must_be_positive():
    with pytest.raises(ValueError, match="slice_s"):
        sliced_get_msg(MissedWakeUp(None).get_msg, slice_s=0)
