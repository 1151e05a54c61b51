"""Telemetry from the participant's live page: `POST /s/{session}/telemetry` and its ping.

The session page (`server.viewer.relay.viewer_page`, a participant's) runs `studyTelemetry` from
web/static/study.js: it pings `GET /s/{session}/telemetry/ping` every 2 s (the round trip it measures
is the app's, relay included) and posts a report every 5 s, and at once when the tab is hidden or left:
inputs, idle and hidden time, round-trip samples since its previous report (`server.schemas.TelemetryIn`).
The scene frames come from the relay, which counts the viser frames it sent each participant connection
(`server.viewer.relay.participant_frames`): a report stores those sent since the session's last report.

Only the session's participant may report (their token, as the viewer's link carries it). Reports and
pings are rate-limited per session (`DYAD_TELEMETRY_*_PER_MINUTE`, 429); a body over MAX_BODY bytes
gets 413 and anything that is not a valid report 422, so a flood or garbage never reaches the database
or the session. A report is stored once per (session, page load, seq) (`TelemetryReport` rows) and goes
on the session's MCAP as a `telemetry` study event.
"""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, FastAPI, Request
from fastapi.responses import JSONResponse, Response
from limits import RateLimitItemPerMinute
from limits.storage import MemoryStorage
from limits.strategies import MovingWindowRateLimiter
from pydantic import ValidationError

from server.auth import Authenticator
from server.schemas import TelemetryIn, clean_errors
from server.settings import Settings
from server.viewer.relay import admit, participant_frames
from studies.report.telemetry import TelemetryThresholds

MAX_BODY = 4096  # [bytes]: a report is a few hundred


class TelemetryLimits:
    """Reports and pings a minute per session: the `limits` package's moving window, in memory."""

    def __init__(self, reports_per_minute: int, pings_per_minute: int):
        self._items = {
            "report": RateLimitItemPerMinute(reports_per_minute),
            "ping": RateLimitItemPerMinute(pings_per_minute),
        }
        self._window = MovingWindowRateLimiter(MemoryStorage())

    def allow(self, kind: str, session_id: str) -> bool:
        return self._window.hit(self._items[kind], "telemetry", kind, session_id)


def thresholds(settings: Settings) -> TelemetryThresholds:
    """The experimenter's flag thresholds, from the studio's settings."""
    return TelemetryThresholds(
        rtt_p95_ms=settings.telemetry_rtt_p95_ms,
        hidden_fraction=settings.telemetry_hidden_fraction,
        min_fps=settings.telemetry_min_fps,
        idle_fraction=settings.telemetry_idle_fraction,
        min_inputs=settings.telemetry_min_inputs,
    )


def install(app: FastAPI, settings: Settings) -> None:
    per_minute = settings.telemetry_reports_per_minute, settings.telemetry_pings_per_minute
    app.state.telemetry_limits = TelemetryLimits(*per_minute)
    app.state.telemetry_frames_seen = {}  # session id -> the relay's frame count at its last report
    app.state.participant_relays = {}  # session id -> the relay's counts of each participant connection
    app.include_router(router)


router = APIRouter(tags=["telemetry"])


def _frames_since_last_report(app: FastAPI, session_id: str) -> int:
    total = participant_frames(app, session_id)
    seen = app.state.telemetry_frames_seen
    last = seen.get(session_id, 0)
    seen[session_id] = total
    return max(0, total - last)


def _problem(status: int, detail, retry_after: int | None = None) -> JSONResponse:
    headers = {"Retry-After": str(retry_after)} if retry_after else None
    return JSONResponse({"detail": detail}, status_code=status, headers=headers)


def _participant(request: Request, session_id: str, kind: str):
    """The session entry, once the token is its participant's and the rate allows; else a problem."""
    who, entry = admit(request, session_id)
    Authenticator.check_session(who, session_id, participant_only=True)
    if not request.app.state.telemetry_limits.allow(kind, session_id):
        return None, _problem(429, f"too many telemetry {kind}s for this session; wait a minute", 60)
    return entry, None


@router.get("/s/{session_id}/telemetry/ping", status_code=204, summary="Round-trip ping of the participant's page")
def ping(request: Request, session_id: str) -> Response:
    _, problem = _participant(request, session_id, "ping")
    return problem or Response(status_code=204, headers={"Cache-Control": "no-store"})


@router.post("/s/{session_id}/telemetry", status_code=204, summary="A telemetry report of the participant's page")
async def report(request: Request, session_id: str) -> Response:
    entry, problem = _participant(request, session_id, "report")
    if problem is not None:
        return problem
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > MAX_BODY:
        return _problem(413, f"a telemetry report is at most {MAX_BODY} bytes")
    body = bytearray()
    async for chunk in request.stream():
        body += chunk
        if len(body) > MAX_BODY:
            return _problem(413, f"a telemetry report is at most {MAX_BODY} bytes")
    try:
        sent = TelemetryIn.model_validate_json(bytes(body))
    except ValidationError as exc:
        return _problem(422, clean_errors(exc.errors()))
    live = entry.live
    record = getattr(live, "record", None)
    records = request.app.state.registry.records
    if record is None or records is None:
        return _problem(409, f"session {session_id} is free play: it records no telemetry")
    data = sent.model_dump()
    data["frames"] = _frames_since_last_report(request.app, session_id)
    stored = await asyncio.to_thread(records.db.add_telemetry, record.session_id, sent.load, sent.seq, data)
    if stored:
        live.note_telemetry(data)
    return Response(status_code=204)
