"""The live side of a study session's loop: the participant source and the clock (DESIGN §2: the only
parts a live session does not share with a headless run).

`LiveParticipant` is the person in the browser: their inputs come from the live session's InputQueue (what
the viewer and the API submit: the one queue between them and the session), one event per control step (a
simulated person's too, given as its `feed`: the conformance test's). `PacedClock` is the `RealTimeClock`
(or a given clock), counting the control steps and viewer frames that ran behind real time (the live
benchmark reads these). Given the queue's `arrived` event, it ends the wait for the next control step
when an input arrives: that step runs at once, up to one step ahead of real time, so the person's input
is applied and shown without waiting out the rest of the 10 ms (the step is the same one in simulated
time either way: what the session computes and records does not change, only when on the wall clock).
"""

from __future__ import annotations

import threading
import time

from server.live.input_queue import InputQueue
from studies.participants.participant import Participant
from studies.run.clock import FastClock, RealTimeClock

LATE_TICK = 0.005  # [s] behind real time: a late step (the Session's own threshold)
LATE_FRAME = 0.5 / 30.0  # [s] behind real time: a late frame (half a frame period)


class LiveParticipant:
    """A person in a browser (a Participant): their inputs come from the session's InputQueue, one event per
    control step (a run of drags counts as its last)."""

    def __init__(self, code: str, inputs: InputQueue, before_episode=None, feed: Participant | None = None):
        self.code = code
        self._inputs = inputs
        self._before_episode = before_episode
        self._feed = feed
        self.taken = 0

    def begin_episode(self, episode, view) -> None:
        if self._before_episode is not None:
            self._before_episode(episode)
        if self._feed is not None:
            self._feed.begin_episode(episode, view)

    def poll(self, view) -> list:
        if self._feed is not None:  # a simulated person at the table: their inputs go through the queue too
            for event in self._feed.poll(view):
                self._inputs.put(event)
        events = self._inputs.take()
        self.taken += len(events)
        return events

    def end_episode(self, outcome: str) -> None:
        if self._feed is not None:
            self._feed.end_episode(outcome)


class PacedClock:
    """A session clock (the real-time one unless given another: a test's FastClock), counting control steps
    and viewer frames that ran behind it, and the stalls it gave up catching up on (`slips`)."""

    def __init__(
        self, inner: RealTimeClock | FastClock | None = None, wake: threading.Event | None = None, step: float = 0.01
    ) -> None:
        """`wake`: set when an input is queued (the next step then begins at once, at most `step` [s] of
        simulated time ahead of real time); None: every step waits for its time."""
        self.inner = inner if inner is not None else RealTimeClock()
        self.realtime = self.inner.realtime
        self.ticks = self.late_ticks = self.frames = self.late_frames = 0
        self.early = 0  # steps begun before their time because an input had arrived
        self.frame_pending = False  # set by a step that published a frame: its lateness is the frame's
        self.resumed_at = time.perf_counter()
        self._wake, self._step = wake, step
        self._anchor = (time.perf_counter(), 0.0)  # (wall, sim time) as the inner clock's, followed here
        self._slips_seen = 0

    @property
    def slips(self) -> int:
        return getattr(self.inner, "slips", 0)

    @property
    def slipped_s(self) -> float:
        return getattr(self.inner, "slipped_s", 0.0)

    def start(self, sim_time: float) -> None:
        self.inner.start(sim_time)
        self._anchor = (time.perf_counter(), sim_time)

    def wait_until(self, sim_time: float) -> float:
        if self._wake is not None and self.realtime and self._woken(sim_time):
            late = 0.0
            self.early += 1
        else:
            late = self.inner.wait_until(sim_time)
            if self.slips != self._slips_seen:  # the inner clock re-anchored at this step
                self._slips_seen, self._anchor = self.slips, (time.perf_counter(), sim_time)
        self.ticks += 1
        self.late_ticks += late > LATE_TICK
        if self.frame_pending:
            self.frame_pending = False
            self.frames += 1
            self.late_frames += late > LATE_FRAME
        self.resumed_at = time.perf_counter()
        return late

    def _woken(self, sim_time: float) -> bool:
        """Wait for `sim_time` or an input, whichever is first; True when an input ended the wait early."""
        wall0, sim0 = self._anchor
        ahead = wall0 + (sim_time - sim0) / getattr(self.inner, "speed", 1.0) - time.perf_counter()
        if ahead <= 0.0:
            return False  # on time or late: the inner clock counts it
        if ahead > self._step:  # the last step began early: not more than one step ahead of real time
            time.sleep(ahead - self._step)
            ahead = self._step
        return self._wake.wait(ahead)
