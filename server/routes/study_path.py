"""The participant's path through a study, as pages and small JSON calls under /study/{study}/ (docs/studies.md).

`{study}` is the protocol's name. The participant's access token travels in an HttpOnly cookie (scoped
to the study's path) or as `?token=`; pages that need it answer 401 without it. Every request here is
rate limited per client address (`Settings.study_requests_per_minute`): a flood gets 429.
"""

from __future__ import annotations

import secrets
from typing import Annotated

from fastapi import APIRouter, Depends, FastAPI, Path, Query, Request
from fastapi.exception_handlers import http_exception_handler, request_validation_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response
from limits import RateLimitItemPerMinute
from limits.storage import MemoryStorage
from limits.strategies import MovingWindowRateLimiter
from starlette.exceptions import HTTPException as StarletteHTTPException

from server.auth import new_participant_token, token_hash
from server.schemas import ConsentIn, Ident, WithdrawIn
from server.study_participants import TAKEN_PART, StudyInfo, StudyParticipants, StudyPathError
from web.pages import notice, render

COOKIE = "dyad_study"
StudyName = Annotated[str, Path(pattern=r"^[a-z0-9][a-z0-9_-]{0,63}$", description="the study's protocol name")]
_PAGE = {"Cache-Control": "no-store", "Referrer-Policy": "no-referrer", "X-Frame-Options": "DENY"}


class RateLimit:
    """At most `per_minute` requests a minute from one client address: the `limits` package's moving
    window, in memory (one process serves the studio)."""

    def __init__(self, per_minute: int):
        self.per_minute = per_minute
        self._item = RateLimitItemPerMinute(per_minute)
        self._window = MovingWindowRateLimiter(MemoryStorage())

    def __call__(self, request: Request) -> None:
        host = request.client.host if request.client else "?"
        if not self._window.hit(self._item, "study-path", host):
            raise StudyPathError(429, "too many requests from your address; wait a minute", 60)


def _limit(request: Request) -> None:
    request.app.state.study_rate_limit(request)


router = APIRouter(prefix="/study/{study}", include_in_schema=True, tags=["study path"], dependencies=[Depends(_limit)])


def service(request: Request) -> StudyParticipants:
    return request.app.state.study_participants


Service = Annotated[StudyParticipants, Depends(service)]


def _token(request: Request) -> str | None:
    return request.query_params.get("token") or request.cookies.get(COOKIE)


def _with_cookie(response: Response, request: Request, study: str, token: str) -> Response:
    response.set_cookie(
        COOKIE, token, path=f"/study/{study}", httponly=True, samesite="lax", secure=request.url.scheme == "https",
        max_age=60 * 60 * 24 * 30,
    )  # fmt: skip
    return response


@router.get("/join", response_class=HTMLResponse, summary="The study link: the consent page, or back to your step")
def join(
    request: Request,
    study: StudyName,
    studies: Service,
    PROLIFIC_PID: Annotated[Ident | None, Query()] = None,  # noqa: N803 (Prolific's own parameter names)
    STUDY_ID: Annotated[Ident | None, Query()] = None,  # noqa: N803
    SESSION_ID: Annotated[Ident | None, Query()] = None,  # noqa: N803
):
    info = studies.study(study)
    token = request.cookies.get(COOKIE)
    if token:
        try:
            e = studies.enrollment(info, token)
            return RedirectResponse(studies.next_page(info, e), 303, headers=_PAGE)
        except StudyPathError:
            pass  # a stale cookie: start again
    if PROLIFIC_PID is not None and SESSION_ID is not None:  # the same person again, without their cookie
        e = _by_prolific_id(studies, info, PROLIFIC_PID, SESSION_ID)
        if e is not None:
            token = new_participant_token()
            studies.records.db.update_enrollment(e.id, token_hash=token_hash(token))
            redirect = RedirectResponse(studies.next_page(info, e), 303, headers=_PAGE)
            return _with_cookie(redirect, request, study, token)
    if PROLIFIC_PID is not None and studies.prolific_enrolled(
        info, PROLIFIC_PID
    ):  # no second consent, no second person
        raise StudyPathError(409, TAKEN_PART)
    if studies.full(info):
        raise StudyPathError(409, "this study has all the participants it needs; thank you")
    p = info.plan.protocol
    ids = {"PROLIFIC_PID": PROLIFIC_PID, "STUDY_ID": STUDY_ID, "SESSION_ID": SESSION_ID}
    page = render(
        "consent.html", title=p.title, version=p.consent.version, text=p.consent.text,
        study=study, ids={k: v for k, v in ids.items() if v is not None}, text_hash=p.consent.text_hash,
    )  # fmt: skip
    return HTMLResponse(page, headers=_PAGE)


def _by_prolific_id(studies: StudyParticipants, info: StudyInfo, pid: str, session_id: str):
    """The enrollment of a Prolific participant coming back without their cookie (another browser). Their
    Prolific id alone is not a secret (researchers and other studies see it), so the attempt's SESSION_ID,
    which only that participant's own link carries, must match the one stored at consent too."""
    db = studies.records.db
    study_id = studies.records.ensure_study(info.plan)
    people = {
        p.id: p
        for p in db.list_participants(study_id)
        if p.prolific_pid == pid and secrets.compare_digest(p.session_id_ext or "", session_id)
    }
    found = [e for e in db.enrollments_of(study_id) if e.participant_id in people and e.state != "abandoned"]
    return found[-1] if found else None


@router.post("/consent", summary="Accept the consent text shown: assigns a slot, stores the consent record")
def consent(request: Request, study: StudyName, studies: Service, body: ConsentIn):
    info = studies.study(study)
    if request.cookies.get(COOKIE):  # consented already (a second click, the back button): no second person
        try:
            e = studies.enrollment(info, request.cookies.get(COOKIE))
            return JSONResponse({"next": studies.next_page(info, e)}, status_code=200)
        except StudyPathError:
            pass  # a stale cookie: this is a new consent
    ids = {"PROLIFIC_PID": body.PROLIFIC_PID, "STUDY_ID": body.STUDY_ID, "SESSION_ID": body.SESSION_ID}
    token, e = studies.consent(info, body.version, body.text_hash, ids)
    response = JSONResponse({"next": studies.next_page(info, e)}, status_code=201)
    return _with_cookie(response, request, study, token)


@router.get("/instructions", response_class=HTMLResponse, summary="The protocol's instructions")
def instructions(request: Request, study: StudyName, studies: Service):
    info = studies.study(study)
    e = studies.enrollment(info, _token(request))
    if not studies.session_done(e) and studies.pending_questionnaire(info, e) is not None:
        return RedirectResponse(f"/study/{study}/questionnaire", 303, headers=_PAGE)  # the one before, first
    p = info.plan.protocol
    code = studies.records.db.get_participant(e.participant_id).code
    page = render("instructions.html", title=p.title, code=code, text=p.instructions, study=study)
    return HTMLResponse(page, headers=_PAGE)


@router.post("/session", summary="Open (or return to) the participant's live session; its viewer path")
def open_session(request: Request, study: StudyName, studies: Service):
    info = studies.study(study)
    e = studies.enrollment(info, _token(request))
    if not studies.session_done(e) and studies.pending_questionnaire(info, e) is not None:
        raise StudyPathError(409, "please answer the questionnaire before the session first")
    return {"viewer": studies.open_session(info, e)}


@router.get("/session", summary="Back to the live session (resumed from the last checkpoint if it ended)")
def session(request: Request, study: StudyName, studies: Service):
    info = studies.study(study)
    e = studies.enrollment(info, _token(request))
    if e.state in ("consented", "completed") or studies.pending_questionnaire(info, e) is not None:
        return RedirectResponse(studies.next_page(info, e), 303, headers=_PAGE)
    return RedirectResponse(studies.open_session(info, e), 303, headers=_PAGE)


@router.get("/complete", response_class=HTMLResponse, summary="The completion page (the code, once saved)")
def complete(request: Request, study: StudyName, studies: Service):
    info = studies.study(study)
    e = studies.enrollment(info, _token(request))
    if studies.session_done(e) and studies.pending_questionnaire(info, e) is not None:
        return RedirectResponse(f"/study/{study}/questionnaire", 303, headers=_PAGE)
    p = info.plan.protocol
    code = studies.records.db.get_participant(e.participant_id).code
    page = render("complete.html", title=p.title, code=code, study=study)
    return HTMLResponse(page, headers=_PAGE)


@router.get("/status", summary="The participant's progress; `completion_code` once their data is committed")
def status(request: Request, study: StudyName, studies: Service):
    """`completion_code` (the study-wide one where the protocol sets it) and `completion_url` appear only
    once the session's rows and recording are durably committed and every questionnaire after it is
    submitted; while one is due, `next` names its page."""
    info = studies.study(study)
    e = studies.enrollment(info, _token(request))
    out = studies.progress(e)
    spec = info.plan.protocol.study
    if studies.session_done(e) and studies.pending_questionnaire(info, e) is not None:
        return {**out, "completion_code": None, "completion_url": None, "next": f"/study/{study}/questionnaire"}
    code = out["completion_code"] and (spec.completion_code or out["completion_code"])
    return {**out, "completion_code": code or None, "completion_url": spec.completion_link(code) if code else None}


@router.post("/withdraw", summary="Withdraw: delete every row and file of the participant")
def withdraw(request: Request, study: StudyName, studies: Service, body: WithdrawIn):
    info = studies.study(study)
    e = studies.enrollment(info, _token(request))
    deleted = studies.withdraw(info.plan.study_name, e.participant_id)
    response = JSONResponse({"withdrawn": True, "deleted": deleted, "next": f"/study/{study}/withdrawn"})
    response.delete_cookie(COOKIE, path=f"/study/{study}")
    return response


@router.get("/withdrawn", response_class=HTMLResponse, summary="After a withdrawal")
def withdrawn(request: Request, study: StudyName):
    message = "You have withdrawn from the study. Everything recorded about you has been deleted."
    return HTMLResponse(notice("Withdrawn", message, _study_title(request)), headers=_PAGE)


def start(app: FastAPI, registry, settings) -> None:
    """At startup (the app's lifespan): the service behind these routes and its rate limit."""
    app.state.study_participants = StudyParticipants(registry, registry.records, settings)
    app.state.study_rate_limit = RateLimit(settings.study_requests_per_minute)


def install(app: FastAPI) -> None:
    """Add the study path to the app: its routers (the pages, the questionnaires) and its error pages: a
    browser's page load gets an HTML page in the study's style, an API client JSON."""
    from server.routes.study_questionnaire import router as questionnaire_router

    app.include_router(router)
    app.include_router(questionnaire_router)
    json_validation = app.exception_handlers.get(RequestValidationError, request_validation_exception_handler)

    @app.exception_handler(StudyPathError)
    async def _(request: Request, exc: StudyPathError):
        headers = {"Retry-After": str(exc.retry_after)} if exc.retry_after else {}
        if _wants_page(request):
            page = notice("Sorry", exc.detail, _study_title(request))
            return HTMLResponse(page, status_code=exc.status, headers={**_PAGE, **headers})
        return JSONResponse({"detail": exc.detail}, status_code=exc.status, headers=headers)

    @app.exception_handler(RequestValidationError)
    async def _(request: Request, exc: RequestValidationError):
        if request.url.path.startswith("/study/") and _wants_page(request):
            page = notice("This link is not valid", invalid_link_message(exc.errors()), _study_title(request))
            return HTMLResponse(page, status_code=422, headers=_PAGE)
        return await json_validation(request, exc)

    @app.exception_handler(StarletteHTTPException)
    async def _(request: Request, exc: StarletteHTTPException):
        if request.url.path.startswith("/study/") and _wants_page(request) and exc.status_code in (404, 405):
            message = "There is no such page in this study. Please open the study again through its link."
            page = notice("Sorry", message, _study_title(request))
            return HTMLResponse(page, status_code=exc.status_code, headers=_PAGE)
        return await http_exception_handler(request, exc)


def _wants_page(request: Request) -> bool:
    """A browser loading a page (a GET that accepts HTML), not a script's fetch of JSON."""
    return request.method == "GET" and "text/html" in request.headers.get("accept", "")


def _study_title(request: Request) -> str:
    """The title of the study in the path, shown on its error pages; "" for a study not open here."""
    name = request.url.path.split("/")[2] if request.url.path.count("/") >= 2 else ""
    studies = getattr(request.app.state, "study_participants", None)
    try:
        return studies.study(name).plan.protocol.title if studies is not None else ""
    except Exception:  # an error page must not fail: no such study, no data folder, a bad protocol file
        return ""


def invalid_link_message(errors) -> str:
    """What was wrong with a study link, in a participant's words; the values given are not echoed."""
    locs = [e.get("loc", ()) for e in errors]
    where = sorted({str(loc[-1]) for loc in locs if len(loc) >= 2 and loc[0] in ("query", "path")})
    if "study" in where:
        return "There is no such study here. Please open the study again through the link you were given."
    ids = ", ".join(w for w in where if w in ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID")) or "it"
    return (f"Part of your study link is not valid ({ids}: letters, digits, '-' and '_', at most 64). Please open "
            "the study again from the study platform (for example Prolific), or contact the researcher.")  # fmt: skip
