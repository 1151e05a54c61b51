"""The live side of a study session's loop: the participant source and the clock (DESIGN §2: the only
parts a live session does not share with a headless run).

`LiveParticipant` is a `RealParticipant` fed by the live session's InputQueue (what the viewer and the
API submit), one event per control step as in free play. `PacedClock` is the `RealTimeClock`, counting
the control steps and viewer frames that ran behind real time (the live benchmark reads these).
"""

from __future__ import annotations

import time

from server.input_queue import InputQueue
from studies.clock import RealTimeClock
from studies.participant import RealParticipant

LATE_TICK = 0.005  # [s] behind real time: a late step (the Session's own threshold)
LATE_FRAME = 0.5 / 30.0  # [s] behind real time: a late frame (half a frame period)


class LiveParticipant(RealParticipant):
    """A person in a browser: their inputs come from the session's InputQueue, one event per control step
    (a run of drags counts as its last), as in a free-play session; `submit` still works as well."""

    def __init__(self, code: str, inputs: InputQueue, before_episode=None):
        super().__init__(code)
        self._inputs = inputs
        self._before_episode = before_episode
        self.taken = 0

    def begin_episode(self, episode, view) -> None:
        if self._before_episode is not None:
            self._before_episode(episode)

    def poll(self, view) -> list:
        events = self._inputs.take() + super().poll(view)
        self.taken += len(events)
        return events


class PacedClock(RealTimeClock):
    """The real-time clock, counting control steps and viewer frames that ran behind it."""

    def __init__(self) -> None:
        super().__init__()
        self.ticks = self.late_ticks = self.frames = self.late_frames = 0
        self.frame_pending = False  # set by a step that published a frame: its lateness is the frame's
        self.resumed_at = time.perf_counter()

    def wait_until(self, sim_time: float) -> float:
        late = super().wait_until(sim_time)
        self.ticks += 1
        self.late_ticks += late > LATE_TICK
        if self.frame_pending:
            self.frame_pending = False
            self.frames += 1
            self.late_frames += late > LATE_FRAME
        self.resumed_at = time.perf_counter()
        return late
