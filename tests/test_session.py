"""Headless sessions: `dyad run` records everything, deterministically, and survives kill -9."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sim.inputs import Grab
from sim.world import World, WorldConfig
from studies.recording.reader import SessionReader, proto_fields
from studies.recording.salvage import is_finished
from studies.run.checkpoint import Checkpoint
from studies.run.runner import run_protocol
from studies.storage.database import open_database

EXPECTED_TOPICS = {
    "/session/metadata",
    "/scene",
    "/tf",
    "/study/events",
    "/human_inputs",
    "/joint_states",
    "/camera/pickup_camera/compressed",
    "/learner/decisions",
    "/log",
}
FOXGLOVE = {
    "/tf": "foxglove.FrameTransforms",
    "/scene": "foxglove.SceneUpdate",
    "/camera/pickup_camera/compressed": "foxglove.CompressedImage",
    "/log": "foxglove.Log",
}


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    summary = run_protocol("demo", 0, out, progress=False)
    return out, summary


def _joint_states(path):
    with SessionReader(path) as r:
        return [(m.t, m.data["position"]) for m in r.messages(["/joint_states"])]


def test_run_writes_finished_mcap_files_with_every_channel(demo_run):
    out, summary = demo_run
    files = sorted(out.glob("*.mcap"))
    assert len(files) == summary["participants"] == 3
    for f in files:
        assert is_finished(f)
        with SessionReader(f) as r:
            topics = r.topics()
            assert set(topics) == EXPECTED_TOPICS
            meta = r.metadata()
            assert meta["protocol"] == "demo" and len(meta["protocol_hash"]) == 64 and meta["mujoco_version"]
            events = [m.data for m in r.messages(["/study/events"])]
            starts = [e for e in events if e["event"] == "episode_start"]
            ends = [e for e in events if e["event"] == "episode_end"]
            assert len(starts) == len(ends) == 2
            t0, t1 = r.time_range()
            # 50 Hz joint states and 20 Hz transforms over the session's simulated time
            assert topics["/joint_states"] == pytest.approx(50 * (t1 - t0), rel=0.05)
            assert topics["/tf"] == pytest.approx(20 * (t1 - t0), rel=0.1)
            schemas = {m.topic: m.schema_name for m in r.messages(list(FOXGLOVE))}
            assert schemas == FOXGLOVE
            kinds = [m.data["kind"] for m in r.messages(["/human_inputs"])]
            # the demo's can stands at the pick-up place (placement_by "world"): the helper only shows the card
            assert kinds.count("grab") == kinds.count("release") and "show_card" in kinds


def test_database_rows_match_the_recordings(demo_run):
    out, summary = demo_run
    db = open_database(f"sqlite:///{out / 'dyad.db'}")
    try:
        study_sessions = db.sessions_with_status("completed")
        assert len(study_sessions) == 3
        total = 0
        for s in study_sessions:
            episodes = db.episodes_of(s.id)
            assert [e.outcome for e in episodes] == ["script_completed"] * 2
            with SessionReader(s.mcap_path) as r:
                ends = [m for m in r.messages(["/study/events"]) if m.data["event"] == "episode_end"]
            assert [round(e.ended_at_sim, 2) for e in episodes] == [round(m.t, 2) for m in ends]
            total += len(episodes)
        assert total == sum(p["episodes"] for p in summary["phases"].values())
    finally:
        db.close()


def test_same_seed_gives_identical_summary_and_joint_states(demo_run, tmp_path):
    out, summary = demo_run
    again = run_protocol("demo", 0, tmp_path, progress=False)
    assert json.dumps(again, sort_keys=True) == json.dumps(summary, sort_keys=True)
    assert (tmp_path / "summary.json").read_text() == (out / "summary.json").read_text()
    for a, b in zip(sorted(out.glob("*.mcap")), sorted(tmp_path.glob("*.mcap")), strict=True):
        assert _joint_states(a) == _joint_states(b)


def test_checkpoint_resumes_the_world_exactly(demo_run, tmp_path):
    out, _ = demo_run
    ckpt = Checkpoint.load(next((out / "checkpoints").glob("*P01.npz")))
    assert ckpt.cursor == 2 and ckpt.learner == {"episodes_run": 2}
    w1, w2 = World(WorldConfig(render_cameras=False)), World(WorldConfig(render_cameras=False))
    w1.set_state(ckpt.world)
    ckpt.save(tmp_path / "again.npz")
    w2.set_state(Checkpoint.load(tmp_path / "again.npz").world)
    for _ in range(50):
        a, b = w1.step(), w2.step()
    assert np.array_equal(w1.data.qpos, w2.data.qpos) and a.time == b.time


def test_bad_participant_input_is_logged_and_dropped_and_the_session_goes_on(tmp_path):
    from studies.protocols.protocol import load_named
    from studies.protocols.schedule import compile_schedule
    from studies.recording.writer import SessionRecorder
    from studies.run.clock import FastClock
    from studies.run.learners import make_learner
    from studies.run.session import Session
    from studies.run.session_log import LogRates, SessionLog

    class Clumsy:
        code = "P01"

        def begin_episode(self, episode, view):
            self.n = 0

        def poll(self, view):
            self.n += 1
            return [Grab("table", (0, 0, 0), (0, 0, 0))] if self.n == 3 else []

        def end_episode(self, outcome):
            pass

    protocol = load_named("demo")
    ps = compile_schedule(protocol, 0).participants[0]
    world = World(WorldConfig(render_cameras=False))
    world.reset(protocol.scenario, 0)
    with SessionRecorder.open(tmp_path / "s.mcap", {"format_version": 1}) as rec:
        session = Session(
            world,
            make_learner(protocol, np.random.default_rng(0)),
            Clumsy(),
            ps,
            protocol.scenario,
            SessionLog(rec, world, "P01", "scripted", LogRates()),
            FastClock(),
            0,
        )
        results = session.run()
    assert [r.outcome for r in results] == ["script_completed"] * 2 and session.dropped_inputs == 2
    with SessionReader(tmp_path / "s.mcap") as r:  # the two warnings (level 3) beside the session's lines
        levels = [dict(proto_fields(m.data)).get(2) for m in r.messages(["/log"])]
        assert levels.count(3) == 2 and len(levels) == 2 + 8


def test_kill_9_mid_run_is_salvaged_at_the_next_start(tmp_path):
    out = tmp_path / "run"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proto = tmp_path / "long.toml"
    # the demo with long phases, so the kill lands mid-session
    text = (Path(__file__).parents[1] / "studies/protocols/demo.toml").read_text()
    proto.write_text(text.replace('name = "demo"', 'name = "long"').replace("episodes = 2", "episodes = 400"))
    child = subprocess.Popen(
        [sys.executable, "-m", "server.cli", "run", str(proto), "--seed", "1", "--out", str(out), "--quiet"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    deadline = time.time() + 60
    while time.time() < deadline and not list(out.glob("*.mcap")):
        time.sleep(0.2)
    time.sleep(3.0)
    killed_at = time.time()
    child.send_signal(signal.SIGKILL)
    child.wait()
    (mcap,) = out.glob("*.mcap")
    assert not is_finished(mcap)
    wall_written = mcap.stat().st_mtime
    # the next start salvages it (run just one participant with a tiny protocol in the same folder)
    from studies.run.recovery import recover_interrupted

    db = open_database(f"sqlite:///{out / 'dyad.db'}")
    try:
        (report,) = recover_interrupted(db)
        assert db.get_session(report.session_id).status == "recovered" and report.mcap == mcap.resolve()
    finally:
        db.close()
    assert is_finished(mcap)
    with SessionReader(mcap) as r:
        assert r.recovered
        t0, t1 = r.time_range()
        assert r.topics()["/joint_states"] > 100
    # at most the last second of writing is lost: the file was last written within ~1 s of the kill
    assert killed_at - wall_written < 1.2
    assert t1 > 1.0
