"""FrameSchedule: when a live session's viewer frame is due, and what made each frame due.

A frame is due in the control step that applied a participant's input (they see it at once), in a step in
which a body moved more than PUBLISH_MOVED_M since the last frame, and otherwise every PUBLISH_EVERY steps
(~33 Hz): at most one a step. A due frame sends only what moved more than `VIEWER_TOLERANCE` since it was
last sent (`SceneViewer.publish`); one that finds nothing to send counts as `unchanged`: the participant's
picture is current without a message.
"""

from __future__ import annotations

import numpy as np

from server.viewer.scene_batches import PoseTolerance

PUBLISH_EVERY = 3  # control steps (10 ms) per viewer frame at the least: ~33 Hz
PUBLISH_MOVED_M = 0.01  # [m]: a body this far from where the last frame drew it is published at once
VIEWER_TOLERANCE = PoseTolerance(pos_m=1e-4, quat=1e-3)  # 0.1 mm, ~0.1 degrees: below what a screen shows


class FrameSchedule:
    def __init__(self) -> None:
        self.ticks = 0  # control steps seen
        self.counts = {"input": 0, "motion": 0, "clock": 0, "unchanged": 0}  # frames, by what made them due
        self._frame_tick = 0  # the tick of the last frame
        self._frame_taken = 0  # the participant's inputs taken up to the last frame
        self._frame_pos: np.ndarray | None = None  # every body's position [m] in the last frame, (n, 3)

    def due(self, pos: np.ndarray, taken: int) -> str | None:
        """Why this step's frame is due ("input", "motion", "clock"), or None; `pos` every body's position."""
        if taken != self._frame_taken:
            return "input"
        last = self._frame_pos
        if last is not None and pos.shape == last.shape and np.abs(pos - last).max() > PUBLISH_MOVED_M:
            return "motion"
        if self.ticks - self._frame_tick >= PUBLISH_EVERY:
            return "clock"
        return None

    def shown(self, pos: np.ndarray, taken: int, why: str | None = None, sent: int | None = None) -> None:
        """A frame was published (`sent` nodes; 0: nothing had moved), made due by `why` (None: out of turn)."""
        self._frame_tick, self._frame_taken, self._frame_pos = self.ticks, taken, pos
        if why is not None:
            self.counts[why] += 1
            if sent == 0:
                self.counts["unchanged"] += 1
