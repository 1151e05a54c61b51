"""The study path's questionnaires (docs/studies.md): the page of the block due, and its answers.

`GET /study/{study}/questionnaire` shows the first block of the protocol's `[[questionnaires]]` due where the
participant is (before their live session, or after it and before the completion code) with the answers
saved so far; with none due it sends them on. `POST /study/{study}/questionnaire/{name}` stores answers:
a draft (`final: false`) keeps what fits as they answer, so a reload shows it; `final: true` submits the
block once every required item is answered and every answer fits, else 422 with a message per item.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Path, Request
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse

from server.routes.study_path import _PAGE, Service, StudyName, _limit, _token
from server.schemas import QuestionnaireIn
from server.study_participants import StudyPathError
from studies.questionnaires.blocks import instruction_before
from web.pages import render

router = APIRouter(prefix="/study/{study}", tags=["study path"], dependencies=[Depends(_limit)])
BlockName = Annotated[str, Path(pattern=r"^[a-z0-9][a-z0-9_-]{0,63}$", description="the block's name")]


def _item_view(item, previous) -> dict[str, Any]:
    """What the page needs of an item: its texts, and for a row of points their values and end labels."""
    view = {"hint": "", "choices": [], "points": [], "low": "", "high": "", "max_length": 0, **item.to_dict()}
    view.update(instruction=instruction_before(item, previous), min=item.minimum, max=item.maximum)
    if item.kind in ("likert", "scale"):
        labels = list(item.anchors) if len(item.anchors) == len(item.values()) else []
        view["points"] = [{"value": v, "label": labels[k] if labels else ""} for k, v in enumerate(item.values())]
        view["low"], view["high"] = (item.anchors[0], item.anchors[-1]) if not labels else ("", "")
    return view


@router.get("/questionnaire", response_class=HTMLResponse, summary="The questionnaire due, with the answers so far")
def questionnaire_page(request: Request, study: StudyName, studies: Service):
    info = studies.study(study)
    e = studies.enrollment(info, _token(request))
    block = studies.pending_questionnaire(info, e)
    if block is None:
        return RedirectResponse(studies.next_page(info, e), 303, headers=_PAGE)
    p = info.plan.protocol
    blocks = p.questionnaires_at(block.when)
    saved = studies.records.db.answers_of(e.participant_id).get(block.name)
    items = [_item_view(item, block.items[k - 1] if k else None) for k, item in enumerate(block.items)]
    page = render(
        "questionnaire.html", title=p.title, study=study, block=block.name, heading=block.title, intro=block.intro,
        source=block.source, items=items, answers=saved.answers if saved else {},
        step=f"{'Before' if block.when == 'before' else 'After'} the session · questionnaire "
             f"{blocks.index(block) + 1} of {len(blocks)}",
    )  # fmt: skip
    return HTMLResponse(page, headers=_PAGE)


@router.post("/questionnaire/{name}", summary="Save answers to the questionnaire due; `final` submits it")
def answer(request: Request, study: StudyName, name: BlockName, studies: Service, body: QuestionnaireIn):
    info = studies.study(study)
    e = studies.enrollment(info, _token(request))
    block = studies.pending_questionnaire(info, e)
    if block is None or block.name != name:
        names = [q.name for q in info.plan.protocol.questionnaires]
        if name not in names:
            raise StudyPathError(404, f"this study has no questionnaire {name!r}")
        raise StudyPathError(409, "this questionnaire is not the one due now: reload the page")
    values, errors = block.check(body.answers, body.final)
    complete = body.final and not errors
    studies.records.db.save_answers(e.participant_id, block.name, values, complete, block.block)
    if errors:
        count = len(errors)
        detail = f"{count} answer{'s' if count > 1 else ''} need{'' if count > 1 else 's'} your attention"
        return JSONResponse({"detail": detail, "errors": errors, "saved": sorted(values)}, status_code=422)
    return {"saved": sorted(values), "complete": complete, "next": studies.next_page(info, e) if complete else None}
