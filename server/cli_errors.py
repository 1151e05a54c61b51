"""The `dyad` command line's one error path: a known error becomes `dyad <cmd>: <message>` on stderr, exit 2.

`CliError` is what the command line itself raises (a port in use, an argument out of range). The other
known errors are the packages' own bases (`SimError`, `StudiesError`, `RecordingError`, `ServerError`),
a pydantic `ValidationError` of the server's `Settings` (a `--port` or `DYAD_*` variable out of range) and
`OSError` (a folder that cannot be written). `message(exc)` is the one line for them, or None for any
other exception: a bug, left to its traceback. The packages are imported only once something failed, so
`dyad --help` stays instant.
"""

from __future__ import annotations

import sys
from typing import Any

EXIT_USAGE = 2  # as argparse exits on a bad argument

# The command-line option of a Settings field, besides its DYAD_<FIELD> environment variable.
SETTINGS_OPTIONS = {"host": "--host", "port": "--port", "data_dir": "--data"}
_KINDS = {int: "an integer", float: "a number", bool: "true or false", str: "text"}


class CliError(Exception):
    """An argument or a situation that a `dyad` command cannot run with; the message says what would be valid."""


def message(exc: BaseException) -> str | None:
    """The one-line message for a known error, else None."""
    from server.errors import ServerError
    from sim.errors import SimError
    from studies.errors import StudiesError
    from studies.recording.errors import RecordingError

    if isinstance(exc, CliError | SimError | StudiesError | RecordingError | ServerError):
        text = str(exc) or type(exc).__name__
    elif _is_validation_error(exc):
        text = settings_message(exc) if exc.title == "Settings" else _validation_message(exc)
    elif isinstance(exc, OSError):
        text = f"{exc.strerror or exc}: {exc.filename}" if exc.filename else str(exc)
    else:
        return None
    return one_line(text)


def one_line(text: str) -> str:
    return " ".join(text.split())


def report(command: str, exc: BaseException) -> int:
    """Print `dyad <command>: <message>` on stderr; the exit status (2)."""
    print(f"dyad {command}: {message(exc) or one_line(str(exc))}", file=sys.stderr)
    return EXIT_USAGE


def settings_message(exc: Any) -> str:
    """`--port or DYAD_PORT must be an integer 0..65535, not 99999` for each invalid field of `Settings`."""
    from server.settings import Settings

    parts = []
    for err in exc.errors():
        name = str(err["loc"][0]) if err.get("loc") else ""
        field = Settings.model_fields.get(name)
        if field is None:
            parts.append(f"{name}: {err['msg']}")
            continue
        where = " or ".join(o for o in (SETTINGS_OPTIONS.get(name), f"DYAD_{name.upper()}") if o)
        parts.append(f"{where} must be {_valid(field, err['msg'])}, not {err.get('input')!r}")
    return "; ".join(parts)


def _valid(field: Any, fallback: str) -> str:
    kind = _KINDS.get(field.annotation)
    if kind is None:
        return fallback[0].lower() + fallback[1:] if fallback else "valid"
    bounds = {}
    for m in field.metadata:
        for key in ("ge", "gt", "le", "lt"):
            if getattr(m, key, None) is not None:
                bounds[key] = getattr(m, key)
    if "ge" in bounds and "le" in bounds:
        return f"{kind} {bounds['ge']}..{bounds['le']}"
    signs = {"ge": ">=", "gt": ">", "le": "<=", "lt": "<"}
    return f"{kind} " + " and ".join(f"{signs[k]} {v}" for k, v in bounds.items()) if bounds else kind


def _is_validation_error(exc: BaseException) -> bool:
    pydantic = sys.modules.get("pydantic")  # not imported: the error cannot be one of its
    return pydantic is not None and isinstance(exc, pydantic.ValidationError)


def _validation_message(exc: Any) -> str:
    return "; ".join(f"{'.'.join(str(p) for p in e.get('loc', ()))}: {e['msg']}" for e in exc.errors())
