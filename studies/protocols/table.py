"""`Table`: one TOML table of a protocol file under validation. It knows its key path, rejects keys it was
not told of, and reads typed values; every error is a `ProtocolError` naming the file, the key, the
problem and what is allowed."""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any, NoReturn

from studies.errors import ProtocolError

REQUIRED: Any = object()
_TYPE_NAMES = {bool: "boolean", int: "integer", float: "float", str: "string", dict: "table", list: "array"}
_FREE_ALLOWED = "strings, numbers, booleans, arrays and tables (no dates or times)"


def _type_name(value: Any) -> str:
    return _TYPE_NAMES.get(type(value), "date/time" if isinstance(value, dt.date | dt.time) else "value")


class Table:
    """One TOML table under validation: knows its key path, rejects unknown keys, reads typed values."""

    def __init__(self, file: str | Path, path: str, value: Any, keys: Iterable[str]) -> None:
        self.file, self.path, self.keys = file, path, tuple(keys)
        if not isinstance(value, dict):
            self.fail("", f"expected a table, got {_type_name(value)}", "a table")
        self.data: dict[str, Any] = value
        for key in value:
            if key not in self.keys:
                self.fail(key, "unknown key", sorted(self.keys))

    def key(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path and key else (self.path or key or "<root>")

    def fail(self, key: str, problem: str, allowed: str | Iterable[str]) -> NoReturn:
        raise ProtocolError(self.file, self.key(key), problem, allowed)

    def _get(self, key: str, types: tuple[type, ...], allowed: str, default: Any) -> Any:
        if key not in self.data:
            if default is REQUIRED:
                self.fail(key, "missing required key", allowed)
            return default
        value = self.data[key]
        if isinstance(value, bool) and bool not in types or not isinstance(value, types):
            self.fail(key, f"expected {allowed}, got {_type_name(value)} {value!r}", allowed)
        return value

    def string(self, key: str, default: Any = REQUIRED, choices: Iterable[str] | None = None) -> str:
        value = self._get(key, (str,), "a string", default)
        if choices is not None and value not in choices:
            self.fail(key, f"unknown value {value!r}", list(choices))
        return value

    def name(self, key: str) -> str:
        value = self.string(key)
        if not value.strip():
            self.fail(key, "must not be empty", "a non-empty string")
        return value

    def integer(self, key: str, minimum: int, default: Any = REQUIRED) -> int:
        value = self._get(key, (int,), f"an integer >= {minimum}", default)
        if value < minimum:
            self.fail(key, f"must be >= {minimum}, got {value}", f"an integer >= {minimum}")
        return value

    def number(self, key: str, default: Any = REQUIRED, positive: bool = False) -> float:
        allowed = "a finite number > 0" if positive else "a finite number"
        value = float(self._get(key, (int, float), allowed, default))
        if not math.isfinite(value) or (positive and value <= 0):
            self.fail(key, f"got {value}, expected {allowed}", allowed)
        return value

    def boolean(self, key: str, default: Any = REQUIRED) -> bool:
        return self._get(key, (bool,), "true or false", default)

    def table(self, key: str, keys: Iterable[str], default: Any = REQUIRED) -> Table:
        return Table(self.file, self.key(key), self._get(key, (dict,), "a table", default), keys)

    def tables(self, key: str, keys: Iterable[str], default: Any = REQUIRED) -> list[Table]:
        """An array of tables; a single table is accepted as an array of one."""
        value = self._get(key, (list, dict), "an array of tables", default)
        if isinstance(value, dict):
            return [Table(self.file, self.key(key), value, keys)]
        return [Table(self.file, f"{self.key(key)}[{i}]", v, keys) for i, v in enumerate(value)]

    def free(self, key: str) -> dict[str, Any]:
        value = self._get(key, (dict,), "a table", {})
        _check_free(self, key, value)
        return value


def _check_free(table: Table, key: str, value: Any) -> None:
    if isinstance(value, dt.date | dt.time):
        table.fail(key, "dates and times are not allowed here", _FREE_ALLOWED)
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for k, v in items:
        _check_free(table, f"{key}.{k}" if isinstance(k, str) else f"{key}[{k}]", v)


def unique_strings(t: Table, key: str, values: list[Any]) -> tuple[str, ...]:
    """`values`, non-empty strings with no two the same (a protocol's names, groups, codes)."""
    for i, v in enumerate(values):
        if not isinstance(v, str) or not v.strip():
            t.fail(f"{key}[{i}]", f"expected a non-empty string, got {v!r}", "non-empty strings")
    if len(set(values)) != len(values):
        t.fail(key, f"duplicate entries in {values}", "unique names")
    return tuple(values)
