"""Errors raised by session recording, reading and salvage."""

from __future__ import annotations


class RecordingError(Exception):
    """A recording could not be written, read or salvaged as asked (bad topic, bad time, bad file).

    Subclasses Exception for now; it will move under the studies package's base exception.
    """
