"""Enrollments in the study database: one durable transaction per participant who joins, all or nothing."""

from __future__ import annotations

import pytest
from sqlalchemy import text

from studies.errors import StorageError
from studies.storage.database import open_database
from studies.storage.models import SCHEMA_VERSION


def test_an_enrollment_is_written_whole_or_not_at_all(database_url):  # SQLite and PostgreSQL
    with open_database(database_url) as db:
        assert SCHEMA_VERSION == 3
        study = db.create_study("s", "study_path", "ab" * 32, "1.0")
        ids = {"PROLIFIC_PID": "5f9a0c1e2b3d4e5f60718293", "STUDY_ID": "st", "SESSION_ID": None}
        person, enrollment = db.enroll(study.id, "P01", "training", 0, "1" * 64, ("2", "c" * 64), {"slot": 0}, ids=ids)
        assert person.status == "consented" and person.prolific_pid == ids["PROLIFIC_PID"]
        assert enrollment.slot == 0 and enrollment.state == "consented"
        assert db.enrollment_of_token("1" * 64).participant_id == person.id
        (consent,) = db.consents_of(person.id)
        assert (consent.consent_version, consent.text_hash) == ("2", "c" * 64)
        with pytest.raises(StorageError, match="constraint"):  # the same code again: nothing of it stays
            db.enroll(study.id, "P01", "training", 1, "2" * 64, ("2", "c" * 64), {"slot": 1})
        with db.engine.connect() as conn:
            for table in ("participants", "consent_records", "enrollments", "assignments"):
                assert conn.execute(text(f"SELECT count(*) FROM {table}")).scalar() == 1, table
        with pytest.raises(StorageError, match="enrollment state"):
            db.update_enrollment(enrollment.id, state="lost")
        with pytest.raises(StorageError, match="no settable column"):
            db.update_enrollment(enrollment.id, slot=3)
        assert db.delete_participant(person.id) == []
        assert db.enrollments_of(study.id) == [] and db.assignments_of(study.id) == []
