"""The demo study's simulated person, `Helper`: hands the episode's objects over, then shows the card.

At the start of each episode they carry the episode's object to where the protocol placed it (a real
hand-over: Grab, a path of Drags, Release), then watch, and show the white card for a moment when the
robot's status says it is done. They act only through HumanInput and see only what a person sees.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np

from sim.inputs import Drag, Grab, HideCard, HumanInput, Release, ShowCard
from studies.participants.hand_motions import carry_path

if TYPE_CHECKING:
    from studies.participants.participant import PersonView
    from studies.protocols.schedule import ScheduledEpisode


class Helper:
    profile = "naive"

    def __init__(self, code: str, rng: np.random.Generator, dt: float = 0.01, card_seconds: float = 0.5):
        self.code, self.rng, self.dt, self.card_seconds = code, rng, dt, card_seconds
        self._plan: Iterator[list[HumanInput]] = iter(())

    def begin_episode(self, episode: ScheduledEpisode, view: PersonView) -> None:
        self._plan = self._hand_over(episode, view)

    def _hand_over(self, episode: ScheduledEpisode, view: PersonView) -> Iterator[list[HumanInput]]:
        for placement in episode.placements:
            start = view.object_position(placement.object)
            goal = np.array([placement.x, placement.y, start[2]])
            if np.linalg.norm(goal[:2] - start[:2]) < 0.01:
                continue  # already there
            yield [Grab(placement.object, tuple(start), tuple(start))]
            for p in carry_path(start, goal, self.dt):
                yield [Drag(tuple(p))]
            yield [Release()]
        while view.robot_status != "done":
            yield []
        yield [ShowCard("white")]
        for _ in range(int(self.card_seconds / self.dt)):
            yield []
        yield [HideCard()]
        while True:
            yield []

    def poll(self, view: PersonView) -> list[HumanInput]:
        return next(self._plan, [])

    def end_episode(self, outcome: str) -> None:
        self._plan = iter(())
