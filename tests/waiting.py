"""wait_for: the one way the tests wait on a live world, a server or a browser (never a bare sleep)."""

from __future__ import annotations

import time

DEFAULT_TIMEOUT = 30.0  # [s] generous: a busy machine is slow, and an event that comes early ends the wait


def wait_for(predicate, timeout: float = DEFAULT_TIMEOUT, what: str = "condition", every: float = 0.02):
    """The first truthy value of `predicate()` within `timeout` seconds; an AssertionError naming `what`."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(every)
