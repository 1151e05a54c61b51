"""The live clock after a stall: it re-anchors rather than racing the simulation to catch up."""

import time

from studies.run.clock import FastClock, RealTimeClock

DT = 0.01  # [s] one control step


def test_after_a_stall_the_steps_that_follow_take_real_time_again():
    clock = RealTimeClock(max_lag=0.05)
    clock.start(0.0)
    time.sleep(0.2)  # the stall itself (a busy machine), not a wait on an event
    assert clock.wait_until(DT) > 0.15  # that step was late, by the stall
    assert clock.slips == 1 and clock.slipped_s > 0.15
    t0 = time.perf_counter()
    for k in range(2, 12):
        clock.wait_until(k * DT)
    # Ten more steps take ten steps of wall time: racing to catch up would have run them at once.
    assert time.perf_counter() - t0 >= 10 * DT * 0.95


def test_a_small_delay_is_caught_up_without_a_slip():
    clock = RealTimeClock(max_lag=10.0)
    clock.start(0.0)
    time.sleep(0.05)
    assert clock.wait_until(DT) > 0.03
    clock.wait_until(2 * DT)  # already due: the clock catches up
    assert clock.slips == 0


def test_the_fast_clock_never_waits():
    clock = FastClock()
    clock.start(0.0)
    assert clock.wait_until(1e6) == 0.0
