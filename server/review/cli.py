"""`dyad review FILE.mcap`: serve one recording for review on 127.0.0.1 and print its URL.

The same routes and viewer as the studio's review (server/routes/review.py) in a small app of its own,
with a fresh token in the printed link. Annotations are stored when the file belongs to a study
database: `dyad.db` beside the file or one folder up (a `dyad run` folder, a studio's data folder) with a
session whose recording is this file; otherwise the panel says they are off. A file cut off by a crash
is reviewed once salvaged (`--salvage` does it in place, as the next `dyad run` would).
"""

from __future__ import annotations

import secrets
import sys
from pathlib import Path


def find_session(path: Path):
    """(database, session id) of the study database that holds this recording, else (None, None)."""
    from studies.errors import StorageError
    from studies.storage.database import open_database

    for folder in (path.parent, path.parent.parent):
        db_path = folder / "dyad.db"
        if not db_path.exists():
            continue
        try:
            db = open_database(f"sqlite:///{db_path.resolve()}")
        except StorageError as exc:  # e.g. an older schema: review the file, without annotations
            print(f"dyad review: annotations off, {db_path} cannot be used: {exc}", file=sys.stderr)
            continue
        for status in ("completed", "aborted", "recovered"):
            for row in db.sessions_with_status(status):
                if row.mcap_path and Path(row.mcap_path).resolve() == path.resolve():
                    return db, row.id
        db.close()
    return None, None


def build_review_app(path: Path, token: str, reviewer: str = "reviewer"):
    """(FastAPI app, session key in its URLs) serving `path` for review."""
    from fastapi import FastAPI

    from server.app import _install_error_handlers
    from server.auth import Authenticator
    from server.live.registry import SessionNotFoundError
    from server.review.registry import DbAnnotations, ReviewRegistry, ReviewSource, protocol_codes
    from server.routes.review import router
    from server.settings import Settings
    from studies.recording.reader import SessionReader

    with SessionReader(path) as reader:
        protocol = str(reader.metadata().get("protocol", ""))
    db, session_id = find_session(path)
    key = session_id or 1
    annotations = DbAnnotations(db, session_id, reviewer) if db is not None else None
    source = ReviewSource(path, protocol_codes(protocol), annotations)

    def resolve(asked: int) -> ReviewSource:
        if asked != key:
            raise SessionNotFoundError(f"this review serves session {key} only")
        return source

    app = FastAPI(title="Dyad Studio review")
    app.state.settings = Settings(data_dir=path.parent)
    app.state.auth = Authenticator(token, lambda hashed: None)
    app.state.reviews = ReviewRegistry(resolve)
    app.state.review_db = db
    _install_error_handlers(app)
    app.include_router(router)
    return app, key


def review_main(file: str, host: str = "127.0.0.1", port: int = 8010, salvage: bool = False) -> int:
    """Serve `file` for review until SIGINT or SIGTERM; 2 (and one line on stderr) when it cannot."""
    import uvicorn

    from server.cli_errors import CliError, report
    from server.serve import check_port, run_server, uvicorn_config
    from server.settings import Settings
    from studies.recording.errors import RecordingError
    from studies.recording.salvage import is_finished, is_mcap, not_mcap_message
    from studies.recording.salvage import salvage as salvage_file

    path = Path(file)
    try:
        if not path.is_file():
            raise CliError(f"no such file {path}; give a recorded session's .mcap file")
        check_port(host, port)  # before a salvage rewrites the file
        if not is_finished(path):
            if not is_mcap(path):
                raise CliError(not_mcap_message(path))
            if not salvage:
                raise CliError(f"{path} was cut off (a crash?); rerun with --salvage to repair it in place")
            done = salvage_file(path)
            print(f"salvaged {done.messages_recovered} messages (up to {done.last_time} s)")
        token = secrets.token_urlsafe(24)
        app, key = build_review_app(path, token)
    except (CliError, RecordingError) as exc:
        return report("review", exc)
    settings = Settings(host=host, port=port, data_dir=path.parent)
    print(f"Reviewing {path.name}:\n  http://{host}:{port}/review/{key}?token={token}\n(Ctrl-C to stop)", flush=True)
    try:
        run_server(uvicorn.Server(uvicorn_config(app, settings, log_level="warning")))
    finally:
        app.state.reviews.close_all()
        if app.state.review_db is not None:
            app.state.review_db.close()
    return 0


def export_main(file: str, page: str, start: float | None, end: float | None, fps: float) -> int:
    """`dyad review FILE --export PAGE.html [--start S --end E --fps F]`: the playback page, no server."""
    from server.cli_errors import CliError, report
    from server.review.export import export_html
    from studies.recording.errors import RecordingError
    from studies.review.timeline_index import TimelineIndex

    try:
        if not Path(file).is_file():
            raise CliError(f"no such file {file}; give a recorded session's .mcap file")
        with TimelineIndex.open(file) as index:
            html = export_html(index, start, end, fps)
    except (CliError, RecordingError, ValueError, OSError) as exc:
        return report("review", exc)
    Path(page).write_text(html, encoding="utf-8")
    print(f"{page}: {len(html) / 1e6:.1f} MB")
    return 0
