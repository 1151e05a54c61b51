"""ORM models of the study database, schema version `SCHEMA_VERSION`; every child row cascades on delete."""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    DateTime,
    Dialect,
    Float,
    ForeignKey,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

SCHEMA_VERSION = 3  # 2: annotations (review) and enrollments (participants who joined through a study link);
# 3: the platform's identifiers (Prolific ids) moved out of `participants` into `platform_ids`, and the
# questionnaires' answers (`questionnaire_answers`, a new table that `create_all` adds)
PILOT = "pilot"  # an experimenter's own session of a schedule slot (studies/run/study_records.py): never in the data
PARTICIPANT_ROLES = ("training", "test", PILOT)  # a string column: `pilot` needed no schema change
PARTICIPANT_STATUSES = ("enrolled", "consented", "active", "completed", "withdrawn")
ENROLLMENT_STATES = ("consented", "running", "completed", "abandoned")  # see server/study_participants.py
SESSION_STATUSES = ("created", "running", "paused", "completed", "aborted", "recovered")
SESSION_TRANSITIONS: dict[str, tuple[str, ...]] = {  # status -> statuses it may move to
    "created": ("running", "aborted", "recovered"),
    "running": ("paused", "completed", "aborted", "recovered"),
    "paused": ("running", "completed", "aborted", "recovered"),
    "completed": (),
    "aborted": (),
    "recovered": (),
}


def utc_now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


class UTCDateTime(TypeDecorator[dt.datetime]):
    """An aware UTC datetime on every backend (SQLite stores naive UTC text, PostgreSQL timestamptz)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: dt.datetime | None, dialect: Dialect) -> dt.datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError(f"naive datetime {value!r}: pass a timezone-aware one (e.g. UTC)")
        value = value.astimezone(dt.UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: dt.datetime | None, dialect: Dialect) -> dt.datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=dt.UTC) if value.tzinfo is None else value.astimezone(dt.UTC)


class Base(DeclarativeBase):
    pass


class SchemaInfo(Base):
    __tablename__ = "schema_info"

    id: Mapped[int] = mapped_column(primary_key=True)  # always 1: a single row
    version: Mapped[int]


class Study(Base):
    __tablename__ = "studies"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    protocol_name: Mapped[str] = mapped_column(String(200))
    protocol_hash: Mapped[str] = mapped_column(String(64))
    protocol_version: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utc_now)


class Participant(Base):
    __tablename__ = "participants"
    __table_args__ = (UniqueConstraint("study_id", "code"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), index=True)
    code: Mapped[str] = mapped_column(String(16))  # P01, P02, ... within the study
    role: Mapped[str] = mapped_column(String(16))  # PARTICIPANT_ROLES; a pilot's slot is in its Assignment
    group: Mapped[str | None] = mapped_column("group_name", String(64))  # "group" is an SQL keyword
    profile: Mapped[str | None] = mapped_column(String(64))  # simulated profile; None for real people
    status: Mapped[str] = mapped_column(String(16), default="enrolled")  # PARTICIPANT_STATUSES
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utc_now)
    # Their recruitment platform's ids, in a table of their own (loaded with the row, deleted with it).
    platform: Mapped[PlatformIds | None] = relationship(
        lazy="joined", cascade="all, delete-orphan", passive_deletes=True, single_parent=True
    )

    @property
    def prolific_pid(self) -> str | None:
        return None if self.platform is None else self.platform.prolific_pid

    @property
    def study_id_ext(self) -> str | None:
        return None if self.platform is None else self.platform.study_id_ext

    @property
    def session_id_ext(self) -> str | None:
        return None if self.platform is None else self.platform.session_id_ext


class PlatformIds(Base):
    """A participant's identifiers on the recruitment platform (Prolific's PROLIFIC_PID, STUDY_ID and
    SESSION_ID), kept apart from the study data: reports, exports and recordings name the participant by
    their pseudonymous code (P01, ...) only; the row cascades away with its participant."""

    __tablename__ = "platform_ids"

    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id", ondelete="CASCADE"), primary_key=True)
    prolific_pid: Mapped[str | None] = mapped_column(String(128))
    study_id_ext: Mapped[str | None] = mapped_column(String(128))
    session_id_ext: Mapped[str | None] = mapped_column(String(128))


class ConsentRecord(Base):
    __tablename__ = "consent_records"

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id", ondelete="CASCADE"), index=True)
    consent_version: Mapped[str] = mapped_column(String(64))
    text_hash: Mapped[str] = mapped_column(String(64))  # sha256 hex of the text shown
    accepted_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utc_now)


class StudySession(Base):
    """One session of one participant (named so as not to clash with `sqlalchemy.orm.Session`)."""

    __tablename__ = "sessions"

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id", ondelete="CASCADE"), index=True)
    status: Mapped[str] = mapped_column(String(16), default="created")  # SESSION_STATUSES
    mcap_path: Mapped[str | None] = mapped_column(Text)
    seed: Mapped[int] = mapped_column(BigInteger)
    protocol_hash: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utc_now)
    started_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime)
    ended_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime)


class Episode(Base):
    __tablename__ = "episodes"
    __table_args__ = (UniqueConstraint("session_id", "episode_index"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"), index=True)
    index: Mapped[int] = mapped_column("episode_index")  # within the session, from 0
    phase: Mapped[str] = mapped_column(String(64))
    started_at_sim: Mapped[float] = mapped_column(Float)  # simulated seconds
    ended_at_sim: Mapped[float | None] = mapped_column(Float)
    outcome: Mapped[str] = mapped_column(String(64))
    reward: Mapped[float] = mapped_column(Float)
    success: Mapped[bool | None] = mapped_column(Boolean)
    data: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)


class Assignment(Base):
    """A logged assignment decision (group, profile, phase order, ...) with when it was made."""

    __tablename__ = "assignments"

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), index=True)
    participant_id: Mapped[int | None] = mapped_column(ForeignKey("participants.id", ondelete="CASCADE"), index=True)
    decision: Mapped[dict[str, Any]] = mapped_column(JSON)
    at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utc_now)


class Enrollment(Base):
    """A participant who joined through a study link: their slot of the schedule, their access token's hash,
    when they were last seen (abandoned slots are reclaimed after a timeout) and their completion code."""

    __tablename__ = "enrollments"

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), index=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participants.id", ondelete="CASCADE"), unique=True, index=True
    )
    slot: Mapped[int]  # the participant's index in the compiled schedule (0 is P01's slot)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True, index=True)  # sha256 hex of the token
    state: Mapped[str] = mapped_column(String(16), default="consented")  # ENROLLMENT_STATES
    completion_code: Mapped[str | None] = mapped_column(String(32))
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utc_now)
    last_seen_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utc_now)
    completed_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime)


ANNOTATION_KINDS = ("bookmark", "interval")


class Annotation(Base):
    """A reviewer's mark on a recorded session: a bookmark at one time, or a coded interval (review)."""

    __tablename__ = "annotations"

    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"), index=True)
    reviewer: Mapped[str] = mapped_column(String(64))
    kind: Mapped[str] = mapped_column(String(16))  # ANNOTATION_KINDS
    code: Mapped[str | None] = mapped_column(String(64))  # one of the protocol's [review] codes (intervals)
    start_s: Mapped[float] = mapped_column(Float)  # session time [s]
    end_s: Mapped[float | None] = mapped_column(Float)  # intervals only
    note: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utc_now)


class QuestionnaireAnswers(Base):
    """A participant's answers to one questionnaire block of the protocol ([[questionnaires]]): item id ->
    value, saved as they answer (`complete` once the block was submitted with every required item)."""

    __tablename__ = "questionnaire_answers"
    __table_args__ = (UniqueConstraint("participant_id", "questionnaire"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id", ondelete="CASCADE"), index=True)
    questionnaire: Mapped[str] = mapped_column(String(64))  # the block's name in the protocol
    block: Mapped[str] = mapped_column(String(32), default="")  # the ready block it is ("godspeed"), or ""
    answers: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    complete: Mapped[bool] = mapped_column(Boolean, default=False)
    updated_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utc_now)
    completed_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime)


class TelemetryReport(Base):
    """What one page load of a participant's live session page measured over one interval (telemetry):
    counts and durations since the page's previous report, and its round-trip samples."""

    __tablename__ = "telemetry_reports"
    __table_args__ = (UniqueConstraint("session_id", "load_id", "seq"),)  # a report sent twice is stored once

    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"), index=True)
    load_id: Mapped[str] = mapped_column(String(64))  # one page load of the session page (a reload: a new one)
    seq: Mapped[int] = mapped_column()  # the load's report number, from 0
    interval_ms: Mapped[float] = mapped_column(Float)  # the page's time this report covers [ms]
    frames: Mapped[int] = mapped_column()  # scene (viser websocket) messages received
    inputs: Mapped[int] = mapped_column()  # pointer presses, key presses, wheel turns
    idle_ms: Mapped[float] = mapped_column(Float)  # visible, and no input for IDLE_AFTER_MS or more [ms]
    hidden_ms: Mapped[float] = mapped_column(Float)  # the tab hidden (document.visibilityState) [ms]
    rtt_ms: Mapped[list[float]] = mapped_column(JSON, default=list)  # ping round trips [ms]
    hidden: Mapped[bool] = mapped_column(Boolean, default=False)  # hidden when sent
    received_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utc_now)
