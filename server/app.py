"""create_app(settings): the one composition root of the studio's server.

Nothing happens at import: the experimenter token, the session registry, its threads and viser servers
are made in the lifespan (or on demand) and stopped with it. Routes are thin: the sessions API here, the
viewer page and relay in `server.viewer.relay`. Every error leaves as a clear 4xx JSON `{"detail": ...}`;
bad input never reaches the physics and never echoes back (a NaN in the echo would make it a 500).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from contextlib import asynccontextmanager
from functools import partial

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi_offline import FastAPIOffline

from server.auth import Authenticator, AuthError
from server.errors import (
    InvalidRequestError,
    QueueFullError,
    SessionLimitError,
    SessionStartError,
    SessionStateError,
)
from server.live.registry import SessionNotFoundError, SessionRegistry
from server.live.unstarted import watching as watching_unstarted
from server.redaction import without_paths
from server.routes import study_path, telemetry
from server.routes.dashboard import router as dashboard_router
from server.routes.dashboard_answers import router as dashboard_answers_router
from server.routes.front import router as front_router
from server.routes.review import router as review_router
from server.routes.sessions import router as api_router
from server.schemas import API_VERSION, clean_errors
from server.settings import Settings, experimenter_token, get_settings
from server.viewer.relay import router as viewer_router
from sim.errors import SimError
from studies.errors import StorageError, StudiesError
from studies.run.study_records import StudyRecords

log = logging.getLogger(__name__)


def create_app(
    settings: Settings | None = None,
    *,
    registry: SessionRegistry | None = None,
    demo_scenario: str | None = None,
    demo_protocol: str | None = None,
    on_ready: Callable[[FastAPI], None] | None = None,
) -> FastAPI:
    """The FastAPI app. At startup, open and start one session (`app.state.demo`): a study session of
    `demo_protocol` (its first participant, who paces the rounds), or free play in `demo_scenario`."""
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        token, generated = experimenter_token(settings)
        if generated:
            print(f"New experimenter token (stored in {settings.data_dir / 'experimenter_token'}): {token}")
        sessions = registry or SessionRegistry(
            max_live=settings.max_live_sessions,
            viewer_port_start=settings.viser_port_start,
            queue_size=settings.input_queue_size,
            records=StudyRecords(settings.data_dir, settings.database_url),
            protocol_dir=settings.protocol_dir,
            session_hosts=settings.session_hosts,
            ray_address=settings.ray_address,
            session_cpus=settings.session_cpus,
        )
        app.state.settings = settings
        app.state.registry = sessions
        app.state.auth = Authenticator(token, sessions.session_of_token)
        app.state.experimenter_token = token
        app.state.experimenter_token_new = generated  # printed above, once: `dyad serve` prints it no more
        app.state.demo = None
        app.state.reviews = _review_registry(sessions, settings)  # recorded sessions, opened on demand
        study_path.start(app, sessions, settings)  # participants who join through study links
        try:
            if demo_protocol is not None:
                entry, participant_token = await asyncio.to_thread(
                    partial(sessions.create, protocol=demo_protocol, paced=True)
                )
                entry.live.start()
                app.state.demo = (entry, participant_token)
            elif demo_scenario is not None:
                entry, participant_token = await asyncio.to_thread(sessions.create, demo_scenario)
                entry.live.start()
                app.state.demo = (entry, participant_token)
            if on_ready is not None:
                on_ready(app)
            async with watching_unstarted(sessions, settings.unstarted_timeout_s):  # server/live/unstarted.py
                yield
        finally:
            await asyncio.to_thread(sessions.close_all)
            await asyncio.to_thread(app.state.reviews.close_all)

    app = FastAPIOffline(  # /docs and /redoc load Swagger UI and ReDoc from the app (/static/docs), not a CDN
        static_url="/static/docs",
        title="Dyad Studio",
        version=API_VERSION,
        description="Live human-robot interaction sessions: experimenters run them, participants act in them.",
        lifespan=lifespan,
    )
    app.dependency_overrides[get_settings] = lambda: settings
    _install_error_handlers(app, settings)
    app.include_router(api_router)
    app.include_router(viewer_router)
    telemetry.install(app, settings)  # /s/{session}/telemetry: the participant's page reports its data quality
    app.include_router(review_router)
    study_path.install(app)  # /study/{study}/...: link, consent, instructions, session, completion
    app.include_router(dashboard_router)  # /dashboard and /api/studies
    app.include_router(dashboard_answers_router)  # /api/studies/{id}/answers: the questionnaires' answers
    app.include_router(front_router)  # / : the front page
    return app


def _review_registry(sessions: SessionRegistry, settings: Settings):
    """Reviews of the data folder's recorded sessions (server/routes/review.py), by database session id."""
    from server.errors import InvalidRequestError
    from server.review.registry import ReviewRegistry, studio_source

    def resolve(session_id: int):
        if sessions.records is None:
            raise InvalidRequestError("this studio has no data folder, so no recorded sessions to review")
        return studio_source(sessions.records, settings.protocol_dir, session_id)

    return ReviewRegistry(resolve)


def _install_error_handlers(app: FastAPI, settings: Settings | None = None) -> None:
    """The error handlers; with `settings`, error texts give paths relative to its data and protocol folders."""
    roots = (settings.data_dir, settings.protocol_dir) if settings is not None else ()

    def problem(status: int, detail, headers: dict[str, str] | None = None) -> JSONResponse:
        if isinstance(detail, str):  # what failed, not where the studio keeps its files
            detail = without_paths(detail, *roots)
        return JSONResponse({"detail": detail}, status_code=status, headers=headers)

    @app.exception_handler(RequestValidationError)
    async def _(request: Request, exc: RequestValidationError):
        return problem(422, clean_errors(exc.errors()))

    @app.exception_handler(AuthError)
    async def _(request: Request, exc: AuthError):
        return problem(exc.status, exc.detail, {"WWW-Authenticate": "Bearer"} if exc.status == 401 else None)

    @app.exception_handler(SessionNotFoundError)
    async def _(request: Request, exc: SessionNotFoundError):
        return problem(404, str(exc))

    @app.exception_handler(SimError)
    async def _(request: Request, exc: SimError):
        return problem(422, str(exc))

    @app.exception_handler(InvalidRequestError)
    async def _(request: Request, exc: InvalidRequestError):
        return problem(422, str(exc))

    @app.exception_handler(StudiesError)  # an invalid protocol file (ProtocolError names the key)
    async def _(request: Request, exc: StudiesError):
        return problem(422, str(exc))

    @app.exception_handler(StorageError)
    async def _(request: Request, exc: StorageError):
        log.error("study database: %s", exc)
        return problem(503, f"the study database is not available: {exc}")

    @app.exception_handler(SessionStateError)
    async def _(request: Request, exc: SessionStateError):
        return problem(409, str(exc))

    @app.exception_handler(SessionLimitError)
    async def _(request: Request, exc: SessionLimitError):
        return problem(409, str(exc))

    @app.exception_handler(QueueFullError)
    async def _(request: Request, exc: QueueFullError):
        return problem(429, str(exc), {"Retry-After": "1"})

    @app.exception_handler(SessionStartError)
    async def _(request: Request, exc: SessionStartError):
        log.error("%s", exc)
        return problem(503, str(exc))
