"""Simulated participants, an explicit registry of profiles. They act only through HumanInput.

`Helper` is the demo study's person: at the start of each episode they carry the episode's object to
where the protocol placed it (a real hand-over: Grab, a path of Drags, Release), then watch, and show
the white card for a moment when the robot's status says it is done. The seeds' richer profiles (naive,
knowledgeable, robot-experienced, bored tester; the kinesthetic teacher) build on the same pieces.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from sim.inputs import Drag, Grab, HideCard, HumanInput, Release, ShowCard
from studies.errors import StudiesError
from studies.participant import PersonView
from studies.schedule import ScheduledEpisode

CARRY_SPEED = 0.5  # how fast a hand moves an object [m/s]
LIFT = 0.12  # [m] above where the object was


def carry_path(start: np.ndarray, goal: np.ndarray, dt: float) -> list[np.ndarray]:
    """Hand positions to lift an object, move it over the goal and set it down, at CARRY_SPEED."""
    up = start + [0.0, 0.0, LIFT]
    over = np.array([goal[0], goal[1], up[2]])
    down = np.array([goal[0], goal[1], start[2]])
    path = []
    for a, b in ((start, up), (up, over), (over, down)):
        n = max(2, int(np.linalg.norm(b - a) / (CARRY_SPEED * dt)))
        path += [a + (b - a) * s for s in np.linspace(0.0, 1.0, n)[1:]]
    return path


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


def _kinesthetic_teacher(code: str, rng: np.random.Generator, dt: float = 0.01):
    from studies.teacher import KinestheticTeacher  # it builds on this module's hand-over

    return KinestheticTeacher(code, rng, dt)


def _dexter_teacher(code: str, rng: np.random.Generator, dt: float = 0.01):
    from studies.dexter_teacher import DexterTeacher  # it builds on this module's carry path

    return DexterTeacher(code, rng, dt)


def _gesture(profile: str):
    def make(code: str, rng: np.random.Generator, dt: float = 0.01):
        from studies.gesture_participants import GestureParticipant, NaivePerson  # seed 000's people

        return NaivePerson(code, rng, dt) if profile == "naive" else GestureParticipant(code, rng, dt, profile)

    return make


PROFILES: dict[str, Callable[..., object]] = {
    "naive": _gesture("naive"),  # the hand-over Helper, or seed 000's naive person where a phase says so
    "kinesthetic_teacher": _kinesthetic_teacher,
    "dexter_teacher": _dexter_teacher,
    "knowledgeable": _gesture("knowledgeable"),
    "robot_experienced": _gesture("robot_experienced"),
    "bored_tester": _gesture("bored_tester"),
}


def make_participant(profile: str, code: str, rng: np.random.Generator, dt: float = 0.01):
    if profile not in PROFILES:
        raise StudiesError(f"unknown simulated profile {profile!r}; profiles: {sorted(PROFILES)}")
    return PROFILES[profile](code, rng, dt)
