"""A study participant's rows from the slot they are given to their completion code, their resumption or
their erasure: the study's decisions on the study path, without its transport (tokens, cookies, live
sessions: server/study_participants.py holds those and calls these).

- `choose`: settle who has finished, then choose a slot for a new participant; holds reclaimed from
  participants long gone are marked abandoned and logged.
- `settle`: the completion code is issued once the participant's latest session is `completed` and its
  MCAP file is closed (its footer magic there) and fsynced to the disk.
- `start_point`: a returning participant resumes from their last checkpoint (an episode a stop cut short
  runs again).
- `erase`: withdrawal deletes every row of the participant (cascading to their platform ids, consent,
  enrollment, sessions, episodes, assignments) with SQLite's secure_delete on and then a WAL checkpoint
  that truncates the WAL, so no page of dyad.db or dyad.db-wal keeps their bytes; their MCAP files and
  checkpoints; and the study's built reports (which have their episodes in them; rebuilt on demand).
"""

from __future__ import annotations

import datetime as dt
import os
import secrets
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from studies.enrollment.assignment import SlotUse, choose_slot
from studies.recording.salvage import MCAP_MAGIC


@dataclass(frozen=True)
class Erased:
    """What a withdrawal deleted: the participant's code, their sessions and the files removed; whether the
    database's WAL was emptied (False only if another reader kept it busy: it is then emptied at the next
    erasure or when the studio closes the database)."""

    code: str
    sessions: int
    files: int
    wal_cleared: bool = True


def recording_closed(path: str | Path | None) -> bool:
    """The MCAP file exists and ends with the magic its writer puts there when it closes it."""
    if not path or not Path(path).is_file():
        return False
    with open(path, "rb") as f:
        f.seek(0, 2)
        if f.tell() < 2 * len(MCAP_MAGIC):
            return False
        f.seek(-len(MCAP_MAGIC), 2)
        return f.read() == MCAP_MAGIC


def fsync_file(path: str | Path) -> None:
    """Push a closed file (and its directory entry) to the disk before anyone is told it is saved."""
    for target in (path, Path(path).parent):
        fd = os.open(target, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def sessions_of(db, e) -> list:
    """The session rows of an enrollment's participant, oldest first."""
    return [r for r in db.list_sessions(e.study_id) if r.participant_id == e.participant_id]


def latest_session(db, e, status: str):
    rows = [r for r in sessions_of(db, e) if r.status == status]
    return rows[-1] if rows else None


def settle(db, e, now: dt.datetime) -> tuple[Any, bool]:
    """(the enrollment, whether its completion code was issued just now). The caller serialises calls:
    two at once must not issue two codes."""
    row = latest_session(db, e, "completed")
    if row is None or not recording_closed(row.mcap_path):
        return e, False
    e = db.get_enrollment(e.id)
    if e.state == "completed":
        return e, False
    fsync_file(row.mcap_path)  # the rows are committed (synchronous=FULL); the recording too
    code = secrets.token_hex(4).upper()
    e = db.update_enrollment(e.id, durable=True, state="completed", completion_code=code, completed_at=now)
    db.set_participant_status(e.participant_id, "completed")
    return e, True


def choose(
    db,
    study_id: int,
    schedules: Sequence,
    now: dt.datetime,
    slot_timeout_s: float,
    sequential: bool,
    present: Callable[[int], bool],
    settle_running: Callable[[Any], Any],
):
    """Settle the running enrollments (`settle_running`), then choose a slot (studies.enrollment.assignment);
    the holds it reclaims are marked abandoned and logged. `present(enrollment_id)`: their viewer is open."""
    rows = [settle_running(e) if e.state == "running" else e for e in db.enrollments_of(study_id)]
    uses = [SlotUse(e.id, e.slot, e.state, e.last_seen_at, present(e.id)) for e in rows]
    decision = choose_slot(schedules, uses, now, slot_timeout_s, sequential)
    for e in rows:
        if e.id in decision.reclaimed:
            db.update_enrollment(e.id, state="abandoned")
            db.log_assignment(study_id, {"kind": "reclaim", "slot": e.slot, "enrollment": e.id}, e.participant_id)
    return decision


def start_point(records, study_name: str, e) -> dict[str, Any]:
    """Resume from this participant's last checkpoint; else start their slot (`StudyRecords.make_learner`
    carries the learner over from the previous slot's participants where the protocol says so)."""
    from studies.run.checkpoint import Checkpoint

    db = records.db
    person = db.get_participant(e.participant_id)
    for row in sorted(sessions_of(db, e), key=lambda r: r.id, reverse=True):
        path = records.checkpoint_path(study_name, person.code, row.id)
        if not path.exists():
            continue
        cursor = Checkpoint.load(path).cursor
        episodes = db.episodes_of(row.id)
        if episodes and episodes[-1].outcome == "stopped" and episodes[-1].index == cursor - 1:
            cursor -= 1  # the episode a stop cut short runs again
        return {"start_from": path, "resume_at": cursor}
    return {}


def erase(records, study_name: str, participant_id: int) -> Erased:
    """Delete every row and file of the participant (their live sessions must be stopped first)."""
    db = records.db
    person = db.get_participant(participant_id)
    sessions = [r for r in db.list_sessions(person.study_id) if r.participant_id == participant_id]
    files = [records.checkpoint_path(study_name, person.code, r.id) for r in sessions]
    files += [f.with_suffix(".tmp") for f in files]
    files += [Path(p) for p in db.delete_participant(person.id)]
    files += [Path(r.mcap_path) for r in sessions if r.mcap_path]
    removed = 0
    for f in dict.fromkeys(files):
        if f.exists():
            f.unlink()
            removed += 1
    wal_cleared = db.checkpoint()  # the deleted rows' pages out of the WAL (secure_delete zeroed them)
    reports = records.data_dir / "reports"
    study = db.get_study(person.study_id)
    built = (f"study{study.id}", f"study{study.id}-with-pilots", study.name)  # the dashboard's, `dyad report`'s
    for report in (reports / name for name in built):
        if report.is_dir():  # a built report has their episodes in it: it goes too (it can be rebuilt)
            shutil.rmtree(report)
    return Erased(person.code, len(sessions), removed, wal_cleared)
