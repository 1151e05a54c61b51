"""A session's recording as frames, one per recorded joint state, streamed in time order.

A frame carries the robot's joints at that instant and the position targets its servos held then, the
latest image of each camera at or before it, and what the person was doing: showing the white card (the
human reward) and holding a robot link (an intervention: kinesthetic teaching, the arm moves as the
person guides it). Inputs recorded at a
frame's time applied in the step that ended then, so they count for that frame.
"""

from __future__ import annotations

import io
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from PIL import Image

from studies.export.errors import ExportError
from studies.recording import channels as ch
from studies.recording.reader import SessionReader, proto_fields

COMPRESSED_IMAGE_DATA = 2  # foxglove.CompressedImage: timestamp = 1, data = 2, format = 3, frame_id = 4
EPS = 1e-6  # [s]: far below a control step, far above the recording's nanosecond rounding


@dataclass(frozen=True, slots=True)
class Frame:
    t: float  # session time [s] (the MCAP log time)
    episode: int  # index into the session's episodes
    position: list[float]  # joint positions [rad; the finger in m], in `names` order
    velocity: list[float]
    command: list[float] | None  # the servos' position targets then (None in recordings made before they were)
    card: bool  # the white card is shown
    intervention: bool  # a person holds a robot link: the arm is in teach mode
    images: dict[str, np.ndarray]  # camera -> (H, W, 3) uint8, the latest at or before t (shared, not copied)


@dataclass(frozen=True)
class RecordingLayout:
    """What a recording's frames look like: joint names, robot, cameras and their image sizes."""

    robot: str
    names: tuple[str, ...]
    cameras: dict[str, tuple[int, int]]  # camera -> (height, width)
    frames: int  # recorded joint states


def camera_name(topic: str) -> str:
    return topic[len(ch.CAMERA_TOPIC_PREFIX) : -len(ch.CAMERA_TOPIC_SUFFIX)]


def decode_image(message: bytes) -> np.ndarray:
    """The RGB pixels of one recorded foxglove.CompressedImage (PNG or JPEG)."""
    for field, value in proto_fields(message):
        if field == COMPRESSED_IMAGE_DATA:
            return np.asarray(Image.open(io.BytesIO(bytes(value))).convert("RGB"))
    raise ExportError("a camera message holds no image data")


def layout_of(reader: SessionReader) -> RecordingLayout:
    topics = reader.topics()
    first = next(iter(reader.messages(ch.TOPIC_JOINT_STATES)), None)
    if first is None:
        raise ExportError(f"{reader.path}: no joint states recorded")
    cameras = {}
    for topic in sorted(t for t in topics if ch.is_camera_topic(t)):
        image = decode_image(next(iter(reader.messages(topic))).data)
        cameras[camera_name(topic)] = image.shape[:2]
    data = first.data
    return RecordingLayout(data.get("robot", ""), tuple(data["names"]), cameras, topics[ch.TOPIC_JOINT_STATES])


def free_objects(scenario: str) -> frozenset[str]:
    """The scene's free objects (cans, balls): a grab of any other body is a grab of the robot."""
    from sim.scenarios import SCENARIOS

    spec = SCENARIOS.get(scenario)
    return frozenset(spec.objects) if spec is not None else frozenset()


def episode_of(starts: list[float], t: float, current: int) -> int:
    """The episode a message at `t` belongs to: (start, end], the first episode from its start on."""
    while current + 1 < len(starts) and t > starts[current + 1] + EPS:
        current += 1
    return current


def session_frames(
    reader: SessionReader, starts: list[float], objects: frozenset[str], layout: RecordingLayout
) -> Iterator[Frame]:
    """The frames of one recording; `starts` are its episodes' start times, `objects` the scene's free
    objects (a grab of anything else is a grab of the robot)."""
    topics = [ch.TOPIC_JOINT_STATES, ch.TOPIC_HUMAN_INPUTS, *(ch.camera_topic(c) for c in layout.cameras)]
    images = {c: np.zeros((h, w, 3), np.uint8) for c, (h, w) in layout.cameras.items()}  # black until the first
    card = intervention = False
    pending: dict | None = None
    pending_t = 0.0
    episode = 0

    def frame(state: dict, t: float) -> Frame:
        nonlocal episode
        episode = episode_of(starts, t, episode)
        return Frame(
            t, episode, state["position"], state["velocity"], state.get("command"), card, intervention, dict(images)
        )

    for msg in reader.messages(topics):
        if pending is not None and msg.t > pending_t + EPS:
            yield frame(pending, pending_t)
            pending = None
        if msg.topic == ch.TOPIC_JOINT_STATES:
            if pending is not None:  # two joint states at one instant: the first is a frame of its own
                yield frame(pending, pending_t)
            pending, pending_t = msg.data, msg.t
        elif msg.topic == ch.TOPIC_HUMAN_INPUTS:
            kind = msg.data.get("kind")
            if kind == "show_card":
                card = True
            elif kind == "hide_card":
                card = False
            elif kind == "grab":
                intervention = msg.data.get("body") not in objects
            elif kind == "release":
                intervention = False
        else:
            images[camera_name(msg.topic)] = decode_image(msg.data)
    if pending is not None:
        yield frame(pending, pending_t)
