"""The study database's Alembic migrations on SQLite and a real PostgreSQL: a database written by schema 2
opens, upgrades and keeps its rows; the models and the head migration agree (autogenerate finds nothing)."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import create_engine, inspect, text

from studies.errors import StorageError
from studies.storage import migrate
from studies.storage.database import open_database
from studies.storage.models import SCHEMA_VERSION, Base

FIXTURES = Path(__file__).resolve().parent / "fixtures"
PID = "ZZOLDPID0000000000000042"
NOW = dt.datetime(2026, 12, 1, 12, 0, tzinfo=dt.UTC)


def _schema2(url: str) -> None:
    """A database as schema 2's studio wrote it: its tables (tests/fixtures/schema2_<dialect>.sql) and rows of
    one study: a participant with Prolific ids, their consent, enrollment, session, episode, annotation."""
    engine = create_engine(url)
    ddl = (FIXTURES / f"schema2_{engine.dialect.name}.sql").read_text()
    statements = [
        s.strip() for s in "\n".join(line for line in ddl.splitlines() if not line.startswith("--")).split(";")
    ]
    at = NOW.replace(tzinfo=None) if engine.dialect.name == "sqlite" else NOW
    rows = [
        ("INSERT INTO schema_info (id, version) VALUES (1, 2)", {}),
        (
            "INSERT INTO studies (id, name, protocol_name, protocol_hash, protocol_version, created_at) "
            "VALUES (1, 'old study', 'demo', :h, '1', :at)",
            {"h": "ab" * 32, "at": at},
        ),
        (
            "INSERT INTO participants (id, study_id, prolific_pid, study_id_ext, session_id_ext, code, role, status, "
            "created_at) VALUES (1, 1, :pid, 'STUDY1', NULL, 'P01', 'training', 'completed', :at)",
            {"pid": PID, "at": at},
        ),
        (
            "INSERT INTO participants (id, study_id, code, role, status, created_at) "
            "VALUES (2, 1, 'P02', 'test', 'consented', :at)",
            {"at": at},
        ),
        (
            "INSERT INTO consent_records (id, participant_id, consent_version, text_hash, accepted_at) "
            "VALUES (1, 1, '2', :h, :at)",
            {"h": "c" * 64, "at": at},
        ),
        (
            "INSERT INTO enrollments (id, study_id, participant_id, slot, token_hash, state, completion_code, "
            "created_at, last_seen_at) VALUES (1, 1, 1, 0, :t, 'completed', 'DONE1234', :at, :at)",
            {"t": "1" * 64, "at": at},
        ),
        (
            "INSERT INTO sessions (id, participant_id, status, mcap_path, seed, protocol_hash, created_at) "
            "VALUES (1, 1, 'completed', 'runs/s1.mcap', 7, :h, :at)",
            {"h": "ab" * 32, "at": at},
        ),
        (
            "INSERT INTO episodes (id, session_id, episode_index, phase, started_at_sim, ended_at_sim, outcome, "
            "reward, success, data) VALUES (1, 1, 0, 'train', 0.0, 5.0, 'success', 1.0, TRUE, '{\"steps\": 3}')",
            {},
        ),
        (
            "INSERT INTO annotations (id, session_id, reviewer, kind, code, start_s, end_s, note, created_at) "
            "VALUES (1, 1, 'rater1', 'bookmark', NULL, 1.5, NULL, 'look', :at)",
            {"at": at},
        ),
    ]
    with engine.begin() as conn:
        for statement in filter(None, statements):
            conn.exec_driver_sql(statement)
        for sql, values in rows:
            conn.execute(text(sql), values)
    engine.dispose()


def _diff(engine) -> list:
    with engine.connect() as conn:
        return compare_metadata(MigrationContext.configure(conn), Base.metadata)


def test_a_schema_2_database_opens_upgrades_and_keeps_its_rows(database_url):
    _schema2(database_url)
    with open_database(database_url) as db:
        person = db.get_participant(1)
        assert (person.code, person.status, person.prolific_pid, person.study_id_ext, person.session_id_ext) == (
            "P01", "completed", PID, "STUDY1", None
        )  # fmt: skip
        assert db.get_participant(2).platform is None  # no ids, no platform row
        assert db.get_study(1).created_at == NOW
        [consent] = db.consents_of(1)
        assert (consent.consent_version, consent.text_hash, consent.accepted_at) == ("2", "c" * 64, NOW)
        [enrollment] = db.enrollments_of(1)
        assert (enrollment.state, enrollment.completion_code, enrollment.participant_id) == ("completed", "DONE1234", 1)
        [session] = db.list_sessions(1)
        assert (session.status, session.mcap_path, session.seed) == ("completed", "runs/s1.mcap", 7)
        [episode] = db.episodes_of(1)
        assert (episode.outcome, episode.success, episode.data) == ("success", True, {"steps": 3})
        assert [a.note for a in db.annotations_of(1)] == ["look"]
        # the new tables work, and the old columns are gone
        db.save_answers(1, "post", {"q1": 3}, complete=True)
        report = dict.fromkeys(("interval_ms", "frames", "inputs", "idle_ms", "hidden_ms"), 1)
        assert db.add_telemetry(1, "load-1", 0, report | {"rtt_ms": [2.0], "hidden": False})
        columns = {c["name"] for c in inspect(db.engine).get_columns("participants")}
        assert not columns & {"prolific_pid", "study_id_ext", "session_id_ext"}
        with db.engine.connect() as conn:
            assert conn.execute(text("SELECT version FROM schema_info")).scalar() == SCHEMA_VERSION
            assert conn.execute(text("SELECT version_num FROM alembic_version")).scalar() == migrate.revisions()[0]
        assert _diff(db.engine) == []  # upgraded through the step, it is the models' schema
        assert db.delete_participant(1) == ["runs/s1.mcap"]  # the moved ids cascade with their participant
        with db.engine.connect() as conn:
            assert conn.execute(text("SELECT count(*) FROM platform_ids")).scalar() == 0
    assert migrate.upgrade(create_engine(database_url), "again") == "current"


def test_a_new_database_is_the_head_migration_and_the_models_agree(database_url):
    """`alembic check`: the head migration's schema and the models are the same (autogenerate finds no diff)."""
    with open_database(database_url) as db:
        assert _diff(db.engine) == []
        assert set(inspect(db.engine).get_table_names()) == {*Base.metadata.tables, "alembic_version"}
        with db.engine.connect() as conn:
            assert conn.execute(text("SELECT version FROM schema_info")).scalar() == SCHEMA_VERSION
    assert migrate.upgrade(create_engine(database_url), "again") == "current"


def test_a_database_up_to_date_before_the_migrations_is_stamped(database_url):
    """A schema 3 database written by `create_all` (before Alembic): stamped at head, its rows untouched."""
    engine = create_engine(database_url)
    Base.metadata.create_all(engine)
    with engine.begin() as conn:
        conn.execute(text("INSERT INTO schema_info (id, version) VALUES (1, 3)"))
    with open_database(database_url) as db:
        study = db.create_study("s", "demo", "ab" * 32, "1")
    assert migrate.upgrade(engine, "again") == "current"
    engine.dispose()

    other = create_engine(database_url)
    with other.begin() as conn:  # the same, now without alembic_version: stamped, not rebuilt
        conn.execute(text("DROP TABLE alembic_version"))
    assert migrate.upgrade(other, "stamp") == "stamped"
    with open_database(database_url) as db:
        assert db.get_study(study.id).name == "s"
    other.dispose()


def test_a_newer_database_is_refused_naming_what_this_code_reads(tmp_path):
    url = f"sqlite:///{tmp_path / 'dyad.db'}"
    open_database(url).close()
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = '0099'"))
    engine.dispose()
    with pytest.raises(StorageError, match=r"migration '0099', this code knows \['0002', '0003'\]"):
        open_database(url)
    bare = create_engine(f"sqlite:///{tmp_path / 'other.db'}")
    with bare.begin() as conn:
        conn.execute(text("CREATE TABLE notes (id INTEGER PRIMARY KEY)"))
    bare.dispose()
    with pytest.raises(StorageError, match="not a study database"):
        open_database(f"sqlite:///{tmp_path / 'other.db'}")
