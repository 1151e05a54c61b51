"""What makes a live session cheap and quick: the viewer sends only what moved (a resting scene sends
nothing, and the picture stays within the tolerance of the world), and an input ends the wait for the next
control step (applied at once, never more than one step ahead of real time)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from server.live.frames import VIEWER_TOLERANCE
from server.live.input_queue import InputQueue
from server.live.pacing import PacedClock
from server.viewer.scene_batches import stack_poses
from server.viewer.scene_description import describe
from server.viewer.scene_viewer import SceneViewer
from sim.inputs import Drag, Grab, Release
from sim.world import World, WorldConfig
from studies.run.clock import RealTimeClock

DT = 0.01  # [s] a control step


@pytest.fixture
def tolerant_viewer():
    world = World(WorldConfig(render_cameras=False))
    world.reset("katana_pick_place", 0)
    viewer = SceneViewer(describe(world), lambda event: None, port=0, pose_tolerance=VIEWER_TOLERANCE)
    yield world, viewer
    viewer.close()
    world.close()


class _Recorder:
    """A viser handle that notes each node whose positions are assigned, and forwards everything."""

    def __init__(self, handle, sent: list[str]):
        object.__setattr__(self, "_handle", handle)
        object.__setattr__(self, "_sent", sent)

    def __getattr__(self, name):
        return getattr(self._handle, name)

    def __setattr__(self, name, value):
        if name == "batched_positions":
            self._sent.append(self._handle.name)
        setattr(self._handle, name, value)


def _sent_nodes(viewer) -> list[str]:
    """The names of the nodes whose poses `publish` assigns from now on (a list that grows)."""
    sent: list[str] = []
    for node in viewer._moving:
        node.handle = _Recorder(node.handle, sent)
    return sent


def test_a_resting_scene_sends_nothing_and_a_moved_body_only_its_nodes(tolerant_viewer):
    world, viewer = tolerant_viewer
    for _ in range(300):  # the cans settle: what is left is contact jitter of ~1e-5 m
        world.step()
    sent = _sent_nodes(viewer)
    assert viewer.publish(world.poses()) > 0  # the first frame after the settling: what moved since opening
    sent.clear()
    quiet = [viewer.publish(world.poses()) for _ in range(20) if world.step() is not None]
    assert quiet == [0] * 20 and sent == []  # nothing moved beyond 0.1 mm: no message at all
    can = world.body_position("red_can").copy()
    world.step(inputs=[Grab("red_can", tuple(can), tuple(can))])
    for k in range(30):
        world.step(inputs=[Drag(tuple(can + [0.0, 0.0, 0.003 * k]))])
    world.step(inputs=[Release()])
    n = viewer.publish(world.poses())
    assert 0 < n < len(viewer._moving)  # the can's batch (and what it knocked), not every node
    assert all(name.startswith("/grabbable/") for name in sent)


def test_the_picture_stays_within_the_tolerance_of_the_world(tolerant_viewer):
    world, viewer = tolerant_viewer
    rng = np.random.default_rng(0)
    for i in range(200):
        world.step({"arm": rng.uniform(-0.2, 0.2, 5)} if i % 50 == 0 else None)
        viewer.publish(world.poses())
        _, pos, quat = stack_poses(world.poses())
        shown_pos, shown_quat = viewer._sent
        assert np.abs(shown_pos - pos).max() <= VIEWER_TOLERANCE.pos_m
        assert np.abs(shown_quat - quat).max() <= VIEWER_TOLERANCE.quat


def test_input_queue_arrived_follows_what_is_queued():
    q = InputQueue(8)
    assert not q.arrived.is_set()
    q.put(Drag((0.0, 0.0, 1.0)))
    q.put(Drag((0.0, 0.0, 1.1)))
    assert q.arrived.is_set()
    assert q.take() == [Drag((0.0, 0.0, 1.1))]  # a run of drags is its last
    assert not q.arrived.is_set()
    q.put(Release())
    q.put(Drag((0.0, 0.0, 1.0)))
    q.clear()  # keeps the release
    assert q.arrived.is_set()
    q.take()
    assert not q.arrived.is_set()


def test_an_input_ends_the_wait_for_the_next_step():
    q = InputQueue(8)
    clock = PacedClock(RealTimeClock(), q.arrived, DT)
    rng = np.random.default_rng(0)
    put_at: list[float] = []

    def person() -> None:
        put_at.append(time.perf_counter())
        q.put(Drag((0.0, 0.0, 1.0)))

    clock.start(0.0)
    t0 = time.perf_counter()
    clock.wait_until(DT)  # nothing queued: the step waits its time
    assert time.perf_counter() - t0 >= DT - 0.001 and clock.early == 0
    # Each step: an input 1-8 ms into its 10 ms wait. Judged only where the input did come while the step
    # still had time to wait (a busy machine fires the timer late), by whether the wait ended before its
    # time: a clock that ignored the input would wait the whole 10 ms every time.
    cut_short, inputs_in_time = 0, 0
    for _ in range(20):
        clock.start(0.0)  # a step just done: 10 ms until the next is due
        started = time.perf_counter()
        timer = threading.Timer(rng.uniform(0.001, 0.008), person)
        timer.start()
        clock.wait_until(DT)
        ended = time.perf_counter()
        timer.join()
        q.take()
        if put_at[-1] - started < DT - 0.002:
            inputs_in_time += 1
            cut_short += ended - started < DT - 0.001
    assert inputs_in_time >= 5, f"only {inputs_in_time} of 20 timers fired within their step"
    assert cut_short >= 0.75 * inputs_in_time, (cut_short, inputs_in_time)
    assert clock.early >= cut_short


def test_inputs_never_run_the_session_more_than_a_step_ahead():
    q = InputQueue(8)
    q.put(Drag((0.0, 0.0, 1.0)))  # and never taken: the wake stays set
    clock = PacedClock(RealTimeClock(), q.arrived, DT)
    clock.start(0.0)
    t0 = time.perf_counter()
    for k in range(1, 41):
        clock.wait_until(k * DT)
    wall = time.perf_counter() - t0
    assert wall >= 39 * DT - 0.002  # 40 steps: at most one of them ahead of the wall clock
    assert clock.early >= 39
