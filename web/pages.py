"""The studio's own browser pages: Jinja2 templates under web/templates, their CSS/JS under web/static.

Autoescape is on: every value a page shows is HTML-escaped, values given to scripts go through `tojson`
(which escapes <, > and & too), and protocol texts become paragraphs through the `paragraphs` filter. No
page loads anything from another site: the studio and its browser tests run offline.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from jinja2 import Environment, FileSystemLoader, StrictUndefined
from markupsafe import Markup

STATIC = Path(__file__).resolve().parent / "static"
TEMPLATES = Path(__file__).resolve().parent / "templates"
ASSETS = {
    "study.css": "text/css", "study.js": "text/javascript", "dashboard.js": "text/javascript",
    "dashboard_answers.js": "text/javascript",
    # uPlot 1.6.32 (npm `uplot`, MIT: uPlot.LICENSE), the dashboard's chart, served here rather than from a CDN
    "uPlot.iife.min.js": "text/javascript", "uPlot.min.css": "text/css", "uPlot.LICENSE": "text/plain",
}  # fmt: skip


def paragraphs(text: str) -> Markup:
    """Plain text (a protocol's consent or instructions) as escaped HTML paragraphs, a blank line apart."""
    parts = [p.strip() for p in text.replace("\r\n", "\n").split("\n\n") if p.strip()]
    return Markup("").join(Markup("<p>{}</p>").format(Markup("<br>").join(p.split("\n"))) for p in parts)


@lru_cache(maxsize=1)
def environment() -> Environment:
    env = Environment(
        loader=FileSystemLoader(TEMPLATES), autoescape=True, undefined=StrictUndefined, keep_trailing_newline=True
    )
    env.filters["paragraphs"] = paragraphs
    return env


def render(name: str, **values: object) -> str:
    """The page `name` of web/templates with `values`; a value the template names but is not given raises."""
    return environment().get_template(name).render(**values)


def notice(title: str, message: str, study: str = "") -> str:
    """A plain page for errors and ends (expired place, full study, withdrawn), under the study's title."""
    return render("notice.html", title=title, message=message, study=study)


def asset(name: str) -> tuple[bytes, str] | None:
    """A static file's bytes and media type, or None for a name that is not one of ASSETS."""
    if name not in ASSETS:
        return None
    return (STATIC / name).read_bytes(), ASSETS[name]
