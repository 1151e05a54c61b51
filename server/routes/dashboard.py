"""The experimenter's dashboard: its page (`/dashboard`) and the JSON it polls under /api/studies (docs/studies.md).

Every /api route here needs the experimenter's token, as the sessions API does; the page itself holds
no data and asks for the token. Studies are the database's study rows (a protocol at a seed and hash);
live sessions, and starting, pausing and stopping them, are the sessions API's (`/api/sessions`).
"""

from __future__ import annotations

import dataclasses
import io
import shutil
import tempfile
import zipfile
from enum import Enum
from pathlib import Path as FilePath
from typing import Annotated, Any

from fastapi import APIRouter, Path, Query, Request
from fastapi.responses import FileResponse, HTMLResponse, Response
from sqlalchemy import select
from sqlalchemy.orm import Session as OrmSession
from starlette.background import BackgroundTask

from server.deps import Experimenter
from server.study_participants import StudyPathError
from studies.enrollment.lifecycle import recording_closed
from studies.export import FORMATS, ExportError, export
from studies.storage.models import PILOT, Study
from web.pages import asset, render

router = APIRouter(tags=["dashboard"])
StudyId = Annotated[int, Path(ge=1, le=2**31 - 1, description="the study's database id")]
RowId = Annotated[int, Path(ge=1, le=2**31 - 1)]
FINAL = ("completed", "aborted", "recovered")
ExportFormat = Enum("ExportFormat", {name: name for name in FORMATS}, type=str)  # `dyad export --format`


def _records(request: Request):
    records = request.app.state.registry.records
    if records is None:
        raise StudyPathError(503, "this studio has no data folder for studies")
    return records


def _study(request: Request, study_id: int) -> Study:
    db = _records(request).db
    with OrmSession(db.engine) as s:
        row = s.get(Study, study_id)
    if row is None:
        raise StudyPathError(404, f"no study {study_id}; GET /api/studies lists them")
    return row


@router.get("/dashboard", response_class=HTMLResponse, include_in_schema=False)
def dashboard_page() -> HTMLResponse:
    return HTMLResponse(render("dashboard.html"), headers={"Cache-Control": "no-store", "X-Frame-Options": "DENY"})


@router.get("/static/study/{name}", include_in_schema=False)
def static_file(name: str) -> Response:
    found = asset(name)
    if found is None:
        raise StudyPathError(404, f"no file {name!r}")
    return Response(found[0], media_type=found[1], headers={"Cache-Control": "max-age=300"})


@router.get("/api/studies")
def list_studies(request: Request, who: Experimenter) -> list[dict[str, Any]]:
    """Every study in the database: its protocol, counts, and its participant link if it is open here."""
    db = _records(request).db
    registry, settings = request.app.state.registry, request.app.state.settings
    with OrmSession(db.engine) as s:
        rows = list(s.scalars(select(Study).order_by(Study.id)))
    offered = _current_hashes(registry.protocols())
    out = []
    for st in rows:
        everyone = db.list_participants(st.id)
        people = [p for p in everyone if p.role != PILOT]  # the experimenter's own sessions are counted apart
        sessions = db.list_sessions(st.id)
        listed = settings.open_studies is None or st.protocol_name in settings.open_studies
        open_ = offered.get(st.protocol_name) == st.protocol_hash and listed  # the link leads to this study
        out.append(
            {
                "id": st.id, "name": st.name, "protocol": st.protocol_name, "protocol_version": st.protocol_version,
                "protocol_hash": st.protocol_hash, "created_at": st.created_at.isoformat(),
                "participants": _count(p.status for p in people), "pilots": len(everyone) - len(people),
                "sessions": _count(r.status for r in sessions),
                "join_path": f"/study/{st.protocol_name}/join" if open_ else None,
            }
        )  # fmt: skip
    return out


def _current_hashes(files: dict[str, FilePath]) -> dict[str, str]:
    """Protocol name -> the hash of its file now (a changed file is a new study; an invalid one is left out)."""
    from studies.errors import ProtocolError
    from studies.protocols.protocol import load_protocol

    out = {}
    for name, path in files.items():
        try:
            out[name] = load_protocol(path).hash
        except ProtocolError:
            continue
    return out


def _count(values) -> dict[str, int]:
    out: dict[str, int] = {}
    for v in values:
        out[v] = out.get(v, 0) + 1
    return out


@router.get("/api/studies/{study_id}/participants")
def participants(request: Request, who: Experimenter, study_id: StudyId) -> list[dict[str, Any]]:
    db = _records(request).db
    _study(request, study_id)
    enrollments = {e.participant_id: e for e in db.enrollments_of(study_id)}
    pilots = {a.participant_id: a.decision.get("slot") for a in db.assignments_of(study_id)
              if a.decision.get("kind") == "pilot"}  # fmt: skip
    sessions = db.list_sessions(study_id)
    out = []
    for p in db.list_participants(study_id):
        e = enrollments.get(p.id)
        consents = db.consents_of(p.id)
        out.append(
            {
                "id": p.id, "code": p.code, "role": p.role, "group": p.group, "status": p.status,
                "pilot": p.role == PILOT, "pilot_slot": pilots.get(p.id),  # an experimenter's own session
                "prolific_pid": p.prolific_pid, "study_id_ext": p.study_id_ext, "session_id_ext": p.session_id_ext,
                "consent_version": consents[-1].consent_version if consents else None,
                "consented_at": consents[-1].accepted_at.isoformat() if consents else None,
                "slot": e.slot if e else None, "enrollment": e.state if e else None,
                "last_seen_at": e.last_seen_at.isoformat() if e else None,
                "sessions": [
                    {"id": r.id, "status": r.status, "recording": recording_closed(r.mcap_path)}
                    for r in sessions if r.participant_id == p.id
                ],
            }
        )  # fmt: skip
    return out


@router.get("/api/studies/{study_id}/curves")
def curves(request: Request, who: Experimenter, study_id: StudyId) -> list[dict[str, Any]]:
    """Reward per episode of every session of the study, in schedule order: the dashboard's learning curves."""
    db = _records(request).db
    _study(request, study_id)
    codes = {p.id: p.code for p in db.list_participants(study_id)}
    out = []
    for r in db.list_sessions(study_id):
        episodes = db.episodes_of(r.id)
        out.append(
            {
                "session": r.id, "participant": codes.get(r.participant_id), "status": r.status,
                "episodes": [
                    {"index": e.index, "phase": e.phase, "reward": e.reward, "success": e.success, "outcome": e.outcome}
                    for e in episodes
                ],
            }
        )  # fmt: skip
    return out


@router.get("/api/studies/{study_id}/telemetry")
def telemetry(request: Request, who: Experimenter, study_id: StudyId) -> dict[str, Any]:
    """Data quality per participant from their live page (server/routes/telemetry.py): the summary of
    every report of theirs and the flags the studio's thresholds (`DYAD_TELEMETRY_*`) raise."""
    from server.routes.telemetry import thresholds
    from studies.report.telemetry import flags, summarise

    db = _records(request).db
    _study(request, study_id)
    limits = thresholds(request.app.state.settings)
    reports = db.telemetry_of_study(study_id)
    out = []
    for p in db.list_participants(study_id):
        if p.id not in reports:
            continue
        summary = summarise(reports[p.id])
        out.append({"participant_id": p.id, "code": p.code, **summary.to_dict(), "flags": flags(summary, limits)})
    return {"thresholds": dataclasses.asdict(limits), "participants": out}


@router.get("/api/studies/{study_id}/assignments")
def assignments(request: Request, who: Experimenter, study_id: StudyId) -> list[dict[str, Any]]:
    """Every assignment decision of the study, oldest first."""
    _study(request, study_id)
    rows = _records(request).db.assignments_of(study_id)
    return [{"id": a.id, "at": a.at.isoformat(), "participant_id": a.participant_id, **a.decision} for a in rows]


@router.get("/api/studies/{study_id}/sessions/{session_id}/recording", response_class=FileResponse)
def recording(request: Request, who: Experimenter, study_id: StudyId, session_id: RowId):
    """The session's MCAP file, once the session has ended and the file is closed."""
    db = _records(request).db
    _study(request, study_id)
    row = next((r for r in db.list_sessions(study_id) if r.id == session_id), None)
    if row is None:
        raise StudyPathError(404, f"study {study_id} has no session {session_id}")
    if row.status not in FINAL or not recording_closed(row.mcap_path):
        raise StudyPathError(409, f"session {session_id} is {row.status}: its recording is not closed yet")
    path = FilePath(row.mcap_path)
    return FileResponse(path, media_type="application/octet-stream", filename=path.name)


@router.delete("/api/studies/{study_id}/participants/{participant_id}")
def withdraw_participant(request: Request, who: Experimenter, study_id: StudyId, participant_id: RowId):
    """Withdraw a participant for them: every row and file of theirs is deleted."""
    study = _study(request, study_id)
    db = _records(request).db
    if not any(p.id == participant_id for p in db.list_participants(study_id)):
        raise StudyPathError(404, f"study {study_id} has no participant {participant_id}")
    deleted = request.app.state.study_participants.withdraw(study.name, participant_id)
    return {"withdrawn": True, "deleted": deleted}


IncludePilots = Annotated[bool, Query(description="also the experimenter's own (pilot) sessions")]


def _build_report(request: Request, study_id: int, include_pilots: bool = False) -> FilePath:
    try:
        from studies.report.build import build_report
    except ImportError as exc:
        raise StudyPathError(503, f"report not available: this studio has no report builder ({exc})") from exc
    records = _records(request)
    out = records.data_dir / "reports" / (f"study{study_id}" + ("-with-pilots" if include_pilots else ""))
    from server.routes.telemetry import thresholds

    limits = thresholds(request.app.state.settings)  # the flags the dashboard shows, in the report too
    return FilePath(
        build_report(records.data_dir, out, study=study_id, include_pilots=include_pilots, telemetry=limits)
    )


@router.get("/api/studies/{study_id}/report", response_class=FileResponse)
def report(request: Request, who: Experimenter, study_id: StudyId, include_pilots: IncludePilots = False):
    """Build the study's report (`dyad report`) and return its report.html; pilots are left out unless asked."""
    _study(request, study_id)
    return FileResponse(_build_report(request, study_id, include_pilots), media_type="text/html")


@router.get("/api/studies/{study_id}/report.zip")
def report_zip(
    request: Request, who: Experimenter, study_id: StudyId, include_pilots: IncludePilots = False
) -> Response:
    """The whole report folder (report.html, figures, CSV) as one zip file."""
    _study(request, study_id)
    folder = _build_report(request, study_id, include_pilots).parent
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(folder.rglob("*")):
            if f.is_file():
                z.write(f, f.relative_to(folder))
    headers = {"Content-Disposition": f'attachment; filename="study{study_id}_report.zip"'}
    return Response(buf.getvalue(), media_type="application/zip", headers=headers)


@router.get("/api/studies/{study_id}/export/{fmt}", response_class=FileResponse)
def export_zip(request: Request, who: Experimenter, study_id: StudyId, fmt: ExportFormat) -> FileResponse:
    """The study's finished sessions exported as `dyad export --format FMT` does (a LeRobot v3.0 dataset,
    BIDS-style tables or a Parquet table per channel), one zip of the export's folder; 409 while the study
    has no finished session with a recording."""
    _study(request, study_id)
    work = FilePath(tempfile.mkdtemp(prefix=f"dyad-export-{study_id}-"))
    try:
        out = work / fmt.value
        try:
            export(_records(request).data_dir, fmt.value, out, study=str(study_id))
        except ExportError as exc:
            raise StudyPathError(409, f"study {study_id} cannot be exported yet: {exc}") from exc
        archive = work / f"study{study_id}_{fmt.value}.zip"
        with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(out.rglob("*")):
                if f.is_file():
                    z.write(f, f.relative_to(out))
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    return FileResponse(  # streamed from disk; the folder goes once it is sent
        archive, media_type="application/zip", filename=archive.name,
        background=BackgroundTask(shutil.rmtree, work, ignore_errors=True),
    )  # fmt: skip
