"""The study database's methods for enrollments: participants who joined through a study link.

A mixin of `studies.storage.database.Database` (which gives it `_session`, `_get` and `_add`), kept apart so
that each file stays one concept: the study path's rows (server/study_participants.py) live here.
"""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import select

from studies.errors import StorageError
from studies.storage.models import (
    ENROLLMENT_STATES,
    PARTICIPANT_ROLES,
    Assignment,
    ConsentRecord,
    Enrollment,
    Participant,
    PlatformIds,
    Study,
    utc_now,
)


class EnrollmentMethods:
    def enroll(
        self,
        study_id: int,
        code: str,
        role: str,
        slot: int,
        token_hash: str,
        consent: tuple[str, str],
        decision: dict[str, Any],
        *,
        group: str | None = None,
        ids: dict[str, str | None] | None = None,
        at: dt.datetime | None = None,
    ) -> tuple[Participant, Enrollment]:
        """A participant who joined through a study link, in one durable transaction (all or nothing): their
        row (with the platform's ids), their consent record (version, text hash), their enrollment (slot,
        token hash) and the assignment decision that gave them the slot."""
        _check(role, PARTICIPANT_ROLES, "participant role")
        ids, at = ids or {}, at or utc_now()
        with self._session(durable=True) as s:
            self._get(s, Study, study_id)
            person = Participant(
                study_id=study_id, code=code, role=role, group=group, status="consented", created_at=at,
                platform=platform_ids(ids.get("PROLIFIC_PID"), ids.get("STUDY_ID"), ids.get("SESSION_ID")),
            )  # fmt: skip
            s.add(person)
            s.flush()  # its id
            version, text_hash = consent
            s.add(ConsentRecord(participant_id=person.id, consent_version=version, text_hash=text_hash, accepted_at=at))
            row = Enrollment(
                study_id=study_id, participant_id=person.id, slot=slot, token_hash=token_hash, created_at=at,
                last_seen_at=at,
            )  # fmt: skip
            s.add(row)
            s.add(Assignment(study_id=study_id, participant_id=person.id, decision=decision, at=at))
        return person, row

    def get_enrollment(self, enrollment_id: int) -> Enrollment:
        with self._session() as s:
            return self._get(s, Enrollment, enrollment_id)

    def enrollment_of_token(self, token_hash: str) -> Enrollment | None:
        with self._session() as s:
            return s.scalars(select(Enrollment).where(Enrollment.token_hash == token_hash)).first()

    def enrollments_of(self, study_id: int) -> list[Enrollment]:
        with self._session() as s:
            stmt = select(Enrollment).where(Enrollment.study_id == study_id).order_by(Enrollment.id)
            return list(s.scalars(stmt))

    def update_enrollment(self, enrollment_id: int, durable: bool = False, **values: Any) -> Enrollment:
        """Set columns of an enrollment (state, token_hash, last_seen_at, completion_code, completed_at)."""
        if "state" in values:
            _check(values["state"], ENROLLMENT_STATES, "enrollment state")
        with self._session(durable) as s:
            row = self._get(s, Enrollment, enrollment_id)
            for key, value in values.items():
                if key not in ("state", "token_hash", "last_seen_at", "completion_code", "completed_at"):
                    raise StorageError(f"enrollment has no settable column {key!r}")
                setattr(row, key, value)
        return row


def platform_ids(prolific_pid: str | None, study_id_ext: str | None, session_id_ext: str | None) -> PlatformIds | None:
    """The platform-ids row of a new participant, or None when the platform gave none."""
    if prolific_pid is None and study_id_ext is None and session_id_ext is None:
        return None
    return PlatformIds(prolific_pid=prolific_pid, study_id_ext=study_id_ext, session_id_ext=session_id_ext)


def _check(value: str, allowed: Any, what: str) -> None:
    if value not in allowed:
        raise StorageError(f"unknown {what} {value!r}; allowed: {', '.join(allowed)}")
