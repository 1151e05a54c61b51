"""The recording as Foxglove reads it: /tf is the model's body tree, /log the session's lines.

Read with the `mcap` library's own reader and the protobuf schemas the file carries (mcap-protobuf-support
builds the message classes from them), not with the project's reader; world poses are checked against the
World that was recorded, composed with MuJoCo's own pose functions.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from sim.inputs import Grab
from sim.world import World, WorldConfig
from studies.protocols.protocol import load_named
from studies.protocols.schedule import compile_schedule
from studies.recording import channels as ch
from studies.recording.reader import SessionReader
from studies.recording.writer import SessionRecorder
from studies.review.timeline_index import TimelineIndex
from studies.run.clock import FastClock
from studies.run.learners import make_learner
from studies.run.runner import run_protocol
from studies.run.session import Session
from studies.run.session_log import LogRates, SessionLog

V1_FIXTURE = Path(__file__).parent / "fixtures" / "recording_v1_katana.mcap"


def _decoded(path: Path, topic: str) -> list[tuple[float, str, object]]:
    """(t [s], schema name, protobuf message) of every message on `topic`, as the mcap library decodes it."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(m.log_time / 1e9, s.name, proto) for s, _, m, proto in reader.iter_decoded_messages(topics=[topic])]


def _record_moving(world: World, path: Path, steps: int) -> dict[int, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Record `steps` control steps of every joint swinging a little; the World's poses by time [ns]."""
    seen: dict[int, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    with SessionRecorder.open(path, {"session_id": "tree"}) as rec:
        log = SessionLog(rec, world, "P01", "none", LogRates())
        log.scene()
        seen[0] = {p.name: (p.pos.copy(), p.quat.copy()) for p in world.poses()}
        groups = world.index.groups
        start = {g: world.joint_positions(g) for g in groups}
        for k in range(steps):
            cmd = {g: np.clip(start[g] + 0.3 * np.sin(0.05 * k), groups[g].low, groups[g].high) for g in groups}
            obs = world.step(cmd, [])
            log.tick(obs)
            seen[round(obs.time * 1e9)] = {p.name: (p.pos.copy(), p.quat.copy()) for p in world.poses()}
    return seen


def _mj_compose(parent: tuple[np.ndarray, np.ndarray], pos, quat) -> tuple[np.ndarray, np.ndarray]:
    """T_world_parent T_parent_child with MuJoCo's pose functions (an independent reference)."""
    out_pos, out_quat = np.zeros(3), np.zeros(4)
    mujoco.mju_mulPose(out_pos, out_quat, parent[0], parent[1], np.asarray(pos), np.asarray(quat))
    return out_pos, out_quat


@pytest.mark.parametrize("scenario", ["dexter_table", "katana_pick_place"])
def test_every_transform_hangs_from_its_mujoco_parent_body_and_composes_to_the_world_pose(scenario, tmp_path):
    world = World(WorldConfig(render_cameras=False))
    world.reset(scenario, 0)
    path = tmp_path / "tree.mcap"
    seen = _record_moving(world, path, 60)
    m = world.model
    names = {m.body(b).name for b in range(1, m.nbody)}
    expected = {m.body(b).name: m.body(int(m.body_parentid[b])).name or "world" for b in range(1, m.nbody)}
    tf = _decoded(path, ch.TOPIC_TF)
    assert tf and {name for _, name, _ in tf} == {"foxglove.FrameTransforms"}
    world_poses: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for t, _, msg in tf:
        frames = {x.child_frame_id: x for x in msg.transforms}
        for x in msg.transforms:
            assert x.parent_frame_id in names | {"world"}, (x.child_frame_id, x.parent_frame_id)
            assert x.parent_frame_id == expected[x.child_frame_id]
        # parents first: compose down the tree from what is known so far (static bodies from the first message)
        pending = dict(frames)
        while pending:
            ready = [c for c, x in pending.items() if x.parent_frame_id == "world" or x.parent_frame_id in world_poses]
            assert ready, f"frames whose parents never arrive: {sorted(pending)}"
            for c in ready:
                x = pending.pop(c)
                pos = [x.translation.x, x.translation.y, x.translation.z]
                quat = [x.rotation.w, x.rotation.x, x.rotation.y, x.rotation.z]
                root = (np.zeros(3), np.array([1.0, 0, 0, 0]))
                world_poses[c] = _mj_compose(world_poses.get(x.parent_frame_id, root), pos, quat)
        truth = seen[round(t * 1e9)]
        for name, (pos, quat) in world_poses.items():
            np.testing.assert_allclose(pos, truth[name][0], atol=1e-9)
            np.testing.assert_allclose(quat, truth[name][1], atol=1e-9)
    assert set(world_poses) == set(expected)  # every body of the model is a frame of the tree
    depth = {c: 0 for c in expected}
    for c in expected:
        p = expected[c]
        while p != "world":
            depth[c], p = depth[c] + 1, expected[p]
    assert max(depth.values()) >= 5  # an arm's chain, not a flat list under world
    # The project's readers give the same world poses
    with SessionReader(path) as reader, TimelineIndex.open(path) as index:
        assert reader.frame_parents() == expected
        for t, _, _ in tf[:: max(1, len(tf) // 5)]:
            truth = seen[round(t * 1e9)]
            got = reader.poses_at(t)
            shown = {p.name: (p.pos, p.quat) for p in index.poses_at(t)}
            assert set(got) == set(shown) == set(truth)
            for name, (pos, quat) in got.items():
                np.testing.assert_allclose(pos, truth[name][0], atol=1e-9)
                np.testing.assert_allclose(quat, truth[name][1], atol=1e-9)
                np.testing.assert_array_equal(shown[name][0], pos)  # both compose the same way


def test_a_recording_of_format_1_reads_the_world_poses_it_holds():
    """Written before the frame tree (tests/fixtures/README.md): every parent `world`, and poses_at and the
    review's index give exactly the transforms in the file."""
    tf = _decoded(V1_FIXTURE, ch.TOPIC_TF)
    assert len(tf) > 5 and all(x.parent_frame_id == "world" for _, _, msg in tf for x in msg.transforms)
    with SessionReader(V1_FIXTURE) as reader, TimelineIndex.open(V1_FIXTURE) as index:
        assert reader.metadata()["format_version"] == 1
        assert set(reader.frame_parents().values()) == {"world"}
        held: dict[str, tuple[list[float], list[float]]] = {}
        for t, _, msg in tf:
            for x in msg.transforms:
                held[x.child_frame_id] = (
                    [x.translation.x, x.translation.y, x.translation.z],
                    [x.rotation.w, x.rotation.x, x.rotation.y, x.rotation.z],
                )
            got = reader.poses_at(t)
            shown = {p.name: (p.pos, p.quat) for p in index.poses_at(t)}
            assert set(got) == set(shown) == set(held)
            for name, (pos, quat) in held.items():
                assert got[name][0].tolist() == pos and got[name][1].tolist() == quat
                assert shown[name][0].tolist() == pos and shown[name][1].tolist() == quat


LEVEL_NAMES = {1: "DEBUG", 2: "INFO", 3: "WARNING", 4: "ERROR", 5: "FATAL"}


def _log_lines(path: Path) -> list[tuple[str, str, str]]:
    """(level, name, message) of every /log message, decoded as foxglove.Log."""
    lines = []
    for _, schema, msg in _decoded(path, ch.TOPIC_LOG):
        assert schema == "foxglove.Log"
        level = msg.DESCRIPTOR.fields_by_name["level"].enum_type.values_by_number[msg.level].name
        lines.append((level, msg.name, msg.message))
    return lines


def test_a_headless_run_logs_its_session_phase_and_episode_lines(tmp_path):
    run_protocol("demo", 0, tmp_path, progress=False)
    files = sorted(tmp_path.glob("*.mcap"))
    assert len(files) == 3
    phases_seen = set()
    for f in files:
        with SessionReader(f) as r:
            code = r.metadata()["participant"]
            events = [m.data for m in r.messages([ch.TOPIC_STUDY_EVENTS])]
        want = [f"session started: participant {code}, learner scripted, katana in katana_pick_place"]
        phase = None
        for e in events:
            d = e["details"]
            if e["event"] == "episode_start":
                if e["phase"] != phase:
                    want += [f"phase {phase} ended"] * (phase is not None) + [f"phase {e['phase']} started"]
                    phase = e["phase"]
                want.append(f"episode {e['trial']} of {phase} started: exploration {d['exploration']}")
            else:
                assert e["event"] == "episode_end"
                want.append(f"episode {e['trial']} of {phase} ended: {d['outcome']}, reward {d['reward']:g}")
            phases_seen.add(phase)
        want += [f"phase {phase} ended", "session ended: every episode ran"]
        assert len(events) == 4
        assert _log_lines(f) == [("INFO", "session", line) for line in want]
    assert len(phases_seen) > 1


def test_a_rejected_input_is_a_warning_line_between_its_episode_lines(tmp_path):
    class Clumsy:  # grabs the table (not grabbable) once
        code, n = "P01", 0

        def begin_episode(self, episode, view):
            pass

        def poll(self, view):
            self.n += 1
            return [Grab("table", (0, 0, 0), (0, 0, 0))] if self.n == 3 else []

        def end_episode(self, outcome):
            pass

    protocol = load_named("demo")
    ps = compile_schedule(protocol, 0).participants[0]
    world = World(WorldConfig(render_cameras=False))
    world.reset(protocol.scenario, 0)
    with SessionRecorder.open(tmp_path / "s.mcap", {"session_id": "clumsy"}) as rec:
        log = SessionLog(rec, world, "P01", "scripted", LogRates())
        learner = make_learner(protocol, np.random.default_rng(0))
        Session(world, learner, Clumsy(), ps, protocol.scenario, log, FastClock(), 0).run()
    lines = _log_lines(tmp_path / "s.mcap")
    warnings = [k for k, (level, _, _) in enumerate(lines) if level == "WARNING"]
    assert len(warnings) == 1
    level, name, message = lines[warnings[0]]
    assert name == "session" and message.startswith("dropped input Grab(") and "table" in message
    assert lines[warnings[0] - 1][2] == "episode 0 of train started: exploration True"
    assert lines[-1] == ("INFO", "session", "session ended: every episode ran")
