"""The participant's path through a study over HTTP: link, consent, instructions, live session, completion
code; coming back mid-session (same live session, or resumed from the checkpoint after a restart);
withdrawal; bad input. Every session is real (a World in a session host, a viser server, SQLite, MCAP
files).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from sqlalchemy import text
from study_path_helpers import (
    EXP,
    PID,
    PROTOCOLS,
    assert_same_bodies,
    checkpoint_bodies,
    join_and_consent,
    live_of,
    play_round,
    studio,
    study_status,
    wait_for,
)

from studies.protocols.protocol import load_protocol
from studies.recording.reader import SessionReader
from studies.run.checkpoint import Checkpoint
from studies.storage.database import open_database

STUDY = "study_path"


def db_of(client):
    return open_database(client.app.state.settings.database_url)


def test_the_link_shows_the_versioned_consent_and_stores_nothing_before_it(tmp_path):
    with studio(tmp_path, 8830) as client:
        r = client.get(f"/study/{STUDY}/join", params={"PROLIFIC_PID": PID, "STUDY_ID": "s1", "SESSION_ID": "x9"})
        assert r.status_code == 200 and "Consent form, version 2" in r.text
        assert "We record how you move the robot" in r.text and '"PROLIFIC_PID": "5f9a' in r.text
        db = db_of(client)
        try:
            with db.engine.connect() as conn:
                assert conn.execute(text("SELECT count(*) FROM participants")).scalar() == 0
        finally:
            db.close()


def test_link_consent_instructions_session_completion_code(tmp_path):
    with studio(tmp_path, 8840) as client:
        nxt = join_and_consent(client, STUDY, STUDY_ID="prolific-study-1", SESSION_ID="prolific-session-1")
        assert nxt == {"next": f"/study/{STUDY}/instructions"} and client.cookies.get("dyad_study")
        protocol = load_protocol(client.app.state.registry.protocols()[STUDY])
        twice = {"accept": True, "version": protocol.consent.version, "text_hash": protocol.consent.text_hash}
        r = client.post(f"/study/{STUDY}/consent", json=twice)  # a second click: the same person, no new row
        assert r.status_code == 200 and r.json() == {"next": f"/study/{STUDY}/instructions"}
        db = db_of(client)
        try:
            (person,) = db.list_participants(1)
            assert (person.code, person.prolific_pid, person.study_id_ext, person.session_id_ext) == (
                "P01",
                PID,
                "prolific-study-1",
                "prolific-session-1",
            )
            (consent,) = db.consents_of(person.id)
            assert consent.consent_version == "2" and consent.text_hash == protocol.consent.text_hash
            (decision,) = db.assignments_of(1)
            assert decision.participant_id == person.id and decision.decision["slot"] == 0
        finally:
            db.close()
        page = client.get(f"/study/{STUDY}/instructions")
        assert page.status_code == 200 and "Watch the robot move its arm." in page.text
        assert client.get(f"/study/{STUDY}/status").json()["completion_code"] is None

        viewer = client.post(f"/study/{STUDY}/session").json()["viewer"]
        sid, token, live = live_of(client, viewer)
        assert client.get(viewer).status_code == 200  # the 3D viewer page
        assert f"]({'/study/' + STUDY}/instructions)" in live.viewer.instructions  # step out, or withdraw
        for k in range(3):
            play_round(client, sid, token)
            if k < 2:
                assert client.get(f"/study/{STUDY}/status").json()["completion_code"] is None
        st = wait_for(lambda: (s := study_status(client, sid))["state"] == "finished" and s, what="the end")
        link = lambda: f"/study/{STUDY}/complete" in study_status(client, sid)["panel"]["status"]  # noqa: E731
        wait_for(link, what="the panel's link to the completion page")  # as the participant's panel shows it
        with ThreadPoolExecutor(4) as pool:  # the completion page polling from several tabs at once
            polls = list(pool.map(lambda _: client.get(f"/study/{STUDY}/status").json(), range(8)))
        assert len({p["completion_code"] for p in polls}) == 1  # one code, however many ask
        progress = client.get(f"/study/{STUDY}/status").json()
        code = progress["completion_code"]
        assert progress["state"] == "completed" and len(code) == 8
        db = db_of(client)
        try:
            row = db.get_session(st["study"]["db_session"])
            assert row.status == "completed" and [e.index for e in db.episodes_of(row.id)] == [0, 1, 2]
            (enrollment,) = db.enrollments_of(1)
            assert enrollment.completion_code == code and db.get_participant(person.id).status == "completed"
        finally:
            db.close()
        with SessionReader(row.mcap_path) as rec:  # closed: the indexed reader opens it
            assert rec.metadata()["participant"] == "P01" and rec.topics()["/study/events"] > 0
        assert client.get(f"/study/{STUDY}/complete").status_code == 200
        assert client.get(f"/study/{STUDY}/status").json()["completion_code"] == code  # the same code again
        r = client.get(f"/study/{STUDY}/join", follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"] == f"/study/{STUDY}/complete"
        wait_for(lambda: not live.alive, what="the finished session to close")

        # The next participant takes slot P02; the protocol carries the learner over from P01's session.
        client.cookies.clear()
        join_and_consent(client, STUDY, pid="bbbbbbbbbbbbbbbbbbbbbbb2")
        sid2, _, _ = live_of(client, client.post(f"/study/{STUDY}/session").json()["viewer"])
        # The learner is made by the session's thread as it starts: wait for it rather than read too early.
        second = lambda: (s := study_status(client, sid2)["study"])["learner_state"] and s  # noqa: E731
        study = wait_for(second, what="the second session's learner")
        assert study["participant"] == "P02"
        assert study["learner_state"] == f"carried over from P01 (session {row.id}, completed)"
        client.post(f"/api/sessions/{sid2}/stop", headers=EXP)


def test_a_reload_resumes_the_same_session_and_a_restart_resumes_from_the_checkpoint(tmp_path):
    with studio(tmp_path, 8850) as client:
        join_and_consent(client, STUDY)
        cookie = client.cookies.get("dyad_study")
        viewer = client.post(f"/study/{STUDY}/session").json()["viewer"]
        sid, token, live = live_of(client, viewer)
        play_round(client, sid, token)
        wait_for(lambda: study_status(client, sid)["study"]["waiting_for_participant"], what="round 2 to wait")
        before = study_status(client, sid)
        assert before["study"]["episode"] == 2 and before["sim_time"] > 0.3

        # A reload (the study link, or the session page): the same live session, where it was.
        r = client.get(f"/study/{STUDY}/join", follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"] == f"/study/{STUDY}/session"
        r = client.get(f"/study/{STUDY}/session", follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"] == viewer
        again = study_status(client, sid)
        assert again["sim_time"] == before["sim_time"] and again["joint_pos"] == before["joint_pos"]
        db_session = before["study"]["db_session"]
    # The studio stopped (a restart): the round that was waiting ended as stopped; the checkpoint is kept.
    checkpoint = tmp_path / "checkpoints" / f"{before['study']['study']}_P01_s{db_session}.npz"
    saved = Checkpoint.load(checkpoint)
    assert saved.learner == {"episodes_run": 2} and saved.cursor == 2

    with studio(tmp_path, 8860) as client:
        client.cookies.set("dyad_study", cookie, path=f"/study/{STUDY}")
        r = client.get(f"/study/{STUDY}/session", follow_redirects=False)
        assert r.status_code == 303
        sid2, token2, live2 = live_of(client, r.headers["location"])
        assert sid2 != sid
        st = wait_for(
            lambda: (s := study_status(client, sid2))["study"]["waiting_for_participant"] and s, what="resume"
        )
        study = st["study"]
        assert study["episode"] == 2 and study["learner_state"].startswith("resumed at episode 2 from")
        # the same world: the continuing round picks up at the very state the first session left
        assert st["sim_time"] == pytest.approx(before["sim_time"], abs=1e-9)
        for group, q in before["joint_pos"].items():
            np.testing.assert_allclose(st["joint_pos"][group], q, atol=1e-9)
        # ...every body where the checkpoint has it, as its session host shows them
        assert_same_bodies(live2.body_positions(), checkpoint_bodies(saved, PROTOCOLS / f"{STUDY}.toml"))
        play_round(client, sid2, token2)
        play_round(client, sid2, token2)
        wait_for(lambda: study_status(client, sid2)["state"] == "finished", what="the end")
        code = wait_for(lambda: client.get(f"/study/{STUDY}/status").json()["completion_code"], what="the code")
        assert code
        new_checkpoint = tmp_path / "checkpoints" / f"{study['study']}_P01_s{study['db_session']}.npz"
        assert Checkpoint.load(new_checkpoint).learner == {"episodes_run": 4}  # the learner went on, not afresh
        db = db_of(client)
        try:
            first, second = db.list_sessions(1)
            assert (first.status, second.status) == ("aborted", "completed")
            assert [(e.index, e.outcome) for e in db.episodes_of(first.id)] == [(0, "script_completed"), (1, "stopped")]
            assert [e.index for e in db.episodes_of(second.id)] == [1, 2]
        finally:
            db.close()


def _rows_mentioning(db, participant_id: int) -> dict[str, int]:
    counts = {}
    with db.engine.connect() as conn:
        q = f"SELECT count(*) FROM participants WHERE id={participant_id}"
        counts["participants"] = conn.execute(text(q)).scalar()
        for table in ("consent_records", "enrollments", "sessions", "assignments"):
            q = f"SELECT count(*) FROM {table} WHERE participant_id={participant_id}"
            counts[table] = conn.execute(text(q)).scalar()
        q = "SELECT count(*) FROM episodes JOIN sessions ON sessions.id = episodes.session_id WHERE participant_id="
        q += str(participant_id)
        counts["episodes"] = conn.execute(text(q)).scalar()
        for table in ("participants", "assignments"):
            for row in conn.execute(text(f"SELECT * FROM {table}")):
                counts[f"{table} naming {PID}"] = counts.get(f"{table} naming {PID}", 0) + (PID in str(tuple(row)))
    return counts


def test_withdrawal_deletes_rows_mcap_and_checkpoints(tmp_path):
    with studio(tmp_path, 8880) as client:
        join_and_consent(client, STUDY)
        viewer = client.post(f"/study/{STUDY}/session").json()["viewer"]
        sid, token, live = live_of(client, viewer)
        play_round(client, sid, token)
        study = study_status(client, sid)["study"]
        mcap = tmp_path / "recordings" / f"{study['study']}_P01_s{study['db_session']}.mcap"
        checkpoint = tmp_path / "checkpoints" / f"{study['study']}_P01_s{study['db_session']}.npz"
        assert mcap.exists() and checkpoint.exists()
        db = db_of(client)
        try:
            (person,) = db.list_participants(1)
            assert all(v > 0 for k, v in _rows_mentioning(db, person.id).items() if "naming" not in k)
        finally:
            db.close()

        r = client.post(f"/study/{STUDY}/withdraw", json={"confirm": True})
        assert r.status_code == 200 and r.json()["withdrawn"] and r.json()["deleted"]["files"] >= 2
        assert not live.alive and sid not in {e.id for e in client.app.state.registry.list()}
        assert not mcap.exists() and not checkpoint.exists()
        assert not list(tmp_path.rglob("*P01_s*"))
        db = db_of(client)
        try:
            assert set(_rows_mentioning(db, person.id).values()) == {0}
        finally:
            db.close()
        assert client.get(f"/study/{STUDY}/instructions").status_code == 401  # the cookie is gone too
