"""Participants: the person's side of a session, real (events from the browser) or simulated.

Both produce sim's HumanInput vocabulary, and nothing else reaches the world. A simulated participant
sees only what a person at the table would see, through `PersonView`: where things are, what the robot
visibly does (its links, its status line), whether the card is up. It never sees the learner's state or
the robot's sensor readings.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from sim.inputs import HumanInput
from sim.world import World
from studies.protocols.schedule import ScheduledEpisode


class PersonView:
    """What a person sees of the world at this moment (read-only, no sensors, no learner)."""

    def __init__(self, world: World, robot_status: str = ""):
        self._world = world
        self.robot_status = robot_status

    @property
    def time(self) -> float:
        return self._world.time

    def object_position(self, name: str) -> np.ndarray:
        return self._world.body_position(name)

    def objects(self) -> dict[str, np.ndarray]:
        return {n: self._world.body_position(n) for n in self._world.object_names}

    def body_position(self, name: str) -> np.ndarray:
        """A robot link or any visible body, by name."""
        return self._world.body_position(name)

    def body_axes(self, name: str) -> np.ndarray:
        """A body's rotation (columns: its x, y, z axes in the world), e.g. where the head looks."""
        return self._world.body_rotation(name)

    @property
    def card_shown(self) -> bool:
        return self._world.card_shown

    @property
    def holding(self) -> str | None:
        return self._world.holding


class Participant(Protocol):
    code: str

    def begin_episode(self, episode: ScheduledEpisode, view: PersonView) -> None: ...

    def poll(self, view: PersonView) -> list[HumanInput]:
        """The inputs of this control step (may be empty)."""
        ...

    def end_episode(self, outcome: str) -> None: ...
