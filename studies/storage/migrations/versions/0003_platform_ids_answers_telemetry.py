"""Schema 3: the participants' platform ids move to `platform_ids` (their old columns dropped, on SQLite
with secure_delete on, so their bytes go too); the questionnaires' answers and the live page's telemetry
get tables of their own.

A database written before the migrations at schema 3 may lack the telemetry table (added under schema 3
by `create_all`): each table is created when missing, the ids moved only where the old columns are.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-23
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None

SCHEMA_VERSION = 3
PLATFORM_ID_COLUMNS = ("prolific_pid", "study_id_ext", "session_id_ext")
UTC_DATETIME = sa.DateTime(timezone=True)


def upgrade() -> None:
    bind = op.get_bind()
    inspector = sa.inspect(bind)
    have = set(inspector.get_table_names())
    if "platform_ids" not in have:
        op.create_table(
            "platform_ids",
            sa.Column("participant_id", sa.Integer(), nullable=False),
            sa.Column("prolific_pid", sa.String(length=128), nullable=True),
            sa.Column("study_id_ext", sa.String(length=128), nullable=True),
            sa.Column("session_id_ext", sa.String(length=128), nullable=True),
            sa.ForeignKeyConstraint(["participant_id"], ["participants.id"], ondelete="CASCADE"),
            sa.PrimaryKeyConstraint("participant_id"),
        )
    if "questionnaire_answers" not in have:
        op.create_table(
            "questionnaire_answers",
            sa.Column("id", sa.Integer(), nullable=False),
            sa.Column("participant_id", sa.Integer(), nullable=False),
            sa.Column("questionnaire", sa.String(length=64), nullable=False),
            sa.Column("block", sa.String(length=32), nullable=False),
            sa.Column("answers", sa.JSON(), nullable=False),
            sa.Column("complete", sa.Boolean(), nullable=False),
            sa.Column("updated_at", UTC_DATETIME, nullable=False),
            sa.Column("completed_at", UTC_DATETIME, nullable=True),
            sa.ForeignKeyConstraint(["participant_id"], ["participants.id"], ondelete="CASCADE"),
            sa.PrimaryKeyConstraint("id"),
            sa.UniqueConstraint("participant_id", "questionnaire"),
        )
        op.create_index(
            "ix_questionnaire_answers_participant_id", "questionnaire_answers", ["participant_id"], unique=False
        )
    if "telemetry_reports" not in have:
        op.create_table(
            "telemetry_reports",
            sa.Column("id", sa.Integer(), nullable=False),
            sa.Column("session_id", sa.Integer(), nullable=False),
            sa.Column("load_id", sa.String(length=64), nullable=False),
            sa.Column("seq", sa.Integer(), nullable=False),
            sa.Column("interval_ms", sa.Float(), nullable=False),
            sa.Column("frames", sa.Integer(), nullable=False),
            sa.Column("inputs", sa.Integer(), nullable=False),
            sa.Column("idle_ms", sa.Float(), nullable=False),
            sa.Column("hidden_ms", sa.Float(), nullable=False),
            sa.Column("rtt_ms", sa.JSON(), nullable=False),
            sa.Column("hidden", sa.Boolean(), nullable=False),
            sa.Column("received_at", UTC_DATETIME, nullable=False),
            sa.ForeignKeyConstraint(["session_id"], ["sessions.id"], ondelete="CASCADE"),
            sa.PrimaryKeyConstraint("id"),
            sa.UniqueConstraint("session_id", "load_id", "seq"),
        )
        op.create_index("ix_telemetry_reports_session_id", "telemetry_reports", ["session_id"], unique=False)
    columns = {c["name"] for c in inspector.get_columns("participants")}
    if columns.issuperset(PLATFORM_ID_COLUMNS):
        ids = ", ".join(PLATFORM_ID_COLUMNS)
        anything = " OR ".join(f"{c} IS NOT NULL" for c in PLATFORM_ID_COLUMNS)
        bind.execute(
            sa.text(
                f"INSERT INTO platform_ids (participant_id, {ids}) SELECT id, {ids} FROM participants WHERE {anything}"
            )
        )
        for column in PLATFORM_ID_COLUMNS:  # ALTER TABLE in place: SQLite's table copy would cascade deletes
            op.execute(f"ALTER TABLE participants DROP COLUMN {column}")
    bind.execute(sa.text("UPDATE schema_info SET version = :v"), {"v": SCHEMA_VERSION})


def downgrade() -> None:
    bind = op.get_bind()
    for column in PLATFORM_ID_COLUMNS:
        op.execute(f"ALTER TABLE participants ADD COLUMN {column} VARCHAR(128)")
    for column in PLATFORM_ID_COLUMNS:
        bind.execute(
            sa.text(
                f"UPDATE participants SET {column} = "
                f"(SELECT {column} FROM platform_ids WHERE platform_ids.participant_id = participants.id)"
            )
        )
    for table in ("telemetry_reports", "questionnaire_answers", "platform_ids"):
        op.drop_table(table)
    bind.execute(sa.text("UPDATE schema_info SET version = 2"))
