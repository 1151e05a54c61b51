"""The dashboard's questionnaire answers: `GET /api/studies/{id}/answers` (experimenter token), one entry per
participant and block of the protocol's `[[questionnaires]]`, drafts included (`complete` false), with the
ready blocks' scores (studies.questionnaires.scoring)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

from server.deps import Experimenter
from server.routes.dashboard import StudyId, _records, _study
from studies.questionnaires.scoring import scores

router = APIRouter(tags=["dashboard"])


@router.get("/api/studies/{study_id}/answers")
def answers(request: Request, who: Experimenter, study_id: StudyId) -> list[dict[str, Any]]:
    """Each participant's answers to each questionnaire block, in participant then block order."""
    _study(request, study_id)
    return [
        {"participant": p.code, "group": p.group, "questionnaire": a.questionnaire, "block": a.block,
         "complete": a.complete, "answered_at": (a.completed_at or a.updated_at).isoformat(), "answers": a.answers,
         "scores": scores(a.block, a.answers)}
        for p, a in _records(request).db.study_answers(study_id)
    ]  # fmt: skip
