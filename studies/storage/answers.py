"""The study database's methods for questionnaire answers (studies.storage.models.QuestionnaireAnswers).

A mixin of `studies.storage.database.Database` (which gives it `_session` and `_get`), kept apart as
enrollments.py is. A block's answers are one row per participant, rewritten as they answer; the row that
completes a block is written durably (`synchronous=FULL`), since the completion code follows it.
"""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import select

from studies.storage.models import Participant, QuestionnaireAnswers, utc_now


class AnswerMethods:
    def save_answers(
        self, participant_id: int, questionnaire: str, answers: dict[str, Any], complete: bool, block: str = "",
        at: dt.datetime | None = None,
    ) -> QuestionnaireAnswers:  # fmt: skip
        """Store a participant's answers to a block (replacing what they gave before); `complete` marks it done."""
        at = at or utc_now()
        with self._session(durable=complete) as s:
            self._get(s, Participant, participant_id)
            mine = QuestionnaireAnswers.participant_id == participant_id
            stmt = select(QuestionnaireAnswers).where(mine, QuestionnaireAnswers.questionnaire == questionnaire)
            row = s.scalars(stmt).first()
            if row is None:
                row = QuestionnaireAnswers(participant_id=participant_id, questionnaire=questionnaire)
                s.add(row)
            row.answers, row.complete, row.block, row.updated_at = dict(answers), complete, block, at
            row.completed_at = at if complete else None
        return row

    def answers_of(self, participant_id: int) -> dict[str, QuestionnaireAnswers]:
        """A participant's answer rows by questionnaire name."""
        with self._session() as s:
            stmt = select(QuestionnaireAnswers).where(QuestionnaireAnswers.participant_id == participant_id)
            return {r.questionnaire: r for r in s.scalars(stmt.order_by(QuestionnaireAnswers.id))}

    def study_answers(self, study_id: int) -> list[tuple[Participant, QuestionnaireAnswers]]:
        """Every answer row of a study's participants, with the participant, in participant then block order."""
        with self._session() as s:
            stmt = (
                select(Participant, QuestionnaireAnswers)
                .join(QuestionnaireAnswers, QuestionnaireAnswers.participant_id == Participant.id)
                .where(Participant.study_id == study_id)
                .order_by(Participant.id, QuestionnaireAnswers.id)
            )
            return [(p, a) for p, a in s.execute(stmt)]
