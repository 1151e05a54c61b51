"""The LeRobot v3.0 format as this export writes it: paths, features (info.json) and Arrow schemas.

Paths and the five index features are LeRobot's own (`lerobot/datasets/utils.py`, `utils/constants.py`
DEFAULT_FEATURES); the rest are this studio's recordings: joint positions and velocities, the action
that moved the arm, the person's card (the reward) and their hold on the arm (an intervention).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"

ACTION_DESCRIPTION = (
    "What moved the arm to the next frame: the joint position targets [rad; the finger in m] its servos "
    "held over that interval, i.e. the learner's command. While human.intervention is true the person's "
    "guidance moved the arm: the servos of the arm they hold follow their hand (kinesthetic teaching), so "
    "its targets are where the person moved it. The last frame of an episode keeps its own targets."
)


def features(layout: Any, fps: int, videos: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """info.json's `features`: dtype, shape and names of every column and video."""
    names = list(layout.names)
    n = len(names)

    def scalar(dtype: str, description: str) -> dict[str, Any]:
        return {"dtype": dtype, "shape": [1], "names": None, "description": description}

    out: dict[str, dict[str, Any]] = {
        "observation.state": {"dtype": "float32", "shape": [n], "names": names,
                              "description": "Joint positions [rad; the finger in m] from /joint_states."},
        "observation.velocity": {"dtype": "float32", "shape": [n], "names": names,
                                 "description": "Joint velocities [rad/s; m/s] from /joint_states."},
        "action": {"dtype": "float32", "shape": [n], "names": names, "description": ACTION_DESCRIPTION},
        "next.reward": scalar("float32", "The human reward: 1 while the person shows the white card, else 0."),
        "next.done": scalar("bool", "The last frame of its episode."),
        "human.intervention": scalar("bool", "The person holds a robot link (teach mode): the action is theirs."),
        "session_time": scalar("float64", "Time on the session's recording [s] (its MCAP log time)."),
    }  # fmt: skip
    for key, info in videos.items():
        h, w = info["video.height"], info["video.width"]
        out[key] = {
            "dtype": "video",
            "shape": [h, w, 3],
            "names": ["height", "width", "channels"],
            "info": info,
            "description": "The camera's recorded images (1 Hz in the studio), each held until the next.",
        }
    out.update({
        "timestamp": scalar("float32", f"Seconds from the episode's first frame: frame_index / {fps}."),
        "frame_index": scalar("int64", "Frame within the episode."),
        "episode_index": scalar("int64", "Episode within the dataset."),
        "index": scalar("int64", "Frame within the dataset."),
        "task_index": scalar("int64", "The task (the protocol's phase) in meta/tasks.parquet."),
    })  # fmt: skip
    return out


def data_schema(n: int) -> Any:
    import pyarrow as pa

    vec = pa.list_(pa.float32(), n)
    return pa.schema([
        ("observation.state", vec), ("observation.velocity", vec), ("action", vec),
        ("next.reward", pa.float32()), ("next.done", pa.bool_()), ("human.intervention", pa.bool_()),
        ("session_time", pa.float64()), ("timestamp", pa.float32()), ("frame_index", pa.int64()),
        ("episode_index", pa.int64()), ("index", pa.int64()), ("task_index", pa.int64()),
    ])  # fmt: skip


def episodes_schema(video_keys: list[str]) -> Any:
    import pyarrow as pa

    fields = [
        ("episode_index", pa.int64()), ("tasks", pa.list_(pa.string())), ("length", pa.int64()),
        ("data/chunk_index", pa.int64()), ("data/file_index", pa.int64()),
        ("dataset_from_index", pa.int64()), ("dataset_to_index", pa.int64()),
    ]  # fmt: skip
    for key in video_keys:
        fields += [
            (f"videos/{key}/chunk_index", pa.int64()),
            (f"videos/{key}/file_index", pa.int64()),
            (f"videos/{key}/from_timestamp", pa.float64()),
            (f"videos/{key}/to_timestamp", pa.float64()),
        ]
    fields += [
        ("meta/episodes/chunk_index", pa.int64()), ("meta/episodes/file_index", pa.int64()),
        ("task_index", pa.int64()), ("dyad.session", pa.string()), ("dyad.participant", pa.string()),
        ("dyad.group", pa.string()), ("dyad.phase", pa.string()), ("dyad.phase_episode", pa.int64()),
        ("dyad.outcome", pa.string()), ("dyad.reward", pa.float64()), ("dyad.success", pa.bool_()),
    ]  # fmt: skip
    return pa.schema(fields)


def write_tasks(path: Path, tasks: dict[str, int], metadata: dict[str, str]) -> None:
    """meta/tasks.parquet as pandas writes LeRobot's: `task_index` with the task as the frame's index
    (the `pandas` metadata names it), so `pd.read_parquet` gives LeRobot's task -> task_index table."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object",
                            "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
             "metadata": None},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }  # fmt: skip
    table = pa.table({"task_index": pa.array(list(tasks.values()), pa.int64()), "task": pa.array(list(tasks))})
    table = table.replace_schema_metadata({"pandas": json.dumps(pandas_meta), **metadata})
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path, compression="zstd")
