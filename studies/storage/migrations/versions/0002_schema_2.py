"""Schema 2, the baseline: studies, participants (with their platform ids), consents, sessions, episodes,
assignments, enrollments and annotations.

A database written before the migrations has some of these tables already (schema 1 lacks enrollments and
annotations, which the studio then added by `create_all`): this revision creates only the tables missing,
and the schema_info row if there is none, so that every database the studio wrote comes to the same head.

Revision ID: 0002
Revises:
Create Date: 2026-12-23
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = None
branch_labels = None
depends_on = None

UTC_DATETIME = sa.DateTime(timezone=True)  # studies.storage.models.UTCDateTime's column type


def _tables() -> set[str]:
    return set(sa.inspect(op.get_bind()).get_table_names())


def upgrade() -> None:
    have = _tables()
    if "schema_info" not in have:
        op.create_table(
            "schema_info",
            sa.Column("id", sa.Integer(), nullable=False),
            sa.Column("version", sa.Integer(), nullable=False),
            sa.PrimaryKeyConstraint("id"),
        )
    if "studies" not in have:
        op.create_table(
            "studies",
            sa.Column("id", sa.Integer(), nullable=False),
            sa.Column("name", sa.String(length=200), nullable=False),
            sa.Column("protocol_name", sa.String(length=200), nullable=False),
            sa.Column("protocol_hash", sa.String(length=64), nullable=False),
            sa.Column("protocol_version", sa.String(length=64), nullable=False),
            sa.Column("created_at", UTC_DATETIME, nullable=False),
            sa.PrimaryKeyConstraint("id"),
        )
    if "participants" not in have:
        op.create_table(
            "participants",
            sa.Column("id", sa.Integer(), nullable=False),
            sa.Column("study_id", sa.Integer(), nullable=False),
            sa.Column("code", sa.String(length=16), nullable=False),
            sa.Column("role", sa.String(length=16), nullable=False),
            sa.Column("group_name", sa.String(length=64), nullable=True),
            sa.Column("profile", sa.String(length=64), nullable=True),
            sa.Column("status", sa.String(length=16), nullable=False),
            sa.Column("created_at", UTC_DATETIME, nullable=False),
            sa.Column("prolific_pid", sa.String(length=128), nullable=True),  # schema 3 moves these three
            sa.Column("study_id_ext", sa.String(length=128), nullable=True),
            sa.Column("session_id_ext", sa.String(length=128), nullable=True),
            sa.ForeignKeyConstraint(["study_id"], ["studies.id"], ondelete="CASCADE"),
            sa.PrimaryKeyConstraint("id"),
            sa.UniqueConstraint("study_id", "code"),
        )
        op.create_index("ix_participants_study_id", "participants", ["study_id"], unique=False)
    if "assignments" not in have:
        op.create_table(
            "assignments",
            sa.Column("id", sa.Integer(), nullable=False),
            sa.Column("study_id", sa.Integer(), nullable=False),
            sa.Column("participant_id", sa.Integer(), nullable=True),
            sa.Column("decision", sa.JSON(), nullable=False),
            sa.Column("at", UTC_DATETIME, nullable=False),
            sa.ForeignKeyConstraint(["participant_id"], ["participants.id"], ondelete="CASCADE"),
            sa.ForeignKeyConstraint(["study_id"], ["studies.id"], ondelete="CASCADE"),
            sa.PrimaryKeyConstraint("id"),
        )
        op.create_index("ix_assignments_participant_id", "assignments", ["participant_id"], unique=False)
        op.create_index("ix_assignments_study_id", "assignments", ["study_id"], unique=False)
    if "consent_records" not in have:
        op.create_table(
            "consent_records",
            sa.Column("id", sa.Integer(), nullable=False),
            sa.Column("participant_id", sa.Integer(), nullable=False),
            sa.Column("consent_version", sa.String(length=64), nullable=False),
            sa.Column("text_hash", sa.String(length=64), nullable=False),
            sa.Column("accepted_at", UTC_DATETIME, nullable=False),
            sa.ForeignKeyConstraint(["participant_id"], ["participants.id"], ondelete="CASCADE"),
            sa.PrimaryKeyConstraint("id"),
        )
        op.create_index("ix_consent_records_participant_id", "consent_records", ["participant_id"], unique=False)
    if "enrollments" not in have:
        op.create_table(
            "enrollments",
            sa.Column("id", sa.Integer(), nullable=False),
            sa.Column("study_id", sa.Integer(), nullable=False),
            sa.Column("participant_id", sa.Integer(), nullable=False),
            sa.Column("slot", sa.Integer(), nullable=False),
            sa.Column("token_hash", sa.String(length=64), nullable=False),
            sa.Column("state", sa.String(length=16), nullable=False),
            sa.Column("completion_code", sa.String(length=32), nullable=True),
            sa.Column("created_at", UTC_DATETIME, nullable=False),
            sa.Column("last_seen_at", UTC_DATETIME, nullable=False),
            sa.Column("completed_at", UTC_DATETIME, nullable=True),
            sa.ForeignKeyConstraint(["participant_id"], ["participants.id"], ondelete="CASCADE"),
            sa.ForeignKeyConstraint(["study_id"], ["studies.id"], ondelete="CASCADE"),
            sa.PrimaryKeyConstraint("id"),
        )
        op.create_index("ix_enrollments_participant_id", "enrollments", ["participant_id"], unique=True)
        op.create_index("ix_enrollments_study_id", "enrollments", ["study_id"], unique=False)
        op.create_index("ix_enrollments_token_hash", "enrollments", ["token_hash"], unique=True)
    if "sessions" not in have:
        op.create_table(
            "sessions",
            sa.Column("id", sa.Integer(), nullable=False),
            sa.Column("participant_id", sa.Integer(), nullable=False),
            sa.Column("status", sa.String(length=16), nullable=False),
            sa.Column("mcap_path", sa.Text(), nullable=True),
            sa.Column("seed", sa.BigInteger(), nullable=False),
            sa.Column("protocol_hash", sa.String(length=64), nullable=False),
            sa.Column("created_at", UTC_DATETIME, nullable=False),
            sa.Column("started_at", UTC_DATETIME, nullable=True),
            sa.Column("ended_at", UTC_DATETIME, nullable=True),
            sa.ForeignKeyConstraint(["participant_id"], ["participants.id"], ondelete="CASCADE"),
            sa.PrimaryKeyConstraint("id"),
        )
        op.create_index("ix_sessions_participant_id", "sessions", ["participant_id"], unique=False)
    if "annotations" not in have:
        op.create_table(
            "annotations",
            sa.Column("id", sa.Integer(), nullable=False),
            sa.Column("session_id", sa.Integer(), nullable=False),
            sa.Column("reviewer", sa.String(length=64), nullable=False),
            sa.Column("kind", sa.String(length=16), nullable=False),
            sa.Column("code", sa.String(length=64), nullable=True),
            sa.Column("start_s", sa.Float(), nullable=False),
            sa.Column("end_s", sa.Float(), nullable=True),
            sa.Column("note", sa.Text(), nullable=False),
            sa.Column("created_at", UTC_DATETIME, nullable=False),
            sa.ForeignKeyConstraint(["session_id"], ["sessions.id"], ondelete="CASCADE"),
            sa.PrimaryKeyConstraint("id"),
        )
        op.create_index("ix_annotations_session_id", "annotations", ["session_id"], unique=False)
    if "episodes" not in have:
        op.create_table(
            "episodes",
            sa.Column("id", sa.Integer(), nullable=False),
            sa.Column("session_id", sa.Integer(), nullable=False),
            sa.Column("episode_index", sa.Integer(), nullable=False),
            sa.Column("phase", sa.String(length=64), nullable=False),
            sa.Column("started_at_sim", sa.Float(), nullable=False),
            sa.Column("ended_at_sim", sa.Float(), nullable=True),
            sa.Column("outcome", sa.String(length=64), nullable=False),
            sa.Column("reward", sa.Float(), nullable=False),
            sa.Column("success", sa.Boolean(), nullable=True),
            sa.Column("data", sa.JSON(), nullable=False),
            sa.ForeignKeyConstraint(["session_id"], ["sessions.id"], ondelete="CASCADE"),
            sa.PrimaryKeyConstraint("id"),
            sa.UniqueConstraint("session_id", "episode_index"),
        )
        op.create_index("ix_episodes_session_id", "episodes", ["session_id"], unique=False)
    bind = op.get_bind()
    if bind.execute(sa.text("SELECT count(*) FROM schema_info")).scalar() == 0:
        bind.execute(sa.text("INSERT INTO schema_info (id, version) VALUES (1, 2)"))


def downgrade() -> None:
    for table in (
        "episodes", "annotations", "sessions", "enrollments", "consent_records", "assignments", "participants",
        "studies", "schema_info",
    ):  # fmt: skip
        op.drop_table(table)
