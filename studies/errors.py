"""Exceptions of the studies package: one base, one subclass per concern."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path


class StudiesError(Exception):
    """Base of every error raised by `studies/` (protocols, schedules, storage, recording)."""


class ProtocolError(StudiesError):
    """A protocol file is missing, unreadable or invalid.

    The message always names the file, the key path (e.g. `phases[1].episodes`) and what is allowed.
    """

    def __init__(self, file: str | Path, key: str, problem: str, allowed: str | Iterable[str]) -> None:
        self.file = str(file)
        self.key = key
        self.problem = problem
        self.allowed = allowed if isinstance(allowed, str) else ", ".join(str(a) for a in allowed)
        super().__init__(f"{self.file}: {self.key}: {self.problem} (allowed: {self.allowed})")

    def __reduce__(self) -> tuple[type, tuple[str, str, str, str]]:  # picklable despite the custom init
        return (type(self), (self.file, self.key, self.problem, self.allowed))


class StorageError(StudiesError):
    """The study database cannot be opened, has another schema version, or a row is missing."""
