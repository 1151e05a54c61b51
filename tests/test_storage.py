"""The study database on a temporary SQLite file and a real PostgreSQL database (the `database_url` fixture):
round trips, transitions, errors and cascades on both; SQLite's pragmas; schema versions."""

from __future__ import annotations

import datetime as dt

import pytest
from sqlalchemy import event, func, select, text

from studies.errors import StorageError, StudiesError
from studies.protocols.protocol import load_named
from studies.storage.database import open_database
from studies.storage.models import SCHEMA_VERSION, ConsentRecord, Episode, StudySession


@pytest.fixture
def db(database_url):
    database = open_database(database_url)
    yield database
    database.close()


@pytest.fixture
def sqlite_db(tmp_path):
    database = open_database(f"sqlite:///{tmp_path / 'sub' / 'dyad.db'}")
    yield database
    database.close()


def _filled(db):
    protocol = load_named("demo")
    study = db.create_study("pilot", protocol.name, protocol.hash, protocol.version)
    part = db.add_participant(study.id, "P01", "training", profile="naive", prolific_pid="abc")
    db.record_consent(part.id, protocol.consent.version, protocol.consent.text_hash)
    session = db.create_session(part.id, seed=7, protocol_hash=protocol.hash, mcap_path="runs/s1.mcap")
    for i in range(2):
        db.add_episode(session.id, i, "train", 10.0 * i, 10.0 * i + 5, "success", 1.0, True, {"steps": i})
    return study, part, session


def _count(db, model):
    with db.engine.connect() as conn:
        return conn.scalar(select(func.count()).select_from(model))


def test_round_trip_study_participant_consent_session_episodes(db):
    study, part, session = _filled(db)
    assert db.get_study(study.id).protocol_name == "demo"
    stored = db.get_participant(part.id)
    assert (stored.code, stored.role, stored.profile, stored.status) == (
        "P01",
        "training",
        "naive",
        "consented",
    )
    [consent] = db.consents_of(part.id)
    assert consent.consent_version == "1" and len(consent.text_hash) == 64
    assert consent.accepted_at.tzinfo is not None
    [listed] = db.list_sessions(study.id)
    assert (listed.id, listed.status, listed.seed, listed.mcap_path) == (
        session.id,
        "created",
        7,
        "runs/s1.mcap",
    )
    episodes = db.episodes_of(session.id)
    assert [(e.index, e.phase, e.ended_at_sim, e.success, e.data) for e in episodes] == [
        (0, "train", 5.0, True, {"steps": 0}),
        (1, "train", 15.0, True, {"steps": 1}),
    ]
    db.log_assignment(study.id, {"group": None, "code": "P01"}, part.id)
    assert db.assignments_of(study.id)[0].decision == {"group": None, "code": "P01"}


def test_session_status_transitions_are_checked_and_stamped(db):
    _, _, session = _filled(db)
    running = db.update_session_status(session.id, "running")
    assert running.started_at is not None and running.ended_at is None
    done = db.update_session_status(session.id, "completed")
    assert done.ended_at >= done.started_at and done.ended_at.tzinfo == dt.UTC
    with pytest.raises(StorageError, match="cannot go from 'completed' to 'running'"):
        db.update_session_status(session.id, "running")
    with pytest.raises(StorageError, match="recovered"):
        db.update_session_status(session.id, "crashed")


def test_bad_references_and_duplicates_are_storage_errors(db):
    study, part, session = _filled(db)
    with pytest.raises(StorageError, match="no participants row"):
        db.create_session(999, seed=0, protocol_hash="x")
    with pytest.raises(StorageError, match="constraint"):
        db.add_participant(study.id, "P01", "test")
    with pytest.raises(StorageError, match="training, test"):
        db.add_participant(study.id, "P02", "observer")
    with pytest.raises(StorageError, match="constraint"):
        db.add_episode(session.id, 0, "train", 0.0, 1.0, "timeout", 0.0)


def test_sqlite_runs_in_wal_with_foreign_keys(sqlite_db):
    with sqlite_db.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == 1  # NORMAL


def test_consent_is_written_with_synchronous_full(sqlite_db):
    db = sqlite_db
    study, part, _ = _filled(db)
    seen = []

    def spy(conn, _cursor, statement, *_args):
        if statement.startswith("INSERT INTO consent_records"):
            seen.append(conn.connection.dbapi_connection.execute("PRAGMA synchronous").fetchone()[0])

    event.listen(db.engine, "before_cursor_execute", spy)
    db.record_consent(part.id, "2", "0" * 64)
    event.remove(db.engine, "before_cursor_execute", spy)
    assert seen == [2]  # FULL
    with db.engine.connect() as conn:  # and the pooled connection is back to NORMAL
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == 1


def test_deleting_a_participant_cascades_and_returns_mcap_paths(db):
    study, part, session = _filled(db)
    other = db.add_participant(study.id, "P02", "test")
    db.create_session(other.id, seed=1, protocol_hash="h")
    db.log_assignment(study.id, {"group": "A"}, part.id)
    assert db.delete_participant(part.id) == ["runs/s1.mcap"]
    assert [p.code for p in db.list_participants(study.id)] == ["P02"]
    assert (_count(db, ConsentRecord), _count(db, Episode), _count(db, StudySession)) == (0, 0, 1)
    assert db.assignments_of(study.id) == []
    with pytest.raises(StorageError):
        db.delete_participant(part.id)


def test_schema_version_mismatch_raises(tmp_path):
    url = f"sqlite:///{tmp_path / 'dyad.db'}"
    with open_database(url) as db:
        _filled(db)
        with db.engine.begin() as conn:
            conn.execute(text("UPDATE schema_info SET version = 99"))
    with pytest.raises(StorageError, match=rf"schema version 99, this code reads \[1, 2, {SCHEMA_VERSION}\]") as info:
        open_database(url)
    assert isinstance(info.value, StudiesError)
    with open_database(f"sqlite:///{tmp_path / 'new.db'}") as db, db.engine.connect() as conn:
        assert conn.execute(text("SELECT version FROM schema_info")).scalar() == SCHEMA_VERSION  # new file


def test_a_version_1_database_is_upgraded_in_place_and_keeps_its_rows(tmp_path):
    """Run folders and studios of schema 1 (before enrollments and annotations) open, gain the new tables
    and keep every row: reports and reviews of earlier studies still work."""
    url = f"sqlite:///{tmp_path / 'dyad.db'}"
    with open_database(url) as db:
        study, *_ = _filled(db)
        before = [p.code for p in db.list_participants(study.id)]
        with db.engine.begin() as conn:  # what schema 1 wrote: no enrollments, no annotations, no migrations
            conn.execute(text("DROP TABLE alembic_version"))
            conn.execute(text("DROP TABLE enrollments"))
            conn.execute(text("DROP TABLE annotations"))
            conn.execute(text("UPDATE schema_info SET version = 1"))
    with open_database(url) as db:
        assert [p.code for p in db.list_participants(study.id)] == before
        with db.engine.connect() as conn:
            assert conn.execute(text("SELECT version FROM schema_info")).scalar() == SCHEMA_VERSION == 3
            assert conn.execute(text("SELECT count(*) FROM enrollments")).scalar() == 0
            assert conn.execute(text("SELECT count(*) FROM annotations")).scalar() == 0


def test_a_version_2_database_moves_the_platform_ids_into_their_own_table(tmp_path):
    """Schema 2 kept the Prolific ids in `participants`; opened now, they are in `platform_ids` (read through
    the participant as before) and the old columns are gone, their bytes with them."""
    url = f"sqlite:///{tmp_path / 'dyad.db'}"
    with open_database(url) as db:
        study, part, _ = _filled(db)
        with db.engine.begin() as conn:  # what schema 2 wrote: the ids in the participant's row, no migrations
            conn.execute(text("DROP TABLE alembic_version"))
            conn.execute(text("DROP TABLE platform_ids"))
            for column in ("prolific_pid", "study_id_ext", "session_id_ext"):
                conn.execute(text(f"ALTER TABLE participants ADD COLUMN {column} VARCHAR(128)"))
            conn.execute(text("UPDATE participants SET prolific_pid = 'ZZOLDPID42', session_id_ext = 'ZZOLDSES42'"))
            conn.execute(text("UPDATE schema_info SET version = 2"))
    with open_database(url) as db:
        person = db.get_participant(part.id)
        assert (person.prolific_pid, person.study_id_ext, person.session_id_ext) == ("ZZOLDPID42", None, "ZZOLDSES42")
        with db.engine.connect() as conn:
            columns = {row[1] for row in conn.exec_driver_sql("PRAGMA table_info(participants)")}
            assert not columns & {"prolific_pid", "study_id_ext", "session_id_ext"}
        db.delete_participant(part.id)
        assert db.checkpoint()
    for f in tmp_path.iterdir():
        assert b"ZZOLDPID42" not in f.read_bytes(), f.name


def test_erased_rows_leave_no_bytes_in_the_database_or_its_wal(tmp_path):
    """secure_delete on every connection, and a TRUNCATE checkpoint: a deleted participant's ids are in no
    free page of dyad.db and the WAL is empty; the files are 0600 and their folder 0700."""
    folder = tmp_path / "data"
    with open_database(f"sqlite:///{folder / 'dyad.db'}") as db:
        with db.engine.connect() as conn:
            assert conn.exec_driver_sql("PRAGMA secure_delete").scalar() == 1
        study = db.create_study("s", "p", "ab" * 32, "1")
        ids = {"PROLIFIC_PID": "ZZPIDsecure0001", "STUDY_ID": "ZZSTUDYsecure01", "SESSION_ID": "ZZSESSsecure001"}
        person, _ = db.enroll(study.id, "P01", "training", 0, "1" * 64, ("2", "c" * 64), {"slot": 0}, ids=ids)
        db.add_participant(study.id, "P02", "training", prolific_pid="ZZPIDkept000002")
        assert db.get_participant(person.id).prolific_pid == "ZZPIDsecure0001"
        assert (folder / "dyad.db-wal").stat().st_size > 0
        db.delete_participant(person.id)
        assert db.checkpoint()
        assert (folder / "dyad.db-wal").stat().st_size == 0
        raw = b"".join(f.read_bytes() for f in folder.iterdir())
        assert not [v for v in ids.values() if v.encode() in raw]
        assert b"ZZPIDkept000002" in raw  # the other participant's row stays
        assert {f.name: f.stat().st_mode & 0o777 for f in folder.iterdir()} == {
            "dyad.db": 0o600, "dyad.db-wal": 0o600, "dyad.db-shm": 0o600
        }  # fmt: skip
        assert folder.stat().st_mode & 0o777 == 0o700
