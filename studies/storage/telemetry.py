"""The study database's methods for telemetry: what a participant's live session page measured.

A mixin of `studies.storage.database.Database` (which gives it `_session`), as `enrollments.py` is. Rows
are `TelemetryReport`s, one per report a page sends; they cascade with their session, so erasing a
participant erases their telemetry.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import select

from studies.storage.models import Participant, StudySession, TelemetryReport

REPORT_FIELDS = ("interval_ms", "frames", "inputs", "idle_ms", "hidden_ms", "rtt_ms", "hidden")


class TelemetryMethods:
    def add_telemetry(self, session_id: int, load_id: str, seq: int, report: dict[str, Any]) -> bool:
        """Store one report; False (and nothing stored) when this load already sent report `seq`."""
        with self._session() as s:
            seen = s.scalar(
                select(TelemetryReport.id).where(
                    TelemetryReport.session_id == session_id,
                    TelemetryReport.load_id == load_id,
                    TelemetryReport.seq == seq,
                )
            )
            if seen is not None:
                return False
            fields = {k: report[k] for k in REPORT_FIELDS}
            s.add(TelemetryReport(session_id=session_id, load_id=load_id, seq=seq, **fields))
        return True

    def telemetry_of_session(self, session_id: int) -> list[TelemetryReport]:
        with self._session() as s:
            q = select(TelemetryReport).where(TelemetryReport.session_id == session_id)
            return list(s.scalars(q.order_by(TelemetryReport.id)))

    def telemetry_of_study(self, study_id: int) -> dict[int, list[TelemetryReport]]:
        """participant id -> their reports, in the order received (every session of theirs)."""
        with self._session() as s:
            q = (
                select(Participant.id, TelemetryReport)
                .join(StudySession, StudySession.participant_id == Participant.id)
                .join(TelemetryReport, TelemetryReport.session_id == StudySession.id)
                .where(Participant.study_id == study_id)
                .order_by(TelemetryReport.id)
            )
            out: dict[int, list[TelemetryReport]] = {}
            for pid, row in s.execute(q):
                out.setdefault(pid, []).append(row)
            return out
