"""A learner's cost per tick against the world's step cost, timed in the same session of the same run.

    python benchmarks/bench_learner.py [--ticks N] [--katana-ticks N] [--seed S]

It runs the real studies `Session` (world + learner + simulated participant, recording dropped)
for a number of control steps and times, tick by tick, `learner.act(obs)` + `learner.update(obs)` (the
learner's share) and `World.step` (physics, sensors, and the cameras when a frame is due):

- `declarative`: seed 001's control-basis learner on Dexter, with the protocol's own world (its
  `[world]`: 320 x 240 stereo at 10 Hz) and teacher: the look at the empty table, then stage 1 trials
  (search, reach, grasp). Ticks where a new pair of frames arrived (perception runs) are shown apart.
- `pick_and_place`: seed 002's cognitive-map learner on the Katana, with the kinesthetic teacher.

The ratio learner / world is the figure that matters; a live session must also fit both (and the
viewer) in the 10 ms of a control step.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass, field

from sim.gl import use_egl

use_egl()  # before anything imports MuJoCo

import numpy as np  # noqa: E402

from sim.world import World  # noqa: E402
from studies.participants.profiles import make_participant  # noqa: E402
from studies.protocols.protocol import load_named  # noqa: E402
from studies.protocols.schedule import compile_schedule  # noqa: E402
from studies.run.clock import FastClock  # noqa: E402
from studies.run.learners import make_learner  # noqa: E402
from studies.run.runner import world_config_for  # noqa: E402
from studies.run.seeding import learner_rng  # noqa: E402
from studies.run.session import Session  # noqa: E402
from studies.run.session_log import LogRates, SessionLog  # noqa: E402


class NullRecorder:
    def __getattr__(self, name):
        return lambda *a, **k: None


@dataclass
class Timings:
    learner: list[float] = field(default_factory=list)  # [s] act + update, per tick
    world: list[float] = field(default_factory=list)  # [s] World.step, per tick
    frame: list[bool] = field(default_factory=list)  # a new camera frame reached the learner this tick
    render: list[bool] = field(default_factory=list)  # the world rendered a new frame in this step
    phase: list[str] = field(default_factory=list)  # the protocol phase the tick belongs to

    def select(self, keep) -> Timings:
        """The ticks whose phase `keep(phase)` accepts."""
        columns = (self.learner, self.world, self.frame, self.render, self.phase)
        rows = [r for r in zip(*columns, strict=True) if keep(r[4])]
        return Timings(*(list(c) for c in zip(*rows, strict=True))) if rows else Timings()


class TimedLearner:
    """The learner, with act + update timed; everything else passes through."""

    def __init__(self, learner, timings: Timings):
        self._learner, self._t, self._pending, self._image_time = learner, timings, 0.0, None

    def act(self, obs):
        t = time.perf_counter()
        step = self._learner.act(obs)
        self._pending = time.perf_counter() - t
        self._t.frame.append(obs.image_time is not None and obs.image_time != self._image_time)
        self._image_time = obs.image_time
        return step

    def update(self, obs):
        t = time.perf_counter()
        self._learner.update(obs)
        self._t.learner.append(self._pending + time.perf_counter() - t)

    def __getattr__(self, name):
        return getattr(self._learner, name)


class TimedWorld:
    """The world, with `step` timed; attribute reads and everything else go to the real world."""

    def __init__(self, world: World, timings: Timings):
        object.__setattr__(self, "_world", world)
        object.__setattr__(self, "_t", timings)
        object.__setattr__(self, "_image_time", None)

    def step(self, command=None, inputs=None):
        t = time.perf_counter()
        obs = self._world.step(command, inputs)
        self._t.world.append(time.perf_counter() - t)
        self._t.render.append(obs.image_time is not None and obs.image_time != self._image_time)
        object.__setattr__(self, "_image_time", obs.image_time)
        return obs

    def __getattr__(self, name):
        return getattr(self._world, name)


def measure(protocol_name: str, ticks: int, seed: int) -> Timings:
    """Run the protocol's first participant for `ticks` control steps; the per-tick timings."""
    protocol = load_named(protocol_name)
    ps = compile_schedule(protocol, seed).participants[0]
    world = World(world_config_for(protocol))
    world.reset(protocol.scenario, 0)
    timings = Timings()
    learner = TimedLearner(make_learner(protocol, learner_rng(seed, 0)), timings)
    person = make_participant(ps.profile or "naive", ps.code, np.random.default_rng(seed), world.config.control_dt)
    log = SessionLog(NullRecorder(), world, ps.code, protocol.learner.kind, LogRates())
    session = None

    def on_tick(_world, _status) -> None:
        timings.phase.append(ps.episodes[session.cursor].phase)
        if len(timings.phase) >= ticks:
            session.stop_requested.set()

    session = Session(
        TimedWorld(world, timings), learner, person, ps, protocol.scenario, log, FastClock(), seed, None, on_tick
    )
    try:
        session.run()
    finally:
        world.close()
    return timings


def _us(values: list[float]) -> float:
    return statistics.fmean(values) * 1e6 if values else float("nan")


def _pick(values: list[float], mask: list[bool], want: bool) -> list[float]:
    return [v for v, m in zip(values, mask, strict=True) if m == want]


def report(label: str, t: Timings) -> None:
    """Markdown rows: every tick, ticks with and without a new camera frame, the real-time share."""
    learner, world = _us(t.learner), _us(t.world)
    print(f"| {label}, every tick | {len(t.learner)} | {learner:.0f} | {world:.0f} | {learner / world:.2f} |")
    if any(t.frame) and any(t.render):
        lf, wf = _us(_pick(t.learner, t.frame, True)), _us(_pick(t.world, t.render, True))
        lo, wo = _us(_pick(t.learner, t.frame, False)), _us(_pick(t.world, t.render, False))
        label = "&nbsp; with a new camera frame (learner perceives, world renders)"
        print(f"| {label} | {sum(t.frame)} | {lf:.0f} | {wf:.0f} | {lf / wf:.2f} |")
        print(f"| &nbsp; without | {len(t.frame) - sum(t.frame)} | {lo:.0f} | {wo:.0f} | {lo / wo:.2f} |")
    print(f"| &nbsp; learner + world, share of a 10 ms control step | | | | {(learner + world) / 1e4:.0%} |")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--ticks", type=int, default=12000, help="control steps of the declarative session")
    parser.add_argument("--katana-ticks", type=int, default=3000, help="of the pick_and_place session; 0: skip")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    print("| session (learner) | ticks | learner act+update [µs/tick] | World.step [µs/tick] | learner / world |")
    print("|---|---|---|---|---|")
    t = measure("declarative", args.ticks, args.seed)
    report("declarative (control_basis): the look at the empty table", t.select(lambda p: p == "background"))
    trials = t.select(lambda p: p != "background")
    if trials.learner:
        report("declarative (control_basis): stage 1 trials", trials)
    if args.katana_ticks:
        report("pick_and_place (cognitive_map)", measure("pick_and_place", args.katana_ticks, args.seed))


if __name__ == "__main__":
    main()
