"""What a report reads back: one study's rows from its database and its sessions' MCAP recordings.

A source is either a run folder of `dyad run` (`dyad.db`, the MCAP files, `summary.json`) or a studio
data folder of `dyad serve` (`dyad.db`, `recordings/`); both keep the database at `<source>/dyad.db`.
Nothing here holds on to a learner or a world: every number comes from the files.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from studies.errors import StudiesError
from studies.recording import channels as ch
from studies.recording.errors import RecordingError
from studies.recording.reader import SessionReader
from studies.storage.database import Database, open_database
from studies.storage.models import PILOT, Episode, Participant, Study, StudySession


class ReportError(StudiesError):
    """A report cannot be built: no database there, an unknown study, a study with no episodes."""


@dataclass
class SessionData:
    """One session: its rows and what its recording says (empty when the file is missing or unfinished)."""

    session: StudySession
    participant: Participant
    episodes: list[Episode]
    mcap: Path | None
    recording_note: str = ""  # why the recording could not be read, if it could not
    metadata: dict[str, Any] = field(default_factory=dict)
    topics: dict[str, int] = field(default_factory=dict)
    decisions: list[tuple[float, dict[str, Any]]] = field(default_factory=list)  # (t, details)
    input_times: list[float] = field(default_factory=list)
    events: list[tuple[float, dict[str, Any]]] = field(default_factory=list)  # /study/events
    tool_path: dict[str, list] = field(default_factory=dict)  # frame -> [(t, [x, y, z])] of recruitments

    @property
    def recorded(self) -> bool:
        return not self.recording_note


@dataclass
class StudyData:
    source: Path
    study: Study
    sessions: list[SessionData]
    summary: dict[str, Any] | None  # summary.json of a run folder, if it is this study's
    pilots_left_out: int = 0  # the experimenter's own sessions, not in `sessions` (include_pilots to have them)
    answers: list = field(default_factory=list)  # (participant, questionnaire answers row) pairs, answers.csv
    telemetry: dict = field(default_factory=dict)  # participant code -> their TelemetryReport rows (data quality)

    @property
    def learner(self) -> str:
        kinds = {s.metadata.get("learner") for s in self.sessions if s.metadata.get("learner")}
        return kinds.pop() if len(kinds) == 1 else ""

    @property
    def topics(self) -> set[str]:
        return {t for s in self.sessions for t in s.topics}


def list_studies(db: Database) -> list[Study]:
    with Session(db.engine, expire_on_commit=False) as s:
        return list(s.scalars(select(Study).order_by(Study.id)))


def choose_study(studies: list[Study], study: str | int | None, where: Path) -> Study:
    """By id or name; without one, the only study or else the latest (the last `dyad run` there)."""
    if not studies:
        raise ReportError(f"{where}: the database holds no study")
    if study is None:
        return studies[-1]
    for row in studies:
        if str(row.id) == str(study) or row.name == str(study):
            return row
    valid = ", ".join(f"{r.id} ({r.name})" for r in studies)
    raise ReportError(f"{where}: no study {str(study)!r}; studies: {valid}")


def database_path(source: Path) -> Path:
    db = source / "dyad.db"
    if not db.is_file():
        raise ReportError(f"{source}: no dyad.db there; give a `dyad run --out` folder or a `dyad serve --data` folder")
    return db


def _find_mcap(source: Path, recorded: str | None) -> Path | None:
    """The recording where the database says, else by its name in the source (a folder moved elsewhere)."""
    if not recorded:
        return None
    path = Path(recorded)
    if not path.is_absolute():
        path = source / path
    for candidate in (path, source / path.name, source / "recordings" / path.name):
        if candidate.is_file():
            return candidate
    return None


RECRUITED = "state_recruited"


def _read_recording(data: SessionData) -> None:
    if data.mcap is None:
        data.recording_note = "no recording"
        return
    try:
        reader = SessionReader(data.mcap)
    except RecordingError as exc:
        live = data.session.status in ("created", "running", "paused")
        data.recording_note = "recording still being written" if live else f"recording not readable: {exc}"
        return
    with reader:
        data.metadata = reader.metadata()
        data.topics = reader.topics()
        topics = [ch.TOPIC_LEARNER_DECISIONS, ch.TOPIC_HUMAN_INPUTS, ch.TOPIC_STUDY_EVENTS]
        recruit_times = []
        for msg in reader.messages(topics):
            if msg.topic == ch.TOPIC_LEARNER_DECISIONS:
                details = msg.data.get("details") or {}
                data.decisions.append((msg.t, details))
                if any(e.get("event") == RECRUITED for e in details.get("events", [])):
                    recruit_times.append(msg.t)
            elif msg.topic == ch.TOPIC_HUMAN_INPUTS:
                data.input_times.append(msg.t)
            else:
                data.events.append((msg.t, msg.data))
        if recruit_times and ch.TOPIC_TF in data.topics:
            for t in recruit_times:  # where the robot's links were when each state was recruited
                for frame, (pos, _quat) in reader.poses_at(t).items():
                    data.tool_path.setdefault(frame, []).append((t, pos.tolist()))


def load_study(source: str | Path, study: str | int | None = None, include_pilots: bool = False) -> StudyData:
    """Read one study of a run folder or a studio data folder back from its database and recordings; the
    experimenter's own sessions (participants of role `pilot`) only with `include_pilots`."""
    source = Path(source)
    if not source.is_dir():
        raise ReportError(f"{source}: not a folder")
    db = open_database(f"sqlite:///{database_path(source).resolve()}")
    try:
        studies = list_studies(db)
        row = choose_study(studies, study, source)
        participants = {p.id: p for p in db.list_participants(row.id)}
        sessions, pilots = [], 0
        for srow in db.list_sessions(row.id):
            if participants[srow.participant_id].role == PILOT and not include_pilots:
                pilots += 1
                continue
            data = SessionData(
                srow, participants[srow.participant_id], db.episodes_of(srow.id), _find_mcap(source, srow.mcap_path)
            )
            if srow.mcap_path and data.mcap is None:
                data.recording_note = "recording missing"
            else:
                _read_recording(data)
            sessions.append(data)
        answers = db.study_answers(row.id)
        telemetry = {participants[pid].code: rows for pid, rows in db.telemetry_of_study(row.id).items()
                     if include_pilots or participants[pid].role != PILOT}  # fmt: skip
    finally:
        db.close()
    latest = row.id == max(r.id for r in studies)
    summary = _summary_of(source, row) if latest else None
    return StudyData(source, row, sessions, summary, pilots, answers, telemetry)


def _summary_of(source: Path, study: Study) -> dict[str, Any] | None:
    """The folder's summary.json if it is this study's: it describes the last `dyad run` there."""
    path = source / "summary.json"
    if not path.is_file():
        return None
    try:
        summary = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    same = summary.get("protocol_hash") == study.protocol_hash and study.name.startswith(
        f"{summary.get('protocol')}-seed{summary.get('seed')}-"
    )
    return summary if same else None
