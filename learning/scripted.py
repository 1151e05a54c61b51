"""ScriptedLearner: a fixed joint-space script, not a learner. It learns nothing and says so.

It stands in where a protocol needs a robot that moves (pilots, the demo study, tests of the session
loop) before or instead of the seeds' learners: it visits the waypoints of its script in order, at a
bounded joint speed, and ends the episode when the last one is reached. A waypoint that closes the
gripper on an object is never reached (the fingers stop on the object): `settle_s` lets the script go on
once its commanded target has stood at the waypoint that long (the demo study's grasp).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from learning.learner import EpisodeInfo, EpisodeOutcome, LearnerStep, SensorFrame
from learning.learner_config import NON_NEGATIVE, NOT_EMPTY, POSITIVE, Check, parse_config


class ScriptedLearner:
    name = "scripted"

    def __init__(
        self,
        waypoints: list[dict[str, list[float]]],
        max_speed: float = 1.0,  # [rad/s] per joint
        tolerance: float = 0.03,  # [rad] a waypoint counts as reached within this, every joint
        linger: float = 1.0,  # [s] held at the last waypoint, status "done", before the episode ends
        dt: float = 0.01,
        settle_s: float | None = None,  # [s] a waypoint counts as reached this long after the target got there
    ):
        if not waypoints:
            raise ValueError("a script needs at least one waypoint")
        self.waypoints = [{g: np.asarray(v, dtype=float) for g, v in wp.items()} for wp in waypoints]
        self.max_speed, self.tolerance, self.linger, self.dt = max_speed, tolerance, linger, dt
        self.settle_s = settle_s
        self._target_at: float | None = None  # when the commanded target arrived at the current waypoint
        self._done_since: float | None = None
        self.episodes_run = 0
        self._index = 0
        self._target: dict[str, np.ndarray] = {}

    def begin_episode(self, info: EpisodeInfo, frame: SensorFrame) -> None:
        self._index = 0
        self._done_since = None
        self._target_at = None
        self._target = {g: np.array(frame.joint_pos[g], dtype=float) for g in self.waypoints[0]}

    def act(self, frame: SensorFrame) -> LearnerStep:
        goal = self.waypoints[self._index]
        reached = all(np.max(np.abs(frame.joint_pos[g] - v)) < self.tolerance for g, v in goal.items())
        if not reached and self.settle_s is not None and self._target_at is not None:
            reached = frame.time - self._target_at >= self.settle_s  # the fingers stopped on the object
        decision = None
        if self._done_since is not None or (reached and self._index == len(self.waypoints) - 1):
            if self._done_since is None:
                self._done_since = frame.time
                decision = {"event": "script_completed", "waypoint": self._index}
            over = frame.time - self._done_since >= self.linger
            return LearnerStep(
                command=self._target_copy(),
                decision=decision,
                done=EpisodeOutcome("script_completed", 0.0, True, {"waypoints": len(self.waypoints)})
                if over
                else None,
                status="done",
            )
        if reached:
            decision = {"event": "waypoint_reached", "waypoint": self._index}
            self._index += 1
            self._target_at = None
            goal = self.waypoints[self._index]
        step = self.max_speed * self.dt
        for g, v in goal.items():  # move the commanded target towards the waypoint at bounded speed
            cur = self._target.setdefault(g, np.array(frame.joint_pos[g], dtype=float))
            self._target[g] = cur + np.clip(v - cur, -step, step)
        if self._target_at is None and all(np.array_equal(self._target[g], v) for g, v in goal.items()):
            self._target_at = frame.time
        return LearnerStep(
            command=self._target_copy(),
            decision=decision,
            status=f"following its script: waypoint {self._index + 1} of {len(self.waypoints)}",
        )

    def _target_copy(self) -> dict[str, np.ndarray]:
        return {g: v.copy() for g, v in self._target.items()}

    def update(self, frame: SensorFrame) -> None:
        """Nothing to learn."""

    def end_episode(self, outcome: EpisodeOutcome) -> None:
        self.episodes_run += 1

    def state_dict(self) -> dict[str, Any]:
        return {"episodes_run": self.episodes_run}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.episodes_run = int(state["episodes_run"])


CHECKS: dict[str, Check] = {
    "waypoints": NOT_EMPTY,
    "max_speed": POSITIVE,
    "tolerance": POSITIVE,
    "linger": NON_NEGATIVE,
    "dt": POSITIVE,
    "settle_s": POSITIVE,
}


def scripted_config_from_mapping(table: Mapping[str, Any]) -> dict[str, Any]:
    """ScriptedLearner's keyword arguments from a protocol's `[learner.config]`, strictly (learning.learner_config)."""
    return parse_config(ScriptedLearner, table, {ScriptedLearner: CHECKS})
