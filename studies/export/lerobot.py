"""`export_lerobot`: sessions as one LeRobot v3.0 dataset, written frame by frame.

    meta/info.json                         codebase_version v3.0, fps, features (dtype, shape, names)
    meta/stats.json                        min, max, mean, std, count per feature
    meta/tasks.parquet                     task (the index) -> task_index: one task per protocol phase
    meta/episodes/chunk-000/file-000.parquet   one row per episode: length, frame range, video range
    data/chunk-000/file-000.parquet        one row per recorded joint state
    videos/observation.images.<camera>/chunk-000/file-000.mp4   one frame per row, H.264

Layout and names as LeRobot's `lerobot/datasets/utils.py` (DEFAULT_DATA_PATH, DEFAULT_VIDEO_PATH,
DEFAULT_EPISODES_PATH) and `utils/constants.py` (DEFAULT_FEATURES) define them; docs/export.md says what
each column means here.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from studies.export.errors import ExportError
from studies.export.frames import Frame, RecordingLayout, free_objects, layout_of, session_frames
from studies.export.lerobot_schema import (
    CODEBASE_VERSION,
    DATA_PATH,
    EPISODES_PATH,
    VIDEO_PATH,
    data_schema,
    episodes_schema,
    features,
    write_tasks,
)
from studies.export.source import ExportSource
from studies.export.stats import RunningStats
from studies.export.table_writer import TableWriter
from studies.export.tasks import task_text
from studies.recording.reader import SessionReader

STATS_BATCH = 4096  # frames gathered before the running statistics take them


def _fps(reader: SessionReader) -> int:
    times = [m.t for _, m in zip(range(2), reader.messages("/joint_states"), strict=False)]
    if len(times) < 2 or times[1] <= times[0]:
        raise ExportError(f"{reader.path}: fewer than two joint states: no frame rate to tell")
    return round(1.0 / (times[1] - times[0]))


def _layouts(source: ExportSource) -> tuple[RecordingLayout, int]:
    layout, fps = None, None
    for s in source.sessions:
        with SessionReader(s.mcap) as reader:
            here, rate = layout_of(reader), _fps(reader)
        if layout is not None and (here.names, here.cameras, rate) != (layout.names, layout.cameras, fps):
            raise ExportError(f"{s.mcap}: its joints, cameras or rate differ from the first session's; export apart")
        layout, fps = here, rate
    assert layout is not None and fps is not None
    return layout, fps


class _Dataset:
    """The files of one dataset being written; `frame()` takes frames in order, `close()` the rest."""

    def __init__(self, out: Path, source: ExportSource, layout: RecordingLayout, fps: int) -> None:
        from studies.export.video import CameraVideo

        self.out, self.layout, self.fps = out, layout, fps
        self.meta = {"dyad.protocol": source.protocol_name, "dyad.protocol_hash": source.protocol_hash}
        n = len(layout.names)
        self.data = TableWriter(out / DATA_PATH.format(chunk_index=0, file_index=0), data_schema(n), self.meta)
        self.videos = {
            f"observation.images.{cam}": CameraVideo(
                out / VIDEO_PATH.format(video_key=f"observation.images.{cam}", chunk_index=0, file_index=0), fps, h, w
            )
            for cam, (h, w) in layout.cameras.items()
        }
        self.stats = {k: RunningStats() for k in ("observation.state", "observation.velocity", "action", "scalars")}
        self.image_stats = {k: RunningStats(reduce=(1, 2)) for k in self.videos}
        self._held: dict[str, tuple[np.ndarray | None, int]] = {k: (None, 0) for k in self.videos}
        self._batch: dict[str, list] = {k: [] for k in self.stats}
        self.tasks: dict[str, int] = {}
        self.episodes: list[dict[str, Any]] = []
        self.index = 0

    def begin_episode(self, task: str, extra: dict[str, Any]) -> None:
        task_index = self.tasks.setdefault(task, len(self.tasks))
        self.episodes.append({"episode_index": len(self.episodes), "tasks": [task], "length": 0,
                              "dataset_from_index": self.index, "task_index": task_index, **extra})  # fmt: skip

    def frame(self, f: Frame, action: list[float], done: bool) -> None:
        ep = self.episodes[-1]
        row = {
            "timestamp": ep["length"] / self.fps, "frame_index": ep["length"], "episode_index": ep["episode_index"],
            "index": self.index, "task_index": ep["task_index"], "observation.state": f.position,
            "observation.velocity": f.velocity, "action": action, "next.reward": 1.0 if f.card else 0.0,
            "next.done": done, "human.intervention": f.intervention, "session_time": f.t,
        }  # fmt: skip
        self.data.add(row)
        for key in ("observation.state", "observation.velocity", "action"):
            self._batch[key].append(row[key])
        self._batch["scalars"].append(
            [row["timestamp"], row["frame_index"], row["episode_index"], row["index"], row["task_index"],
             row["next.reward"], float(done), float(f.intervention), f.t]
        )  # fmt: skip
        if len(self._batch["scalars"]) >= STATS_BATCH:
            self._take_stats()
        for key, video in self.videos.items():
            image = f.images[key[len("observation.images.") :]]
            video.add(image)
            held, count = self._held[key]
            if held is image:
                self._held[key] = (held, count + 1)
            else:
                self._take_image(key)
                self._held[key] = (image, 1)
        ep["length"] += 1
        self.index += 1

    def _take_stats(self) -> None:
        for key, rows in self._batch.items():
            if rows:
                self.stats[key].update(np.array(rows, dtype=np.float64))
        self._batch = {k: [] for k in self.stats}

    def _take_image(self, key: str) -> None:
        held, count = self._held[key]
        if held is not None:
            self.image_stats[key].update(held[None].astype(np.float64) / 255.0, weight=count)

    def close(self) -> dict[str, Any]:
        self.data.close()
        for key, video in self.videos.items():
            video.close()
            self._take_image(key)
        self._take_stats()
        for ep in self.episodes:
            ep["dataset_to_index"] = ep["dataset_from_index"] + ep["length"]
            for key in self.videos:
                ep[f"videos/{key}/chunk_index"], ep[f"videos/{key}/file_index"] = 0, 0
                ep[f"videos/{key}/from_timestamp"] = ep["dataset_from_index"] / self.fps
                ep[f"videos/{key}/to_timestamp"] = ep["dataset_to_index"] / self.fps
        return self._write_meta()

    def _write_meta(self) -> dict[str, Any]:
        meta_dir = self.out / "meta"
        rows = TableWriter(self.out / EPISODES_PATH, episodes_schema(list(self.videos)), self.meta)
        for ep in self.episodes:
            rows.add({**ep, "data/chunk_index": 0, "data/file_index": 0,
                      "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})  # fmt: skip
        rows.close()
        write_tasks(meta_dir / "tasks.parquet", self.tasks, self.meta)
        scalars = ("timestamp", "frame_index", "episode_index", "index", "task_index", "next.reward", "next.done",
                   "human.intervention", "session_time")  # fmt: skip
        s = self.stats["scalars"].as_dict()
        stats: dict[str, Any] = {
            k: self.stats[k].as_dict() for k in ("observation.state", "observation.velocity", "action")
        }
        for i, name in enumerate(scalars):
            stats[name] = {k: ([v[i]] if k != "count" else v) for k, v in s.items()}
        for key, st in self.image_stats.items():
            stats[key] = st.as_dict(shape=(3, 1, 1))
        (meta_dir / "stats.json").write_text(json.dumps(stats, indent=2, sort_keys=True) + "\n")
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": self.layout.robot,
            "total_episodes": len(self.episodes),
            "total_frames": self.index,
            "total_tasks": len(self.tasks),
            "chunks_size": 1000,
            "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 200,
            "fps": self.fps,
            "splits": {"train": f"0:{len(self.episodes)}"},
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH if self.videos else None,
            "features": features(self.layout, self.fps, {k: v.codec_info for k, v in self.videos.items()}),
            "dyad": {"protocol": self.meta["dyad.protocol"], "protocol_hash": self.meta["dyad.protocol_hash"]},
        }
        (meta_dir / "info.json").write_text(json.dumps(info, indent=4) + "\n")
        return info


def action(frame: Frame, following: Frame | None) -> list[float]:
    """What moved the arm from `frame` to the `following` frame of its episode: the servos' position
    targets recorded with that frame (held over the steps between the two). For an arm a person holds,
    its servos follow their hand, so the target is where the person moved it. The last frame of an
    episode keeps its own targets. A recording made before targets were recorded gives the joint
    positions reached by the following frame (the last frame repeats its state)."""
    if following is None:
        return frame.command if frame.command is not None else frame.position
    return following.command if following.command is not None else following.position


def export_lerobot(source: ExportSource, out: Path) -> dict[str, Any]:
    """Write the dataset into `out`; returns its info.json. One episode per recorded episode with frames."""
    layout, fps = _layouts(source)
    dataset = _Dataset(out, source, layout, fps)
    try:
        for s in source.sessions:
            starts = [e.started_at_sim for e in s.episodes]
            tasks = [task_text(s.study.protocol_name, s.study.protocol_hash, e.phase) for e in s.episodes]
            with SessionReader(s.mcap) as reader:
                objects = free_objects(reader.metadata().get("scenario", ""))
                previous: Frame | None = None
                for f in session_frames(reader, starts, objects, layout):
                    if previous is not None:
                        same = f.episode == previous.episode
                        dataset.frame(previous, action(previous, f if same else None), not same)
                    if previous is None or f.episode != previous.episode:
                        e = s.episodes[f.episode]
                        dataset.begin_episode(tasks[f.episode], _episode_columns(s, e))
                    previous = f
                if previous is not None:
                    dataset.frame(previous, action(previous, None), True)
    finally:
        info = dataset.close()
    return info


def _episode_columns(s, e) -> dict[str, Any]:
    """The studio's own columns of an episode row: whose, which phase, how it ended."""
    return {"dyad.session": s.key, "dyad.participant": s.participant.code, "dyad.group": s.participant.group or "",
            "dyad.phase": e.phase, "dyad.phase_episode": int(e.data.get("phase_episode", -1)) if e.data else -1,
            "dyad.outcome": e.outcome, "dyad.reward": float(e.reward), "dyad.success": e.success}  # fmt: skip
