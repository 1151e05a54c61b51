"""HoldStill: the robot of free play. It commands nothing (the world holds every joint where it is), so
only the person acts; it never ends an episode and learns nothing."""

from __future__ import annotations

from typing import Any

from learning.learner import EpisodeInfo, EpisodeOutcome, LearnerStep, SensorFrame


class HoldStill:
    name = "hold_still"

    def begin_episode(self, info: EpisodeInfo, frame: SensorFrame) -> None:
        pass

    def act(self, frame: SensorFrame) -> LearnerStep:
        return LearnerStep(command=None, status="The robot holds still.")

    def update(self, frame: SensorFrame) -> None:
        pass

    def end_episode(self, outcome: EpisodeOutcome) -> None:
        pass

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass
