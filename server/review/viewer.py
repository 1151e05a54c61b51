"""ReviewViewer: a recorded session in the live sessions' viser scene, driven by a timeline.

The scene is `server.viewer.scene_viewer.SceneViewer`'s, built from the recording alone (geoms decoded from /scene,
static bodies from the first /tf, the robot's camera view), with no World. The panels are the review's
(`server.review.panels`): timeline (play, pause, speed, scrub, step, jump to events), the human inputs,
the robot's camera image, the learner's state, reward and outcomes, annotations. `seek(t)` puts every
part at time t; a player thread advances t while playing. Callbacks are `async def` and only call
`seek`/`play`/`pause`, which take the viewer's lock.
"""

from __future__ import annotations

import threading
import time

from server.viewer.scene_description import CAMERAS, SceneDescription
from server.viewer.scene_viewer import SceneViewer
from studies.review.timeline_index import TimelineIndex

FRAME_S = 1 / 20  # the player's tick (the recording's /tf rate) [s]
STEP_S = 0.05  # one step of the step buttons [s]
SPEEDS = ("0.25", "0.5", "1", "2", "4", "8", "16")


def describe_recording(index: TimelineIndex) -> SceneDescription:
    """The SceneDescription of a recording: what `SceneViewer` needs, without a World."""
    poses = index.poses_at(index.start)
    if not poses or not index.geoms:
        raise ValueError(f"{index.path.name} has no scene (/scene) or no poses (/tf) to show")
    return SceneDescription(
        robot=index.robot,
        geoms=tuple(index.geoms),
        static_bodies=frozenset(index.static_poses) | {"world"},
        grabbable=frozenset(),  # a recording is watched, not driven
        buttons=(),
        present=True,
        camera=CAMERAS[index.robot],
        poses=tuple(poses),
    )


class ReviewViewer(SceneViewer):
    def __init__(
        self,
        index: TimelineIndex,
        port: int = 8600,
        host: str = "127.0.0.1",
        annotations=None,
        codes: tuple[str, ...] = (),
        viewer_key: str | None = None,
    ):
        """`annotations`: a `server.review.panels.AnnotationSink` (None: the panel says they are off);
        `viewer_key`: the secret its server requires, which the app's relay sends."""
        self.index = index
        self.t = index.start
        self.speed = 1.0
        self.playing = False
        self.annotations, self.codes = annotations, tuple(codes)
        self._seek_lock = threading.RLock()
        self._stop = threading.Event()
        super().__init__(
            describe_recording(index),
            submit=lambda event: None,
            port=port,
            host=host,
            label=f"Review: {index.path.name}",
            viewer_key=viewer_key,
        )
        self.seek(index.start)
        self._player = threading.Thread(target=self._play_loop, name="review-player", daemon=True)
        self._player.start()

    def _add_gui(self) -> None:
        from server.review.panels import ReviewPanels

        self.panels = ReviewPanels(self)

    # -- the timeline -------------------------------------------------------------------------------
    def seek(self, t: float) -> float:
        """Show the recording at time t (clamped to the recording): scene, panels; returns the time shown."""
        with self._seek_lock:
            t = min(max(float(t), self.index.start), self.index.end)
            self.t = t
            poses = self.index.poses_at(t)
            if poses:
                self.publish(poses)
            self.panels.show(t)
            return t

    def step(self, frames: int) -> float:
        self.pause()
        return self.seek(self.t + frames * STEP_S)

    def play(self) -> None:
        if self.t >= self.index.end:
            self.seek(self.index.start)
        self.playing = True
        self.panels.show_playing(True)

    def pause(self) -> None:
        self.playing = False
        self.panels.show_playing(False)

    def set_speed(self, speed: float) -> None:
        if not 0 < speed <= 64:
            raise ValueError(f"speed must be in (0, 64], got {speed}")
        self.speed = speed

    def next_marker(self, kind: str | None = None, backwards: bool = False) -> float | None:
        """Jump to the next (or previous) marker, of `kind` if given; None when there is none."""
        eps = 1e-6
        ms = [m for m in self.index.markers if kind is None or m.kind == kind]
        found = [m for m in ms if (m.t < self.t - eps if backwards else m.t > self.t + eps)]
        if not found:
            return None
        self.pause()
        return self.seek((found[-1] if backwards else found[0]).t)

    def _play_loop(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(FRAME_S):
            now = time.monotonic()
            if self.playing:
                t = self.t + (now - last) * self.speed
                shown = self.seek(t)
                if shown >= self.index.end:
                    self.pause()
            last = now

    def close(self) -> None:
        self._stop.set()
        self._player.join(2)
        super().close()
        self.index.close()
