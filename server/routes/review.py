"""Review routes (experimenter only): open a recorded session in the review viewer, its annotations, exports.

    GET  /review/{session_id}[?reviewer=NAME]          the review page (viser's client, relayed): a new view,
                                                       a timeline of its own, NAME its annotations' default
    WS   /review/{session_id}/ws/{view}                its websocket, relayed to that view's ReviewViewer
    GET  /api/recordings/{session_id}/annotations.csv  every reviewer's annotations of the session
    POST /api/recordings/{session_id}/annotations      add one (JSON: reviewer, kind, start_s, end_s, code, note)
    GET  /api/recordings/{session_id}/export.html      self-contained page with a playback bar (?start=&end=&fps=)

`session_id` is the session's row id in the study database (`dyad.db` of the data folder). The token
comes as `Authorization: Bearer` or `?token=` (the page's link and its websocket).
"""

from __future__ import annotations

import asyncio
import json
from typing import Annotated

from fastapi import APIRouter, Path, Query, Request
from fastapi.responses import HTMLResponse, PlainTextResponse
from starlette.websockets import WebSocket

from server.schemas import AnnotationIn
from server.viewer.relay import _PAGE_HEADERS, _POINT_AT_RELAY, deny, origin_allowed, relay, viser_client_html

router = APIRouter(tags=["review"])
VIEW_GRACE_S = 30.0  # how long a view outlives its page's websocket
SessionNumber = Annotated[int, Path(ge=1, le=2**62, description="the session's id in the study database")]


def _experimenter(conn) -> None:
    from server.auth import presented_token

    conn.app.state.auth.experimenter(presented_token(conn))


def _reviews(conn):
    return conn.app.state.reviews


def review_page(session_id: int, view: str) -> str:
    html = viser_client_html()
    script = _POINT_AT_RELAY % json.dumps(f"/review/{session_id}/ws/{view}")
    head = html.find("<head>") + len("<head>")
    return html[:head] + script + html[head:] if head >= len("<head>") else script + html


@router.get("/review/{session_id}", response_class=HTMLResponse, include_in_schema=False)
async def review(
    request: Request,
    session_id: SessionNumber,
    reviewer: Annotated[str | None, Query(min_length=1, max_length=64)] = None,
):
    """The review page of a recorded session: the 3D scene, a timeline, the learner's state beside it."""
    _experimenter(request)
    view, _ = await asyncio.to_thread(_reviews(request).open, session_id, reviewer)
    return HTMLResponse(review_page(session_id, view), headers=_PAGE_HEADERS)


@router.websocket("/review/{session_id}/ws/{view}")
async def review_socket(websocket: WebSocket, session_id: int, view: str):
    from server.auth import AuthError

    try:
        _experimenter(websocket)
    except AuthError as exc:
        return await deny(websocket, exc.status, exc.detail)
    if not origin_allowed(websocket, websocket.app.state.settings.allowed_origins):
        return await deny(websocket, 403, "origin not allowed")
    reviews = _reviews(websocket)
    viewer = reviews.view(session_id, view)
    if viewer is None:
        return await deny(websocket, 404, f"this review of session {session_id} is not open: load /review/{session_id}")
    try:
        per_s = websocket.app.state.settings.connection_messages_per_s
        # The reviewer drives the timeline: not watch-only.
        await relay(websocket, viewer.port, key=viewer.viewer_key, messages_per_s=per_s)
    finally:
        asyncio.get_running_loop().create_task(_close_when_left(reviews, view, viewer))


async def _close_when_left(reviews, view: str, viewer) -> None:
    """Close a view once its page has gone (closed, reloaded): after VIEW_GRACE_S with no client, so that
    viser's client, which reconnects after a dropped connection, finds its view still there."""
    await asyncio.sleep(VIEW_GRACE_S)
    if viewer.client_count == 0:
        await asyncio.to_thread(reviews.close, view)


@router.get("/api/recordings/{session_id}/annotations.csv", response_class=PlainTextResponse)
async def annotations_csv(request: Request, session_id: SessionNumber, reviewer: str | None = None):
    """Every reviewer's bookmarks and coded intervals of the session (or one reviewer's), as CSV."""
    from studies.review.annotations import to_csv

    _experimenter(request)
    source = await asyncio.to_thread(_reviews(request).source, session_id)
    if source.annotations is None:
        return PlainTextResponse(to_csv([]), media_type="text/csv")
    rows = await asyncio.to_thread(source.annotations.db.annotations_of, session_id, reviewer)
    headers = {"Content-Disposition": f'attachment; filename="session{session_id}_annotations.csv"'}
    return PlainTextResponse(to_csv(rows), media_type="text/csv", headers=headers)


@router.post("/api/recordings/{session_id}/annotations", status_code=201)
async def add_annotation(request: Request, session_id: SessionNumber, body: AnnotationIn):
    """Add a bookmark or a coded interval (the code must be one of the protocol's `[review] codes`)."""
    from server.errors import InvalidRequestError

    _experimenter(request)
    source = await asyncio.to_thread(_reviews(request).source, session_id)
    if source.annotations is None:
        raise InvalidRequestError(f"session {session_id} has no study database for annotations")
    if body.kind == "interval":
        if body.code not in source.codes:
            raise InvalidRequestError(f"unknown code {body.code!r}; the protocol's codes: {list(source.codes)}")
        if body.end_s is None or body.end_s < body.start_s:
            raise InvalidRequestError("an interval needs end_s at or after start_s")
    elif body.end_s is not None or body.code is not None:
        raise InvalidRequestError("a bookmark has a single time and no code: leave end_s and code out")
    row = await asyncio.to_thread(
        source.annotations.add, body.reviewer, body.kind, body.start_s, body.end_s, body.code, body.note
    )
    return {"id": row.id, "session_id": session_id, **body.model_dump()}


@router.get("/api/recordings/{session_id}/export.html", response_class=HTMLResponse)
async def export(
    request: Request,
    session_id: SessionNumber,
    start: Annotated[float | None, Query(ge=0, allow_inf_nan=False)] = None,
    end: Annotated[float | None, Query(ge=0, allow_inf_nan=False)] = None,
    fps: Annotated[float, Query(gt=0, le=60, allow_inf_nan=False)] = 10.0,
):
    """The session (or [start, end] of it) as one self-contained HTML page with a playback bar."""
    from server.errors import InvalidRequestError
    from server.review.export import export_html
    from studies.review.timeline_index import TimelineIndex

    _experimenter(request)
    source = await asyncio.to_thread(_reviews(request).source, session_id)

    def build() -> str:
        with TimelineIndex.open(source.path) as index:
            return export_html(index, start, end, fps)

    try:
        html = await asyncio.to_thread(build)
    except ValueError as exc:
        raise InvalidRequestError(str(exc)) from exc
    headers = {"Content-Disposition": f'attachment; filename="session{session_id}.html"'}
    return HTMLResponse(html, headers=headers)
