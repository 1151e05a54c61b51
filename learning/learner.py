"""What a learner is to the rest of the studio: sensor frames in, commands and decisions out.

learning/ never imports sim/: `SensorFrame` states the fields it reads from an observation (sim's
`Observation` satisfies it), and a command is plain numpy per actuator group. The session calls, each
control step: `step = learner.act(frame)`, the world steps, then `learner.update(next_frame)`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class SensorFrame(Protocol):
    """What the robot senses (see sim.observation.Observation for the meaning of each field)."""

    time: float
    joint_pos: dict[str, np.ndarray]
    joint_vel: dict[str, np.ndarray]
    fingertip_force: dict[str, np.ndarray]
    ir_range: dict[str, float]
    ir_reflectance: dict[str, int]
    finger_force: dict[str, float]
    buttons: dict[str, bool]
    held: tuple[str, ...]
    images: dict[str, np.ndarray]
    image_time: float | None


@dataclass(frozen=True)
class EpisodeInfo:
    """What the protocol tells a learner at the start of an episode."""

    phase: str
    index: int  # episode index within the phase
    exploration: bool  # False in test episodes: act greedily, learn nothing
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class EpisodeOutcome:
    """How an episode ended, in the learner's terms (the session adds timeouts)."""

    outcome: str  # e.g. "grasped", "dropped_in_box1", "gave_up"
    reward: float  # accumulated reward of the episode
    success: bool | None = None
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class LearnerStep:
    """One control step's output. `decision` (JSON-ready) is logged whenever the learner decides."""

    command: dict[str, np.ndarray]
    decision: dict[str, Any] | None = None
    done: EpisodeOutcome | None = None  # set when the learner ends the episode
    status: str = ""  # what the robot is doing, in words, for the participant's status panel


class Learner(Protocol):
    """The interface every learner implements (plain classes, randomness from an injected Generator)."""

    name: str

    def begin_episode(self, info: EpisodeInfo, frame: SensorFrame) -> None: ...

    def act(self, frame: SensorFrame) -> LearnerStep: ...

    def update(self, frame: SensorFrame) -> None: ...

    def end_episode(self, outcome: EpisodeOutcome) -> None: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


@runtime_checkable
class ReportsEpisodeReward(Protocol):
    """A learner whose episodes the session's judge ends (from where things came to rest, not from the
    learner) says what reward it received meanwhile, by its own measure; the episode's reward is that."""

    def episode_reward(self) -> float: ...
