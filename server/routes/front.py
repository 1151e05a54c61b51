"""The studio's front page (`/`): what it is, and the way to the dashboard, the open study links and the API docs.

The page holds no token or secret: it links the dashboard (which asks for the experimenter's token) and
the study links of the protocols open to them, as the study path decides (`Settings.open_studies`, the
built-in protocols and those of `Settings.protocol_dir`). Protocol names and descriptions come from files,
so everything shown is HTML-escaped (`web.pages.render`: Jinja2 with autoescape). The API docs themselves
(`/docs`, `/redoc`) are FastAPI's, with their Swagger UI and ReDoc assets served by the app
(fastapi-offline), not a CDN.
"""

from __future__ import annotations

import re
from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from server.schemas import API_VERSION
from web.pages import render

router = APIRouter(include_in_schema=False)
_PAGE = {"Cache-Control": "no-store", "X-Frame-Options": "DENY"}
_STUDY_NAME = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")  # what /study/{study}/ accepts (server/routes/study_path.py)


def package_version() -> str:
    try:
        return version("dyad-studio")
    except PackageNotFoundError:  # run from a checkout that was never installed
        return "unknown"


def open_studies(request: Request) -> list[tuple[str, str]]:
    """(protocol name, description) of every protocol open to study links here, by name.

    The same rule as the study path's (`StudyParticipants.study`): offered here and listed in
    `open_studies` (None: every one offered). A protocol file that does not load is left out, as the
    dashboard leaves it out: its link would only answer an error.
    """
    from studies.errors import StudiesError
    from studies.protocols.protocol import load_protocol

    registry, settings = request.app.state.registry, request.app.state.settings
    if registry.records is None:  # no data folder: the study path answers 503
        return []
    listed = settings.open_studies
    out = []
    for name, path in sorted(registry.protocols().items()):
        if (listed is not None and name not in listed) or not _STUDY_NAME.match(name):
            continue
        try:
            out.append((name, load_protocol(path).description))
        except (StudiesError, OSError):
            continue
    return out


@router.get("/", response_class=HTMLResponse)
def front_page(request: Request) -> HTMLResponse:
    page = render("front.html", studies=open_studies(request), api_version=API_VERSION, version=package_version())
    return HTMLResponse(page, headers=_PAGE)
