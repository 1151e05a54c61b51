"""The export package's one exception: a SOURCE, format or output folder that `dyad export` cannot use."""

from __future__ import annotations

from studies.errors import StudiesError


class ExportError(StudiesError):
    """An export cannot run; the message names what would be valid (formats, studies, a folder to give)."""
