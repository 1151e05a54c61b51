"""The teacher of seed 001, simulated: clears the table for the robot's look at it, and in stage 3 sits
across the table and brings the ball closer when the robot reaches for a ball it cannot reach.

Where the ball lies at the start of an episode is the world's doing (the phase's placement distribution,
`placement_by = "world"`): the protocol's placements say "within reach" or "beyond reach". The teacher
acts only through HumanInput and sees only what a person sees (PersonView): where the ball and the
robot's hands are. Modes, by the phase's `teacher` param:
- `clear_table`: take the ball off the table and hold it out of the robot's view (behind it, low);
- `watch`: nothing (stages 1 and 2: the person is away);
- `help`: when present, and the ball lies beyond what the teacher judges the robot's reach
  (`teacher_reach_x` [m], default: the reach measured from the model, as a person learns it by
  watching), wait until a hand has moved `reach_cue` [m] (the robot starting to reach out), then
  carry the ball to `bring_to_x`, keeping its side of the table, and let go.
Presence: the phase's `presence` param is the share of a `person_present` phase's episodes the person is
at the table for, spread evenly over them (0.5: every other one); otherwise the teacher leaves at once
(Presence(False)).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from sim.inputs import Drag, Grab, HumanInput, Presence, Release
from studies.participants.hand_motions import line

if TYPE_CHECKING:
    from studies.participants.participant import PersonView
    from studies.protocols.schedule import ScheduledEpisode

HANDS = ("left_hand_palm", "right_hand_palm")
AWAY = np.array([-0.45, 1.05, 0.35])  # behind the robot's left shoulder, low: out of every head view [m]
VIA = np.array([0.35, 0.95, 1.05])  # round the table's corner and the left arm on the way there [m]
HELP_SPEED = 1.0  # [m/s] of the hand carrying the ball closer


def present_in(index: int, share: float) -> bool:
    """Whether the person is at the table in trial `index` of a phase: `share` of the trials, spread
    evenly (0.5: every other trial, the first one included), so a short test phase gets its share too."""
    return math.ceil((index + 1) * share - 1e-9) > math.ceil(index * share - 1e-9)


@lru_cache(maxsize=1)
def measured_reach() -> float:
    from sim.reach import reach_limit

    return reach_limit()


class DexterTeacher:
    profile = "dexter_teacher"

    def __init__(self, code: str, rng: np.random.Generator, dt: float = 0.01):
        self.code, self.rng, self.dt = code, rng, dt
        self._plan: Iterator[list[HumanInput]] = iter(())
        self.log: list[dict] = []  # per episode: phase, index, present, helped, where the ball was

    def begin_episode(self, episode: ScheduledEpisode, view: PersonView) -> None:
        params = dict(episode.params)
        mode = params.get("teacher", "watch")
        present = episode.person_present and present_in(episode.index, float(params.get("presence", 1.0)))
        record = {"phase": episode.phase, "index": episode.index, "present": present, "helped": False}
        record["ball"] = [round(float(v), 4) for v in view.object_position("ball")[:2]]
        self.log.append(record)
        self._plan = self._episode(mode, episode.person_present, present, params, view, record)

    def poll(self, view: PersonView) -> list[HumanInput]:
        return next(self._plan, [])

    def end_episode(self, outcome: str) -> None:
        self._plan = iter(())

    # -- the episode ---------------------------------------------------------------------------------
    def _episode(self, mode, scheduled, present, params, view, record) -> Iterator[list[HumanInput]]:
        if scheduled and not present:
            yield [Presence(False)]  # not at the table this time
        if mode == "clear_table":
            yield from self._clear(view)
        elif mode == "help" and present:
            yield from self._help(params, view, record)
        while True:
            yield []

    def _carry(self, start: np.ndarray, points: list[np.ndarray], speed: float) -> Iterator[list[HumanInput]]:
        yield [Grab("ball", tuple(start), tuple(start))]
        here = start
        for p in points:
            for q in line(here, p, speed, self.dt):
                yield [Drag(tuple(q))]
            here = p

    def _clear(self, view: PersonView) -> Iterator[list[HumanInput]]:
        start = view.object_position("ball")
        up = start + [0.0, 0.0, 0.2]
        yield from self._carry(start, [up, VIA, AWAY], speed=1.0)
        while True:  # hold it there until the episode ends
            yield []

    def _help(self, params, view: PersonView, record) -> Iterator[list[HumanInput]]:
        reach_x = float(params.get("teacher_reach_x", measured_reach()))
        cue = float(params.get("reach_cue", 0.1))
        bring_x = float(params.get("bring_to_x", 0.85))
        ball = view.object_position("ball")
        if ball[0] <= reach_x:
            return  # the robot can get this one itself
        rest = {h: view.body_position(h) for h in HANDS}
        while not any(np.linalg.norm(view.body_position(h) - rest[h]) > cue for h in HANDS):
            yield []  # wait for the robot to reach out (or the episode to end)
        record["helped"] = True
        # Quickly, while the arm is still swinging up to reach: the ball goes over to where the hand can
        # take it, lifted clear of the table, and is set down gently.
        start = view.object_position("ball")
        goal = np.array([bring_x, np.sign(start[1]) * max(abs(start[1]), 0.15), start[2]])
        lift = float(params.get("lift", 0.15))
        yield from self._carry(start, [start + [0, 0, lift], goal + [0, 0, lift], goal], speed=HELP_SPEED)
        for _ in range(int(0.3 / self.dt)):
            yield [Drag(tuple(goal))]
        yield [Release()]
