"""Recovery after a crash: sessions a dead process left running or paused are salvaged and marked recovered.

`dyad run` recovers its output folder's database when it starts, the studio its own database when it
opens it; both call `recover_interrupted`. A salvaged recording is repaired up to its last flush
(`studies.recording.salvage`); the session row becomes `recovered`, a final status.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from studies.recording.salvage import salvage

INTERRUPTED = ("running", "paused")  # statuses only a live process holds


@dataclass(frozen=True)
class RecoveredSession:
    session_id: int
    mcap: Path | None  # its recording, None when it had none
    messages: int  # messages the salvaged recording holds (0 when there was no file)


def recover_interrupted(db, recordings: Path | None = None) -> list[RecoveredSession]:
    """Salvage the recordings of the sessions left running or paused in `db` and mark them recovered.

    With `recordings`, only the sessions whose recording lies in that folder (a studio's own: a
    database may hold sessions recorded elsewhere); without, every such session."""
    mine = recordings.resolve() if recordings is not None else None
    recovered = []
    for status in INTERRUPTED:
        for row in db.sessions_with_status(status):
            path = Path(row.mcap_path) if row.mcap_path else None
            if mine is not None and (path is None or path.parent != mine):
                continue
            messages = salvage(path).messages_recovered if path is not None and path.exists() else 0
            db.update_session_status(row.id, "recovered")
            recovered.append(RecoveredSession(row.id, path, messages))
    return recovered
