"""The studio's front page (`/`): what it is, and the way to the dashboard, the open study links and the API docs.

The page holds no token or secret: it links the dashboard (which asks for the experimenter's token) and
the study links of the protocols open to them, as the study path decides (`Settings.open_studies`, the
built-in protocols and those of `Settings.protocol_dir`). Protocol names and descriptions come from files,
so everything shown is HTML-escaped (`web.pages.render`). The API docs themselves (`/docs`, `/redoc`) are
FastAPI's, with their Swagger UI and ReDoc assets served by the app (fastapi-offline), not a CDN.
"""

from __future__ import annotations

import html
import re
from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from server.schemas import API_VERSION
from web.pages import Markup, render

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


def _study_list(studies: list[tuple[str, str]]) -> Markup:
    if not studies:
        return Markup('<p class="small">No protocol is open to study links here.</p>')
    rows = []
    for name, description in studies:
        path = html.escape(f"/study/{name}/join", quote=True)
        rows.append(f'<tr><td><a href="{path}"><code>{path}</code></a></td><td>{html.escape(description)}</td></tr>')
    return Markup(f'<table class="links"><thead><tr><th>study link</th><th>what it is</th></tr></thead>'
                  f'<tbody>{"".join(rows)}</tbody></table>')  # fmt: skip


@router.get("/", response_class=HTMLResponse)
def front_page(request: Request) -> HTMLResponse:
    page = render(
        "front.html", studies=_study_list(open_studies(request)), api_version=API_VERSION, version=package_version()
    )
    return HTMLResponse(page, headers=_PAGE)
