"""serve(settings): run the studio with uvicorn, ONE worker (sessions live in this process), and a demo session.

The demo session runs the `demo` protocol live for its first participant: the Katana follows its script,
the person hands the can over by dragging it and can show the white card; the participant starts each
round ("Start the round"), so nothing is over before the link is opened. It is recorded and written to
the database like any study session. Prints the demo's participant link, and where the experimenter
token is: the token itself is printed once, when it is made (the app's first start on a data folder).

Every log line, uvicorn's access log and the studio's own, passes `server.redaction.RedactSecrets`: no
query string, token, Prolific id or credential is written, in any encoding. The process umask is 0o077,
so every file the studio writes (the database and its WAL, recordings, checkpoints, reports, exports) is
0600 and every folder 0700.

The port is checked before anything is created (`check_port`): a port in use fails at once, leaving the
data folder untouched. SIGINT (Ctrl-C) and SIGTERM stop the server gracefully (uvicorn closes the app,
whose shutdown stops every session and closes the database) and `serve` returns quietly (`run_server`).
"""

from __future__ import annotations

import errno
import logging
import signal
import socket
import threading

from server.cli_errors import CliError
from server.redaction import install_log_redaction
from server.settings import TOKEN_FILE, Settings, get_settings
from studies.storage.private_files import private_umask

DEMO_PROTOCOL = "demo"


def display_base(settings: Settings, port: int | None = None) -> str:
    if settings.public_url:
        return settings.public_url.rstrip("/")
    host = "127.0.0.1" if settings.host in ("0.0.0.0", "::", "") else settings.host
    return f"http://{host}:{port if port is not None else settings.port}"


def announce(app, settings: Settings) -> None:
    base = display_base(settings)
    print(f"Dyad Studio on {base}  (API docs: {base}/docs)")
    if settings.experimenter_token is not None:
        print("Experimenter token: the one set in DYAD_EXPERIMENTER_TOKEN")
    elif not getattr(app.state, "experimenter_token_new", False):  # a new one was printed as it was made
        print(f"Experimenter token: in {settings.data_dir / TOKEN_FILE} (printed only when it was made)")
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
    install_log_redaction(logging.getLogger("uvicorn.error").level)  # after Config, which sets uvicorn's loggers
    return config


def check_port(host: str, port: int, option: str = "--port") -> None:
    """Raise `CliError` unless this process can listen on (host, port), bound as uvicorn binds it."""
    if not 0 <= port <= 65535:
        raise CliError(f"{option} must be 0..65535, not {port}")
    if port == 0:  # any free port
        return
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    try:
        with socket.socket(family, socket.SOCK_STREAM) as sock:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((host, port))
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise CliError(f"port {port} on {host} is in use; stop what holds it or choose another {option}") from None
        why = exc.strerror or str(exc)
        raise CliError(f"cannot listen on {host}:{port} ({why}); choose another --host or {option}") from None


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def run_server(server) -> None:
    """`server.run()` (a uvicorn.Server) until SIGINT or SIGTERM, then return quietly.

    uvicorn catches both signals, shuts the app down gracefully and then raises the signal again; here
    either one becomes a KeyboardInterrupt that ends `run()` and is swallowed (exit status 0, no traceback),
    also when it comes before uvicorn's handlers are in place."""
    if threading.current_thread() is not threading.main_thread():  # signals belong to the main thread
        server.run()
        return
    previous = {sig: signal.signal(sig, _interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        server.run()
    except KeyboardInterrupt:
        pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def serve(settings: Settings | None = None, demo_protocol: str | None = DEMO_PROTOCOL) -> None:
    """Run the studio until SIGINT (Ctrl-C) or SIGTERM, which stop every session cleanly."""
    import uvicorn

    settings = settings or get_settings()
    check_port(settings.host, settings.port)  # before the app, the printed links and the demo session
    if settings.session_hosts == "ray":  # a cluster that does not answer fails here, in one line
        from server.hosts.ray_host import RayEngineError, connect_ray

        try:
            connect_ray(settings.ray_address)
        except RayEngineError as exc:
            raise CliError(str(exc).replace("the Ray address", "--address", 1)) from None
    private_umask()  # people's data: whatever the studio writes is its user's alone (0600 files, 0700 folders)
    from sim.gl import check_rendering

    check_rendering()  # the live sessions' cameras: no OpenGL backend fails here, with its fix

    from server.app import create_app

    app = create_app(settings, demo_protocol=demo_protocol, on_ready=lambda a: announce(a, settings))
    run_server(uvicorn.Server(uvicorn_config(app, settings)))
