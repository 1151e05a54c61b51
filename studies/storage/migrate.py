"""Bringing a study database to this code's schema: Alembic's migrations (migrations/versions/) run in code.

`upgrade(engine)` runs `alembic upgrade head` through Alembic's command API, with a Config built here and
the migrations' folder inside this package, on one connection that first takes a lock (SQLite's write lock,
`BEGIN IMMEDIATE`; a PostgreSQL advisory lock), so that processes opening one database at once (a sweep's
seeds, session hosts) migrate it once and the others find it done. A database written before the
migrations (a `schema_info` row, no `alembic_version`) is stamped when it has every table of this schema,
else upgraded by the same revisions, which create only what it lacks. `schema_info.version` stays, written
by each revision, so that an older studio still refuses a newer database.
"""

from __future__ import annotations

import functools
from pathlib import Path

from sqlalchemy import Connection, Engine, inspect, text

from studies.errors import StorageError
from studies.storage.models import SCHEMA_VERSION, Base

MIGRATIONS = Path(__file__).resolve().parent / "migrations"
PRE_ALEMBIC = (1, 2, 3)  # schema versions written before the migrations, brought to head on open
PLATFORM_ID_COLUMNS = ("prolific_pid", "study_id_ext", "session_id_ext")  # schema 2's, in participants
ADVISORY_LOCK_KEY = 0x6479_6164  # "dyad": the PostgreSQL advisory lock held while migrating, till commit


def alembic_config(connection: Connection | None = None):
    """Alembic's Config for the study database, built in code (no alembic.ini); `connection` for env.py."""
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    if connection is not None:
        config.attributes["connection"] = connection
    return config


@functools.cache
def revisions() -> tuple[str, tuple[str, ...]]:
    """The head revision and every revision this code knows."""
    from alembic.script import ScriptDirectory

    scripts = ScriptDirectory.from_config(alembic_config())
    return scripts.get_current_head(), tuple(s.revision for s in scripts.walk_revisions())


def _revision(conn: Connection, tables: set[str]) -> str | None:
    if "alembic_version" not in tables:
        return None
    return conn.execute(text("SELECT version_num FROM alembic_version")).scalar()


def _schema_version(conn: Connection, tables: set[str]) -> int | None:
    if "schema_info" not in tables:
        return None
    return conn.execute(text("SELECT version FROM schema_info WHERE id = 1")).scalar()


def _check(where: str, tables: set[str], version: int | None, revision: str | None) -> None:
    head, known = revisions()
    if tables and "schema_info" not in tables:
        raise StorageError(f"{where}: has tables {sorted(tables)} but no schema_info; not a study database")
    readable = sorted({*PRE_ALEMBIC, SCHEMA_VERSION})
    if version is not None and version not in readable:
        found = f"schema version {version}, this code reads {readable}"
    elif revision is not None and revision not in known:
        found = f"migration {revision!r}, this code knows {list(reversed(known))} (head {head})"
    else:
        return
    advice = "open it with the studio version that wrote it, or open a new database"
    raise StorageError(f"{where}: database {found}; {advice}")


def _lock(conn: Connection) -> None:
    if conn.dialect.name == "sqlite":
        conn.exec_driver_sql("BEGIN IMMEDIATE")  # the write lock, waited for up to SQLite's busy timeout
    elif conn.dialect.name == "postgresql":
        conn.execute(text("SELECT pg_advisory_xact_lock(:k)"), {"k": ADVISORY_LOCK_KEY})  # until commit


def _up_to_date_without_alembic(conn: Connection, tables: set[str], version: int | None) -> bool:
    if version != SCHEMA_VERSION or not set(Base.metadata.tables).issubset(tables):
        return False
    columns = {c["name"] for c in inspect(conn).get_columns("participants")}
    return not columns & set(PLATFORM_ID_COLUMNS)


def upgrade(engine: Engine, where: str) -> str:
    """Bring the database to the head revision; what was done: "current", "created", "stamped" or "upgraded"."""
    head, _ = revisions()
    with engine.connect() as conn:  # the common case first, without a lock: already at head
        tables = set(inspect(conn).get_table_names())
        version, revision = _schema_version(conn, tables), _revision(conn, tables)
        _check(where, tables, version, revision)
        if revision == head:
            return "current"
    from alembic import command

    with engine.connect() as conn:
        _lock(conn)
        tables = set(inspect(conn).get_table_names())  # again, under the lock: another process may have done it
        version, revision = _schema_version(conn, tables), _revision(conn, tables)
        _check(where, tables, version, revision)
        if revision == head:
            conn.rollback()
            return "current"
        config = alembic_config(conn)
        if revision is None and _up_to_date_without_alembic(conn, tables, version):
            command.stamp(config, "head")
            done = "stamped"
        else:
            command.upgrade(config, "head")
            done = "created" if not tables else "upgraded"
        conn.commit()
    return done
