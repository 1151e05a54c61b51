"""Session clocks: live sessions pace simulated time to the wall clock, headless runs go flat out."""

from __future__ import annotations

import time

MAX_LAG = 0.25  # [s] behind the wall clock before a live session stops trying to catch up


class FastClock:
    """As fast as the CPU allows: waiting is free."""

    realtime = False

    def start(self, sim_time: float) -> None:
        pass

    def wait_until(self, sim_time: float) -> float:
        return 0.0


class RealTimeClock:
    """Sleeps so that simulated time keeps up with wall time; reports how late each step was [s].

    A step more than `max_lag` late (a stall: a busy machine, a page load rendering on the same cores)
    re-anchors the clock at that step instead of running flat out to catch up. Racing would put seconds
    of the robot's time into a moment of the person's: a drag of one second would span several of the
    robot's, and the learner would act on a world the person had not seen yet. `slips` counts them and
    `slipped_s` adds up the wall time given up.
    """

    realtime = True

    def __init__(self, speed: float = 1.0, max_lag: float = MAX_LAG):
        self.speed = speed
        self.max_lag = max_lag
        self.slips = 0
        self.slipped_s = 0.0
        self._wall0 = time.perf_counter()
        self._sim0 = 0.0

    def start(self, sim_time: float) -> None:
        self._wall0, self._sim0 = time.perf_counter(), sim_time

    def wait_until(self, sim_time: float) -> float:
        due = self._wall0 + (sim_time - self._sim0) / self.speed
        now = time.perf_counter()
        ahead = due - now
        if ahead > 0:
            time.sleep(ahead)
            return 0.0
        if -ahead > self.max_lag:
            self.slips += 1
            self.slipped_s -= ahead
            self._wall0, self._sim0 = now, sim_time
        return -ahead
