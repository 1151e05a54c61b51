"""The sessions API: experimenters create and control sessions; participants send inputs to their own."""

from __future__ import annotations

import asyncio
import contextlib
import json
from pathlib import PurePath
from typing import Annotated

from fastapi import APIRouter, Body, Request, WebSocket, status
from pydantic import TypeAdapter, ValidationError

from server.auth import Authenticator, AuthError, Principal, presented_token
from server.deps import Caller, Entry, Experimenter, Registry
from server.errors import QueueFullError, SessionStateError
from server.live.registry import SessionEntry, SessionNotFoundError
from server.schemas import (
    API_VERSION,
    Health,
    InputAccepted,
    InputIn,
    ParticipantLink,
    ProtocolInfo,
    ReadyAccepted,
    SessionCreate,
    SessionCreated,
    SessionStatus,
    clean_errors,
)
from server.viewer.message_rate import POLICY_VIOLATION, MessageRate
from server.viewer.relay import deny, origin_allowed
from sim.errors import InvalidInputError
from sim.scenarios import SCENARIOS

router = APIRouter(prefix="/api")
_input_adapter: TypeAdapter = TypeAdapter(InputIn)
WS_MAX_MESSAGE = 4096  # [bytes]: an input is a few dozen


def _status(entry: SessionEntry, who: Principal | None = None) -> SessionStatus:
    """The session's state; a participant's own view names their recording by its file name, not its path
    on the studio's disk."""
    status = entry.live.status()
    if who is not None and who.role == "participant" and isinstance(status.get("study"), dict):
        mcap = status["study"].get("mcap")
        status = {**status, "study": {**status["study"], "mcap": PurePath(mcap).name if mcap else None}}
    return SessionStatus(
        id=entry.id,
        scenario=entry.scenario,
        seed=entry.seed,
        protocol=entry.protocol,
        participant=entry.participant,
        created_at=entry.created_at,
        status=status,
    )


def _link(request: Request, entry: SessionEntry, token: str) -> dict[str, str]:
    path = f"/s/{entry.id}?token={token}"
    base = request.app.state.settings.public_url or str(request.base_url)
    return {"participant_token": token, "participant_path": path, "participant_url": base.rstrip("/") + path}


@router.get("/health", response_model=Health, tags=["meta"])
async def health(request: Request) -> Health:
    # On the event loop, without the thread pool a sync route and dependency would take: it reads two
    # attributes, and its answer time is then the loop's own (what a monitor polling it wants to know).
    return Health(status="ok", version=API_VERSION, live_sessions=request.app.state.registry.live_count)


@router.get("/scenarios", tags=["sessions"])
def scenarios(who: Experimenter) -> list[dict[str, str]]:
    return [{"name": n, "robot": s.robot, "description": s.description} for n, s in SCENARIOS.items()]


@router.get("/protocols", response_model=list[ProtocolInfo], tags=["sessions"])
def protocols(who: Experimenter, sessions: Registry) -> list[ProtocolInfo]:
    """The protocols a study session can run (built-in, and the lab's folder if configured)."""
    from studies.errors import ProtocolError
    from studies.protocols.protocol import load_protocol

    out = []
    for name, path in sessions.protocols().items():
        try:
            p = load_protocol(path)
        except ProtocolError:
            continue  # an invalid file is reported when a session names it
        out.append(
            ProtocolInfo(
                name=name,
                version=p.version,
                hash=p.hash,
                robot=p.robot,
                scenario=p.scenario,
                learner=p.learner.kind,
                seed=p.seed,
                participants=p.participants.count,
                description=p.description,
            )
        )
    return out


@router.post("/sessions", response_model=SessionCreated, status_code=status.HTTP_201_CREATED, tags=["sessions"])
def create_session(request: Request, who: Experimenter, sessions: Registry, body: SessionCreate | None = None):
    """Open a live session (world and viewer up); `start: true` also starts it. Returns the participant link.

    With `protocol`, a study session: participant `participant` of the protocol (compiled with `seed`),
    its learner, recording and database rows; otherwise free play in `scenario`.
    """
    body = body or SessionCreate()
    entry, token = sessions.create(
        body.scenario,
        body.seed,
        body.person_present,
        protocol=body.protocol,
        participant=body.participant,
        paced=body.paced,
    )
    if body.start:
        entry.live.start()
    return SessionCreated(
        id=entry.id,
        scenario=entry.scenario,
        protocol=entry.protocol,
        participant=entry.participant,
        status=entry.live.status(),
        **_link(request, entry, token),
    )


@router.get("/sessions", response_model=list[SessionStatus], tags=["sessions"])
def list_sessions(who: Experimenter, sessions: Registry):
    return [_status(e) for e in sessions.list()]


@router.get("/sessions/{session_id}", response_model=SessionStatus, tags=["sessions"])
def get_session(who: Caller, entry: Entry):
    """The session's state: the experimenter's, or its own participant's."""
    Authenticator.check_session(who, entry.id)
    return _status(entry, who)


def _control(name: str, doc: str):
    def control(who: Experimenter, entry: Entry) -> SessionStatus:
        getattr(entry.live, name)()
        return _status(entry)

    control.__doc__ = doc
    control.__name__ = f"{name}_session"
    router.add_api_route(
        f"/sessions/{{session_id}}/{name}", control, methods=["POST"], response_model=SessionStatus, tags=["sessions"]
    )


_control("start", "Start stepping the world in real time (or resume a paused session).")
_control("pause", "Hold the simulation; the viewer stays up.")
_control("resume", "Continue a paused session.")
_control("stop", "End the session: its world and viewer are closed. Its status stays readable.")


@router.post("/sessions/{session_id}/ready", response_model=ReadyAccepted, tags=["sessions"])
def participant_ready(who: Caller, entry: Entry):
    """A paced study session: start the round waiting for the participant (theirs, or the experimenter's)."""
    Authenticator.check_session(who, entry.id)
    ready = getattr(entry.live, "ready", None)
    plan = getattr(entry.live, "plan", None)  # free play has none (a HostedSession's is None)
    if ready is None or plan is None or not plan.paced:
        raise SessionStateError(f"session {entry.id} is not paced by its participant: it has no rounds to start")
    if not entry.live.alive:
        raise SessionStateError(f"session {entry.id} is {entry.live.state}")
    return ReadyAccepted(started=ready())


@router.post("/sessions/{session_id}/participant-link", response_model=ParticipantLink, tags=["sessions"])
def new_participant_link(request: Request, who: Experimenter, entry: Entry, sessions: Registry):
    """A new participant token for the session; the previous link stops working."""
    token = sessions.new_token(entry.id)
    return ParticipantLink(id=entry.id, **_link(request, entry, token))


@router.post(
    "/sessions/{session_id}/inputs",
    response_model=InputAccepted,
    status_code=status.HTTP_202_ACCEPTED,
    tags=["inputs"],
)
def post_input(who: Caller, entry: Entry, event: Annotated[InputIn, Body()]):
    """One human input (grab, drag, release, show_card, hide_card, press, presence), for the session thread."""
    Authenticator.check_session(who, entry.id, participant_only=True)
    return InputAccepted(queued=_submit(entry, event.to_input()), kind=event.kind)


def _submit(entry: SessionEntry, event) -> bool:
    live = entry.live
    if not live.alive:
        raise SessionStateError(f"session {entry.id} is {live.state}: it takes no inputs")
    live.check_input(event)
    if not live.submit(event):
        if event.kind == "drag":  # dropped: a newer drag supersedes it, so this is not an error
            return False
        raise QueueFullError(f"session {entry.id}: too many inputs queued; slow down")
    return True


@router.websocket("/sessions/{session_id}/inputs/ws")
async def inputs_socket(websocket: WebSocket, session_id: str):
    """Inputs as JSON text messages, one per message; each is answered {"accepted", "status", "detail"}."""
    app = websocket.app
    try:
        who: Principal = app.state.auth.identify(presented_token(websocket))
        entry = app.state.registry.get(session_id)
        Authenticator.check_session(who, session_id, participant_only=True)
    except AuthError as exc:
        return await deny(websocket, exc.status, exc.detail)
    except SessionNotFoundError as exc:
        return await deny(websocket, 404, str(exc))
    if not origin_allowed(websocket, app.state.settings.allowed_origins):
        return await deny(websocket, 403, "origin not allowed")
    await websocket.accept()
    rate = MessageRate(app.state.settings.connection_messages_per_s)  # this connection's limit
    held: list = []  # the newest drag dropped over the limit: submitted before the next other input
    while True:
        await asyncio.sleep(0)  # a flood's buffered messages would be read one after another without yielding
        message = await websocket.receive()
        if message["type"] == "websocket.disconnect":
            return
        raw = message.get("text") if message.get("text") is not None else message.get("bytes")
        reply = _ws_reply(entry, raw, rate, held)
        if rate.flooding:
            return await websocket.close(POLICY_VIOLATION, f"more than {rate.per_s:g} inputs a second")
        await websocket.send_text(json.dumps(reply))


def _ws_reply(entry: SessionEntry, raw, rate: MessageRate | None = None, held: list | None = None) -> dict:
    """The answer to one inputs-websocket message. Over the connection's `rate`, a drag is dropped (429: a
    newer one supersedes it), the newest kept in `held` and submitted before the next input that is not a
    drag (a release ends the drag where it last was); a grab, release or other input passes, as the input
    queue never loses one."""
    if raw is None or len(raw) > WS_MAX_MESSAGE:
        return {"accepted": False, "status": 422, "detail": f"send one JSON input of at most {WS_MAX_MESSAGE} bytes"}
    try:
        event = _input_adapter.validate_json(raw).to_input()
        if rate is not None and not rate.admit(event.kind == "drag"):
            if held is not None:
                held[:] = [event]
            detail = f"more than {rate.per_s:g} inputs a second on this connection: drag dropped"
            return {"accepted": False, "status": 429, "kind": event.kind, "detail": detail}
        if held:
            newest = held.pop()
            if event.kind != "drag":  # a newer drag supersedes it; anything else comes after it
                with contextlib.suppress(InvalidInputError, SessionStateError, QueueFullError):
                    _submit(entry, newest)
        return {"accepted": _submit(entry, event), "status": 202, "kind": event.kind}
    except ValidationError as exc:
        return {"accepted": False, "status": 422, "detail": clean_errors(exc.errors(include_input=False))}
    except InvalidInputError as exc:
        return {"accepted": False, "status": 422, "detail": str(exc)}
    except SessionStateError as exc:
        return {"accepted": False, "status": 409, "detail": str(exc)}
    except QueueFullError as exc:
        return {"accepted": False, "status": 429, "detail": str(exc)}
