"""One camera's frames as an H.264 MP4 (PyAV), encoded as they come: LeRobot's `observation.images.*`.

Deterministic: one encoder thread and the muxer's bitexact flag, so the same frames give the same bytes.
A keyframe every `GOP` frames (LeRobot encodes with g=2) keeps seeking to any frame cheap.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np

CODEC = "libx264"
PIX_FMT = "yuv420p"
GOP = 2
CRF = 30


class CameraVideo:
    """An MP4 file open for writing: `add(rgb)` appends a frame at the file's fps, `close()` finishes it."""

    def __init__(self, path: Path, fps: int, height: int, width: int) -> None:
        import av  # heavy: only an export with cameras loads it

        path.parent.mkdir(parents=True, exist_ok=True)
        self.path, self.frames, self.fps = path, 0, fps
        self._av = av
        self._container = av.open(str(path), "w", options={"fflags": "+bitexact"})
        stream = self._container.add_stream(CODEC, rate=fps)
        stream.width, stream.height, stream.pix_fmt = width + width % 2, height + height % 2, PIX_FMT
        stream.time_base = Fraction(1, fps)
        stream.thread_count = 1
        stream.codec_context.flags |= av.codec.context.Flags.bitexact
        stream.options = {"g": str(GOP), "crf": str(CRF), "preset": "ultrafast", "threads": "1"}
        self._stream = stream
        self._pad = (height % 2, width % 2)

    @property
    def codec_info(self) -> dict[str, object]:
        """The `info` of the video feature, as LeRobot's get_video_info writes it."""
        s = self._stream
        return {
            "video.height": s.height, "video.width": s.width, "video.codec": "h264", "video.pix_fmt": PIX_FMT,
            "video.is_depth_map": False, "video.fps": self.fps, "video.channels": 3, "has_audio": False,
        }  # fmt: skip

    def add(self, rgb: np.ndarray) -> None:
        if any(self._pad):
            rgb = np.pad(rgb, ((0, self._pad[0]), (0, self._pad[1]), (0, 0)), mode="edge")
        frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
        frame.pts = self.frames
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()
