"""A live session publishes the scene in the step that applied a participant's input, at least every
PUBLISH_EVERY steps otherwise, and never more than once a step (the real viewer, a simulated hand)."""

from __future__ import annotations

import threading

from waiting import wait_for

from server.live.session import PUBLISH_EVERY, LiveSession
from server.viewer.scene_viewer import SceneViewer
from sim.inputs import Drag, Grab
from sim.world import World, WorldConfig
from studies.run.clock import FastClock

WRIST = "katana_link5"
STEPS = 300  # 3 s of the robot's time, as fast as the CPU goes


class Hand:
    """A simulated person: takes the wrist at step 40 and drags it a little every 7th step after, noting
    the step (1-based, as `LiveSession.steps` counts) in which each input is polled, and so applied."""

    def __init__(self, live_steps, point):
        self.live_steps, self.point, self.sent_at = live_steps, point, []

    def begin_episode(self, episode, view) -> None:
        pass

    def end_episode(self, outcome: str) -> None:
        pass

    def poll(self, view) -> list:
        step = self.live_steps() + 1  # the step being run now
        x, y, z = self.point
        if step == 40:
            event = Grab(WRIST, self.point, self.point)
        elif step > 40 and step % 7 == 0:
            event = Drag((x, y + 0.0005 * (step - 40), z))
        else:
            return []
        self.sent_at.append(step)
        return [event]


def test_the_step_that_applied_an_input_publishes_it_and_the_clock_is_the_floor():
    world = World(WorldConfig(render_cameras=False))
    world.reset("katana_pick_place", 0)
    point = tuple(float(v) for v in world.body_position(WRIST))
    published: list[int] = []  # LiveSession.steps at each frame
    done = threading.Event()
    live = None

    class RecordingViewer(SceneViewer):
        def publish(self, poses) -> None:
            super().publish(poses)
            if live is not None and live.state == "running":
                published.append(live.steps)
                if live.steps >= STEPS:
                    done.set()

    hand = Hand(lambda: live.steps, point)
    live = LiveSession(lambda: world, name="publish", viewer_port=0, viewer_factory=RecordingViewer,
                       clock=FastClock(), feed=hand)  # fmt: skip
    live.open()
    try:
        live.start()
        wait_for(done.is_set, 60, f"{STEPS} steps")
    finally:
        live.stop()
    status = live.status()
    assert status["inputs"]["applied"] >= 10, status["inputs"]
    frames = set(published)
    assert len(published) == len(frames), "more than one frame in a step"
    missed = [s for s in hand.sent_at if s not in frames]
    assert not missed, f"inputs applied in steps {missed} were not published in those steps"
    gaps = [b - a for a, b in zip(published, published[1:], strict=False)]
    assert max(gaps) <= PUBLISH_EVERY, f"a gap of {max(gaps)} steps between frames"
    assert status["frames"]["input"] >= len(hand.sent_at) - 1 and status["frames"]["clock"] > 0
