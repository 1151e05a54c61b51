"""Who is asking: the experimenter (one token for the studio) or a participant (one token per session).

A token comes as `Authorization: Bearer <token>` or as the `token` query parameter (participant links,
websockets, which browsers cannot give headers). Tokens are compared in constant time (experimenter) or
looked up by their SHA-256 (participants), so neither the comparison nor the lookup leaks a token.
No token, or one nobody holds: 401. A participant asking about another session: 403.
"""

from __future__ import annotations

import hashlib
import secrets
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from starlette.requests import HTTPConnection

PARTICIPANT_TOKEN_BYTES = 24  # 192 bits from `secrets` (at least 128 wanted)


@dataclass(frozen=True)
class Principal:
    role: Literal["experimenter", "participant"]
    session_id: str | None = None  # the participant's own session


class AuthError(Exception):
    """Carries the HTTP status (401 or 403) and a message; the app turns it into a response."""

    def __init__(self, status: int, detail: str):
        super().__init__(detail)
        self.status, self.detail = status, detail


def new_participant_token() -> str:
    return secrets.token_urlsafe(PARTICIPANT_TOKEN_BYTES)


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def presented_token(conn: HTTPConnection) -> str | None:
    header = conn.headers.get("authorization", "")
    scheme, _, value = header.partition(" ")
    if scheme.lower() == "bearer" and value.strip():
        return value.strip()
    token = conn.query_params.get("token")
    return token or None


class Authenticator:
    def __init__(self, experimenter_token: str, participant_session: Callable[[str], str | None]):
        if len(experimenter_token) < 16:
            raise ValueError("the experimenter token must be at least 16 characters")
        self._experimenter = experimenter_token.encode()
        self._participant_session = participant_session  # token hash -> session id or None

    def identify(self, token: str | None) -> Principal:
        if not token:
            raise AuthError(401, "authentication required: send 'Authorization: Bearer <token>' or ?token=")
        if secrets.compare_digest(token.encode(), self._experimenter):
            return Principal("experimenter")
        session_id = self._participant_session(token_hash(token))
        if session_id is None:
            raise AuthError(401, "unknown or expired token")
        return Principal("participant", session_id)

    def experimenter(self, token: str | None) -> Principal:
        who = self.identify(token)
        if who.role != "experimenter":
            raise AuthError(403, "this needs the experimenter's token")
        return who

    @staticmethod
    def check_session(who: Principal, session_id: str, participant_only: bool = False) -> None:
        """Allow the experimenter (unless participant_only) or this session's own participant."""
        if who.role == "participant" and who.session_id != session_id:
            raise AuthError(403, "this token belongs to another session")
        if participant_only and who.role != "participant":
            raise AuthError(403, "only the session's participant can do this (use the participant link's token)")
