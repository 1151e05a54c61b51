"""MessageRate: the per-connection limit on what one client sends a session (inputs websocket, relay).

A person's browser sends a drag update or a camera move per animation frame (60-144 a second) and a click
now and then; a script can send thousands a second. Each connection has a token bucket of `per_s`
messages a second (a burst of a quarter second's worth). Over it, a message that a newer one supersedes (a drag update,
a camera move: `droppable`) is dropped and counted; one that must not be lost (a grab, a release, a
click) still passes, and is counted as over. A connection that sends more than `CLOSE_FACTOR` times its
limit over the limit within one second (a browser at 144 Hz sending a drag and a camera move a frame
stays well under) is closed with 1008 (policy violation),
so a flood costs the app a bounded amount of parsing and the session at most one input a step.
"""

from __future__ import annotations

import time
from collections.abc import Callable

BURST_S = 0.25  # [s] of the limit a connection may send at once (the bucket's size)
CLOSE_FACTOR = 0.5  # over-limit messages in one second, in multiples of the limit, that close the connection
POLICY_VIOLATION = 1008  # the websocket close code


class MessageRate:
    def __init__(self, per_s: float, clock=time.monotonic):
        if per_s <= 0:
            raise ValueError(f"per_s must be positive, got {per_s}")
        self.per_s = float(per_s)
        self._clock = clock
        self.burst = max(1.0, self.per_s * BURST_S)
        self._tokens = self.burst
        self._at = clock()
        self._window_at = self._at
        self._over_in_window = 0
        self.passed = 0
        self.dropped = 0  # droppable messages over the limit, not passed on
        self.over = 0  # messages over the limit passed on anyway (never lost)

    def admit(self, droppable: bool | Callable[[], bool]) -> bool:
        """True: pass the message on. False: drop it (it was droppable and over the limit). `droppable` may
        be a function, asked only for a message over the limit."""
        now = self._clock()
        self._tokens = min(self.burst, self._tokens + (now - self._at) * self.per_s)
        self._at = now
        if now - self._window_at >= 1.0:  # a new one-second window for the flood count
            self._window_at, self._over_in_window = now, 0
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            self.passed += 1
            return True
        self._over_in_window += 1
        if droppable() if callable(droppable) else droppable:
            self.dropped += 1
            return False
        self.over += 1
        self.passed += 1
        return True

    @property
    def flooding(self) -> bool:
        """The client keeps sending far over its limit: close the connection (POLICY_VIOLATION)."""
        return self._over_in_window > CLOSE_FACTOR * self.per_s

    def counts(self) -> dict[str, int]:
        return {"passed": self.passed, "dropped": self.dropped, "over": self.over}
