"""The review's timeline index and viewer against the recording read back by the mcap library's reader:
the pose shown at t is the recorded pose at t; markers come from the recorded events; a salvaged file is
reviewed up to its last flush."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from server.review.registry import free_port
from server.review.viewer import ReviewViewer, describe_recording
from server.viewer.scene_batches import stack_poses
from studies.recording import SessionReader, SessionRecorder, salvage
from studies.recording import channels as ch
from studies.review.timeline_index import TimelineIndex
from studies.run.runner import run_protocol


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    run_protocol("demo", 0, out, participants=1, progress=False)
    (path,) = sorted(out.glob("*.mcap"))
    return path


def test_scene_decodes_to_every_recorded_body_with_the_worlds_geometry(demo):
    from sim.world import World, WorldConfig

    world = World(WorldConfig(render_cameras=False))
    try:
        world.reset("katana_pick_place", 0)
        geoms = world.geometry()
    finally:
        world.close()
    with TimelineIndex.open(demo) as index:
        assert index.robot == "katana" and index.scenario == "katana_pick_place"
        assert {g.body for g in index.geoms} == {g.body for g in geoms}
        # A capsule is recorded as a cylinder and two spheres; every other kind as one primitive.
        expected = sum(3 if g.kind == "capsule" else 1 for g in geoms)
        assert len(index.geoms) == expected
        boxes = sorted(tuple(np.round(g.size, 6)) for g in geoms if g.kind == "box")
        decoded = sorted(tuple(np.round(g.size, 6)) for g in index.geoms if g.kind == "box")
        assert set(boxes) <= set(decoded)  # planes add thin boxes
        assert index.static_poses and index.moving
        assert not set(index.static_poses) & set(index.moving)


@pytest.mark.parametrize("fraction", [0.0, 0.137, 0.5, 0.93, 1.0])
def test_poses_at_t_equal_the_recorded_poses_at_t(demo, fraction):
    with TimelineIndex.open(demo) as index, SessionReader(demo) as reader:
        t = index.start + fraction * (index.end - index.start)
        shown = {p.name: (p.pos, p.quat) for p in index.poses_at(t)}
        recorded = reader.poses_at(t)
        assert set(shown) == set(recorded)
        for name, (pos, quat) in recorded.items():
            np.testing.assert_array_equal(shown[name][0], pos)
            np.testing.assert_array_equal(shown[name][1], quat)
        # and it is the latest /tf message at or before t
        tf_times = [m.t for m in reader.messages([ch.TOPIC_TF])]
        assert index.pose_time_at(t) == pytest.approx(max(x for x in tf_times if x <= t + 1e-9))


def test_viewer_shows_the_recorded_pose_at_t_in_its_scene_nodes(demo):
    with SessionReader(demo) as reader:
        index = TimelineIndex.open(demo)
        viewer = ReviewViewer(index, port=free_port())
        try:
            for t in (0.0, 1.3, index.end):
                viewer.seek(t)
                recorded = reader.poses_at(t)
                names, pos, quat = stack_poses(
                    [type(p)(p.name, *recorded[p.name]) for p in describe_recording(index).poses]
                )
                for node in viewer._moving:
                    batch_pos, batch_quat = node.poser.poses(pos, quat)
                    np.testing.assert_allclose(node.handle.batched_positions, batch_pos, atol=1e-6)
                    np.testing.assert_allclose(node.handle.batched_wxyzs, batch_quat, atol=1e-6)
                assert viewer.panels.slider.value == pytest.approx(t, abs=0.005)
        finally:
            viewer.close()


def test_markers_and_the_learner_panel_follow_the_recorded_events(demo):
    with SessionReader(demo) as reader:
        events = [m for m in reader.messages([ch.TOPIC_STUDY_EVENTS])]
        cards = [m.t for m in reader.messages([ch.TOPIC_HUMAN_INPUTS]) if m.data["kind"] == "show_card"]
        decisions = list(reader.messages([ch.TOPIC_LEARNER_DECISIONS]))
    index = TimelineIndex.open(demo)
    viewer = ReviewViewer(index, port=free_port())
    try:
        starts = [m.t for m in index.markers if m.kind == "episode_start"]
        assert starts == [e.t for e in events if e.data["event"] == "episode_start"]
        assert [m.t for m in index.markers if m.kind == "card"] == cards
        # the demo's rounds: a start, the card, an end (hand-overs and grabs: test_markers_name_...)
        assert [m.kind for m in index.markers] == ["episode_start", "card", "episode_end"] * 2
        before = viewer.panels.learner.content
        t = viewer.next_marker("card")
        assert t == cards[0] and viewer.t == cards[0]
        latest = max((d for d in decisions if d.t <= t + 1e-9), key=lambda d: d.t)
        assert latest.data["decision"] in viewer.panels.learner.content
        assert viewer.panels.learner.content != before
        assert "show_card" in viewer.panels.inputs.content
        viewer.seek(index.end)
        assert "2 episodes ended" in viewer.panels.outcomes.content
        assert viewer.next_marker() is None  # nothing after the end
        viewer.step(-1)
        assert viewer.t == pytest.approx(index.end - 0.05)
    finally:
        viewer.close()


def _cut_off_recording(folder: Path) -> tuple[Path, float, float]:
    """A session recorded by the real pipeline, copied as it lay on disk mid-session (as a SIGKILL leaves
    it): (the copy, time of the last flush, time of the last message written)."""
    from sim.world import World, WorldConfig
    from studies.run.session_log import LogRates, SessionLog

    world = World(WorldConfig(render_cameras=False))
    live, copy = folder / "live.mcap", folder / "cut.mcap"
    try:
        obs = world.reset("katana_pick_place", 0)
        rec = SessionRecorder.open(live, {"session_id": "cut", "scenario": "katana_pick_place"})
        log = SessionLog(rec, world, "P01", "scripted", LogRates())
        log.scene()
        log.event(0.0, "episode_start", "train", 0)
        target = {"arm": np.array([0.6, 1.2, -1.0, -0.5, 0.3])}
        flushed_at = None
        while obs.time < 3.0:
            obs = world.step(target)
            log.tick(obs)
            if flushed_at is None and obs.time >= 1.5:
                log.decision(obs.time, {"event": "reward", "reward": True})
                rec.flush()  # ends the chunk: everything so far is on disk
                flushed_at = obs.time
        shutil.copyfile(live, copy)  # what a kill now would leave: complete chunks and a torn buffer
        last = obs.time
        rec.close()
    finally:
        world.close()
    return copy, flushed_at, last


def test_a_salvaged_recording_is_reviewed_up_to_its_last_flush(tmp_path):
    from studies.recording.errors import RecordingError

    path, flushed_at, last = _cut_off_recording(tmp_path)
    with pytest.raises(RecordingError):  # cut off: the indexed reader refuses it
        TimelineIndex.open(path)
    report = salvage(path)
    assert report.was_truncated
    with TimelineIndex.open(path) as index, SessionReader(path) as reader:
        assert index.recovered
        assert flushed_at - 1e-9 <= index.end < last  # up to the last flush, nothing after it
        recorded = reader.poses_at(index.end)
        shown = {p.name: p.pos for p in index.poses_at(index.end)}
        for name, (pos, _) in recorded.items():
            np.testing.assert_array_equal(shown[name], pos)
        assert [m.kind for m in index.markers] == ["episode_start", "reward"]
    index = TimelineIndex.open(path)
    viewer = ReviewViewer(index, port=free_port())
    try:
        assert viewer.seek(last) == index.end  # clamped to what survived
        assert "recovered" in viewer.panels.clock.content
        assert "reward" in viewer.panels.learner.content
    finally:
        viewer.close()


def test_a_file_that_is_not_a_finished_recording_is_refused_with_a_clear_error(tmp_path):
    from studies.recording.errors import RecordingError

    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(RecordingError, match="not an MCAP recording"):  # not one cut off: nothing to salvage
        TimelineIndex.open(bad)


@pytest.fixture(scope="module")
def teaching(tmp_path_factory) -> Path:
    """A kinesthetic teaching session: the person's hand drags the arm (hundreds of drags)."""
    out = tmp_path_factory.mktemp("teaching")
    run_protocol(str(Path(__file__).parent / "protocols" / "export_teach.toml"), 1, out, progress=False)
    (path,) = sorted(out.glob("*.mcap"))
    return path


def test_a_file_without_message_indexes_is_indexed_by_walking_its_chunks(teaching, tmp_path):
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, IndexType, Writer

    bare = tmp_path / "no_message_index.mcap"
    with open(teaching, "rb") as src, open(bare, "wb") as out:
        reader = make_reader(src)
        summary = reader.get_summary()
        writer = Writer(out, compression=CompressionType.ZSTD, index_types=IndexType.CHUNK)
        writer.start()
        schemas = {sid: writer.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        channels = {
            cid: writer.register_channel(c.topic, c.message_encoding, schemas.get(c.schema_id, 0))
            for cid, c in summary.channels.items()
        }
        for _, channel, message in reader.iter_messages(log_time_order=False):
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        writer.finish()
    with TimelineIndex.open(teaching) as a, TimelineIndex.open(bare) as b:
        assert not any(c.message_index_offsets for c in b._file.chunk_indexes)
        assert b.markers == a.markers and [d.data for d in b.decisions] == [d.data for d in a.decisions]
        for t in (0.0, 1.0, a.end):
            assert [(p.name, p.pos.tolist()) for p in b.poses_at(t)] == [
                (p.name, p.pos.tolist()) for p in a.poses_at(t)
            ]
        np.testing.assert_array_equal(b.joint_states()[1], a.joint_states()[1])
        np.testing.assert_array_equal(b.drag_times, a.drag_times)
        assert len(a.drag_times) > 100 and not any(i.data["kind"] == "drag" for i in a.inputs)


def test_markers_name_hand_overs_grabs_cards_gestures_and_rewards():
    from studies.review.markers import markers_of
    from studies.review.timeline_index import Timed

    events = [
        Timed(0.0, {"event": "episode_start", "phase": "gaze", "trial": 0}),
        Timed(
            9.0, {"event": "episode_end", "phase": "gaze", "trial": 0, "details": {"outcome": "helped", "reward": 1.0}}
        ),
        Timed(9.0, {"event": "episode_start", "phase": "gaze", "trial": 1}),
    ]
    inputs = [
        Timed(1.0, {"kind": "grab", "body": "red_can"}),
        Timed(2.0, {"kind": "grab", "body": "katana_link5"}),
        Timed(3.0, {"kind": "show_card", "colour": "white"}),
    ]
    decisions = [
        Timed(4.0, {"decision": "decision", "details": {"action": "st_human"}}),
        Timed(5.0, {"decision": "pointing_started", "details": {}}),
        Timed(6.0, {"decision": "waypoint_reached", "details": {}}),  # "point" inside a word is no gesture
        Timed(7.0, {"decision": "reward", "details": {"reward": True}}),
    ]
    marks = markers_of(events, decisions, inputs, "katana_pick_place")
    assert [(m.t, m.kind) for m in marks] == [
        (0.0, "episode_start"),
        (1.0, "hand-over"),
        (2.0, "grab"),
        (3.0, "card"),
        (4.0, "gesture"),
        (5.0, "gesture"),
        (7.0, "reward"),
        (9.0, "episode_end"),
        (9.0, "reward"),
        (9.0, "episode_start"),  # at one instant, in the order they happened
    ]


@pytest.mark.parametrize("scenario", ["katana_pick_place", "dexter_table", "dexter_gestures"])
def test_every_scenario_is_rebuilt_from_its_recording_alone(scenario, tmp_path):
    from sim.scenarios import SCENARIOS
    from sim.world import World, WorldConfig
    from studies.run.session_log import LogRates, SessionLog

    world = World(WorldConfig(render_cameras=False))
    path = tmp_path / f"{scenario}.mcap"
    try:
        obs = world.reset(scenario, 0)
        geoms = world.geometry()
        with SessionRecorder.open(path, {"session_id": "s", "scenario": scenario}) as rec:
            log = SessionLog(rec, world, "P01", "none", LogRates())
            log.scene()
            history = {}
            for _ in range(30):
                obs = world.step({})
                log.tick(obs)
                history[round(obs.time, 6)] = {p.name: p.pos.copy() for p in world.poses()}
    finally:
        world.close()
    index = TimelineIndex.open(path)
    assert index.robot == SCENARIOS[scenario].robot
    assert {g.body for g in index.geoms} == {g.body for g in geoms}
    shown = {p.name: p.pos for p in index.poses_at(index.end)}
    for name, pos in history[round(index.pose_time_at(index.end), 6)].items():
        # the world's poses when the last /tf was written, composed from the body tree (to rounding)
        np.testing.assert_allclose(shown[name], pos, rtol=0, atol=1e-12)
    viewer = ReviewViewer(index, port=free_port())
    try:
        assert viewer.scene.camera == describe_recording(index).camera
        assert viewer.seek(index.end) == index.end
    finally:
        viewer.close()
