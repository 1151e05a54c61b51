"""The study database's methods for review annotations: a reviewer's bookmarks and coded intervals on a
recorded session's timeline.

A mixin of `studies.storage.database.Database` (which gives it `_session` and `_get`), as `enrollments.py`
is. Annotations cascade with their session.
"""

from __future__ import annotations

import math

from sqlalchemy import select

from studies.errors import StorageError
from studies.storage.models import ANNOTATION_KINDS, Annotation, StudySession


class AnnotationMethods:
    def add_annotation(
        self,
        session_id: int,
        reviewer: str,
        kind: str,
        start_s: float,
        end_s: float | None = None,
        code: str | None = None,
        note: str = "",
    ) -> Annotation:
        """A bookmark (end_s None) or a coded interval (start_s <= end_s, with a code) by one reviewer."""
        _check_kind(kind)
        if not reviewer or len(reviewer) > 64:
            raise StorageError("an annotation needs a reviewer name of 1 to 64 characters")
        if not math.isfinite(start_s) or (end_s is not None and not math.isfinite(end_s)):
            raise StorageError("annotation times must be finite numbers of seconds")
        if kind == "interval" and (end_s is None or end_s < start_s or not code):
            raise StorageError("an interval needs a code and an end at or after its start")
        if kind == "bookmark" and end_s is not None:
            raise StorageError("a bookmark has a single time: leave end_s out")
        with self._session() as s:
            self._get(s, StudySession, session_id)
            row = Annotation(
                session_id=session_id, reviewer=reviewer, kind=kind, code=code, start_s=start_s, end_s=end_s,
                note=note,
            )  # fmt: skip
            s.add(row)
        return row

    def annotations_of(self, session_id: int, reviewer: str | None = None) -> list[Annotation]:
        """A session's annotations by start time (one reviewer's, if given)."""
        with self._session() as s:
            stmt = select(Annotation).where(Annotation.session_id == session_id)
            if reviewer is not None:
                stmt = stmt.where(Annotation.reviewer == reviewer)
            return list(s.scalars(stmt.order_by(Annotation.start_s, Annotation.id)))

    def delete_annotation(self, annotation_id: int) -> None:
        with self._session() as s:
            s.delete(self._get(s, Annotation, annotation_id))


def _check_kind(kind: str) -> None:
    if kind not in ANNOTATION_KINDS:
        raise StorageError(f"unknown annotation kind {kind!r}; allowed: {', '.join(ANNOTATION_KINDS)}")
