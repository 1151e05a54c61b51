"""Session clocks: live sessions pace simulated time to the wall clock, headless runs go flat out."""

from __future__ import annotations

import time


class FastClock:
    """As fast as the CPU allows: waiting is free."""

    realtime = False

    def start(self, sim_time: float) -> None:
        pass

    def wait_until(self, sim_time: float) -> float:
        return 0.0


class RealTimeClock:
    """Sleeps so that simulated time keeps up with wall time; reports how late each step was [s]."""

    realtime = True

    def __init__(self, speed: float = 1.0):
        self.speed = speed
        self._wall0 = time.perf_counter()
        self._sim0 = 0.0

    def start(self, sim_time: float) -> None:
        self._wall0, self._sim0 = time.perf_counter(), sim_time

    def wait_until(self, sim_time: float) -> float:
        due = self._wall0 + (sim_time - self._sim0) / self.speed
        ahead = due - time.perf_counter()
        if ahead > 0:
            time.sleep(ahead)
            return 0.0
        return -ahead
