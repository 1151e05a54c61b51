"""Export a recorded session, or an interval of it, as one self-contained HTML page with a playback bar.

The page is viser's own client with the scene embedded (`ViserServer.get_scene_serializer()` and its
`as_html()`): the same scene as the review (SceneViewer's batched nodes), then one pose update per frame
at `fps` with the recorded time between frames as sleeps, so the page plays back in real time. The
serializer records scene messages only (not panels). Static geoms are sent once, moving ones per frame:
a minute at 10 fps is a few MB.
"""

from __future__ import annotations

import contextlib
import io

import numpy as np

from server.review.registry import free_port
from server.review.viewer import describe_recording
from server.viewer.scene_viewer import SceneViewer
from studies.review.timeline_index import TimelineIndex

DEFAULT_FPS = 10.0
MAX_FRAMES = 20_000  # ~33 min at 10 fps: a bigger page would not load in a browser


class _SceneOnly(SceneViewer):
    """The review's scene without panels: the exported page shows only what the serializer records."""

    def _add_gui(self) -> None:
        self.server.gui.configure_theme(show_share_button=False)


def export_html(
    index: TimelineIndex, start: float | None = None, end: float | None = None, fps: float = DEFAULT_FPS
) -> str:
    """The HTML page of [start, end] (default: the whole recording) at `fps` frames per second."""
    a = index.start if start is None else max(index.start, float(start))
    b = index.end if end is None else min(index.end, float(end))
    if not (np.isfinite(a) and np.isfinite(b)) or b < a:
        raise ValueError(f"the interval must lie within {index.start:g}..{index.end:g} s with start <= end")
    if not 0 < fps <= 60:
        raise ValueError(f"fps must be in (0, 60], got {fps}")
    frames = int((b - a) * fps) + 1
    if frames > MAX_FRAMES:
        raise ValueError(f"{frames} frames: export at most {MAX_FRAMES} (a shorter interval or a lower fps)")
    scene = describe_recording(index)
    with contextlib.redirect_stdout(io.StringIO()):
        viewer = _SceneOnly(scene, submit=lambda e: None, port=free_port())
    try:
        viewer.publish(index.poses_at(a))
        serializer = viewer.server.get_scene_serializer()
        for k in range(frames):
            if k:
                serializer.insert_sleep(1.0 / fps)
            poses = index.poses_at(min(b, a + k / fps))
            if poses:
                viewer.publish(poses)
        return serializer.as_html()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):  # viser announces its stop
            viewer.close()
