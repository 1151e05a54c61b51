"""One session path (issue 15): the studio's live path is `dyad run`'s plus a clock and a person.

The same protocol (`demo`), seed and simulated participant (P01, its profile and its seeded rng) run
(a) through `dyad run` (`studies.run.runner.run_protocol`, one participant) and (b) through a live study
session: a `StudyLiveSession` in its own thread with its viewer up, on a fast clock, the simulated
person's inputs put into the session's real InputQueue, which the session takes from. Both give the same
episode rows, the same session row and the same recording: its channels (topics and message counts),
and the person's inputs (/human_inputs) and the robot's joints (/joint_states) message for message.
Ids, wall times and paths differ, and the live recording says it is live (its metadata's `mode`).
"""

from __future__ import annotations

import pytest
from waiting import wait_for

from server.live.study_session import StudyLiveSession
from studies.participants.profiles import make_participant
from studies.protocols.protocol import load_named
from studies.protocols.schedule import compile_schedule
from studies.recording.reader import SessionReader
from studies.run.clock import FastClock
from studies.run.runner import run_protocol, world_config_for
from studies.run.seeding import participant_rng
from studies.run.study_records import StudyPlan, StudyRecords
from studies.storage.database import open_database

PROTOCOL, SEED = "demo", 0
SESSION_KEYS = ("status", "seed", "protocol_hash")  # a session row, less its ids, wall times and path
IDENTICAL_TOPICS = ("/human_inputs", "/joint_states")
NOT_COMPARED = {"session_id", "study", "role", "live_session", "mode"}  # metadata: ids and the live path's own


def _db_rows(url: str):
    db = open_database(url)
    try:
        sessions = [s for study in (1,) for s in db.list_sessions(study)]
        episodes = [
            {"index": e.index, "phase": e.phase, "started_at_sim": e.started_at_sim, "ended_at_sim": e.ended_at_sim,
             "outcome": e.outcome, "reward": e.reward, "success": e.success, "data": e.data}
            for s in sessions for e in db.episodes_of(s.id)
        ]  # fmt: skip
        return [{k: getattr(s, k) for k in SESSION_KEYS} for s in sessions], episodes, [s.mcap_path for s in sessions]
    finally:
        db.close()


def _recording(path: str):
    with SessionReader(path) as rd:
        topics = rd.topics()
        payloads = {t: [(round(m.t, 9), m.data) for m in rd.messages(t)] for t in IDENTICAL_TOPICS}
        return rd.metadata(), topics, payloads


def _live(tmp_path):
    protocol = load_named(PROTOCOL)
    ps = compile_schedule(protocol, SEED).participants[0]
    records = StudyRecords(tmp_path / "studio", f"sqlite:///{tmp_path / 'studio.db'}")
    world_config = world_config_for(protocol)
    person = make_participant(ps.profile or "naive", ps.code, participant_rng(SEED, ps.index), world_config.control_dt)
    live = StudyLiveSession(
        StudyPlan(protocol, SEED, ps), records, name="conformance", viewer_port=0, finished_linger=0.0,
        clock=FastClock(), feed=person,
    )  # fmt: skip
    try:
        live.open()
        live.start()
        wait_for(lambda: live.outcome is not None, what="the live session to run every episode")
        wait_for(lambda: live.state == "stopped", what="the live session's thread to end")
    finally:
        live.stop()
        records.close()
    assert live.outcome == "completed", live.status()
    assert live.status()["inputs"]["applied"] > 0  # the person's inputs went through the queue
    return live


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("one_path")
    run_protocol(PROTOCOL, SEED, tmp / "run", participants=1, progress=False)
    _live(tmp)
    return _db_rows(f"sqlite:///{tmp / 'run' / 'dyad.db'}"), _db_rows(f"sqlite:///{tmp / 'studio.db'}")


def test_the_live_path_writes_the_episode_rows_dyad_run_writes(both):
    (_, headless, _), (_, live, _) = both
    assert len(headless) == 2  # P01's two training episodes
    assert live == headless


def test_the_live_path_writes_the_session_row_dyad_run_writes(both):
    (headless, _, _), (live, _, _) = both
    assert live == headless == [{"status": "completed", "seed": SEED, "protocol_hash": load_named(PROTOCOL).hash}]


def test_the_live_path_records_what_dyad_run_records(both):
    (_, _, [headless_mcap]), (_, _, [live_mcap]) = both
    headless_meta, headless_topics, headless_payloads = _recording(headless_mcap)
    live_meta, live_topics, live_payloads = _recording(live_mcap)
    assert live_meta["mode"] == "live" and "mode" not in headless_meta
    assert {k: v for k, v in live_meta.items() if k not in NOT_COMPARED} == {
        k: v for k, v in headless_meta.items() if k not in NOT_COMPARED
    }
    assert live_topics == headless_topics
    assert headless_topics["/human_inputs"] > 0 and headless_topics["/joint_states"] > 0
    for topic in IDENTICAL_TOPICS:
        assert live_payloads[topic] == headless_payloads[topic], topic
