"""The studio on a real PostgreSQL server as on SQLite: the participant's path through the app, a seed sweep
through the command line, and many processes writing at once losing nothing. (The storage operations run
on both in tests/test_storage.py and test_enrollment_storage.py, the migrations in test_migrations.py.)"""

from __future__ import annotations

import json
import multiprocessing
import os
import subprocess
import sys
from pathlib import Path

from sqlalchemy import func, select, text
from sqlalchemy.orm import Session
from study_path_helpers import join_and_consent, live_of, play_round, studio, study_status, wait_for

from studies.storage.database import open_database
from studies.storage.models import Assignment, Episode, Participant, StudySession

STUDY = "study_path"
PROTOCOL = str(Path(__file__).parent / "protocols" / "sweep_demo.toml")  # 3 participants, 3 episodes
WRITERS, PEOPLE, EPISODES = 4, 6, 4  # processes, participants each, episodes a participant's session


def test_the_study_path_on_postgresql(postgres_url, tmp_path):
    """A participant consents, plays the rounds, gets their completion code; another consents, plays a round
    and withdraws: every row of theirs goes, the first one's stay. The studio's database is PostgreSQL."""
    with studio(tmp_path, 9310, database_url=postgres_url) as client:
        assert client.app.state.settings.database_url == postgres_url
        join_and_consent(client, STUDY)
        sid, token, _ = live_of(client, client.post(f"/study/{STUDY}/session").json()["viewer"])
        for _ in range(3):
            play_round(client, sid, token)
        st = wait_for(lambda: (s := study_status(client, sid))["state"] == "finished" and s, what="the end")
        code = wait_for(lambda: client.get(f"/study/{STUDY}/status").json()["completion_code"], what="the code")

        client.cookies.clear()
        join_and_consent(client, STUDY, pid="bbbbbbbbbbbbbbbbbbbbbbb2")
        sid2, token2, _ = live_of(client, client.post(f"/study/{STUDY}/session").json()["viewer"])
        play_round(client, sid2, token2)
        with open_database(postgres_url) as db:
            first, second = db.list_participants(1)
            assert [s.status for s in db.list_sessions(1)] == ["completed", "running"]
        r = client.post(f"/study/{STUDY}/withdraw", json={"confirm": True})
        assert r.status_code == 200 and r.json()["withdrawn"], r.text

    with open_database(postgres_url) as db:
        assert [p.code for p in db.list_participants(1)] == ["P01"]
        row = db.get_session(st["study"]["db_session"])
        assert row.status == "completed" and [e.index for e in db.episodes_of(row.id)] == [0, 1, 2]
        (enrollment,) = db.enrollments_of(1)
        assert enrollment.completion_code == code and db.get_participant(first.id).status == "completed"
        with db.engine.connect() as conn:
            for table in ("consent_records", "enrollments", "sessions", "assignments", "platform_ids"):
                q = text(f"SELECT count(*) FROM {table} WHERE participant_id = :p")
                assert conn.execute(q, {"p": second.id}).scalar() == 0, table
    assert Path(row.mcap_path).exists() and not list(tmp_path.rglob("*P02_s*"))


def _dyad(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    return subprocess.run([sys.executable, "-m", "server.cli", *args], capture_output=True, text=True, env=env)


def _sweep_rows(url: str) -> list[tuple]:
    """Every completed session's seed, participant and episodes, in the order of the sweep's seeds."""
    with open_database(url) as db, Session(db.engine) as s:
        rows = s.execute(
            select(StudySession, Participant.code)
            .join(Participant, Participant.id == StudySession.participant_id)
            .where(StudySession.status == "completed")
        ).all()
        out = []
        for session, code in rows:
            eps = s.scalars(select(Episode).where(Episode.session_id == session.id).order_by(Episode.index))
            episodes = [(e.index, e.phase, e.outcome, e.reward, e.success, e.ended_at_sim, e.data) for e in eps]
            out.append((Path(session.mcap_path).parent.name, code, session.seed, episodes))
    return sorted(out, key=lambda r: (r[0], r[1]))


def test_a_sweep_writes_to_postgresql_as_to_sqlite(postgres_url, tmp_path):
    """`dyad run --seeds 0-1 --database postgresql://...`: two seeds side by side into one PostgreSQL database,
    the same summaries byte for byte and the same rows as the same sweep into SQLite."""
    runs = {}
    for backend, url in (("sqlite", f"sqlite:///{tmp_path / 'sqlite.db'}"), ("postgresql", postgres_url)):
        out = tmp_path / backend
        proc = _dyad("run", PROTOCOL, "--seeds", "0-1", "--jobs", "2", "--database", url, "--out", str(out), "--quiet")
        assert proc.returncode == 0, proc.stderr
        sweep = json.loads((out / "sweep.json").read_text())
        assert [(s["seed"], s["status"]) for s in sweep["seeds"]] == [(0, "ran"), (1, "ran")]
        assert not (out / "dyad.db").exists()  # the rows went where --database said
        summaries = [(out / f"seed-{seed}" / "summary.json").read_bytes() for seed in (0, 1)]
        runs[backend] = (summaries, _sweep_rows(url))
    assert runs["postgresql"] == runs["sqlite"]
    rows = runs["postgresql"][1]
    assert [(r[0], r[1]) for r in rows] == [(f"seed-{s}", f"P0{k}") for s in (0, 1) for k in (1, 2, 3)]
    assert all(r[3] for r in rows) and sum(len(r[3]) for r in rows) == 2 * 3  # 3 episodes a seed
    assert {r[2] for r in rows[:3]}.isdisjoint(r[2] for r in rows[3:])  # each seed's own session seeds


def _writer(url: str, k: int, barrier) -> None:
    """One of several processes writing one study's rows at once: open (a new database: the migration
    races), then participants, consents, sessions, episodes and assignments, a transaction each."""
    barrier.wait()
    with open_database(url) as db:
        barrier.wait()  # every writer opened: the writes overlap
        study = db.create_study(f"writer-{k}", "sweep_demo", "ab" * 32, "1")
        for p in range(PEOPLE):
            person = db.add_participant(study.id, f"P{p + 1:02d}", "training", prolific_pid=f"pid-{k}-{p}")
            db.record_consent(person.id, "1", "c" * 64)
            db.log_assignment(study.id, {"writer": k, "slot": p}, person.id)
            session = db.create_session(person.id, seed=1000 * k + p, protocol_hash="ab" * 32)
            db.update_session_status(session.id, "running")
            for e in range(EPISODES):
                db.add_episode(session.id, e, "train", float(e), e + 0.5, "success", 1.0, True, {"k": k, "p": p})
            db.update_session_status(session.id, "completed")


def test_many_processes_writing_at_once_lose_nothing(database_url):
    spawn = multiprocessing.get_context("spawn")
    barrier = spawn.Barrier(WRITERS)
    writers = [spawn.Process(target=_writer, args=(database_url, k, barrier)) for k in range(WRITERS)]
    for w in writers:
        w.start()
    for w in writers:
        w.join(timeout=120)
    assert [w.exitcode for w in writers] == [0] * WRITERS
    with open_database(database_url) as db:
        studies = {db.get_study(i).name: i for i in range(1, WRITERS + 1)}
        assert sorted(studies) == [f"writer-{k}" for k in range(WRITERS)]
        for k in range(WRITERS):
            people = db.list_participants(studies[f"writer-{k}"])
            assert [(p.code, p.prolific_pid) for p in people] == [
                (f"P{p + 1:02d}", f"pid-{k}-{p}") for p in range(PEOPLE)
            ]
            sessions = db.list_sessions(studies[f"writer-{k}"])
            assert sorted(s.seed for s in sessions) == [1000 * k + p for p in range(PEOPLE)]
            assert {s.status for s in sessions} == {"completed"}
            for s in sessions:
                assert [e.index for e in db.episodes_of(s.id)] == list(range(EPISODES))
            assert len(db.assignments_of(studies[f"writer-{k}"])) == PEOPLE
        with Session(db.engine) as s:
            assert s.scalar(select(func.count()).select_from(Episode)) == WRITERS * PEOPLE * EPISODES
            assert s.scalar(select(func.count()).select_from(Assignment)) == WRITERS * PEOPLE
            assert s.scalar(text("SELECT count(*) FROM alembic_version")) == 1  # migrated once
