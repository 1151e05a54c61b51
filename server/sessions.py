"""SessionRegistry: the app's live sessions by id, their participant tokens (hashed), and the limit on them.

A session is created with its world and viewer up but not stepping; the experimenter starts it. Each
holds a real-time simulation thread and a viser server on 127.0.0.1, so only `max_live_sessions` may be
alive at once. Stopped sessions stay listed (their final status) until the app shuts down.
"""

from __future__ import annotations

import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from server.auth import new_participant_token, token_hash
from server.errors import ServerError, SessionLimitError
from server.live_session import LiveSession, StepFn
from sim.scenarios import get_scenario

MAX_KEPT = 200  # stopped sessions remembered for their status


class SessionNotFoundError(ServerError, KeyError):
    def __str__(self) -> str:
        return str(self.args[0])


@dataclass
class SessionEntry:
    id: str
    scenario: str
    seed: int
    created_at: float
    live: LiveSession
    token_hash: str


def default_world_factory(scenario: str, seed: int, person_present: bool | None) -> Callable[[], object]:
    def make():
        from sim.world import World, WorldConfig

        world = World(WorldConfig())
        world.reset(scenario, seed, person_present=person_present)
        return world

    return make


class SessionRegistry:
    def __init__(
        self,
        max_live: int = 4,
        viewer_port_start: int = 8100,
        queue_size: int = 256,
        world_factory: Callable[[str, int, bool | None], Callable[[], object]] = default_world_factory,
        step_fn: StepFn | None = None,
    ):
        self.max_live = max_live
        self.viewer_port_start = viewer_port_start
        self.queue_size = queue_size
        self._world_factory = world_factory
        self._step_fn = step_fn
        self._entries: dict[str, SessionEntry] = {}
        self._by_token: dict[str, str] = {}
        self._opening = 0
        self._lock = threading.Lock()

    def create(self, scenario: str, seed: int = 0, person_present: bool | None = None) -> tuple[SessionEntry, str]:
        """Open a new session (world and viewer up, not stepping); returns it and its participant token."""
        get_scenario(scenario)  # UnknownScenarioError (naming the scenarios) before anything starts
        with self._lock:
            alive = sum(e.live.alive for e in self._entries.values()) + self._opening
            if alive >= self.max_live:
                raise SessionLimitError(f"{alive} live sessions already (at most {self.max_live}); stop one first")
            self._opening += 1
        try:
            session_id = secrets.token_hex(6)
            live = LiveSession(
                self._world_factory(scenario, seed, person_present),
                self._step_fn,
                name=session_id,
                viewer_port=self.viewer_port_start,
                queue_size=self.queue_size,
            ).open()
        finally:
            with self._lock:
                self._opening -= 1
        token = new_participant_token()
        entry = SessionEntry(session_id, scenario, seed, time.time(), live, token_hash(token))
        with self._lock:
            self._entries[session_id] = entry
            self._by_token[entry.token_hash] = session_id
            self._forget_old()
        return entry, token

    def get(self, session_id: str) -> SessionEntry:
        entry = self._entries.get(session_id)
        if entry is None:
            raise SessionNotFoundError(f"no session {session_id!r}")
        return entry

    def session_of_token(self, hashed: str) -> str | None:
        return self._by_token.get(hashed)

    def new_token(self, session_id: str) -> str:
        """A fresh participant token for the session; the old link stops working."""
        entry = self.get(session_id)
        token = new_participant_token()
        with self._lock:
            self._by_token.pop(entry.token_hash, None)
            entry.token_hash = token_hash(token)
            self._by_token[entry.token_hash] = session_id
        return token

    def list(self) -> list[SessionEntry]:
        return sorted(self._entries.values(), key=lambda e: e.created_at)

    @property
    def live_count(self) -> int:
        return sum(e.live.alive for e in self._entries.values())

    def close_all(self) -> None:
        for entry in list(self._entries.values()):
            entry.live.stop()

    def _forget_old(self) -> None:
        stopped = [e for e in self.list() if not e.live.alive]
        for e in stopped[: max(0, len(stopped) - MAX_KEPT)]:
            del self._entries[e.id]
            self._by_token.pop(e.token_hash, None)
