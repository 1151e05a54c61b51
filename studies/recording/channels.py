"""The session recording format in one place: version, topic names, schema names and JSON Schemas."""

from __future__ import annotations

import json
from typing import Any

# Bump when a topic, a schema or the meaning of a field changes, so readers can tell old files apart.
# 2: /tf holds each body in its parent body's frame (the model's body tree, roots under `world`), and
#    /log the session's state changes; 1: every transform's parent was `world`. Readers compose the tree
#    (frame_tree.compose), so files of both versions give the same world poses.
RECORDING_FORMAT_VERSION = 2

# Foxglove well-known channels (protobuf, written by foxglove-sdk). Foxglove recognises these
# schemas by exact name only, so the names below must not change.
TOPIC_TF = "/tf"
TOPIC_SCENE = "/scene"
TOPIC_LOG = "/log"
CAMERA_TOPIC_PREFIX = "/camera/"
CAMERA_TOPIC_SUFFIX = "/compressed"

SCHEMA_FRAME_TRANSFORMS = "foxglove.FrameTransforms"
SCHEMA_SCENE_UPDATE = "foxglove.SceneUpdate"
SCHEMA_COMPRESSED_IMAGE = "foxglove.CompressedImage"
SCHEMA_LOG = "foxglove.Log"

# The root of the frame tree: the parent of the model's root bodies.
WORLD_FRAME = "world"

# Dyad JSON channels.
TOPIC_JOINT_STATES = "/joint_states"
TOPIC_HUMAN_INPUTS = "/human_inputs"
TOPIC_LEARNER_DECISIONS = "/learner/decisions"
TOPIC_STUDY_EVENTS = "/study/events"
TOPIC_SESSION_METADATA = "/session/metadata"

# Metadata record names (MCAP Metadata records, string values only).
METADATA_SESSION = "session"
METADATA_SALVAGE = "salvage"

_DRAFT = "https://json-schema.org/draft/2020-12/schema"
_NUMBERS = {"type": "array", "items": {"type": "number"}}

# Schemas require the fields every consumer relies on and allow extra ones, so a module can add a
# field without a format bump; a field's meaning changing needs RECORDING_FORMAT_VERSION + 1.
JOINT_STATES_SCHEMA: dict[str, Any] = {
    "$schema": _DRAFT,
    "title": "dyad.JointStates",
    "description": "Joint positions (and optionally velocities, efforts) of one robot at one instant.",
    "type": "object",
    "properties": {
        "robot": {"type": "string", "description": "Robot (arm) name."},
        "names": {"type": "array", "items": {"type": "string"}},
        "position": {**_NUMBERS, "description": "Joint positions [rad or m], same order as names."},
        "velocity": {**_NUMBERS, "description": "Joint velocities [rad/s or m/s]."},
        "effort": {**_NUMBERS, "description": "Joint torques or forces [N m or N]."},
        "command": {
            **_NUMBERS,
            "description": "The servos' position targets [rad or m] then, same order as names: the learner's "
            "command; for a joint a person holds (teach mode), its own position.",
        },
    },
    "required": ["names", "position"],
}

HUMAN_INPUT_SCHEMA: dict[str, Any] = {
    "$schema": _DRAFT,
    "title": "dyad.HumanInput",
    "description": "One input from a participant: a drag, click, button, slider or key.",
    "type": "object",
    "properties": {
        "participant": {"type": "string", "description": "Pseudonymous participant id."},
        "kind": {"type": "string", "description": "drag, click, button, slider, key, ..."},
        "target": {"type": "string", "description": "What the input acted on (body, widget)."},
        "value": {"description": "Input value: a number, a string, a point [x, y, z], ..."},
        "wall_time": {"type": "number", "description": "Unix time [s] the input was received."},
    },
    "required": ["participant", "kind"],
}

LEARNER_DECISION_SCHEMA: dict[str, Any] = {
    "$schema": _DRAFT,
    "title": "dyad.LearnerDecision",
    "description": "A decision the learning robot made, with what it was based on.",
    "type": "object",
    "properties": {
        "learner": {"type": "string", "description": "Learner (policy) name."},
        "decision": {"type": "string", "description": "What was decided, e.g. ask_for_help, act."},
        "confidence": {"type": "number"},
        "details": {"type": "object", "description": "Learner-specific inputs and outputs."},
    },
    "required": ["learner", "decision"],
}

STUDY_EVENT_SCHEMA: dict[str, Any] = {
    "$schema": _DRAFT,
    "title": "dyad.StudyEvent",
    "description": "A study protocol event: phase or trial start and end, questionnaire, consent, ...",
    "type": "object",
    "properties": {
        "event": {"type": "string"},
        "phase": {"type": "string"},
        "trial": {"type": "integer", "minimum": 0},
        "details": {"type": "object"},
    },
    "required": ["event"],
}

SESSION_METADATA_SCHEMA: dict[str, Any] = {
    "$schema": _DRAFT,
    "title": "dyad.SessionMetadata",
    "description": "Who, what and when of a session; also stored as the MCAP metadata record 'session'.",
    "type": "object",
    "properties": {
        "format_version": {"type": "integer", "minimum": 1},
        "session_id": {"type": "string"},
        "study": {"type": "string"},
        "condition": {"type": "string"},
        "started_at": {"type": "string", "description": "ISO 8601 wall-clock start time."},
    },
    "required": ["format_version"],
}

# topic -> (schema name, JSON Schema). The schema name is the MCAP schema record's name.
JSON_CHANNELS: dict[str, tuple[str, dict[str, Any]]] = {
    TOPIC_JOINT_STATES: ("dyad.JointStates", JOINT_STATES_SCHEMA),
    TOPIC_HUMAN_INPUTS: ("dyad.HumanInput", HUMAN_INPUT_SCHEMA),
    TOPIC_LEARNER_DECISIONS: ("dyad.LearnerDecision", LEARNER_DECISION_SCHEMA),
    TOPIC_STUDY_EVENTS: ("dyad.StudyEvent", STUDY_EVENT_SCHEMA),
    TOPIC_SESSION_METADATA: ("dyad.SessionMetadata", SESSION_METADATA_SCHEMA),
}

FOXGLOVE_CHANNELS: dict[str, str] = {
    TOPIC_TF: SCHEMA_FRAME_TRANSFORMS,
    TOPIC_SCENE: SCHEMA_SCENE_UPDATE,
    TOPIC_LOG: SCHEMA_LOG,
}


def camera_topic(camera: str) -> str:
    """The CompressedImage topic of a camera, e.g. `/camera/wrist/compressed`."""
    if not camera or "/" in camera:
        raise ValueError(f"camera name must be non-empty and contain no '/': {camera!r}")
    return f"{CAMERA_TOPIC_PREFIX}{camera}{CAMERA_TOPIC_SUFFIX}"


def is_camera_topic(topic: str) -> bool:
    """Whether `topic` is a camera image topic."""
    return topic.startswith(CAMERA_TOPIC_PREFIX) and topic.endswith(CAMERA_TOPIC_SUFFIX)


def schema_bytes(schema: dict[str, Any]) -> bytes:
    """The bytes stored in the MCAP schema record (sorted keys: identical schemas, identical bytes)."""
    return json.dumps(schema, sort_keys=True, separators=(",", ":")).encode()
