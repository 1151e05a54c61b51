"""A throwaway PostgreSQL server for the tests: Debian's binaries run by pytest-postgresql's executor.

`make test` installs Debian's `postgresql` (the Makefile's system-deps), whose programs live in
/usr/lib/postgresql/<major>/bin. PostgreSQL refuses to run as root, and the tests run as root in CI: then
the server runs as the `postgres` user the package creates (pg_ctl through `runuser`), in a folder of its
own. A missing server is a setup defect, not a reason to skip: `start_server` raises with what to install.
"""

from __future__ import annotations

import os
import shutil
import socket
import stat
import tempfile
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import psycopg
from pytest_postgresql.executors import PostgreSQLExecutor

DEBIAN_BIN = Path("/usr/lib/postgresql")
SERVICE_USER = "postgres"  # made by Debian's postgresql-common; the server's files belong to it
ADMIN = "dyad"  # the server's superuser (trust authentication on 127.0.0.1 and the socket)
START_TIMEOUT_S = 60


class PostgresUnavailableError(RuntimeError):
    """No PostgreSQL server could be started for the tests."""


@dataclass(frozen=True)
class PostgresServer:
    host: str
    port: int
    user: str

    def url(self, database: str) -> str:
        return f"postgresql://{self.user}@{self.host}:{self.port}/{database}"

    def create_database(self) -> str:
        """A new, empty database on the server; its SQLAlchemy URL."""
        name = f"t_{uuid.uuid4().hex[:12]}"
        with psycopg.connect(self.url("postgres"), autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{name}"')
        return self.url(name)


def pg_ctl() -> Path:
    """Debian's pg_ctl of the newest installed major version (or one on PATH)."""
    found = sorted(DEBIAN_BIN.glob("*/bin/pg_ctl"), key=lambda p: int(p.parts[-3]) if p.parts[-3].isdigit() else 0)
    if found:
        return found[-1]
    on_path = shutil.which("pg_ctl")
    if on_path:
        return Path(on_path)
    raise PostgresUnavailableError(
        "no PostgreSQL server binaries (pg_ctl) under /usr/lib/postgresql/*/bin or on PATH: install Debian's "
        "`postgresql` package (`make system-deps` does); the PostgreSQL tests need a real server"
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _as_service_user(folder: Path, executable: Path) -> Path:
    """A pg_ctl that runs as the `postgres` user (PostgreSQL will not run as root), and the folder its."""
    if shutil.which("runuser") is None:
        raise PostgresUnavailableError("running as root, and no `runuser` to start PostgreSQL as its own user")
    try:
        import pwd

        entry = pwd.getpwnam(SERVICE_USER)
    except KeyError as e:
        raise PostgresUnavailableError(
            f"running as root, and no {SERVICE_USER!r} user to run PostgreSQL as (Debian's postgresql makes it)"
        ) from e
    os.chown(folder, entry.pw_uid, entry.pw_gid)
    wrapper = folder / "pg_ctl"
    wrapper.write_text(f'#!/bin/sh\nexec runuser -u {SERVICE_USER} -- {executable} "$@"\n')
    wrapper.chmod(stat.S_IRWXU | stat.S_IRGRP | stat.S_IXGRP | stat.S_IROTH | stat.S_IXOTH)
    return wrapper


@contextmanager
def start_server() -> Iterator[PostgresServer]:
    """Start a PostgreSQL server in a temporary folder on a free port of 127.0.0.1; stop it and remove the
    folder at the end. fsync is off: the data is thrown away."""
    executable = pg_ctl()
    folder = Path(tempfile.mkdtemp(prefix="dyad-pg-"))
    folder.chmod(0o755)  # the service user reaches its files through it
    if os.geteuid() == 0:
        executable = _as_service_user(folder, executable)
    port = _free_port()
    executor = PostgreSQLExecutor(
        executable=str(executable),
        host="127.0.0.1",
        port=port,
        datadir=str(folder / "data"),
        unixsocketdir=str(folder),
        logfile=str(folder / "server.log"),
        startparams=f"-w -t {START_TIMEOUT_S}",
        user=ADMIN,
        dbname="postgres",
        options="",
        postgres_options="-c fsync=off -c synchronous_commit=off -c full_page_writes=off -c shared_buffers=16MB",
        timeout=START_TIMEOUT_S,
    )
    try:
        executor.start()
    except Exception as e:
        log = folder / "server.log"
        tail = log.read_text(errors="replace")[-2000:] if log.exists() else "(no server log)"
        shutil.rmtree(folder, ignore_errors=True)
        raise PostgresUnavailableError(f"PostgreSQL ({executable}) did not start: {e}\n{tail}") from e
    try:
        yield PostgresServer("127.0.0.1", port, ADMIN)
    finally:
        executor.stop()
        shutil.rmtree(folder, ignore_errors=True)
