"""Read a finished session recording back: metadata, topic counts, messages by time, world poses at a time."""

from __future__ import annotations

import functools
import json
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import foxglove
import numpy as np
from foxglove import messages as fm
from google.protobuf import descriptor_pb2, descriptor_pool, empty_pb2, message_factory
from google.protobuf.message import DecodeError, Message
from google.protobuf.unknown_fields import UnknownFieldSet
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


# --- Protobuf: the Foxglove messages through the protobuf package. ---
# Typed classes come from the schemas, the FileDescriptorSets each MCAP file embeds (the reader's
# own files through `message_class`; bare bytes, as review_index and the exporters hold, through the
# foxglove-sdk's copy of the same schema). `proto_fields` is the schema-less view of any message.


def message_class(schema_name: str, schema_data: bytes) -> type[Message]:
    """The protobuf message class of a recorded schema (a serialised FileDescriptorSet), built once."""
    return _message_class(schema_name, bytes(schema_data))


@functools.cache
def _message_class(schema_name: str, schema_data: bytes) -> type[Message]:
    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema_data).file:
        pool.Add(file)
    try:
        return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))
    except KeyError as exc:
        raise RecordingError(f"schema {schema_name!r} is not in its FileDescriptorSet") from exc


def _sdk_class(schema: foxglove.Schema) -> type[Message]:
    return message_class(schema.name, schema.data)


_DOUBLE, _FIXED64, _FIXED32 = struct.Struct("<d"), struct.Struct("<Q"), struct.Struct("<I")


def proto_fields(buf: bytes | memoryview) -> Iterator[tuple[int, Any]]:
    """(field number, value) pairs of one protobuf message read without its schema (protobuf's
    UnknownFieldSet): ints for varints, floats for 64-bit fields (every such field here is a double),
    bytes for length-delimited fields and 32-bit ones."""
    try:
        fields = UnknownFieldSet(empty_pb2.Empty.FromString(bytes(buf)))
    except DecodeError as exc:
        raise RecordingError(f"not a protobuf message: {exc}") from exc
    for f in fields:
        if f.wire_type == 1:
            yield f.field_number, _DOUBLE.unpack(_FIXED64.pack(f.data))[0]
        elif f.wire_type == 5:
            yield f.field_number, _FIXED32.pack(f.data)
        elif f.wire_type in (0, 2):
            yield f.field_number, f.data
        else:
            raise RecordingError(f"unsupported protobuf wire type {f.wire_type}")


def _transforms(b: bytes, cls: type[Message] | None = None) -> Iterator[tuple[str, str, list[float], list[float]]]:
    """(parent, child, [x, y, z], [w, x, y, z]) per transform of a foxglove.FrameTransforms (`cls`: the
    file's class for it; the foxglove-sdk's by default)."""
    message = (cls or _sdk_class(fm.FrameTransforms.get_schema())).FromString(bytes(b))
    for tf in message.transforms:
        p, q = tf.translation, tf.rotation
        yield tf.parent_frame_id, tf.child_frame_id, [p.x, p.y, p.z], [q.w, q.x, q.y, q.z]


def decode_frame_transforms(data: bytes) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """Decode a foxglove.FrameTransforms message: [(parent, child, pos (3,), quat wxyz (4,))]."""
    return [(p, c, np.array(pos), np.array(q)) for p, c, pos, q in _transforms(data)]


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
        for schema, _, message in self._reader.iter_messages(topics=[ch.TOPIC_TF]):
            cls = message_class(schema.name, schema.data) if schema is not None else None
            for parent, child, pos, quat in _transforms(message.data, cls):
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
