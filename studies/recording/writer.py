"""Write one study session to an MCAP file that Foxglove opens: poses, scene, images, logs, JSON channels.

Written with foxglove-sdk rather than the plain `mcap` writer: it encodes the typed Foxglove schemas
(protobuf) that Foxglove opens natively, with no protobuf dependency here, and writes several times
faster (Rust); JSON channels go through the same writer so one file holds one session.
"""

from __future__ import annotations

import io
import json
import math
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import foxglove
import numpy as np
from foxglove import channels as fc
from foxglove import messages as fm
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from PIL import Image

from sim.geometry import GeomSpec, Pose
from studies.recording import channels as ch
from studies.recording.errors import RecordingError
from studies.recording.frame_tree import ParentFrames
from studies.storage.private_files import private_file

# Seconds of wall time between automatic flushes: bounds what a SIGKILL can lose to about this much.
AUTO_FLUSH_INTERVAL_S = 1.0

_LOG_LEVELS = {
    "debug": fm.LogLevel.Debug,
    "info": fm.LogLevel.Info,
    "warning": fm.LogLevel.Warning,
    "warn": fm.LogLevel.Warning,
    "error": fm.LogLevel.Error,
    "fatal": fm.LogLevel.Fatal,
    "critical": fm.LogLevel.Fatal,
}

# A MuJoCo plane of size 0 is infinite; Foxglove needs a finite cube, so draw this many metres.
_INFINITE_PLANE_HALF_SIZE = 10.0
_PLANE_THICKNESS = 0.002


def _ns(t: float) -> int:
    """Simulation seconds -> MCAP log_time in nanoseconds (MCAP times are unsigned)."""
    if not math.isfinite(t) or t < 0:
        raise RecordingError(f"time must be a finite, non-negative number of seconds, got {t!r}")
    return round(t * 1e9)


def _stamp(ns: int) -> fm.Timestamp:
    return fm.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _floats(v: Any) -> list[float]:
    # ndarray.tolist() is ~3x faster than float() per element; this runs 80 times per 40-body frame.
    return v.tolist() if isinstance(v, np.ndarray) else [float(c) for c in v]


def _quat(wxyz: Any) -> fm.Quaternion:
    # Poses and geoms are wxyz (MuJoCo, viser); Foxglove names the fields, so the order is explicit.
    w, x, y, z = _floats(wxyz)
    return fm.Quaternion(x=x, y=y, z=z, w=w)


def _vec(v: Any) -> fm.Vector3:
    x, y, z = _floats(v)
    return fm.Vector3(x=x, y=y, z=z)


def _rotate(wxyz: Any, v: np.ndarray) -> np.ndarray:
    """Rotate vector v by the unit quaternion wxyz."""
    w, x, y, z = (float(c) for c in wxyz)
    u = np.array([x, y, z])
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def _json_default(value: Any) -> Any:
    # Callers pass numpy arrays and scalars from the simulation; store them as plain JSON.
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _dumps(payload: Any) -> bytes:
    try:
        # allow_nan=False: NaN is not JSON and Foxglove would fail to parse the whole message.
        return json.dumps(payload, default=_json_default, allow_nan=False, separators=(",", ":")).encode()
    except (TypeError, ValueError) as exc:
        raise RecordingError(f"payload is not valid JSON: {exc}") from exc


def _metadata_strings(metadata: dict[str, Any]) -> dict[str, str]:
    """MCAP Metadata records hold strings only: keep strings as they are, JSON-encode the rest."""
    return {str(k): v if isinstance(v, str) else _dumps(v).decode() for k, v in metadata.items()}


def _geom_primitives(g: GeomSpec) -> dict[str, list]:
    """The Foxglove primitives drawing one geom, by SceneEntity field name."""
    color = fm.Color(r=g.rgba[0], g=g.rgba[1], b=g.rgba[2], a=g.rgba[3])
    pos = np.asarray(g.pos, dtype=float)
    rot = _quat(g.quat)
    pose = fm.Pose(position=_vec(pos), orientation=rot)
    s = g.size
    if g.kind in ("box", "ellipsoid"):  # half-extents / semi-axes -> full sizes
        prim = fm.CubePrimitive if g.kind == "box" else fm.SpherePrimitive
        key = "cubes" if g.kind == "box" else "spheres"
        return {key: [prim(pose=pose, size=_vec([2 * s[0], 2 * s[1], 2 * s[2]]), color=color)]}
    if g.kind == "sphere":
        return {"spheres": [fm.SpherePrimitive(pose=pose, size=_vec([2 * s[0]] * 3), color=color)]}
    if g.kind in ("cylinder", "capsule"):  # (radius, half-length), axis along the local z
        r, half = s[0], s[1]
        out = {"cylinders": [fm.CylinderPrimitive(pose=pose, size=_vec([2 * r, 2 * r, 2 * half]), color=color)]}
        if g.kind == "capsule":  # Foxglove has no capsule: add a sphere on each end of the cylinder
            tip = _rotate(g.quat, np.array([0.0, 0.0, half]))
            ball = _vec([2 * r] * 3)
            ends = [fm.Pose(position=_vec(pos + k * tip), orientation=rot) for k in (1.0, -1.0)]
            out["spheres"] = [fm.SpherePrimitive(pose=end, size=ball, color=color) for end in ends]
        return out
    if g.kind == "plane":
        hx = s[0] if s[0] > 0 else _INFINITE_PLANE_HALF_SIZE
        hy = s[1] if s[1] > 0 else _INFINITE_PLANE_HALF_SIZE
        # A thin cube whose top face is the plane, so objects resting on it are not half buried.
        centre = pos + _rotate(g.quat, np.array([0.0, 0.0, -_PLANE_THICKNESS / 2]))
        slab = fm.Pose(position=_vec(centre), orientation=rot)
        size = _vec([2 * hx, 2 * hy, _PLANE_THICKNESS])
        return {"cubes": [fm.CubePrimitive(pose=slab, size=size, color=color)]}
    raise RecordingError(f"unknown geom kind {g.kind!r} on body {g.body!r}")


def encode_image(rgb: np.ndarray, fmt: str = "png", quality: int = 90) -> bytes:
    """Encode an (H, W, 3) uint8 RGB image as PNG (lossless) or JPEG with Pillow."""
    if not isinstance(rgb, np.ndarray) or rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        shape = getattr(rgb, "shape", None)
        raise RecordingError(f"image must be an (H, W, 3) uint8 array, got {shape} {getattr(rgb, 'dtype', '')}")
    buf = io.BytesIO()
    image = Image.fromarray(np.ascontiguousarray(rgb))
    if fmt == "png":
        # Level 1: several times faster than the default 6, and camera images barely compress more.
        image.save(buf, format="PNG", compress_level=1)
    elif fmt in ("jpeg", "jpg"):
        image.save(buf, format="JPEG", quality=quality)
    else:
        raise RecordingError(f"image format must be 'png' or 'jpeg', got {fmt!r}")
    return buf.getvalue()


class SessionRecorder:
    """Records one session to one MCAP file. Open with `SessionRecorder.open`; use from one thread.

    Times `t` are simulation seconds from the session start; they become MCAP log times in ns.
    """

    def __init__(self, path: Path, writer: Any, context: foxglove.Context, fd: int) -> None:
        # Internal: use SessionRecorder.open, which also writes the session metadata.
        self.path = path
        self._writer = writer
        self._context = context  # one Context per file, or channels leak between files
        self._fd = fd  # a second descriptor on the same file, only for fsync
        self._closed = False
        self._count = 0
        self._last_flush = time.monotonic()
        self._tf = fc.FrameTransformsChannel(ch.TOPIC_TF, context=context)
        self._frames = ParentFrames()  # world poses -> poses in parent frames
        self._scene = fc.SceneUpdateChannel(ch.TOPIC_SCENE, context=context)
        self._log = fc.LogChannel(ch.TOPIC_LOG, context=context)
        self._cameras: dict[str, fc.CompressedImageChannel] = {}
        self._json = {
            topic: foxglove.Channel(
                topic,
                schema=foxglove.Schema(name=name, encoding="jsonschema", data=ch.schema_bytes(schema)),
                message_encoding="json",
                context=context,
            )
            for topic, (name, schema) in ch.JSON_CHANNELS.items()
        }

    @classmethod
    def open(cls, path: str | os.PathLike, metadata: dict[str, Any], *, overwrite: bool = False) -> SessionRecorder:
        """Create the file and write `metadata` (plus `format_version`) as the MCAP metadata record
        "session" (string values) and as one message on /session/metadata at t = 0."""
        path = Path(path)
        meta = {**metadata, "format_version": ch.RECORDING_FORMAT_VERSION}
        strings = _metadata_strings(meta)  # bad metadata fails here, before a file exists
        if path.exists() and not overwrite:
            raise RecordingError(f"{path} already exists; pass overwrite=True to replace it")
        context = foxglove.Context()
        options = MCAPWriteOptions(
            compression=MCAPCompression.Zstd,
            # The seekable writer leaves a placeholder chunk header on SIGKILL that readers reject.
            disable_seeking=True,
            # The machine has few cores shared with the simulation: compress on the calling thread.
            compression_threads=0,
        )
        try:
            writer = foxglove.open_mcap(path, allow_overwrite=overwrite, context=context, writer_options=options)
        except Exception as exc:  # foxglove-sdk raises its own exception types for I/O failures
            raise RecordingError(f"cannot create {path}: {exc}") from exc
        private_file(path)  # 0600: a participant's recording (the studio's folders are 0700 besides)
        recorder = cls(path, writer, context, os.open(path, os.O_RDONLY))
        writer.write_metadata(ch.METADATA_SESSION, strings)
        recorder.write_json(ch.TOPIC_SESSION_METADATA, 0.0, meta)
        return recorder

    @property
    def message_count(self) -> int:
        """Messages written so far (all channels)."""
        return self._count

    def write_transforms(self, t: float, poses: list[Pose], parents: Mapping[str, str] | None = None) -> None:
        """One FrameTransforms message of world poses, each written in its parent's frame: `parents` is
        the body tree ({child: parent}, `World.frame_parents()`); a frame not in it hangs from `world`.
        A parent left out of this message must have been written before (static bodies, once)."""
        pos = np.array([_floats(p.pos) for p in poses], dtype=float).reshape(-1, 3)
        quat = np.array([_floats(p.quat) for p in poses], dtype=float).reshape(-1, 4)
        self.write_frames(t, [p.name for p in poses], pos, quat, parents)

    def write_frames(
        self, t: float, names: list[str] | tuple[str, ...], pos: np.ndarray, quat: np.ndarray,
        parents: Mapping[str, str] | None = None,
    ) -> None:  # fmt: skip
        """`write_transforms` from arrays: world positions (N, 3) and wxyz quaternions (N, 4) of `names`."""
        ns = self._check_open(t)
        names = tuple(names)
        if ch.WORLD_FRAME in names:
            raise RecordingError(f"a pose cannot be named {ch.WORLD_FRAME!r}: it is the root frame")
        pos = np.array(pos, dtype=float).reshape(-1, 3)  # copies: the frame tree keeps them
        quat = np.array(quat, dtype=float).reshape(-1, 4)
        tree = self._frames.parents_of(names, parents)
        rel_pos, rel_quat = self._frames.relative(names, pos, quat, tree)
        stamp = _stamp(ns)
        transforms = [
            fm.FrameTransform(
                timestamp=stamp,
                parent_frame_id=parent,
                child_frame_id=name,
                translation=fm.Vector3(x=p[0], y=p[1], z=p[2]),
                rotation=fm.Quaternion(x=q[1], y=q[2], z=q[3], w=q[0]),
            )
            for name, parent, p, q in zip(names, tree, rel_pos.tolist(), rel_quat.tolist(), strict=True)
        ]
        self._tf.log(fm.FrameTransforms(transforms=transforms), log_time=ns)
        self._wrote()

    def write_scene(self, t: float, geoms: list[GeomSpec]) -> None:
        """One SceneUpdate replacing the whole scene: one frame-locked entity per body."""
        ns = self._check_open(t)
        stamp = _stamp(ns)
        by_body: dict[str, dict[str, list]] = {}
        for g in geoms:
            fields = by_body.setdefault(g.body, {"cubes": [], "spheres": [], "cylinders": []})
            for name, prims in _geom_primitives(g).items():
                fields[name].extend(prims)
        entities = [
            # frame_locked: the entity follows its body's frame as /tf moves it.
            fm.SceneEntity(timestamp=stamp, frame_id=body, id=body, frame_locked=True, **fields)
            for body, fields in by_body.items()
        ]
        # Delete everything older first, so bodies removed from the scene disappear too.
        deletion = fm.SceneEntityDeletion(timestamp=stamp, type=fm.SceneEntityDeletionType.All)
        self._scene.log(fm.SceneUpdate(deletions=[deletion], entities=entities), log_time=ns)
        self._wrote()

    def write_image(self, t: float, camera: str, rgb: np.ndarray, fmt: str = "png") -> None:
        """One CompressedImage on /camera/<camera>/compressed (frame_id = camera name)."""
        ns = self._check_open(t)
        data = encode_image(rgb, fmt)
        channel = self._cameras.get(camera)
        if channel is None:
            try:
                topic = ch.camera_topic(camera)
            except ValueError as exc:
                raise RecordingError(str(exc)) from exc
            channel = self._cameras[camera] = fc.CompressedImageChannel(topic, context=self._context)
        msg = fm.CompressedImage(
            timestamp=_stamp(ns), frame_id=camera, data=data, format="jpeg" if fmt == "jpg" else fmt
        )
        channel.log(msg, log_time=ns)
        self._wrote()

    def write_log(self, t: float, level: str, message: str, name: str = "dyad") -> None:
        """One foxglove Log message; level is debug, info, warning, error or fatal."""
        ns = self._check_open(t)
        lvl = _LOG_LEVELS.get(level.lower())
        if lvl is None:
            raise RecordingError(f"unknown log level {level!r}; use one of {sorted(set(_LOG_LEVELS))}")
        self._log.log(fm.Log(timestamp=_stamp(ns), level=lvl, message=message, name=name), log_time=ns)
        self._wrote()

    def write_json(self, topic: str, t: float, payload: dict[str, Any]) -> None:
        """One message on a Dyad JSON channel (see channels.JSON_CHANNELS)."""
        channel = self._json.get(topic)
        if channel is None:
            raise RecordingError(f"unknown JSON topic {topic!r}; valid topics: {', '.join(ch.JSON_CHANNELS)}")
        if not isinstance(payload, dict):
            raise RecordingError(f"payload for {topic} must be a dict, got {type(payload).__name__}")
        ns = self._check_open(t)
        if topic == ch.TOPIC_SESSION_METADATA:
            payload = {**payload, "format_version": ch.RECORDING_FORMAT_VERSION}
        channel.log(_dumps(payload), log_time=ns)
        self._wrote()

    def write_json_bytes(self, topic: str, t: float, data: bytes) -> None:
        """One message on a JSON channel from already-encoded JSON (the caller guarantees it is valid):
        for fixed-shape messages written at high rate, such as joint states, where `json.dumps` would be
        most of the recording's cost."""
        channel = self._json.get(topic)
        if channel is None:
            raise RecordingError(f"unknown JSON topic {topic!r}; valid topics: {', '.join(ch.JSON_CHANNELS)}")
        channel.log(data, log_time=self._check_open(t))
        self._wrote()

    def flush(self) -> None:
        """End the current chunk and fsync: everything written so far survives a crash or power loss."""
        self._check_open()
        self._writer.flush()
        os.fsync(self._fd)
        self._last_flush = time.monotonic()

    def close(self) -> None:
        """Finish the file (last chunk, summary, indexes). Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.close()
        finally:
            os.close(self._fd)

    def __enter__(self) -> SessionRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _check_open(self, t: float | None = None) -> int:
        if self._closed:
            raise RecordingError(f"recording {self.path} is closed")
        return 0 if t is None else _ns(t)

    def _wrote(self) -> None:
        self._count += 1
        # Checked on each write rather than by a timer thread, so the writer is never shared.
        # No fsync here: a flush to the OS survives SIGKILL, and fsync can stall the sim loop.
        now = time.monotonic()
        if now - self._last_flush >= AUTO_FLUSH_INTERVAL_S:
            self._writer.flush()
            self._last_flush = now
