"""Free play as a study session: one open-ended episode (no timeout, no judge) of a robot that holds
still (`learning.hold_still`), in the world as it was opened, recording nothing (`NullLog`). The studio
runs it through the same `Session` loop as a study, on the same paced clock."""

from __future__ import annotations

import math

from studies.protocols.schedule import ParticipantSchedule, ScheduledEpisode

FREE_PLAY = "free_play"


def free_play_schedule(person_present: bool) -> ParticipantSchedule:
    """One episode that goes on until stopped, continuing the world the session opened with."""
    episode = ScheduledEpisode(FREE_PLAY, 0, False, person_present, math.inf, params={"continue_world": True})
    return ParticipantSchedule(0, "free", FREE_PLAY, None, None, False, (episode,))


class NullLog:
    """A session log that records nothing (free play); it keeps the latest warning for the status."""

    offset = 0.0

    def __init__(self) -> None:
        self.recorder = self  # `Session` flushes `log.recorder` at an episode's end
        self.last_warning: str | None = None

    def flush(self) -> None:
        pass

    def scene(self) -> None:
        pass

    def tick(self, obs) -> None:
        pass

    def inputs(self, t: float, events, by: str | None = None) -> None:
        pass

    def decision(self, t: float, decision) -> None:
        pass

    def event(self, t: float, event: str, phase: str | None = None, trial: int | None = None, **details) -> None:
        pass

    def info(self, t: float, message: str) -> None:
        pass

    def warn(self, t: float, message: str) -> None:
        self.last_warning = message

    def end(self, t: float, reason: str) -> None:
        pass
