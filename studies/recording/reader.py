"""Read a finished session recording back: metadata, topic counts, messages by time, world poses at a time."""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import SeekingReader, make_reader

from studies.recording import channels as ch
from studies.recording.errors import RecordingError
from studies.recording.frame_tree import compose
from studies.recording.salvage import unreadable_message


@dataclass(frozen=True, slots=True)
class RecordedMessage:
    """One recorded message. `data` is a dict for JSON channels, the encoded bytes otherwise."""

    topic: str
    t: float  # simulation seconds (MCAP log_time / 1e9)
    schema_name: str
    data: Any


# --- Minimal protobuf wire-format decoding, for foxglove.FrameTransforms only. ---
# foxglove-sdk can encode but not decode, and the protobuf package is not a dependency; the wire
# format of these few messages is small and fixed by the published Foxglove .proto files:
#   FrameTransforms { repeated FrameTransform transforms = 1; }
#   FrameTransform  { Timestamp timestamp = 1; string parent_frame_id = 2; string child_frame_id = 3;
#                     Vector3 translation = 4; Quaternion rotation = 5; }
#   Vector3 { double x = 1; double y = 2; double z = 3; }   Quaternion { double x, y, z, w = 1..4; }
# proto3 omits fields equal to their default, so every missing number is 0.0.

_DOUBLE = struct.Struct("<d")


def proto_fields(buf: bytes | memoryview) -> Iterator[tuple[int, Any]]:
    """(field number, value) pairs of one protobuf message; bytes for length-delimited fields."""
    mv = memoryview(buf)
    i, n = 0, len(mv)
    while i < n:
        key, i = _varint(mv, i)
        field, wire = key >> 3, key & 7
        if wire == 0:
            value, i = _varint(mv, i)
        elif wire == 1:
            value, i = _DOUBLE.unpack_from(mv, i)[0], i + 8
        elif wire == 2:
            size, i = _varint(mv, i)
            value, i = mv[i : i + size], i + size
        elif wire == 5:
            value, i = bytes(mv[i : i + 4]), i + 4
        else:
            raise RecordingError(f"unsupported protobuf wire type {wire}")
        yield field, value


def _varint(b: bytes | memoryview, i: int) -> tuple[int, int]:
    v = b[i]
    if v < 0x80:  # keys and short lengths: one byte, the common case
        return v, i + 1
    result, shift = v & 0x7F, 7
    while True:
        i += 1
        v = b[i]
        result |= (v & 0x7F) << shift
        if v < 0x80:
            return result, i + 1
        shift += 7


def _skip(b: bytes, i: int, wire: int) -> int:
    if wire == 0:
        return _varint(b, i)[1]
    if wire == 2:
        size, i = _varint(b, i)
        return i + size
    if wire in (1, 5):
        return i + (8 if wire == 1 else 4)
    raise RecordingError(f"unsupported protobuf wire type {wire}")


def _doubles(b: bytes, i: int, end: int, out: list[float]) -> list[float]:
    while i < end:
        key, i = _varint(b, i)
        field, wire = key >> 3, key & 7
        if wire == 1 and 1 <= field <= len(out):
            out[field - 1] = _DOUBLE.unpack_from(b, i)[0]
            i += 8
        else:
            i = _skip(b, i, wire)
    return out


def _transforms(b: bytes) -> Iterator[tuple[str, str, list[float], list[float]]]:
    """(parent, child, [x, y, z], [w, x, y, z]) per transform; hand-inlined, it is the replay hot path."""
    i, n = 0, len(b)
    while i < n:
        key, i = _varint(b, i)
        if key != 0x0A:  # not field 1 (transforms), length-delimited
            i = _skip(b, i, key & 7)
            continue
        size, i = _varint(b, i)
        end, parent, child = i + size, "", ""
        pos, xyzw = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]
        while i < end:
            k, i = _varint(b, i)
            field, wire = k >> 3, k & 7
            if wire != 2:
                i = _skip(b, i, wire)
                continue
            sz, i = _varint(b, i)
            if field == 2:
                parent = b[i : i + sz].decode()
            elif field == 3:
                child = b[i : i + sz].decode()
            elif field == 4:
                _doubles(b, i, i + sz, pos)
            elif field == 5:
                _doubles(b, i, i + sz, xyzw)
            i += sz
        yield parent, child, pos, [xyzw[3], xyzw[0], xyzw[1], xyzw[2]]


def decode_frame_transforms(data: bytes) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """Decode a foxglove.FrameTransforms message: [(parent, child, pos (3,), quat wxyz (4,))]."""
    return [(p, c, np.array(pos), np.array(q)) for p, c, pos, q in _transforms(bytes(data))]


def _ns(t: float | None) -> int | None:
    return None if t is None else max(0, round(t * 1e9))


class SessionReader:
    """Reads a finished recording through its index. Use `salvage()` first on a crashed one."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._file = open(self.path, "rb")  # noqa: SIM115 - kept open for the reader's lifetime
        try:
            self._reader = make_reader(self._file)
            summary = self._reader.get_summary() if isinstance(self._reader, SeekingReader) else None
        except (McapError, ValueError, struct.error) as exc:
            self._file.close()
            raise RecordingError(unreadable_message(self.path, exc)) from exc
        if summary is None or not summary.chunk_indexes:
            self._file.close()
            raise RecordingError(unreadable_message(self.path, "no summary or chunk index"))
        self._summary = summary
        self._poses: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> SessionReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def metadata(self) -> dict[str, Any]:
        """The session metadata, with its JSON types (from /session/metadata, else the "session" record)."""
        for msg in self.messages([ch.TOPIC_SESSION_METADATA]):
            return msg.data
        return dict(self.metadata_records().get(ch.METADATA_SESSION, {}))

    def metadata_records(self) -> dict[str, dict[str, str]]:
        """Every MCAP Metadata record, by name (string values)."""
        return {m.name: dict(m.metadata) for m in self._reader.iter_metadata()}

    @property
    def recovered(self) -> bool:
        """Whether this file was rebuilt by salvage() after a crash."""
        return self.metadata_records().get(ch.METADATA_SALVAGE, {}).get("recovered") == "true"

    def topics(self) -> dict[str, int]:
        """Message count per topic (topics with no message are absent)."""
        stats = self._summary.statistics
        counts: dict[str, int] = {}
        if stats is None:  # not written by us; count the slow way
            for msg in self.messages():
                counts[msg.topic] = counts.get(msg.topic, 0) + 1
            return counts
        for channel_id, n in stats.channel_message_counts.items():
            topic = self._summary.channels[channel_id].topic
            counts[topic] = counts.get(topic, 0) + n
        return counts

    def time_range(self) -> tuple[float, float] | None:
        """(first, last) message time in seconds, or None for an empty recording."""
        stats = self._summary.statistics
        if stats is None or stats.message_count == 0:
            return None
        return stats.message_start_time / 1e9, stats.message_end_time / 1e9

    def messages(
        self, topics: Iterable[str] | None = None, start: float | None = None, end: float | None = None
    ) -> Iterator[RecordedMessage]:
        """Messages in time order, optionally only `topics` and start <= t <= end (seconds)."""
        topic_list = [topics] if isinstance(topics, str) else (None if topics is None else list(topics))
        for schema, channel, message in self._reader.iter_messages(
            topics=topic_list, starting_at=_ns(start), ending_at=_ns(end)
        ):
            data: Any = message.data
            if channel.message_encoding == "json":
                data = json.loads(data)
            name = schema.name if schema is not None else ""
            yield RecordedMessage(channel.topic, message.log_time / 1e9, name, data)

    def poses_at(self, t: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Latest world pose {frame: (pos (3,), quat wxyz (4,))} at or before t, from /tf (frames seen by
        then): each frame's latest transform, composed up its parents (`frame_tree.compose`)."""
        if self._poses is None:
            self._poses = self._index_poses()
        ns = _ns(t)
        latest = {}
        for frame, (times, pos, quat, parent) in self._poses.items():
            k = int(np.searchsorted(times, ns, side="right")) - 1
            if k >= 0:
                latest[frame] = (parent, pos[k], quat[k])
        return {frame: (pos.copy(), quat.copy()) for frame, (pos, quat) in compose(latest).items()}

    def frame_parents(self) -> dict[str, str]:
        """The frame tree of /tf: {child: parent}, `world` for the roots (and for every frame of a file of
        format 1)."""
        if self._poses is None:
            self._poses = self._index_poses()
        return {frame: parent for frame, (_, _, _, parent) in self._poses.items()}

    def _index_poses(self) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, str]]:
        # Decode /tf once into per-frame arrays, so replay can ask for poses at any time cheaply. A frame
        # keeps one parent, its latest: the body tree of a model does not change within a session.
        rows: dict[str, tuple[list[int], list[list[float]], list[list[float]]]] = {}
        parents: dict[str, str] = {}
        for _, _, message in self._reader.iter_messages(topics=[ch.TOPIC_TF]):
            for parent, child, pos, quat in _transforms(message.data):
                times, ps, qs = rows.setdefault(child, ([], [], []))
                times.append(message.log_time)
                ps.append(pos)
                qs.append(quat)
                parents[child] = parent
        return {
            frame: (
                np.array(times, dtype=np.int64),
                np.array(ps, dtype=float),
                np.array(qs, dtype=float),
                parents[frame],
            )
            for frame, (times, ps, qs) in rows.items()
        }
