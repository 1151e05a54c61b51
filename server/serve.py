"""serve(settings): run the studio with uvicorn, ONE worker (sessions live in this process), and a demo session.

The demo session runs the `demo` protocol live for its first participant: the Katana follows its script,
the person hands the can over by dragging it and can show the white card; the participant starts each
round ("Start the round"), so nothing is over before the link is opened. It is recorded and written to
the database like any study session. Prints the experimenter token and the demo's participant link.
Tokens in URLs are masked in the access log.
"""

from __future__ import annotations

import logging
import re

from server.settings import Settings, get_settings

DEMO_PROTOCOL = "demo"
_TOKEN_IN_URL = re.compile(r"(token=)[^&\s\"']+")


class RedactTokens(logging.Filter):
    """Replace `token=...` in log records (uvicorn logs every request's path and query)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.args, tuple):
            record.args = tuple(_TOKEN_IN_URL.sub(r"\1***", a) if isinstance(a, str) else a for a in record.args)
        if isinstance(record.msg, str):
            record.msg = _TOKEN_IN_URL.sub(r"\1***", record.msg)
        return True


def display_base(settings: Settings, port: int | None = None) -> str:
    if settings.public_url:
        return settings.public_url.rstrip("/")
    host = "127.0.0.1" if settings.host in ("0.0.0.0", "::", "") else settings.host
    return f"http://{host}:{port if port is not None else settings.port}"


def announce(app, settings: Settings) -> None:
    base = display_base(settings)
    print(f"Dyad Studio on {base}  (API docs: {base}/docs)")
    print(f"Experimenter token: {app.state.experimenter_token}")
    print(f"Experimenter dashboard: {base}/dashboard  (sign in with the token)")
    print(f"Study link of the demo protocol: {base}/study/{DEMO_PROTOCOL}/join")
    if app.state.demo is not None:
        entry, token = app.state.demo
        what = f"protocol {entry.protocol}, {entry.participant}" if entry.protocol else entry.scenario
        print(f"Demo session {entry.id} ({what}), participant link:\n  {base}/s/{entry.id}?token={token}")


def uvicorn_config(app, settings: Settings, **overrides):
    import uvicorn

    options = dict(
        host=settings.host,
        port=settings.port,
        workers=1,  # live sessions are threads of this process: a second worker would not see them
        ws_per_message_deflate=False,  # viser frames are binary and small; compressing them costs CPU
        log_level="info",
    )
    options.update(overrides)
    config = uvicorn.Config(app, **options)
    for name in ("uvicorn.access", "uvicorn.error"):  # after Config, which (re)configures logging
        logging.getLogger(name).addFilter(RedactTokens())
    return config


def serve(settings: Settings | None = None, demo_protocol: str | None = DEMO_PROTOCOL) -> None:
    """Run the studio until interrupted (Ctrl-C stops every session cleanly)."""
    import uvicorn

    from server.app import create_app

    settings = settings or get_settings()
    app = create_app(settings, demo_protocol=demo_protocol, on_ready=lambda a: announce(a, settings))
    uvicorn.Server(uvicorn_config(app, settings)).run()
