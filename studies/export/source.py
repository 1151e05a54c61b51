"""What an export reads: SOURCE resolved to sessions, each with its database rows and its MCAP recording.

SOURCE is a run folder of `dyad run` or a data folder of `dyad serve` (both keep `dyad.db` there), a
sweep (a folder of such folders, read in name order), or a study of `./data/dyad.db` by id or name. Only
rows are held here; the recordings are streamed by the writers.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from studies.export.errors import ExportError
from studies.storage.database import open_database
from studies.storage.models import Episode, Participant, Study, StudySession

DATABASE = "dyad.db"
STUDIO_DATA = Path("data")  # where `dyad serve` keeps its data by default: a study is looked up there
FINISHED = ("completed", "aborted", "recovered")  # a running session's recording has no index yet


@dataclass(frozen=True)
class SessionSource:
    """One recorded session: whose it is, its episodes on the session's timeline, its recording."""

    study: Study
    participant: Participant
    session: StudySession
    episodes: tuple[Episode, ...]
    mcap: Path

    @property
    def key(self) -> str:
        """The session's key in every export: `<study id>-<session id>`, unique within a sweep's folder."""
        return f"{self.study.id}-{self.session.id}"


@dataclass(frozen=True)
class ExportSource:
    """Every session an export covers, in study then session order, and the protocol they ran."""

    where: Path
    sessions: tuple[SessionSource, ...]

    @property
    def protocol_name(self) -> str:
        return _one({s.study.protocol_name for s in self.sessions}, "protocol")

    @property
    def protocol_hash(self) -> str:
        return _one({s.study.protocol_hash for s in self.sessions}, "protocol hash")


def _one(values: set[str], what: str) -> str:
    # A dataset is one protocol: mixing two would mix tasks, features and meanings.
    if len(values) != 1:
        raise ExportError(
            f"the sessions ran {len(values)} different {what}s: {sorted(values)}; export one (a folder or --study)"
        )
    return values.pop()


def resolve_source(source: str | Path, study: str | None = None) -> ExportSource:
    """SOURCE as sessions. Raises ExportError naming what a SOURCE can be, or the studies there are."""
    path = Path(source)
    if path.is_dir() and (path / DATABASE).is_file():
        folders = [path]
    elif path.is_dir():
        folders = sorted(p for p in path.iterdir() if (p / DATABASE).is_file())
        if not folders:
            raise ExportError(
                f"{source}: no {DATABASE} there nor in its subfolders; give a `dyad run --out` folder, a "
                f"`dyad serve --data` folder, a folder of such folders (a sweep) or a study of ./{STUDIO_DATA}"
            )
    else:
        if not (STUDIO_DATA / DATABASE).is_file():
            raise ExportError(f"{source} is not a folder, and there is no ./{STUDIO_DATA}/{DATABASE} to find it in")
        folders, study = [STUDIO_DATA], study or str(source)
    sessions: list[SessionSource] = []
    for folder in folders:
        sessions.extend(_sessions_of(folder, study if len(folders) == 1 else None))
    if not sessions:
        raise ExportError(f"{source}: no finished session with a recording to export")
    return ExportSource(path, tuple(sessions))


def _sessions_of(folder: Path, study: str | None) -> list[SessionSource]:
    db = open_database(f"sqlite:///{(folder / DATABASE).resolve()}")
    try:
        with Session(db.engine) as s:
            studies = list(s.scalars(select(Study).order_by(Study.id)))
        if study is not None:
            chosen = [s for s in studies if str(s.id) == study or s.name == study]
            if not chosen:
                valid = ", ".join(f"{s.id} ({s.name})" for s in studies) or "none"
                raise ExportError(f"{folder}: no study {study!r}; studies: {valid}")
            studies = chosen
        out = []
        for row in studies:
            people = {p.id: p for p in db.list_participants(row.id)}
            for srow in db.list_sessions(row.id):
                mcap = _recording(folder, srow.mcap_path)
                episodes = tuple(db.episodes_of(srow.id))
                if mcap is not None and episodes and srow.status in FINISHED:
                    out.append(SessionSource(row, people[srow.participant_id], srow, episodes, mcap))
        return out
    finally:
        db.close()


def _recording(folder: Path, recorded: str | None) -> Path | None:
    """The recording where the database says, else by its name in the folder (a folder moved elsewhere)."""
    if not recorded:
        return None
    path = Path(recorded)
    here = path if path.is_absolute() else folder / path
    for candidate in (here, folder / path.name, folder / "recordings" / path.name):
        if candidate.is_file():
            return candidate
    return None
