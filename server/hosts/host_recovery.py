"""After a host dies: its one session's torn recording salvaged and its row marked `recovered`.

The same as a studio's start does for every interrupted session (`studies.run.recovery`), for the one
session of the dead host only: the other hosts' sessions are running and must be left alone.
"""

from __future__ import annotations

import logging
from pathlib import Path

from studies.recording.salvage import salvage
from studies.run.recovery import INTERRUPTED, RecoveredSession

log = logging.getLogger(__name__)


def recover_session(records, session_id: int) -> RecoveredSession | None:
    """Salvage session `session_id` of `records` if a dead host left it running or paused; None if it
    had ended (its row final) or is unknown."""
    db = records.db
    row = db.get_session(session_id)
    if row is None or row.status not in INTERRUPTED:
        return None
    path = Path(row.mcap_path) if row.mcap_path else None
    messages = salvage(path).messages_recovered if path is not None and path.exists() else 0
    db.update_session_status(row.id, "recovered")
    log.warning("recovered the session of a dead host %s: %d messages in %s", row.id, messages, path)
    return RecoveredSession(row.id, path, messages)
