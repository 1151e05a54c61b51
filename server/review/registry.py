"""Open reviews: one ReviewViewer per recorded session, opened on first request and kept until shutdown.

A `ReviewSource` says where a session's recording is, the protocol's review codes and where annotations
go; the studio resolves it from the study database (`studio_source`), `dyad review FILE` from the file.
"""

from __future__ import annotations

import secrets
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from server.errors import InvalidRequestError, SessionStateError
from server.live.registry import SessionNotFoundError


@dataclass(frozen=True)
class ReviewSource:
    path: Path
    codes: tuple[str, ...] = ()
    annotations: object | None = None  # a DbAnnotations, or None: annotations off


class DbAnnotations:
    """Where the review panel's annotations go: one session's rows in a study database."""

    def __init__(self, db, session_id: int, default_reviewer: str = "reviewer"):
        self.db, self.session_id, self.default_reviewer = db, session_id, default_reviewer

    def add(self, reviewer: str, kind: str, start_s: float, end_s: float | None, code: str | None, note: str):
        return self.db.add_annotation(
            self.session_id, reviewer.strip() or self.default_reviewer, kind, start_s, end_s, code, note
        )

    def list(self):
        return self.db.annotations_of(self.session_id)


def protocol_codes(name: str, protocol_dir: Path | None = None) -> tuple[str, ...]:
    """The `[review] codes` of the protocol a recording names (none if it is unknown or has none)."""
    from studies.errors import StudiesError
    from studies.protocols.protocol import list_protocols, load_named

    try:
        if name not in list_protocols(protocol_dir):
            return ()
        return tuple(getattr(load_named(name, protocol_dir), "review_codes", ()))
    except StudiesError:
        return ()


def studio_source(records, protocol_dir: Path | None, session_id: int) -> ReviewSource:
    """The recording of a database session of the studio's data folder (404 if none, 409 while running)."""
    from studies.errors import StorageError
    from studies.recording.reader import SessionReader

    try:
        row = records.db.get_session(session_id)
    except StorageError as exc:
        raise SessionNotFoundError(f"no recorded session {session_id}") from exc
    if not row.mcap_path or not Path(row.mcap_path).exists():
        raise SessionNotFoundError(f"session {session_id} has no recording on disk")
    if row.status in ("created", "running", "paused"):
        raise SessionStateError(f"session {session_id} is still {row.status}: review it once it has ended")
    with SessionReader(row.mcap_path) as reader:
        protocol = str(reader.metadata().get("protocol", ""))
    return ReviewSource(
        Path(row.mcap_path), protocol_codes(protocol, protocol_dir), DbAnnotations(records.db, session_id)
    )


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ReviewRegistry:
    """Open reviews, one ReviewViewer per page: each reviewer (each browser tab) drives a timeline of their
    own. A view is closed when its page's websocket ends, and the oldest past `max_open`."""

    def __init__(self, resolve: Callable[[int], ReviewSource], max_open: int = 8):
        self._resolve, self.max_open = resolve, max_open
        self._open: dict[str, tuple[int, object]] = {}  # view key -> (session id, viewer), oldest first
        self._lock = threading.Lock()

    def source(self, session_id: int) -> ReviewSource:
        return self._resolve(session_id)

    def open(self, session_id: int, reviewer: str | None = None) -> tuple[str, object]:
        """(view key, a new ReviewViewer of the session); `reviewer` names its annotations by default."""
        from server.review.viewer import ReviewViewer
        from server.viewer.viewer_key import new_viewer_key
        from studies.recording.errors import RecordingError
        from studies.review.timeline_index import TimelineIndex

        source = self._resolve(session_id)
        annotations = source.annotations
        if annotations is not None and reviewer:
            annotations = DbAnnotations(annotations.db, annotations.session_id, reviewer)
        try:
            index = TimelineIndex.open(source.path)
        except RecordingError as exc:
            raise InvalidRequestError(f"session {session_id}'s recording cannot be reviewed: {exc}") from exc
        try:
            viewer = ReviewViewer(
                index, port=free_port(), annotations=annotations, codes=source.codes, viewer_key=new_viewer_key()
            )
        except ValueError as exc:
            index.close()
            raise InvalidRequestError(f"session {session_id}'s recording cannot be reviewed: {exc}") from exc
        key = secrets.token_urlsafe(12)
        with self._lock:
            while len(self._open) >= self.max_open:
                self._open.pop(next(iter(self._open)))[1].close()
            self._open[key] = (session_id, viewer)
        return key, viewer

    def view(self, session_id: int, key: str):
        """The viewer of an open view of this session, or None."""
        with self._lock:
            entry = self._open.get(key)
        return entry[1] if entry is not None and entry[0] == session_id else None

    def get(self, session_id: int):
        """The newest open view of the session (None if none)."""
        with self._lock:
            views = [v for sid, v in self._open.values() if sid == session_id]
        return views[-1] if views else None

    def close(self, key: str) -> None:
        with self._lock:
            entry = self._open.pop(key, None)
        if entry is not None:
            entry[1].close()

    def close_all(self) -> None:
        with self._lock:
            views, self._open = list(self._open.values()), {}
        for _, viewer in views:
            viewer.close()
