"""The viewer page and its websocket relay: participants reach a session's viser server only through here.

`viewer_page` is viser's own single-file client (from the installed package) with one script added in
front of it that points the client's websocket (`?websocket=`) at this app's relay for the session,
carrying the page's token. `relay` then pumps frames both ways between the browser and the session's
viser server (on 127.0.0.1, or where its session host has it), after the app has checked the token and
the Origin, presenting the session's viewer key (`server.viewer.viewer_key`), which no one else holds.

An experimenter watching a participant's session must not drive it: their connection is relayed
`watch_only`, which passes on only the client → server messages in WATCH_ONLY_MESSAGES (the viewer's
camera, which viser tracks per client, and replies to the server's own requests) and drops every other
one: drags, clicks, GUI updates (buttons, checkboxes), transform controls, uploads, share requests, and
anything it cannot decode. Viser's client → server frames are one msgpack map each with a `type` key
(viser 1.1.1, `infra/_messages.py`), so this is an allowlist on that key. Server → client frames pass
untouched, so the experimenter sees what the participant sees.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from functools import lru_cache
from pathlib import Path
from urllib.parse import urlsplit

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse
from starlette.responses import JSONResponse
from starlette.websockets import WebSocket, WebSocketDisconnect

from server.viewer.message_rate import POLICY_VIOLATION, MessageRate

log = logging.getLogger(__name__)
DEFAULT_MESSAGES_PER_S = 240.0  # a browser's frames a second on one connection (Settings.connection_messages_per_s)

# Runs before viser's client reads the URL: always (re)sets `websocket` to this session's relay, so a
# link cannot point a participant's client at some other server.
_POINT_AT_RELAY = """<script>
(function () {
  var url = new URL(window.location.href), params = url.searchParams;
  var ws = (url.protocol === "https:" ? "wss://" : "ws://") + url.host + %s
    + "?token=" + encodeURIComponent(params.get("token") || "");
  params.set("websocket", ws);
  window.history.replaceState(null, "", url.pathname + "?" + params.toString());
})();
</script>"""


@lru_cache(maxsize=1)
def viser_client_html() -> str:
    import viser

    path = Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"
    if not path.exists():
        raise FileNotFoundError(f"viser's built client is missing at {path}; reinstall viser")
    return path.read_text(encoding="utf-8")


# A participant's page reports its data quality (server/routes/telemetry.py, web/static/study.js).
_TELEMETRY = """<script src="/static/study/study.js"></script>
<script>studyTelemetry(%s);</script>"""


def viewer_page(session_id: str, telemetry: bool = False) -> str:
    """viser's client page for a session; `telemetry`: with the participant's telemetry script."""
    html = viser_client_html()
    script = _POINT_AT_RELAY % json.dumps(f"/s/{session_id}/ws")
    if telemetry:
        script += _TELEMETRY % json.dumps(session_id)
    head = html.find("<head>")
    if head < 0:
        return script + html
    at = head + len("<head>")
    return html[:at] + script + html[at:]


def origin_allowed(websocket: WebSocket, allowed_origins: list[str]) -> bool:
    """A browser always sends Origin: it must be this app's own host or a configured origin.

    Clients that are not browsers send none; they are judged by their token alone.
    """
    origin = websocket.headers.get("origin")
    if origin is None:
        return True
    if origin.rstrip("/") in {o.rstrip("/") for o in allowed_origins}:
        return True
    host = websocket.headers.get("host", "")
    return bool(host) and urlsplit(origin).netloc == host


async def deny(websocket: WebSocket, status: int, detail: str) -> None:
    """Refuse a websocket handshake with an HTTP status (403 close where the server lacks denial responses)."""
    if "websocket.http.response" in websocket.scope.get("extensions", {}):
        await websocket.send_denial_response(JSONResponse({"detail": detail}, status_code=status))
    else:
        await websocket.close(code=1008, reason=detail[:120])


WATCH_ONLY_MESSAGES = frozenset(
    {
        "ViewerCameraMessage",  # the watcher's own camera: viser keeps one per client
        "GetRenderResponseMessage",  # replies to requests the server makes (none drive the session)
        "LocalStorageGetItemResponseMessage",
        "FileTransferPartAck",
    }
)


def viser_message(data: bytes | None) -> dict | None:
    """One client → server viser frame decoded (a msgpack map), or None when it is not one."""
    import msgspec

    if not data:
        return None
    try:
        decoded = msgspec.msgpack.decode(data)
    except (msgspec.DecodeError, ValueError, TypeError):
        return None
    return decoded if isinstance(decoded, dict) else None


def viser_message_type(data: bytes | None) -> str | None:
    """The `type` of one client → server viser frame, or None when it is not one."""
    decoded = viser_message(data)
    kind = decoded.get("type") if decoded is not None else None
    return kind if isinstance(kind, str) else None


def supersedable(data: bytes | None) -> bool:
    """A frame a newer one of its kind replaces (a drag update, a camera move): dropped over the rate limit.
    A drag's start and end, clicks and GUI changes are not: they pass even over the limit."""
    decoded = viser_message(data)
    if decoded is None:
        return False
    kind = decoded.get("type")
    return kind == "ViewerCameraMessage" or (kind == "SceneNodeDragMessage" and decoded.get("phase") == "update")


class RelayCounts:
    """What one relayed connection carried: frames each way, the watcher's frames dropped (by type), and
    the browser's frames over its rate limit (`rate`, a MessageRate: dropped, passed over)."""

    __slots__ = ("to_viser", "to_browser", "dropped", "rate")

    def __init__(self) -> None:
        self.to_viser = self.to_browser = 0
        self.dropped: dict[str, int] = {}
        self.rate: MessageRate | None = None


async def relay(
    websocket: WebSocket,
    port: int,
    watch_only: bool = False,
    counts: RelayCounts | None = None,
    key: str | None = None,
    messages_per_s: float = DEFAULT_MESSAGES_PER_S,
    host: str = "127.0.0.1",
) -> None:
    """Connect to the viser server on host:port (a session host's viewer) with the browser's subprotocol,
    then pump frames.

    `watch_only` (an experimenter's connection): only WATCH_ONLY_MESSAGES go on to viser. `key`: the
    session's viewer key, sent in the handshake (`server.viewer.viewer_key`). `messages_per_s`: the
    browser's frames a second passed on (`MessageRate`: drag updates and camera moves over it dropped; a
    connection flooding far over it closed with 1008).
    """
    counts = counts if counts is not None else RelayCounts()
    rate = counts.rate = MessageRate(messages_per_s)
    closing: list[tuple[int, str]] = []  # the close this relay decided on (a flood), else upstream's
    # The newest drag update and camera move dropped over the rate: sent before the next frame that is not
    # one of them (a drag's end), so the drag ends where the pointer last was, as coalescing would have it.
    held: dict[str | None, bytes] = {}
    from websockets import Subprotocol
    from websockets.asyncio.client import connect
    from websockets.exceptions import WebSocketException

    from server.viewer.viewer_key import key_headers

    offered = websocket.scope.get("subprotocols") or []
    try:
        upstream = await connect(
            f"ws://{host}:{port}",
            subprotocols=[Subprotocol(p) for p in offered] or None,
            additional_headers=key_headers(key),
            max_size=None,
            compression=None,
            open_timeout=5,
        )
    except (OSError, TimeoutError, WebSocketException) as exc:
        log.warning("viewer relay: cannot reach viser on port %s: %s", port, exc)
        await deny(websocket, 503, "the session's viewer is not reachable")
        return
    await websocket.accept(subprotocol=upstream.subprotocol)

    async def to_viser() -> None:
        while True:
            await asyncio.sleep(0)  # a flood's buffered frames would be read (and dropped) without yielding
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            data = message.get("bytes")
            if watch_only:
                kind = viser_message_type(data)
                if kind not in WATCH_ONLY_MESSAGES:
                    key = kind or "(not a viser message)"
                    counts.dropped[key] = counts.dropped.get(key, 0) + 1
                    continue
            if not rate.admit(lambda data=data: supersedable(data)):
                held[viser_message_type(data)] = data  # the newest of its kind, dropped for now
                continue
            if rate.flooding:
                closing.append((POLICY_VIOLATION, f"more than {rate.per_s:g} messages a second"))
                return
            if held:  # a newer frame of a held kind replaces it; anything else (a drag's end) sends them first
                kind = viser_message_type(data)
                if kind in held and supersedable(data):
                    del held[kind]
                else:
                    for frame in held.values():
                        counts.to_viser += 1
                        await upstream.send(frame)
                    held.clear()
            counts.to_viser += 1
            await upstream.send(data if data is not None else message.get("text", ""))

    async def to_browser() -> None:
        async for data in upstream:
            counts.to_browser += 1
            if isinstance(data, bytes):
                await websocket.send_bytes(data)
            else:
                await websocket.send_text(data)

    tasks = [asyncio.create_task(to_viser()), asyncio.create_task(to_browser())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError, WebSocketDisconnect, Exception):
                await task
        code = upstream.close_code or 1001
        reason = upstream.close_reason or ""
        if closing:
            code, reason = closing[0]
        await upstream.close()
        with contextlib.suppress(RuntimeError, WebSocketDisconnect, Exception):
            await websocket.close(code=code if code != 1006 else 1001, reason=reason)


# -- routes ---------------------------------------------------------------------------------------------
router = APIRouter(include_in_schema=False)


def admit(conn, session_id: str):
    """(who, the session entry) if the connection's token may watch it: experimenter or its own participant."""
    from server.auth import Authenticator, presented_token

    who = conn.app.state.auth.identify(presented_token(conn))
    entry = conn.app.state.registry.get(session_id)
    Authenticator.check_session(who, session_id)
    return who, entry


def participant_frames(app, session_id: str) -> int:
    """Viser frames the relay has sent the session's participant, over all their connections (telemetry)."""
    return sum(c.to_browser for c in getattr(app.state, "participant_relays", {}).get(session_id, ()))


@router.get("/s/{session_id}", response_class=HTMLResponse)
def viewer(request: Request, session_id: str):
    """The participant's (or a watching experimenter's) 3D view of a live session."""
    who, entry = admit(request, session_id)
    if not entry.live.alive:
        return HTMLResponse(_ENDED, status_code=410, headers=_PAGE_HEADERS)
    recorded = getattr(entry.live, "record", None) is not None  # a study session (free play records nothing)
    page = viewer_page(session_id, telemetry=who.role == "participant" and recorded)
    return HTMLResponse(page, headers=_PAGE_HEADERS)


@router.websocket("/s/{session_id}/ws")
async def viewer_socket(websocket: WebSocket, session_id: str):
    from server.auth import AuthError
    from server.live.registry import SessionNotFoundError

    try:
        who, entry = admit(websocket, session_id)
    except AuthError as exc:
        return await deny(websocket, exc.status, exc.detail)
    except SessionNotFoundError as exc:
        return await deny(websocket, 404, str(exc))
    if not origin_allowed(websocket, websocket.app.state.settings.allowed_origins):
        return await deny(websocket, 403, "origin not allowed")
    port = entry.live.viewer_port
    if not entry.live.alive or port is None:
        return await deny(websocket, 410, f"session {session_id} has ended")
    counts = RelayCounts()
    watch_only = who.role != "participant"  # experimenters watch; only the participant drives
    relays = getattr(websocket.app.state, "participant_relays", None)  # server/routes/telemetry.py's
    if not watch_only and relays is not None:  # the participant's frames, for their telemetry: a few ints a connection
        relays.setdefault(session_id, []).append(counts)
    per_s = websocket.app.state.settings.connection_messages_per_s
    host = getattr(entry.live, "viewer_host", "127.0.0.1")  # where the session's host has its viewer
    key = entry.live.viewer_key
    await relay(websocket, port, watch_only=watch_only, counts=counts, key=key, messages_per_s=per_s, host=host)
    if counts.dropped:
        log.info("viewer relay, session %s: dropped the watcher's %s", session_id, counts.dropped)
    if counts.rate.dropped or counts.rate.over:
        log.info("viewer relay, session %s: over %g frames a second: %s", session_id, per_s, counts.rate.counts())


# The token is in the page's URL: keep it out of other sites' Referer headers and out of caches.
_PAGE_HEADERS = {"Cache-Control": "no-store", "Referrer-Policy": "no-referrer", "X-Frame-Options": "DENY"}
_ENDED = "<!doctype html><title>Session ended</title><p>This session has ended. Thank you for taking part.</p>"
