"""The studio's own browser pages: HTML templates and their CSS/JS under web/static, filled in by the server.

Templates use `string.Template` placeholders (`$name`), so the pages' CSS and JavaScript braces need no
escaping; every value is HTML-escaped here unless passed as `Markup`. No page loads anything from
another site: the studio and its browser tests run offline.
"""

from __future__ import annotations

import html
from functools import lru_cache
from pathlib import Path
from string import Template

STATIC = Path(__file__).resolve().parent / "static"
ASSETS = {
    "study.css": "text/css", "study.js": "text/javascript", "dashboard.js": "text/javascript",
    # uPlot 1.6.32 (npm `uplot`, MIT: uPlot.LICENSE), the dashboard's chart, served here rather than from a CDN
    "uPlot.iife.min.js": "text/javascript", "uPlot.min.css": "text/css", "uPlot.LICENSE": "text/plain",
}  # fmt: skip


class Markup(str):
    """HTML that is inserted as it is (built here from escaped parts)."""


@lru_cache(maxsize=32)
def _template(name: str) -> Template:
    return Template((STATIC / name).read_text(encoding="utf-8"))


def render(name: str, **values: object) -> str:
    escaped = {k: v if isinstance(v, Markup) else html.escape(str(v), quote=True) for k, v in values.items()}
    return _template(name).substitute(escaped)


def paragraphs(text: str) -> Markup:
    """Plain text (a protocol's consent or instructions) as escaped HTML paragraphs."""
    parts = [p.strip() for p in text.replace("\r\n", "\n").split("\n\n") if p.strip()]
    return Markup("".join(f"<p>{html.escape(p).replace(chr(10), '<br>')}</p>" for p in parts))


def notice(title: str, message: str, study: str = "") -> str:
    """A plain page for errors and ends (expired place, full study, withdrawn)."""
    return render("notice.html", title=title, message=message, study=study)


def asset(name: str) -> tuple[bytes, str] | None:
    """A static file's bytes and media type, or None for a name that is not one of ASSETS."""
    if name not in ASSETS:
        return None
    return (STATIC / name).read_bytes(), ASSETS[name]
