"""StudyRecords: where a live study session's data goes: database rows, the MCAP file, checkpoints.

The same wiring as a headless run (`studies.run.runner`), for one real participant at a time: a study row per
protocol (its hash) and seed, a participant row per person, a session row per live session (created →
running ⇄ paused → completed / aborted), an episode row as each episode ends (`studies.run.rows`), the checkpoint
`checkpoints/<study>_<participant>_s<session>.npz` rewritten at every episode end (one per session:
two sessions of one participant may run at once), and the recording
`recordings/<study>_<participant>_s<session>.mcap`, all under the server's data folder.

Rows are joined by id, never by code. A session's participant is the one who joined through the study
link (`StudyPlan.participant_id`), or else the session is the experimenter's own, a *pilot*: a participant
row of its own (role `pilot`, code `P01-pilot1`, its slot in the assignment log), never a slot of the
counterbalancing, never given a completion code, left out of reports unless asked for, and its learner
never handed on to a real participant (nor theirs to it): a learner carries over from the previous slot's
sessions of the same kind, participants' from participants', pilots' from pilots'.

The database opens on first use (a studio that only runs free-play sessions never creates one). When it
opens, recordings of this studio that a crash left `running` or `paused` are salvaged and their sessions
marked `recovered` (`studies.run.recovery`, as `dyad run` does for its own).
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from studies.protocols.protocol import Protocol
from studies.protocols.schedule import ParticipantSchedule, participant_code
from studies.run.checkpoint import Checkpoint
from studies.run.recovery import recover_interrupted
from studies.run.rows import episode_row, study_name
from studies.run.seeding import learner_rng
from studies.run.session import EpisodeResult
from studies.storage.models import PILOT
from studies.storage.private_files import private_dir

log = logging.getLogger(__name__)

FINAL = ("completed", "aborted", "recovered")


@dataclass(frozen=True)
class StudyPlan:
    """What a live study session runs: one participant of a protocol compiled with a seed."""

    protocol: Protocol
    seed: int
    schedule: ParticipantSchedule
    paced: bool = False  # the participant starts each round ("Start the round")
    # A participant who joined through a study link (server/study_participants.py): their own row,
    participant_id: int | None = None
    # the checkpoint their learner starts from (else the previous slot's, as `make_learner` finds it),
    start_from: Path | None = None
    # with start_from, a resume: its world state too, and the schedule's episode to start at,
    resume_at: int | None = None
    # and where the viewer's panel sends them once every episode ran (the completion page), or any time
    # they want to step out or withdraw (the instructions page).
    finish_url: str | None = None
    leave_url: str | None = None

    @property
    def study_name(self) -> str:
        return study_name(self.protocol, self.seed)

    @property
    def pilot(self) -> bool:
        """The experimenter's own session (no participant who joined through a study link): a pilot."""
        return self.participant_id is None


@dataclass
class SessionRecord:
    """The rows of one live session and its files."""

    study_id: int
    participant_id: int
    session_id: int
    mcap_path: Path
    checkpoint_path: Path
    status: str = "created"
    code: str = ""  # the participant row's code (P01, P01.2, P01-pilot1): the files are named by it


class StudyRecords:
    def __init__(self, data_dir: str | Path, database_url: str):
        self.data_dir = Path(data_dir)
        self.database_url = database_url
        self.recordings = self.data_dir / "recordings"
        self.checkpoints = self.data_dir / "checkpoints"
        self._db = None
        self._lock = threading.RLock()

    @property
    def db(self):
        with self._lock:
            if self._db is None:
                from studies.storage.database import open_database

                private_dir(self.data_dir)
                self._db = open_database(self.database_url)
                for r in recover_interrupted(self._db, self.recordings):
                    what = "recovered interrupted live session %s: %d messages in %s"
                    log.warning(what, r.session_id, r.messages, r.mcap)
            return self._db

    def close(self) -> None:
        with self._lock:
            if self._db is not None:
                self._db.close()
                self._db = None

    # -- rows ---------------------------------------------------------------------------------------------
    def open_session(self, plan: StudyPlan) -> SessionRecord:
        """The study row (found or made), the participant's row (theirs, by id; a new pilot row for the
        experimenter's session) and a new session row, status `created`."""
        db, ps = self.db, plan.schedule
        with self._lock:  # two sessions of one study created at once must not make two study rows
            study_id = self.ensure_study(plan)
            if plan.pilot:
                person = db.add_pilot(study_id, ps.index, ps.code, group=ps.group)
            else:
                person = db.get_participant(plan.participant_id)
            row = db.create_session(person.id, plan.seed, plan.protocol.hash)
        private_dir(self.recordings)  # people's data: only the studio's user reads it (0700, files 0600)
        private_dir(self.checkpoints)
        mcap = (self.recordings / f"{plan.study_name}_{person.code}_s{row.id}.mcap").resolve()
        ckpt = self.checkpoint_path(plan.study_name, person.code, row.id)
        return SessionRecord(study_id, person.id, row.id, mcap, ckpt, code=person.code)

    def ensure_study(self, plan: StudyPlan) -> int:
        """The id of the plan's study row, made if missing."""
        with self._lock:
            study_id = self._find_study(plan)
            if study_id is None:
                p = plan.protocol
                study_id = self.db.create_study(plan.study_name, p.name, p.hash, p.version).id
            return study_id

    def checkpoint_path(self, study_name: str, code: str, session_id: int) -> Path:
        return (self.checkpoints / f"{study_name}_{code}_s{session_id}.npz").resolve()

    def mark(self, record: SessionRecord, status: str) -> None:
        """Move the session row on (no-op once final); `running` also stores the MCAP path."""
        if record.status in FINAL or record.status == status:
            return
        mcap = str(record.mcap_path) if status == "running" else None
        self.db.update_session_status(record.session_id, status, mcap_path=mcap)
        record.status = status
        if status == "running":
            self.db.set_participant_status(record.participant_id, "active")
        elif status == "completed":
            self.db.set_participant_status(record.participant_id, "completed")

    def episode_ended(self, record: SessionRecord, result: EpisodeResult, checkpoint: Checkpoint) -> None:
        """The episode's row, as a headless run writes it (numbered by its place in the schedule), and the
        session's checkpoint."""
        self.db.add_episode(record.session_id, **episode_row(result, checkpoint.cursor - 1))
        checkpoint.save(record.checkpoint_path)

    # -- the learner and the recording's metadata ---------------------------------------------------------
    def make_learner(self, plan: StudyPlan) -> tuple[Any, str]:
        """The protocol's learner, and where its state came from.

        A participant whose schedule carries the learner over (`reset_learner` false) starts from the
        checkpoint of the latest session of the slot before theirs (a completed one if there is one), as a
        headless run hands its learner on: a participant's from the previous slot's participants (who
        joined through the study link), a pilot's from the previous slot's pilots, never across the two.
        """
        from studies.run.learners import make_learner

        ps = plan.schedule
        learner = make_learner(plan.protocol, learner_rng(plan.seed, ps.index))
        if plan.start_from is not None:
            learner.load_state_dict(Checkpoint.load(plan.start_from).learner)
            if plan.resume_at is not None:
                return learner, f"resumed at episode {plan.resume_at + 1} from {plan.start_from.name}"
            return learner, f"carried over from {plan.start_from.name}"
        if ps.reset_learner:
            return learner, "new"
        found = self.carried_checkpoint(plan)
        if found is None:
            whose = f"{participant_code(ps.index - 1)}'s {'pilots' if plan.pilot else 'participants'}"
            log.warning("%s: no checkpoint of %s in %s; the learner starts afresh", ps.code, whose, plan.study_name)
            return learner, f"new (no checkpoint of {whose})"
        path, code, session_id, status = found
        learner.load_state_dict(Checkpoint.load(path).learner)
        return learner, f"carried over from {code} (session {session_id}, {status})"

    def carried_checkpoint(self, plan: StudyPlan) -> tuple[Path, str, int, str] | None:
        """The checkpoint a learner carried over to `plan` starts from: of the latest session (completed
        first) of the slot before `plan`'s, among pilots for a pilot and among participants who joined
        through the study link for them. (path, participant code, session id, session status), or None."""
        db = self.db
        study = self._find_study(plan)
        if study is None:
            return None
        previous = plan.schedule.index - 1
        if plan.pilot:
            people = {a.participant_id for a in db.assignments_of(study)
                      if a.decision.get("kind") == "pilot" and a.decision.get("slot") == previous}  # fmt: skip
        else:
            people = {e.participant_id for e in db.enrollments_of(study) if e.slot == previous}
        codes = {p.id: p.code for p in db.list_participants(study) if p.id in people}
        rows = [r for r in db.list_sessions(study) if r.participant_id in codes]
        rows.sort(key=lambda r: (r.status == "completed", r.id), reverse=True)
        for r in rows:
            path = self.checkpoint_path(plan.study_name, codes[r.participant_id], r.id)
            if path.exists():
                return path, codes[r.participant_id], r.id, r.status
        return None

    def _find_study(self, plan: StudyPlan) -> int | None:
        from sqlalchemy import select
        from sqlalchemy.orm import Session as OrmSession

        from studies.storage.models import Study

        query = select(Study.id).where(Study.name == plan.study_name, Study.protocol_hash == plan.protocol.hash)
        with OrmSession(self.db.engine) as s:
            return s.scalars(query.order_by(Study.id).limit(1)).first()

    @staticmethod
    def metadata(plan: StudyPlan, record: SessionRecord, world, live_id: str) -> dict[str, Any]:
        """The recording's metadata, as a headless run writes it (`studies.recording.metadata`), and the
        live session's name; a pilot's role is `pilot`."""
        from studies.recording.metadata import recording_metadata

        return recording_metadata(
            plan.protocol, plan.seed, plan.schedule, study=plan.study_name, session_id=record.session_id,
            model=world.model_hash, role=PILOT if plan.pilot else None, live_session=live_id, mode="live",
        )  # fmt: skip
