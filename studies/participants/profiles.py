"""Simulated participants, an explicit registry of profiles: name -> factory (code, rng, dt) -> participant.

The top of the participants: it imports each participant class, and none of them imports it back. They
act only through HumanInput and share their hand motions (`studies.participants.hand_motions`). `naive` is the demo
study's hand-over `Helper`, or seed 000's naive person where a phase gives gesture numbers; seed 000's
richer profiles (knowledgeable, robot-experienced, bored tester) are `GestureParticipant`s; seed 001's
and 002's teachers are `DexterTeacher` and `KinestheticTeacher`.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from studies.errors import StudiesError
from studies.participants.dexter_teacher import DexterTeacher
from studies.participants.gesture_participants import GestureParticipant, NaivePerson
from studies.participants.kinesthetic_teacher import KinestheticTeacher

if TYPE_CHECKING:
    from studies.participants.participant import Participant

PROFILES: dict[str, Callable[[str, np.random.Generator, float], Participant]] = {
    "naive": NaivePerson,  # the hand-over Helper, or seed 000's naive person where a phase says so
    "kinesthetic_teacher": KinestheticTeacher,
    "dexter_teacher": DexterTeacher,
    "knowledgeable": partial(GestureParticipant, profile="knowledgeable"),
    "robot_experienced": partial(GestureParticipant, profile="robot_experienced"),
    "bored_tester": partial(GestureParticipant, profile="bored_tester"),
}


def make_participant(profile: str, code: str, rng: np.random.Generator, dt: float = 0.01) -> Participant:
    if profile not in PROFILES:
        raise StudiesError(f"unknown simulated profile {profile!r}; profiles: {sorted(PROFILES)}")
    return PROFILES[profile](code, rng, dt)
