"""What a session writes to its MCAP file, and how often: the recording consumes the session's events.

Rates are per simulated second: body transforms at `tf_hz` (each body in its parent body's frame, the
model's body tree), joint states at `joint_hz` (with the servos' position targets
then, `command`), camera images at `image_hz`; every human input, learner
decision and study event as it happens. The session's log lines go to /log (foxglove.Log) as they happen:
its state changes (session, phase and episode start and end, a live session paused and resumed) at level
info, warnings (a rejected input) at level warning.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.inputs import Drag, HumanInput, input_to_dict
from sim.world import World
from studies.recording.channels import (
    TOPIC_HUMAN_INPUTS,
    TOPIC_JOINT_STATES,
    TOPIC_LEARNER_DECISIONS,
    TOPIC_STUDY_EVENTS,
)
from studies.recording.writer import SessionRecorder


@dataclass(frozen=True)
class LogRates:
    tf_hz: float = 20.0
    joint_hz: float = 50.0
    image_hz: float = 1.0


class SessionLog:
    def __init__(self, recorder: SessionRecorder, world: World, participant: str, learner: str, rates: LogRates):
        self.recorder, self.world, self.participant, self.learner = recorder, world, participant, learner
        self.rates = rates
        self._next = {"tf": 0.0, "joint": 0.0, "image": 0.0}
        self._last_image_time: float | None = None
        names = [n for g in world.groups for n in world.joint_names(g)]
        self._joint_names = names
        self._robot = world.robot
        self._parents = world.frame_parents()  # the body tree /tf is written in
        # The servos' position targets, in `names` order (one actuator per joint): what the learner
        # commanded, or in teach mode the held arm's own position (its servos follow the person's hand).
        self._ctrl = np.concatenate([g.actuators for g in world.index.groups.values()])
        self._phase: str | None = None  # the phase under way, for its start and end lines on /log
        self._started = False
        self._drag_prefix = (json.dumps({"participant": participant, "kind": "drag"})[:-1] + ', "target": [').encode()
        self._joint_prefix = (
            json.dumps({"robot": self._robot, "names": names}, separators=(",", ":"))[:-1] + ',"position":['
        ).encode()
        # Each group's servo targets change when the learner moves that group (the head tracks while the arms
        # rest): their text is kept per group, from the last message where they were the same.
        ends = np.cumsum([len(g.actuators) for g in world.index.groups.values()])
        self._ctrl_groups = [(int(a), int(b)) for a, b in zip(np.r_[0, ends[:-1]], ends, strict=True) if b > a]
        self._command_texts: list[tuple[bytes, str]] = [(b"", "")] * len(self._ctrl_groups)
        # Every episode restarts the world's clock; the recording's timeline is the session's, so each
        # episode is written at `offset` + its simulated time.
        self.offset = 0.0

    def scene(self) -> None:
        t = self.offset + self.world.time
        if not self._started:  # a resumed session's new recording starts here too
            self._started = True
            self.recorder.write_log(
                t, "info", f"session started: participant {self.participant}, learner {self.learner}, "
                f"{self._robot} in {self.world.scenario.name}", name=LOG_SESSION,
            )  # fmt: skip
        self.recorder.write_scene(t, self.world.geometry())
        self.recorder.write_transforms(t, self.world.poses(), self._parents)
        self._next = {"tf": t, "joint": t, "image": t}

    def tick(self, obs) -> None:
        t = self.offset + obs.time
        if t >= self._next["joint"] - 1e-9:
            position = np.concatenate(list(obs.joint_pos.values()))
            velocity = np.concatenate(list(obs.joint_vel.values()))
            command = self.world.data.ctrl[self._ctrl]
            # a sum is finite only if every term is (an overflow of finite terms takes the general path)
            if np.isfinite(position.sum() + velocity.sum() + command.sum()):
                # Fixed shape: the JSON is a prefix and three number lists, no json.dumps (repr of a float
                # is valid JSON and round-trips exactly).
                texts = self._command_texts
                for k, (a, b) in enumerate(self._ctrl_groups):
                    key = command[a:b].tobytes()
                    if texts[k][0] != key:
                        texts[k] = (key, ",".join(map(repr, command[a:b].tolist())))
                text = b'],"command":[' + ",".join([txt for _, txt in texts]).encode() + b"]}"
                body = b'],"velocity":['.join(
                    (",".join(map(repr, position.tolist())).encode(), ",".join(map(repr, velocity.tolist())).encode())
                )
                self.recorder.write_json_bytes(TOPIC_JOINT_STATES, t, self._joint_prefix + body + text)
            else:  # never reached by a sane world; keep the message valid JSON (NaN becomes an error there)
                self.recorder.write_json(
                    TOPIC_JOINT_STATES,
                    t,
                    {
                        "robot": self._robot,
                        "names": self._joint_names,
                        "position": position.tolist(),
                        "velocity": velocity.tolist(),
                        "command": command.tolist(),
                    },
                )
            self._next["joint"] = t + 1.0 / self.rates.joint_hz
        if t >= self._next["tf"] - 1e-9:  # static bodies were written with the scene
            # world.poses(moving_only=True) as two arrays, without a Pose a body
            d, idx = self.world.data, self.world.index
            ids = idx.moving_bodies
            self.recorder.write_frames(t, idx.moving_names, d.xpos[ids], d.xquat[ids], self._parents)
            self._next["tf"] = t + 1.0 / self.rates.tf_hz
        if obs.images and t >= self._next["image"] - 1e-9 and obs.image_time != self._last_image_time:
            for cam, img in obs.images.items():
                self.recorder.write_image(self.offset + obs.image_time, cam, img)
            self._last_image_time = obs.image_time
            self._next["image"] = t + 1.0 / self.rates.image_hz

    def inputs(self, t: float, events: list[HumanInput], by: str | None = None) -> None:
        """The inputs applied in the step that ended at `t`; `by` names who gave them when the person did
        not (the session letting go of the person's hand at a round's end: "session")."""
        t += self.offset
        given = {} if by is None else {"by": by}
        for e in events:
            if not given and type(e) is Drag and e.orientation is None and all(map(math.isfinite, e.target)):
                # The commonest input, many a second while a hand moves: written without json.dumps.
                data = self._drag_prefix + ",".join(map(repr, map(float, e.target))).encode() + b"]}"
                self.recorder.write_json_bytes(TOPIC_HUMAN_INPUTS, t, data)
                continue
            self.recorder.write_json(
                TOPIC_HUMAN_INPUTS, t, {"participant": self.participant, **input_to_dict(e), **given}
            )

    def decision(self, t: float, decision: dict[str, Any]) -> None:
        name = str(decision.get("event", decision.get("decision", "decision")))
        self.recorder.write_json(
            TOPIC_LEARNER_DECISIONS, self.offset + t, {"learner": self.learner, "decision": name, "details": decision}
        )

    def event(self, t: float, event: str, phase: str | None = None, trial: int | None = None, **details) -> None:
        payload: dict[str, Any] = {"event": event, "details": details}
        if phase is not None:
            payload["phase"] = phase
        if trial is not None:
            payload["trial"] = trial
        self.recorder.write_json(TOPIC_STUDY_EVENTS, self.offset + t, payload)
        if event == "episode_start" and phase != self._phase:
            self._end_phase(t)
            if phase is not None:
                self._phase = phase
                self.info(t, f"phase {phase} started")
        self.info(t, _event_line(event, phase, trial, details))

    def info(self, t: float, message: str) -> None:
        """One line of the session's state on /log (level info)."""
        self.recorder.write_log(self.offset + t, "info", message, name=LOG_SESSION)

    def warn(self, t: float, message: str) -> None:
        self.recorder.write_log(self.offset + t, "warning", message, name=LOG_SESSION)

    def end(self, t: float, reason: str) -> None:
        """The session's last lines on /log: the phase under way ended, and the session with `reason`."""
        self._end_phase(t)
        self.info(t, f"session ended: {reason}")

    def _end_phase(self, t: float) -> None:
        if self._phase is not None:
            self.info(t, f"phase {self._phase} ended")
            self._phase = None


LOG_SESSION = "session"  # the `name` of the session's lines on /log (Foxglove's Log panel filters by it)


def _event_line(event: str, phase: str | None, trial: int | None, details: dict[str, Any]) -> str:
    """A study event as a log line: "episode 2 of training ended: success, reward 1"."""
    what, _, edge = event.rpartition("_")
    if edge in ("start", "end") and what:
        head = f"{what} {trial}" if trial is not None else what
        head += f" of {phase}" if phase is not None else ""
        line = f"{head} {'started' if edge == 'start' else 'ended'}"
    else:
        line = event.replace("_", " ") + (f" ({phase})" if phase is not None else "")
    shown = {k: v for k, v in details.items() if v is not None}
    if edge == "end" and "outcome" in shown:
        outcome = shown.pop("outcome")
        line += f": {outcome}" + "".join(f", {k} {v:g}" if isinstance(v, float) else f", {k} {v}"
                                         for k, v in shown.items())  # fmt: skip
    elif shown:
        line += ": " + ", ".join(f"{k} {v}" for k, v in shown.items())
    return line
