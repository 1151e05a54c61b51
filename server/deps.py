"""FastAPI dependencies: the registry, who is calling, and the session a path names."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Path, Query, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from server.auth import Authenticator, AuthError, Principal
from server.live.registry import SessionEntry, SessionRegistry
from server.schemas import SESSION_ID_PATTERN

_bearer = HTTPBearer(auto_error=False, description="the experimenter's token, or a participant's")


def registry(request: Request) -> SessionRegistry:
    return request.app.state.registry


def authenticator(request: Request) -> Authenticator:
    return request.app.state.auth


def caller(
    auth: Annotated[Authenticator, Depends(authenticator)],
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
    token: Annotated[str | None, Query(max_length=256, description="token, for links and websockets")] = None,
) -> Principal:
    return auth.identify(credentials.credentials if credentials is not None else token)


def experimenter(who: Annotated[Principal, Depends(caller)]) -> Principal:
    if who.role != "experimenter":
        raise AuthError(403, "this needs the experimenter's token")
    return who


SessionId = Annotated[str, Path(pattern=SESSION_ID_PATTERN, description="the session's id")]


def session_entry(sessions: Annotated[SessionRegistry, Depends(registry)], session_id: SessionId) -> SessionEntry:
    return sessions.get(session_id)


Registry = Annotated[SessionRegistry, Depends(registry)]
Caller = Annotated[Principal, Depends(caller)]
Experimenter = Annotated[Principal, Depends(experimenter)]
Entry = Annotated[SessionEntry, Depends(session_entry)]
