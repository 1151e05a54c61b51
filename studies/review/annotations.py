"""Review annotations as CSV: export a session's bookmarks and coded intervals, several reviewers in one file,
and import such a file back (into the same or another study database).

Columns (`CSV_COLUMNS`): session_id, reviewer, kind (bookmark | interval), code, start_s, end_s, note,
created_at (ISO 8601, UTC). Times are session seconds, written with `repr` so they read back exactly;
an empty `code` or `end_s` is "none".
"""

from __future__ import annotations

import csv
import datetime as dt
import io
from collections.abc import Iterable
from dataclasses import dataclass

from studies.errors import StorageError

CSV_COLUMNS = ("session_id", "reviewer", "kind", "code", "start_s", "end_s", "note", "created_at")


@dataclass(frozen=True)
class AnnotationRow:
    session_id: int
    reviewer: str
    kind: str
    code: str | None
    start_s: float
    end_s: float | None
    note: str
    created_at: dt.datetime | None = None

    @classmethod
    def of(cls, row) -> AnnotationRow:
        """From a `studies.storage.models.Annotation`."""
        return cls(
            row.session_id, row.reviewer, row.kind, row.code, row.start_s, row.end_s, row.note or "", row.created_at
        )


def to_csv(rows: Iterable) -> str:
    """CSV text of annotations (model rows or AnnotationRows), header first."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for r in rows:
        created = r.created_at.isoformat() if r.created_at is not None else ""
        end = "" if r.end_s is None else repr(float(r.end_s))
        writer.writerow(
            [r.session_id, r.reviewer, r.kind, r.code or "", repr(float(r.start_s)), end, r.note or "", created]
        )
    return out.getvalue()


def from_csv(text: str) -> list[AnnotationRow]:
    """Parse CSV written by `to_csv`; a missing column or a bad number raises StorageError naming the line."""
    reader = csv.DictReader(io.StringIO(text))
    missing = [c for c in CSV_COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise StorageError(f"annotation CSV lacks columns {missing}; columns: {', '.join(CSV_COLUMNS)}")
    rows = []
    for line, r in enumerate(reader, start=2):
        try:
            created = dt.datetime.fromisoformat(r["created_at"]) if r["created_at"] else None
            rows.append(AnnotationRow(
                int(r["session_id"]), r["reviewer"], r["kind"], r["code"] or None, float(r["start_s"]),
                float(r["end_s"]) if r["end_s"] else None, r["note"], created,
            ))  # fmt: skip
        except (TypeError, ValueError) as exc:
            raise StorageError(f"annotation CSV line {line}: {exc}") from exc
    return rows


def import_csv(db, text: str, session_id: int | None = None) -> int:
    """Add the CSV's annotations to `db` (to `session_id` if given, else to each row's own); returns how many."""
    rows = from_csv(text)
    for r in rows:
        db.add_annotation(
            session_id if session_id is not None else r.session_id,
            r.reviewer,
            r.kind,
            r.start_s,
            r.end_s,
            r.code,
            r.note,
        )
    return len(rows)
