"""What the studio's logs and error texts must not carry: secrets (tokens, platform ids) and absolute paths.

`redact(text)` drops every URL's query string (`/study/demo/join?PROLIFIC_PID=..` becomes
`/study/demo/join?…`): participant links, websockets and study links carry tokens and Prolific ids
there, and a query string read by a person is never worth the risk. Beyond URLs it blanks the value of
any `token`, `PROLIFIC_PID`, `STUDY_ID`, `SESSION_ID`, `cc` or `code` key and any `Authorization`/`Bearer`
credential, in any case and in any encoding: the text is also read percent-decoded (once, twice:
`token%3D…`, `token%253D…`), so an encoded key is found too.

`RedactSecrets` is a logging.Filter that applies `redact` to each record: to every argument of
uvicorn's access-log records (its formatter needs their shape) and to the whole formatted message,
traceback included, of any other. `install_log_redaction()` puts it on the handlers of uvicorn's
loggers and gives the studio's own loggers (`server`, `studies`, `sim`, `learning`) a handler of their
own that has it, so every line the studio writes passes it (the record is redacted in place by the
first handler it meets, its own logger's, before any handler of the root logger sees it).

`without_paths(text, *roots)` names files under a root by their path relative to it, for error texts
a browser shows (a report error named the data folder).
"""

from __future__ import annotations

import logging
import os
import re
import sys
from pathlib import Path
from urllib.parse import unquote

REDACTED = "…"
SECRET_KEYS = ("token", "prolific_pid", "study_id", "session_id", "cc", "code", "access_token")
APP_LOGGERS = ("server", "studies", "sim", "learning")
UVICORN_LOGGERS = ("uvicorn", "uvicorn.error", "uvicorn.access")
LOG_FORMAT = "%(levelname)s:     %(name)s: %(message)s"  # uvicorn's column, then whose line it is

# A query string: from "?" after a path (or a URL) to the next blank or quote.
_QUERY = re.compile(r"(?P<path>(?:[a-z][a-z0-9+.-]*://[^\s/?\"']*)?/[^\s?\"']*)\?[^\s\"']+", re.IGNORECASE)
# key=value or key: value (JSON, headers), the key possibly quoted.
_KEYS = "|".join(SECRET_KEYS)
_KEY_VALUE = re.compile(
    rf"(?P<key>[\"']?(?<![a-z0-9])(?:{_KEYS})\b[\"']?\s*(?:=|:)\s*[\"']?)(?P<value>[^\s&\"',;)}}\]]+)",
    re.IGNORECASE,
)
_CREDENTIAL = re.compile(r"(?P<key>\b(?:bearer|basic)\s+)(?P<value>[^\s\"',;]+)", re.IGNORECASE)
_AUTHORIZATION = re.compile(r"(?P<key>\bauthorization[\"']?\s*[:=]\s*[\"']?)(?P<value>[^\s\"',;]+)", re.IGNORECASE)
_DECODE_ROUNDS = 3  # token%3D, token%253D, token%25253D


def _blank(match: re.Match[str]) -> str:
    return match.group("key") + REDACTED


def _redact_once(text: str) -> str:
    text = _QUERY.sub(lambda m: m.group("path") + "?" + REDACTED, text)
    for pattern in (_CREDENTIAL, _AUTHORIZATION, _KEY_VALUE):
        text = pattern.sub(_blank, text)
    return text


def redact(text: str) -> str:
    """The text without query strings, tokens, platform ids or credentials, however percent-encoded."""
    out = _redact_once(text)
    decoded = out
    for _ in range(_DECODE_ROUNDS):  # an encoded secret shows up once decoded: then the decoded text is logged
        step = unquote(decoded)
        if step == decoded:
            break
        decoded = step
        cleaned = _redact_once(decoded)
        if cleaned != decoded:
            out = decoded = cleaned
    return out


class RedactSecrets(logging.Filter):
    """Redact every record that passes (see the module docstring); never drops one."""

    def filter(self, record: logging.LogRecord) -> bool:
        if getattr(record, "_dyad_redacted", False):  # one record can pass several handlers
            return True
        if record.name == "uvicorn.access" and isinstance(record.args, tuple):
            record.args = tuple(redact(a) if isinstance(a, str) else a for a in record.args)
            record.msg = redact(str(record.msg))
        else:
            colored = record.__dict__.get("color_message")  # uvicorn's coloured copy, used on a terminal
            if isinstance(colored, str):
                try:
                    record.color_message = redact(colored % record.args if record.args else colored)
                except (TypeError, ValueError):
                    record.color_message = None
            record.msg, record.args = redact(record.getMessage()), None
        if record.exc_info:
            record.exc_text = redact(logging.Formatter().formatException(record.exc_info))
        elif record.exc_text:
            record.exc_text = redact(record.exc_text)
        if record.stack_info:
            record.stack_info = redact(record.stack_info)
        record._dyad_redacted = True
        return True


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever `sys.stderr` is when a line is written (a test's capture, a redirected stream)."""

    @property
    def stream(self):  # type: ignore[override]
        return sys.stderr

    @stream.setter
    def stream(self, _value) -> None:
        pass


def install_log_redaction(level: int = logging.INFO) -> None:
    """Redact every line of uvicorn's loggers (after uvicorn.Config, which configures them) and of the
    studio's own; idempotent."""
    for name in UVICORN_LOGGERS:
        logger = logging.getLogger(name)
        for handler in logger.handlers:
            if not any(isinstance(f, RedactSecrets) for f in handler.filters):
                handler.addFilter(RedactSecrets())
        if not any(isinstance(f, RedactSecrets) for f in logger.filters):
            logger.addFilter(RedactSecrets())  # records logged here, whichever handler takes them later
    for name in APP_LOGGERS:
        logger = logging.getLogger(name)
        if not any(getattr(h, "_dyad_studio", False) for h in logger.handlers):
            handler = _StderrHandler()
            handler.setFormatter(logging.Formatter(LOG_FORMAT))
            handler.addFilter(RedactSecrets())
            handler._dyad_studio = True  # type: ignore[attr-defined]
            logger.addHandler(handler)  # first of a record's handlers: those above it get it redacted
        if logger.level == logging.NOTSET:
            logger.setLevel(level)


def without_paths(text: str, *roots: str | os.PathLike | None) -> str:
    """`text` with every absolute path under one of `roots` given relative to it (the root itself: `.`)."""
    for root in sorted({str(Path(r).resolve()) for r in roots if r is not None}, key=len, reverse=True):
        text = re.sub(re.escape(root) + r"(/[^\s'\"]*)?", lambda m: (m.group(1) or "/.")[1:], text)
    return text
