"""InputQueue: the thread-safe, bounded hand-over of human inputs from viser and HTTP to a session thread.

A flood (a client sending thousands of drags) must neither grow memory nor stall the loop, yet a press,
a grab or a release must never be lost. So only `Drag` events are droppable: when the queue is full the
oldest queued drag goes first (a newer target supersedes it anyway). Other events are always accepted up
to a hard cap of twice the size, beyond which `put` refuses them (the API answers 429) rather than
dropping them silently. `clear` (a paced session starting its round) keeps the events that let go.
`arrived` is set while something is queued: the session's clock wakes on it to apply an input at once.
"""

from __future__ import annotations

import threading
from collections import deque

from sim.inputs import Drag, HideCard, HumanInput, Release

LETTING_GO = (Release, HideCard)  # kept by `clear`


class InputQueue:
    def __init__(self, maxsize: int = 256):
        if maxsize < 1:
            raise ValueError(f"maxsize must be at least 1, got {maxsize}")
        self.maxsize = maxsize
        self._items: deque[HumanInput] = deque()
        self._lock = threading.Lock()
        self.arrived = threading.Event()  # set while an event is queued
        self.dropped = 0  # drags dropped because the queue was full
        self.refused = 0  # other events refused at the hard cap
        self.coalesced = 0  # queued drags skipped because a newer drag followed them

    def put(self, event: HumanInput) -> bool:
        """Queue one event from any thread; False when it was refused or dropped (and counted)."""
        with self._lock:
            if len(self._items) >= self.maxsize:
                if self._drop_oldest_drag():
                    pass
                elif isinstance(event, Drag):
                    self.dropped += 1
                    return False
                elif len(self._items) >= 2 * self.maxsize:
                    self.refused += 1
                    return False
            self._items.append(event)
            self.arrived.set()
            return True

    def take(self) -> list[HumanInput]:
        """The inputs for one control step: the oldest event, where a run of drags counts as its last one.

        One event per step keeps inputs whose validity depends on an earlier one (a drag after a grab)
        in separate steps, and makes a rejected input attributable.
        """
        with self._lock:
            if not self._items:
                return []
            event = self._items.popleft()
            while isinstance(event, Drag) and self._items and isinstance(self._items[0], Drag):
                event = self._items.popleft()
                self.coalesced += 1
            if not self._items:
                self.arrived.clear()
            return [event]

    def clear(self) -> int:
        """Drop what is queued, except the events that let go (Release, HideCard): what was done to a frozen
        scene does not carry on, but a hand let go or a card lowered stays so. Returns how many were dropped."""
        with self._lock:
            kept = [e for e in self._items if isinstance(e, LETTING_GO)]
            n = len(self._items) - len(kept)
            self._items = deque(kept)
            if not kept:
                self.arrived.clear()
            return n

    def pending(self) -> list[HumanInput]:
        """What is queued, oldest first (a copy: for tests and monitors)."""
        with self._lock:
            return list(self._items)

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)

    def _drop_oldest_drag(self) -> bool:
        for i, queued in enumerate(self._items):
            if isinstance(queued, Drag):
                del self._items[i]
                self.dropped += 1
                return True
        return False
