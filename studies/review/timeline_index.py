"""TimelineIndex: a finished session recording as seekable arrays, for review at any time t.

Opening scans the file once (`studies.review.chunks`): it keeps the times and locations of poses, joint
states and camera images, and decodes the sparse channels (study events, learner decisions, inputs other
than drags) into lists. A seek then decodes only the messages at t: the latest /tf message at or before
t over the static bodies' poses (written once, with the scene), the latest image, the latest decision.
A salvaged file is reviewed like any other, up to its last complete chunk.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim.geometry import GeomSpec, Pose
from studies.recording import channels as ch
from studies.recording.frame_tree import compose
from studies.recording.reader import _transforms, proto_fields
from studies.review.chunks import ChunkFile
from studies.review.markers import Marker, markers_of
from studies.review.scene import decode_scene_update, robot_of

_DRAGS = (b'"kind": "drag"', b'"kind":"drag"')  # as SessionLog writes drags, and as json.dumps would


@dataclass(frozen=True)
class Timed:
    """One decoded message of a sparse channel: session time [s] and its JSON payload."""

    t: float
    data: dict[str, Any]


def _latest(times: np.ndarray, ns: int) -> int:
    """Index of the last time <= ns, or -1."""
    return int(np.searchsorted(times, ns, side="right")) - 1


class TimelineIndex:
    """Open with `TimelineIndex.open(path)`; times are session seconds, as recorded."""

    def __init__(self, path: Path, file: ChunkFile, refs, kept) -> None:
        self.path, self._file = path, file
        self.metadata: dict[str, Any] = {}
        self.geoms: list[GeomSpec] = []
        self.events: list[Timed] = []
        self.decisions: list[Timed] = []
        self.inputs: list[Timed] = []
        input_ns: list[int] = []
        for topic, ns, data in kept:
            t = ns / 1e9
            if topic == ch.TOPIC_SCENE:
                if not self.geoms:
                    self.geoms = decode_scene_update(data)
            elif topic == ch.TOPIC_SESSION_METADATA:
                self.metadata = self.metadata or json.loads(data)
            elif topic == ch.TOPIC_STUDY_EVENTS:
                self.events.append(Timed(t, json.loads(data)))
            elif topic == ch.TOPIC_LEARNER_DECISIONS:
                self.decisions.append(Timed(t, json.loads(data)))
            elif topic == ch.TOPIC_HUMAN_INPUTS:
                self.inputs.append(Timed(t, json.loads(data)))
                input_ns.append(ns)
        salvage = file.metadata_records().get(ch.METADATA_SALVAGE, {})
        self.recovered = salvage.get("recovered") == "true"
        self.decision_times = np.array([d.t for d in self.decisions])
        self.input_times = np.array([d.t for d in self.inputs])
        self._tf = refs[ch.TOPIC_TF].arrays() if ch.TOPIC_TF in refs else None
        self._joints = refs[ch.TOPIC_JOINT_STATES].arrays() if ch.TOPIC_JOINT_STATES in refs else None
        every_input = refs[ch.TOPIC_HUMAN_INPUTS].arrays()[0] if ch.TOPIC_HUMAN_INPUTS in refs else np.zeros(0)
        not_drags = np.array(input_ns, dtype=np.int64)
        self.drag_times = every_input[~np.isin(every_input, not_drags)] / 1e9  # the drags' times only
        self.cameras = {
            topic[len(ch.CAMERA_TOPIC_PREFIX) : -len(ch.CAMERA_TOPIC_SUFFIX)]: r.arrays()
            for topic, r in refs.items()
            if ch.is_camera_topic(topic)
        }
        self.static_poses, self.moving = self._split_static()
        stats = file.summary.statistics
        self.start = stats.message_start_time / 1e9 if stats and stats.message_count else 0.0
        self.end = stats.message_end_time / 1e9 if stats and stats.message_count else 0.0
        self.scenario = str(self.metadata.get("scenario", ""))
        self.robot = robot_of(self.scenario)
        self.markers: list[Marker] = markers_of(self.events, self.decisions, self.inputs, self.scenario)

    @classmethod
    def open(cls, path: str | os.PathLike) -> TimelineIndex:
        path = Path(path)
        file = ChunkFile(path)
        sparse = {ch.TOPIC_SCENE, ch.TOPIC_SESSION_METADATA, ch.TOPIC_STUDY_EVENTS, ch.TOPIC_LEARNER_DECISIONS}
        located = {ch.TOPIC_TF, ch.TOPIC_JOINT_STATES, *(t for t in file.topic_of.values() if ch.is_camera_topic(t))}

        def keep(topic: str, data: bytes) -> bool:
            # drags are many and shown only as "dragging": their times are enough
            return topic != ch.TOPIC_HUMAN_INPUTS or not any(d in data[:80] for d in _DRAGS)

        try:
            refs, kept = file.scan(located, sparse | {ch.TOPIC_HUMAN_INPUTS}, keep)
            return cls(path, file, refs, kept)
        except BaseException:
            file.close()
            raise

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> TimelineIndex:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- poses ------------------------------------------------------------------------------------------
    def _tf_message(self, k: int) -> list[tuple[str, str, list[float], list[float]]]:
        _, chunks, offsets = self._tf
        return list(_transforms(self._file.message(int(chunks[k]), int(offsets[k]))))

    def _split_static(self) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], list[str]]:
        """Static bodies (in the first /tf message only, written with the scene) and moving ones."""
        if self._tf is None or len(self._tf[0]) == 0:
            return {}, []
        first = self._tf_message(0)
        later = {c for _, c, _, _ in self._tf_message(1)} if len(self._tf[0]) > 1 else set()
        world = compose({c: (parent, p, q) for parent, c, p, q in first})  # parent frames -> world poses
        static = {c: (np.array(p), np.array(q)) for c, (p, q) in world.items() if c not in later}
        moving = [c for _, c, _, _ in first if c in later]
        return static, moving

    def poses_at(self, t: float) -> list[Pose]:
        """Every recorded body's pose at t: static ones, then the latest /tf at or before t (empty before)."""
        if self._tf is None:
            return []
        k = _latest(self._tf[0], round(t * 1e9))
        if k < 0:
            return []
        latest = {c: (parent, p, q) for parent, c, p, q in self._tf_message(k)}
        if k > 0:  # the first message holds every body; later ones the moving bodies only
            first = {c: (parent, p, q) for parent, c, p, q in self._tf_message(0)}
            latest = {**first, **latest}
        # In parent frames (the body tree); composed to world poses, as SessionReader.poses_at does.
        return [Pose(name, np.array(p), np.array(q)) for name, (p, q) in compose(latest).items()]

    def pose_time_at(self, t: float) -> float | None:
        """The time of the /tf message `poses_at(t)` shows."""
        if self._tf is None:
            return None
        k = _latest(self._tf[0], round(t * 1e9))
        return None if k < 0 else float(self._tf[0][k]) / 1e9

    # -- the rest of the moment -------------------------------------------------------------------------
    def joint_states_at(self, t: float) -> dict[str, Any] | None:
        if self._joints is None:
            return None
        k = _latest(self._joints[0], round(t * 1e9))
        if k < 0:
            return None
        _, chunks, offsets = self._joints
        return json.loads(self._file.message(int(chunks[k]), int(offsets[k])))

    def joint_states(self) -> tuple[np.ndarray, np.ndarray]:
        """Every joint-state sample: times (N,) [s] and positions (N, J) (for re-simulation checks)."""
        if self._joints is None:
            return np.zeros(0), np.zeros((0, 0))
        times, chunks, offsets = self._joints
        rows = [
            json.loads(self._file.message(int(c), int(o)))["position"] for c, o in zip(chunks, offsets, strict=True)
        ]
        return times / 1e9, np.array(rows, dtype=float)

    def image_at(self, camera: str, t: float) -> tuple[float, bytes, str] | None:
        """(time, encoded bytes, format) of the camera's latest image at or before t."""
        refs = self.cameras.get(camera)
        if refs is None:
            raise KeyError(f"no camera {camera!r} in {self.path.name}; cameras: {sorted(self.cameras)}")
        k = _latest(refs[0], round(t * 1e9))
        if k < 0:
            return None
        data = self._file.message(int(refs[1][k]), int(refs[2][k]))
        fields = dict(proto_fields(data))
        return float(refs[0][k]) / 1e9, bytes(fields.get(2, b"")), bytes(fields.get(3, b"png")).decode()

    def decision_at(self, t: float) -> Timed | None:
        k = _latest(self.decision_times, t + 1e-9)
        return self.decisions[k] if k >= 0 else None

    def inputs_until(self, t: float, n: int = 6) -> list[Timed]:
        """The last n non-drag inputs at or before t."""
        k = _latest(self.input_times, t + 1e-9)
        return self.inputs[max(0, k - n + 1) : k + 1] if k >= 0 else []

    def dragging_at(self, t: float, within: float = 0.1) -> bool:
        k = _latest(self.drag_times, t + 1e-9)
        return k >= 0 and t - self.drag_times[k] <= within

    def outcomes_until(self, t: float) -> list[Timed]:
        """The episode ends at or before t."""
        return [e for e in self.events if e.t <= t + 1e-9 and e.data.get("event") == "episode_end"]

    def reward_series(self, t: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(times, cumulative episode reward, cumulative learner reward events) up to t (all if None)."""
        end = self.end if t is None else t
        ends = [e for e in self.outcomes_until(end)]
        rewards = [d for d in self.decisions if d.t <= end + 1e-9 and d.data.get("decision") == "reward"]
        times = sorted({self.start, end, *(e.t for e in ends), *(d.t for d in rewards)})
        x = np.array(times, dtype=float)
        end_t = np.array([e.t for e in ends])
        end_r = np.cumsum([float(e.data.get("details", {}).get("reward", 0.0)) for e in ends])
        rew_t = np.array([d.t for d in rewards])
        cum = np.array([end_r[k] if (k := _latest(end_t, ti + 1e-9)) >= 0 else 0.0 for ti in x])
        count = np.array([_latest(rew_t, ti + 1e-9) + 1 for ti in x], dtype=float)
        return x, cum, count
