"""Sessions created but never started time out: they are stopped and free their live slot.

A created session holds a world, a viewer and one of the `max_live_sessions` slots from the moment it is
opened, while it waits ("ready") for the experimenter's start. One nobody starts (a pilot abandoned, a
script that created and forgot) would hold its slot until the studio stops; `stop_unstarted` stops those
ready longer than `Settings.unstarted_timeout_s`, and `watch` runs it in the app's lifespan, on the
event loop, at a fraction of the timeout. Started sessions are never touched (paused or waiting for the
participant's "Start the round" is started).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time

log = logging.getLogger(__name__)

MAX_CHECK_EVERY_S = 5.0  # [s] the watch's period at most (a quarter of the timeout when that is shorter)


def stop_unstarted(registry, timeout_s: float, now: float | None = None) -> list[str]:
    """Stop every session still ready (never started) `timeout_s` after its creation; their ids."""
    now = time.time() if now is None else now
    late = [e for e in registry.list() if e.live.state == "ready" and now - e.created_at >= timeout_s]
    for entry in late:
        log.info("session %s was not started within %g s: stopped, its slot freed", entry.id, timeout_s)
        entry.live.stop()
    return [e.id for e in late]


async def watch(registry, timeout_s: float) -> None:
    """Forever (until cancelled): `stop_unstarted` every min(timeout/4, MAX_CHECK_EVERY_S) seconds."""
    every = min(timeout_s / 4, MAX_CHECK_EVERY_S)
    while True:
        await asyncio.sleep(every)
        try:
            await asyncio.to_thread(stop_unstarted, registry, timeout_s)
        except Exception:  # the watch must go on: the next round retries
            log.exception("stopping unstarted sessions failed")


@contextlib.asynccontextmanager
async def watching(registry, timeout_s: float):
    """The lifespan's part: the watch runs while the app does."""
    task = asyncio.get_running_loop().create_task(watch(registry, timeout_s))
    try:
        yield
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
