"""The viewer key: a per-session secret every viser server of the studio checks before it speaks viser.

Why this exists: viser 1.1.1 has no authentication hook. Its server (`viser/infra/_infra.py`,
`start_server`) listens on 127.0.0.1 and serves its client page and its websocket to any local process,
so without a check a plain websocket from another program on the machine could drive a participant's
session, bypassing the app's token, Origin and watch-only checks. The app's relay is the only holder of
each session's key and sends it as `VIEWER_KEY_HEADER` in its handshake; every other client (an HTTP GET
of the page, a websocket without the header or with a wrong one) gets 403 and nothing else.

How, narrowly: viser's `_infra` calls `websockets.asyncio.server.serve(...)` through the `websockets`
name bound in its own module. `install()` rebinds that one name, in `_infra` only, to a proxy of the
`websockets` package whose `asyncio.server.serve` adds a `process_request` that checks the key first.
The `websockets` package itself is untouched (uvicorn and the relay use it too). The key of the server
being started is handed to the proxy by `keyed_server(key)`, held around `ViserServer(...)`: viser's
constructor blocks until its background thread has called `serve`, so the lock pairs one key with one
server. `tests/test_viewer_sockets.py` fails if a viser upgrade changes the call this relies on.
"""

from __future__ import annotations

import contextlib
import http
import secrets
import threading
from collections.abc import Iterator

VIEWER_KEY_HEADER = "X-Dyad-Viewer-Key"
KEY_BYTES = 32  # 256 bits from `secrets`

_lock = threading.Lock()  # held while one keyed ViserServer starts
_pending: list[str | None] = [None]  # the key of the server starting now (None: no key, viser as shipped)


def new_viewer_key() -> str:
    """A fresh viewer key (one per session or review view)."""
    return secrets.token_urlsafe(KEY_BYTES)


class ViserInfraChangedError(RuntimeError):
    """viser's `_infra` no longer starts its server the way `install` wraps: the viewer would be unchecked."""


def _key_check(key: str, inner):
    """A websockets `process_request` that answers 403 unless the handshake carries `key`, then `inner`."""
    from websockets.datastructures import Headers
    from websockets.http11 import Response

    expected = key.encode()

    def process_request(connection, request):
        presented = request.headers.get(VIEWER_KEY_HEADER, "")
        if not secrets.compare_digest(presented.encode(), expected):
            body = b"forbidden\n"
            headers = Headers([("Content-Type", "text/plain"), ("Content-Length", str(len(body)))])
            return Response(http.HTTPStatus.FORBIDDEN.value, "Forbidden", headers, body)
        return inner(connection, request) if inner is not None else None

    return process_request


def _keyed_serve(serve):
    def keyed(handler, *args, **kwargs):
        key = _pending[0]
        if key is not None:
            kwargs["process_request"] = _key_check(key, kwargs.get("process_request"))
        return serve(handler, *args, **kwargs)

    keyed.__wrapped__ = serve
    return keyed


class _Proxy:
    """A module stand-in: the given attributes, everything else from `target`."""

    def __init__(self, target, **overrides):
        self._target = target
        self.__dict__.update(overrides)

    def __getattr__(self, name):
        return getattr(self._target, name)


def install() -> None:
    """Make viser's `_infra` start its servers through the key check (idempotent; raises ViserInfraChangedError)."""
    import websockets
    import websockets.asyncio.server
    from viser.infra import _infra

    current = getattr(_infra, "websockets", None)
    if isinstance(current, _Proxy):
        return
    if current is not websockets or not hasattr(_infra, "WebsockServer"):
        raise ViserInfraChangedError(
            "viser.infra._infra no longer binds the websockets package as `websockets`; "
            "server/viewer/viewer_key.py must follow viser's new server start"
        )
    server = _Proxy(websockets.asyncio.server, serve=_keyed_serve(websockets.asyncio.server.serve))
    _infra.websockets = _Proxy(websockets, asyncio=_Proxy(websockets.asyncio, server=server))


def installed() -> bool:
    from viser.infra import _infra

    return isinstance(getattr(_infra, "websockets", None), _Proxy)


@contextlib.contextmanager
def keyed_server(key: str | None) -> Iterator[None]:
    """Around `viser.ViserServer(...)`: the server it starts requires `key` (None: no key)."""
    if key is not None:
        if not key:
            raise ValueError("a viewer key must not be empty")
        install()
    with _lock:
        _pending[0] = key
        try:
            yield
        finally:
            _pending[0] = None


def key_headers(key: str | None) -> dict[str, str]:
    """The handshake headers the relay sends to a viewer with this key."""
    return {VIEWER_KEY_HEADER: key} if key else {}
