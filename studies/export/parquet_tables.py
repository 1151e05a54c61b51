"""`export_parquet`: one Parquet table per recorded channel, every row keyed by session and time.

    joint_states.parquet      position, velocity, command (lists, in `names` order) per recorded joint state
    human_inputs.parquet      kind, body, target, point, button, colour and the whole input as JSON
    learner_decisions.parquet learner, decision and the decision's details as JSON
    study_events.parquet      event, phase, trial and details as JSON
    session_metadata.parquet  the session's metadata as JSON
    tf.parquet                one row per transform: parent, child, position [m], quaternion wxyz
    log.parquet               level, name, message
    camera_<name>.parquet     format and the encoded image
    scene.parquet             the foxglove.SceneUpdate as recorded (protobuf bytes)

Keys: `session` (`<study id>-<session id>`), `t` [s] on the session's timeline and `log_time_ns` (the
MCAP log time, exact). Rows are written in a session's time order, a row group at a time.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from studies.export.source import ExportSource
from studies.export.table_writer import ROW_GROUP_ROWS, TableWriter
from studies.recording import channels as ch
from studies.recording.reader import SessionReader, decode_frame_transforms, proto_fields

LOG_FIELDS = {2: "level", 3: "message", 4: "name"}  # foxglove.Log: timestamp = 1, level, message, name, file, line
IMAGE_FIELDS = {2: "data", 3: "format", 4: "frame"}  # foxglove.CompressedImage
IMAGE_ROW_GROUP_ROWS = 256  # encoded images and scenes run to kilobytes a row: fewer to a row group


def table_name(topic: str) -> str:
    """`/camera/pickup_camera/compressed` -> `camera_pickup_camera`, `/learner/decisions` -> `learner_decisions`."""
    if ch.is_camera_topic(topic):
        return "camera_" + topic[len(ch.CAMERA_TOPIC_PREFIX) : -len(ch.CAMERA_TOPIC_SUFFIX)]
    return topic.strip("/").replace("/", "_") or "root"


def _schemas() -> dict[str, Any]:
    import pyarrow as pa

    key = [("session", pa.string()), ("t", pa.float64()), ("log_time_ns", pa.int64())]
    floats, text = pa.list_(pa.float64()), pa.string()
    return {
        ch.TOPIC_JOINT_STATES: pa.schema([*key, ("robot", text), ("names", pa.list_(text)), ("position", floats),
                                          ("velocity", floats), ("command", floats)]),
        ch.TOPIC_HUMAN_INPUTS: pa.schema([*key, ("participant", text), ("kind", text), ("body", text),
                                          ("target", floats), ("point", floats), ("button", text), ("colour", text),
                                          ("by", text), ("data", text)]),
        ch.TOPIC_LEARNER_DECISIONS: pa.schema([*key, ("learner", text), ("decision", text), ("data", text)]),
        ch.TOPIC_STUDY_EVENTS: pa.schema([*key, ("event", text), ("phase", text), ("trial", pa.int64()),
                                          ("data", text)]),
        ch.TOPIC_SESSION_METADATA: pa.schema([*key, ("data", text)]),
        ch.TOPIC_TF: pa.schema([*key, ("parent", text), ("child", text), ("x", pa.float64()), ("y", pa.float64()),
                                ("z", pa.float64()), ("qw", pa.float64()), ("qx", pa.float64()), ("qy", pa.float64()),
                                ("qz", pa.float64())]),
        ch.TOPIC_LOG: pa.schema([*key, ("level", pa.int64()), ("name", text), ("message", text)]),
        "camera": pa.schema([*key, ("camera", text), ("format", text), ("data", pa.binary())]),
        "other": pa.schema([*key, ("schema", text), ("data", pa.binary())]),
    }  # fmt: skip


def _floats(v: Any) -> list[float] | None:
    return [float(x) for x in v] if isinstance(v, list) and all(isinstance(x, int | float) for x in v) else None


def _json(d: Any) -> str:
    return json.dumps(d, separators=(",", ":"), allow_nan=False)


def _rows(topic: str, key: dict[str, Any], msg: Any) -> list[dict[str, Any]]:
    d = msg.data
    if topic == ch.TOPIC_JOINT_STATES:
        return [{**key, "robot": d.get("robot"), "names": d.get("names"), "position": d.get("position"),
                 "velocity": d.get("velocity"), "command": _floats(d.get("command"))}]  # fmt: skip
    if topic == ch.TOPIC_HUMAN_INPUTS:
        body = d.get("body")
        return [{**key, "participant": d.get("participant"), "kind": d.get("kind"),
                 "body": body if isinstance(body, str) else None, "target": _floats(d.get("target")),
                 "point": _floats(d.get("point")), "button": d.get("button"), "colour": d.get("colour"),
                 "by": d.get("by"), "data": _json(d)}]  # fmt: skip
    if topic == ch.TOPIC_LEARNER_DECISIONS:
        return [{**key, "learner": d.get("learner"), "decision": d.get("decision"), "data": _json(d)}]
    if topic == ch.TOPIC_STUDY_EVENTS:
        trial = d.get("trial")
        return [{**key, "event": d.get("event"), "phase": d.get("phase"),
                 "trial": trial if isinstance(trial, int) else None, "data": _json(d)}]  # fmt: skip
    if topic == ch.TOPIC_SESSION_METADATA:
        return [{**key, "data": _json(d)}]
    if topic == ch.TOPIC_TF:
        return [{**key, "parent": p, "child": c, "x": pos[0], "y": pos[1], "z": pos[2], "qw": q[0], "qx": q[1],
                 "qy": q[2], "qz": q[3]} for p, c, pos, q in decode_frame_transforms(d)]  # fmt: skip
    if topic == ch.TOPIC_LOG:
        f = {LOG_FIELDS[k]: v for k, v in proto_fields(d) if k in LOG_FIELDS}
        level = f.get("level", 0)
        return [{**key, "level": int(level), "name": bytes(f.get("name", b"")).decode(),
                 "message": bytes(f.get("message", b"")).decode()}]  # fmt: skip
    if ch.is_camera_topic(topic):
        f = {IMAGE_FIELDS[k]: v for k, v in proto_fields(d) if k in IMAGE_FIELDS}
        return [{**key, "camera": bytes(f.get("frame", b"")).decode(), "format": bytes(f.get("format", b"")).decode(),
                 "data": bytes(f.get("data", b""))}]  # fmt: skip
    return [{**key, "schema": msg.schema_name, "data": bytes(d) if not isinstance(d, dict) else _json(d).encode()}]


def export_parquet(source: ExportSource, out: Path) -> dict[str, int]:
    """Write a table per channel into `out`; returns rows per table."""
    schemas = _schemas()
    meta = {"dyad.protocol": source.protocol_name, "dyad.protocol_hash": source.protocol_hash}
    writers: dict[str, TableWriter] = {}
    try:
        for s in source.sessions:
            with SessionReader(s.mcap) as reader:
                for msg in reader.messages():
                    name = table_name(msg.topic)
                    writer = writers.get(name)
                    if writer is None:
                        kind = (
                            msg.topic
                            if msg.topic in schemas
                            else ("camera" if ch.is_camera_topic(msg.topic) else "other")
                        )
                        rows = IMAGE_ROW_GROUP_ROWS if kind in ("camera", "other") else ROW_GROUP_ROWS
                        writer = writers[name] = TableWriter(out / f"{name}.parquet", schemas[kind], meta, rows)
                    key = {"session": s.key, "t": msg.t, "log_time_ns": round(msg.t * 1e9)}
                    for row in _rows(msg.topic, key, msg):
                        writer.add(row)
    finally:
        for w in writers.values():
            w.close()
    return {name: w.rows for name, w in sorted(writers.items())}
