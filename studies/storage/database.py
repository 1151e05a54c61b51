"""The study database: `open_database(url)` and thin repository methods over the models of storage_models.

SQLite by default (`sqlite:///data/dyad.db`), PostgreSQL by URL through the same code. On SQLite every
connection runs in WAL mode with foreign keys on, `synchronous=NORMAL` and `secure_delete=ON` (deleted
rows are overwritten with zeros, not left in free pages); consent records are written with
`synchronous=FULL` so that an acknowledged consent survives a power cut, and `checkpoint()` empties the
WAL file (`wal_checkpoint(TRUNCATE)`) once a participant is erased. The database file, its WAL and its
shared-memory file are mode 0600, its folder 0700. Methods return detached model instances (all columns
loaded); they raise `StorageError` for missing rows and bad values.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import logging
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

from sqlalchemy import Engine, create_engine, delete, event, make_url, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from studies.errors import StorageError
from studies.storage import migrate
from studies.storage.annotations import AnnotationMethods
from studies.storage.answers import AnswerMethods
from studies.storage.enrollments import EnrollmentMethods, platform_ids
from studies.storage.models import (
    PARTICIPANT_ROLES,
    PARTICIPANT_STATUSES,
    PILOT,
    SESSION_STATUSES,
    SESSION_TRANSITIONS,
    Assignment,
    Base,
    ConsentRecord,
    Episode,
    Participant,
    Study,
    StudySession,
    utc_now,
)
from studies.storage.private_files import DIR_MODE, FILE_MODE, private_file
from studies.storage.telemetry import TelemetryMethods

log = logging.getLogger(__name__)

DEFAULT_DATABASE_URL = "sqlite:///data/dyad.db"
PILOT_CODE_TRIES = 5  # a pilot's code chosen again when another process took it first
CHECKPOINT_TRIES = 3  # wal_checkpoint(TRUNCATE) waits for readers itself (SQLite's busy timeout) each time
_Row = TypeVar("_Row", bound=Base)


def _on_sqlite_connect(dbapi_connection: Any, _record: Any) -> None:
    cursor = dbapi_connection.cursor()
    cursor.execute("PRAGMA journal_mode=WAL")
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.execute("PRAGMA synchronous=NORMAL")
    cursor.execute("PRAGMA secure_delete=ON")  # a deleted row's bytes are zeroed, not left in free pages
    cursor.close()


def _sqlite_files(database: str) -> list[Path]:
    return [Path(database + suffix) for suffix in ("", "-wal", "-shm")]


def open_database(url: str) -> Database:
    """Connect and bring the database to this code's schema (Alembic's `upgrade head`, studies.storage.migrate):
    a new database gets every table, an older one its migrations, one of a newer studio a StorageError."""
    parsed = make_url(url)
    sqlite = parsed.get_backend_name() == "sqlite"
    on_disk = sqlite and parsed.database not in (None, "", ":memory:")
    if on_disk:
        Path(parsed.database).parent.mkdir(mode=DIR_MODE, parents=True, exist_ok=True)  # a folder made here: 0700
        # Made 0600 before SQLite opens it: SQLite gives the WAL and shared-memory files the database's mode.
        # Only when missing: closing any descriptor of an open database drops this process's POSIX locks on
        # it, and another connection of the process writing then can corrupt it (a sweep's driver).
        with contextlib.suppress(FileExistsError):
            os.close(os.open(parsed.database, os.O_WRONLY | os.O_CREAT | os.O_EXCL, FILE_MODE))
    where = parsed.render_as_string(hide_password=True)
    engine = create_engine(url)
    if sqlite:
        event.listen(engine, "connect", _on_sqlite_connect)
    try:
        migrate.upgrade(engine, where)
    except BaseException:
        engine.dispose()
        raise
    database = Database(engine)
    if on_disk:
        database.checkpoint()  # a migration's old pages out of the WAL
        for f in _sqlite_files(parsed.database):  # a database a looser umask made before
            private_file(f)
    return database


class Database(EnrollmentMethods, AnswerMethods, TelemetryMethods, AnnotationMethods):
    """A study database: an engine and the repository methods the studio needs."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self.is_sqlite = engine.dialect.name == "sqlite"

    def close(self) -> None:
        self.engine.dispose()

    def checkpoint(self) -> bool:
        """Copy the WAL into the database file and truncate the WAL to zero bytes (SQLite), so that what was
        deleted is in no page of either; whether it completed. A no-op, True, on other databases."""
        if not self.is_sqlite:
            return True
        for _ in range(CHECKPOINT_TRIES):
            with self.engine.connect() as conn:
                busy, _log, _done = conn.exec_driver_sql("PRAGMA wal_checkpoint(TRUNCATE)").one()
            if not busy:
                return True
            time.sleep(0.1)  # a reader on an older snapshot: it ends in milliseconds
        log.error("study database: the WAL checkpoint stayed busy; deleted rows may remain in the WAL file")
        return False

    def __enter__(self) -> Database:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    @contextmanager
    def _session(self, durable: bool = False) -> Iterator[Session]:
        """A session committed on success; `durable` writes with `synchronous=FULL` on SQLite."""
        with self.engine.connect() as conn:
            if durable and self.is_sqlite:
                conn.exec_driver_sql("PRAGMA synchronous=FULL")  # outside any transaction, as SQLite needs
                conn.commit()
            try:
                with Session(bind=conn, expire_on_commit=False) as s:
                    try:
                        yield s
                        s.commit()
                    except IntegrityError as e:
                        raise StorageError(f"constraint violated: {e.orig}") from e
            finally:
                if durable and self.is_sqlite:
                    conn.rollback()
                    conn.exec_driver_sql("PRAGMA synchronous=NORMAL")
                    conn.commit()

    def _add(self, row: _Row, durable: bool = False) -> _Row:
        with self._session(durable) as s:
            s.add(row)
        return row

    def _get(self, s: Session, model: type[_Row], row_id: int) -> _Row:
        row = s.get(model, row_id)
        if row is None:
            raise StorageError(f"no {model.__tablename__} row with id {row_id}")
        return row

    # --- studies and participants ----------------------------------------------------------------

    def create_study(self, name: str, protocol_name: str, protocol_hash: str, protocol_version: str) -> Study:
        row = Study(
            name=name,
            protocol_name=protocol_name,
            protocol_hash=protocol_hash,
            protocol_version=protocol_version,
        )
        return self._add(row)

    def get_study(self, study_id: int) -> Study:
        with self._session() as s:
            return self._get(s, Study, study_id)

    def add_participant(
        self,
        study_id: int,
        code: str,
        role: str,
        *,
        group: str | None = None,
        profile: str | None = None,
        prolific_pid: str | None = None,
        study_id_ext: str | None = None,
        session_id_ext: str | None = None,
        status: str = "enrolled",
    ) -> Participant:
        _check(role, PARTICIPANT_ROLES, "participant role")
        _check(status, PARTICIPANT_STATUSES, "participant status")
        with self._session() as s:
            self._get(s, Study, study_id)
            row = Participant(
                study_id=study_id, code=code, role=role, group=group, profile=profile, status=status,
                platform=platform_ids(prolific_pid, study_id_ext, session_id_ext),
            )  # fmt: skip
            s.add(row)
        return row

    def add_pilot(self, study_id: int, slot: int, slot_code: str, group: str | None = None) -> Participant:
        """An experimenter's session of schedule slot `slot` (code `slot_code`): a participant row of its own,
        role `pilot`, code `<slot_code>-pilot<k>` (the first k free), and the assignment that says which slot
        it ran (`{"kind": "pilot", "slot": slot, ...}`), in one transaction. Session hosts are processes of
        their own: two opening pilots at once may both choose a code, and the second to commit takes the next."""
        for attempt in range(PILOT_CODE_TRIES):
            try:
                with self._session() as s:
                    self._get(s, Study, study_id)
                    taken = set(s.scalars(select(Participant.code).where(Participant.study_id == study_id)))
                    code = next(c for k in range(1, len(taken) + 2) if (c := f"{slot_code}-pilot{k}") not in taken)
                    row = Participant(
                        study_id=study_id, code=code, role=PILOT, group=group, status="enrolled", platform=None
                    )
                    s.add(row)
                    s.flush()  # its id; a code another process took meanwhile fails here (UNIQUE study, code)
                    decision = {"kind": "pilot", "slot": slot, "code": slot_code, "group": group}
                    s.add(Assignment(study_id=study_id, participant_id=row.id, decision=decision))
                return row
            except StorageError as exc:
                if not isinstance(exc.__cause__, IntegrityError) or attempt == PILOT_CODE_TRIES - 1:
                    raise
        raise AssertionError("unreachable")

    def get_participant(self, participant_id: int) -> Participant:
        with self._session() as s:
            return self._get(s, Participant, participant_id)

    def list_participants(self, study_id: int) -> list[Participant]:
        with self._session() as s:
            stmt = select(Participant).where(Participant.study_id == study_id).order_by(Participant.id)
            return list(s.scalars(stmt))

    def set_participant_status(self, participant_id: int, status: str) -> Participant:
        _check(status, PARTICIPANT_STATUSES, "participant status")
        with self._session() as s:
            row = self._get(s, Participant, participant_id)
            row.status = status
        return row

    def record_consent(
        self,
        participant_id: int,
        consent_version: str,
        text_hash: str,
        accepted_at: dt.datetime | None = None,
    ) -> ConsentRecord:
        """Store an accepted consent (durably) and mark the participant `consented`."""
        with self._session(durable=True) as s:
            participant = self._get(s, Participant, participant_id)
            row = ConsentRecord(
                participant_id=participant_id,
                consent_version=consent_version,
                text_hash=text_hash,
                accepted_at=accepted_at or utc_now(),
            )
            s.add(row)
            if participant.status == "enrolled":
                participant.status = "consented"
        return row

    def consents_of(self, participant_id: int) -> list[ConsentRecord]:
        with self._session() as s:
            stmt = select(ConsentRecord).where(ConsentRecord.participant_id == participant_id)
            return list(s.scalars(stmt.order_by(ConsentRecord.id)))

    def delete_participant(self, participant_id: int) -> list[str]:
        """Delete a participant and (by cascade) all their rows, their platform ids included; returns their
        sessions' MCAP paths. On SQLite the rows' bytes are zeroed (secure_delete); `checkpoint()` then
        clears them from the WAL file."""
        with self._session() as s:
            self._get(s, Participant, participant_id)
            stmt = select(StudySession.mcap_path).where(StudySession.participant_id == participant_id)
            paths = [p for p in s.scalars(stmt.order_by(StudySession.id)) if p]
            s.execute(delete(Participant).where(Participant.id == participant_id))
        return paths

    def log_assignment(self, study_id: int, decision: dict[str, Any], participant_id: int | None = None) -> Assignment:
        return self._add(Assignment(study_id=study_id, participant_id=participant_id, decision=decision))

    def assignments_of(self, study_id: int) -> list[Assignment]:
        with self._session() as s:
            stmt = select(Assignment).where(Assignment.study_id == study_id).order_by(Assignment.id)
            return list(s.scalars(stmt))

    # --- sessions and episodes -------------------------------------------------------------------

    def create_session(
        self, participant_id: int, seed: int, protocol_hash: str, mcap_path: str | None = None
    ) -> StudySession:
        with self._session() as s:
            self._get(s, Participant, participant_id)
            row = StudySession(
                participant_id=participant_id, seed=seed, protocol_hash=protocol_hash, mcap_path=mcap_path
            )
            s.add(row)
        return row

    def get_session(self, session_id: int) -> StudySession:
        with self._session() as s:
            return self._get(s, StudySession, session_id)

    def update_session_status(self, session_id: int, status: str, *, mcap_path: str | None = None) -> StudySession:
        """Move a session along SESSION_TRANSITIONS; stamps started_at (first run) and ended_at (end)."""
        _check(status, SESSION_TRANSITIONS, "session status")
        with self._session() as s:
            row = self._get(s, StudySession, session_id)
            allowed = SESSION_TRANSITIONS[row.status]
            if status not in allowed:
                raise StorageError(
                    f"session {session_id}: cannot go from {row.status!r} to {status!r}; "
                    f"allowed: {', '.join(allowed) or '(none, it has ended)'}"
                )
            row.status = status
            if status == "running" and row.started_at is None:
                row.started_at = utc_now()
            if not SESSION_TRANSITIONS[status]:
                row.ended_at = utc_now()
            if mcap_path is not None:
                row.mcap_path = mcap_path
        return row

    def sessions_with_status(self, status: str) -> list[StudySession]:
        """Sessions of any study in one status, e.g. the "running" ones a crash left behind."""
        _check(status, SESSION_STATUSES, "session status")
        with self._session() as s:
            return list(s.scalars(select(StudySession).where(StudySession.status == status).order_by(StudySession.id)))

    def list_sessions(self, study_id: int) -> list[StudySession]:
        with self._session() as s:
            stmt = (
                select(StudySession)
                .join(Participant, Participant.id == StudySession.participant_id)
                .where(Participant.study_id == study_id)
                .order_by(StudySession.id)
            )
            return list(s.scalars(stmt))

    def add_episode(
        self,
        session_id: int,
        index: int,
        phase: str,
        started_at_sim: float,
        ended_at_sim: float | None,
        outcome: str,
        reward: float,
        success: bool | None = None,
        data: dict[str, Any] | None = None,
    ) -> Episode:
        with self._session() as s:
            self._get(s, StudySession, session_id)
            row = Episode(
                session_id=session_id, index=index, phase=phase, started_at_sim=started_at_sim,
                ended_at_sim=ended_at_sim, outcome=outcome, reward=reward, success=success, data=data or {},
            )  # fmt: skip
            s.add(row)
        return row

    def episodes_of(self, session_id: int) -> list[Episode]:
        with self._session() as s:
            stmt = select(Episode).where(Episode.session_id == session_id).order_by(Episode.index)
            return list(s.scalars(stmt))


def _check(value: str, allowed: Any, what: str) -> None:
    if value not in allowed:
        raise StorageError(f"unknown {what} {value!r}; allowed: {', '.join(allowed)}")
