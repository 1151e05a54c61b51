"""StudyParticipants: people who join a study through its link, from consent to the completion code: the
transport side (tokens, their live sessions); the study's decisions are studies.enrollment.lifecycle's.

The path (docs/studies.md): the link shows the protocol's versioned consent text; accepting it assigns a
slot (`studies.enrollment.assignment`, every decision logged), makes the participant's rows (participant with the
Prolific ids, the consent record and the enrollment, both written durably) and hands the browser an
access token (a cookie; only its SHA-256 is stored). Then the instructions, then the live session (a
paced study session of the participant's slot, `StudyLiveSession`), then the completion page, whose
code is issued only once the session's row is `completed`, which the session marks after its MCAP file
is closed, and the file's footer is there and fsynced to the disk.

Coming back: while the live session is open, the same one (a reload of the viewer needs nothing from
here); once it has ended (a restart of the studio, a stop), a new live session resumes from the last
checkpoint: its world state, its learner state, and the episode it was at (one cut short by the stop is
run again). Withdrawal stops the live session and deletes the participant's rows (cascading to consent,
enrollment, sessions, episodes, assignments), their MCAP files and checkpoints, and the study's built
report (which has their episodes in it).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import logging
import threading
from dataclasses import dataclass
from typing import Any

from server.auth import new_participant_token, token_hash
from server.errors import ServerError, SessionLimitError
from server.live.registry import SessionRegistry
from studies.enrollment import lifecycle
from studies.run.study_records import StudyPlan, StudyRecords

log = logging.getLogger(__name__)

SEEN_EVERY = 5.0  # [s] between writes of an enrollment's last_seen_at
OPEN_WAIT_S = 120.0  # [s] a participant's second request waits this long for the session their first opens


TAKEN_PART = (
    "this Prolific id has taken part in this study already; to carry on, open the study from your own "
    "Prolific link (it carries your session), in the browser you began in"
)


class StudyPathError(ServerError):
    """A participant's request the study cannot serve; carries the HTTP status."""

    def __init__(self, status: int, detail: str, retry_after: int | None = None):
        super().__init__(detail)
        self.status, self.detail, self.retry_after = status, detail, retry_after


@dataclass(frozen=True)
class StudyInfo:
    name: str  # the protocol's name: the study's public id in links
    plan: StudyPlan  # slot 0's plan (protocol, seed); `schedules` has every slot
    schedules: tuple


def utc_now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


class StudyParticipants:
    def __init__(self, registry: SessionRegistry, records: StudyRecords, settings, clock=utc_now):
        self.registry, self.records, self.settings, self.clock = registry, records, settings, clock
        self._live: dict[int, tuple[str, str]] = {}  # enrollment id -> (live session id, its token)
        self._opening: dict[int, tuple[threading.Event, int]] = {}  # enrollment -> (set once open, participant)
        self._cancelled: set[int] = set()  # enrollments whose participant withdrew while their session opened
        self._lock = threading.RLock()

    # -- the study ----------------------------------------------------------------------------------------
    def study(self, name: str) -> StudyInfo:
        from studies.protocols.schedule import compile_schedule

        if self.records is None:
            raise StudyPathError(503, "this studio has no data folder for studies")
        open_ = self.settings.open_studies
        if (open_ is not None and name not in open_) or name not in self.registry.protocols():
            raise StudyPathError(404, f"no study {name!r} is open here")
        plan = self.registry.plan(name, None, 0)
        return StudyInfo(name, plan, compile_schedule(plan.protocol, plan.seed).participants)

    def full(self, info: StudyInfo) -> bool:
        """Every slot of the study has a completed session (a read-only look, for the link's first page)."""
        study_id = self.records.ensure_study(info.plan)
        done = {e.slot for e in self.records.db.enrollments_of(study_id) if e.state == "completed"}
        return len(done) >= len(info.schedules)

    # -- consent and assignment ---------------------------------------------------------------------------
    def consent(self, info: StudyInfo, version: str, text_hash: str, ids: dict[str, str | None]) -> tuple[str, Any]:
        """Record an accepted consent; returns (access token, enrollment). 409 if the text changed or full."""
        consent = info.plan.protocol.consent
        if version != consent.version or text_hash != consent.text_hash:
            raise StudyPathError(409, f"the consent text has changed (now version {consent.version}); reload the page")
        db = self.records.db
        with self._lock:
            study_id = self.records.ensure_study(info.plan)
            if ids.get("PROLIFIC_PID") is not None and self.prolific_enrolled(info, ids["PROLIFIC_PID"]):
                raise StudyPathError(409, TAKEN_PART)
            decision = self._decide(info, study_id)
            if decision.slot is None:
                db.log_assignment(study_id, decision.to_dict())
                if decision.reason == "full":
                    raise StudyPathError(409, "this study has all the participants it needs; thank you")
                raise StudyPathError(503, "every place is taken just now; please try again in a few minutes", 60)
            slot = info.schedules[decision.slot]
            taken = {p.code for p in db.list_participants(study_id)}
            code = next(c for k in range(1, 10_000) if (c := slot.code if k == 1 else f"{slot.code}.{k}") not in taken)
            token = new_participant_token()
            _, enrollment = db.enroll(
                study_id, code, slot.role, slot.index, token_hash(token), (consent.version, consent.text_hash),
                decision.to_dict(), group=slot.group, ids=ids, at=self.clock(),
            )  # fmt: skip
        return token, enrollment

    def prolific_enrolled(self, info: StudyInfo, pid: str) -> bool:
        """Whether this Prolific id is enrolled in the study already (an enrollment not abandoned): one
        person is one participant, whichever browser or link they come back with."""
        db = self.records.db
        study_id = self.records.ensure_study(info.plan)
        people = {p.id for p in db.list_participants(study_id) if p.prolific_pid == pid}
        return any(e.participant_id in people and e.state != "abandoned" for e in db.enrollments_of(study_id))

    def _decide(self, info: StudyInfo, study_id: int):
        """Settle who finished, then choose; a reclaimed hold's live session (nobody watching it) is stopped."""
        sequential = info.plan.protocol.learner.carry_across_participants
        decision = lifecycle.choose(
            self.records.db, study_id, info.schedules, self.clock(), self.settings.slot_timeout_s, sequential,
            self._present, self._settle,
        )  # fmt: skip
        for enrollment_id in decision.reclaimed:
            self._stop_live(enrollment_id)
        return decision

    def _present(self, enrollment_id: int) -> bool:
        """The participant's live session is open with their viewer connected: they are there now."""
        entry = self.live_of(enrollment_id)
        return entry is not None and entry.live.status().get("viewer_clients", 0) > 0

    def _settle(self, e):
        """Issue the completion code once the latest session is completed and its recording closed."""
        with self._lock:  # two polls at once must not issue two codes
            e, issued = lifecycle.settle(self.records.db, e, self.clock())
            if issued:
                self._stop_live(e.id)
        return e

    # -- who is asking ------------------------------------------------------------------------------------
    def enrollment(self, info: StudyInfo, token: str | None):
        if not token:
            raise StudyPathError(401, "open the study through its link first (no participant cookie or token)")
        e = self.records.db.enrollment_of_token(token_hash(token))
        if e is None:
            raise StudyPathError(401, "unknown participant token: open the study through its link again")
        if e.study_id != self.records.ensure_study(info.plan):
            raise StudyPathError(403, "this token belongs to another study")
        if e.state == "abandoned":
            raise StudyPathError(410, "your place in this study has expired after a long absence")
        now = self.clock()
        if (now - e.last_seen_at).total_seconds() > SEEN_EVERY:
            e = self.records.db.update_enrollment(e.id, last_seen_at=now)
        return e

    # -- the live session ---------------------------------------------------------------------------------
    def _alive(self, enrollment_id: int) -> bool:
        held = self._live.get(enrollment_id)
        if held is None:
            return False
        try:
            return self.registry.get(held[0]).live.alive
        except KeyError:
            return False

    def live_of(self, enrollment_id: int):
        held = self._live.get(enrollment_id)
        return None if held is None or not self._alive(enrollment_id) else self.registry.get(held[0])

    def open_session(self, info: StudyInfo, e) -> str:
        """The viewer path of the participant's live session: the open one, or a new one (resumed).

        The new one is opened outside the lock (a session host takes a second or two to start), so that
        other participants' requests go on meanwhile; a second request of the same participant waits for
        the first one's session."""
        while True:
            with self._lock:
                if self._alive(e.id):
                    sid, token = self._live[e.id]
                    return f"/s/{sid}?token={token}"
                opening = self._opening.get(e.id)
                if opening is None:
                    options = self._session_options(info, e)
                    self._opening[e.id] = (threading.Event(), e.participant_id)
                    break
            opening[0].wait(OPEN_WAIT_S)  # then look again: theirs is open, or it failed and this one tries
        try:
            try:
                entry, token = self.registry.create(
                    protocol=info.name, participant=e.slot, paced=True, plan_options=options
                )
            except SessionLimitError as exc:  # the experimenter's message, in a participant's words
                raise StudyPathError(503, "the studio is busy just now; please try again in a few minutes", 60) from exc
            with self._lock:
                if e.id in self._cancelled:  # they withdrew while it opened
                    threading.Thread(target=entry.live.stop, name=f"stop-{entry.id}", daemon=True).start()
                    raise StudyPathError(410, "you have withdrawn from this study")
                entry.live.start()
                self._live[e.id] = (entry.id, token)
        finally:
            with self._lock:
                self._cancelled.discard(e.id)
                self._opening.pop(e.id)[0].set()
        with self._lock:
            if e.state != "running":
                self.records.db.update_enrollment(e.id, state="running")
            return f"/s/{entry.id}?token={token}"

    def _session_options(self, info: StudyInfo, e) -> dict[str, Any]:
        """The plan options of the participant's new live session (under the lock): 409 once it is complete."""
        if e.state == "completed" or lifecycle.latest_session(self.records.db, e, "completed") is not None:
            raise StudyPathError(409, "your session is complete: see the completion page")
        code = self.records.db.get_participant(e.participant_id).code  # P01, or P01.2 on a reclaimed slot
        slot = dataclasses.replace(info.schedules[e.slot], code=code)  # so the logs name them as the rows do
        pages = f"/study/{info.name}"  # server/routes/study_path.py
        options: dict[str, Any] = {"participant_id": e.participant_id, "schedule": slot}
        options.update(finish_url=f"{pages}/complete", leave_url=f"{pages}/instructions")
        options.update(lifecycle.start_point(self.records, info.plan.study_name, e))
        return options

    # -- questionnaires and the next page (docs/studies.md) --------------------------------------------
    def session_done(self, e) -> bool:
        """The participant's live session is over: their latest session row is completed."""
        return e.state == "completed" or lifecycle.latest_session(self.records.db, e, "completed") is not None

    def pending_questionnaire(self, info: StudyInfo, e):
        """The first questionnaire block of where they are (before or after the session) not yet submitted."""
        when = "after" if self.session_done(e) else "before"
        done = {name for name, row in self.records.db.answers_of(e.participant_id).items() if row.complete}
        return next((q for q in info.plan.protocol.questionnaires_at(when) if q.name not in done), None)

    def next_page(self, info: StudyInfo, e) -> str:
        """Where the participant goes now: a questionnaire due, the instructions, the session or the end."""
        pages = f"/study/{info.name}"  # server/routes/study_path.py
        if self.pending_questionnaire(info, e) is not None:
            return f"{pages}/questionnaire"
        if self.session_done(e):
            return f"{pages}/complete"
        return f"{pages}/instructions" if e.state == "consented" else f"{pages}/session"

    # -- completion ---------------------------------------------------------------------------------------
    def progress(self, e) -> dict[str, Any]:
        """Where the participant is; the completion code once their data is durably committed."""
        if e.state != "completed":
            e = self._settle(e)
        live = self.live_of(e.id)
        status = live.live.status() if live is not None else None
        study = (status or {}).get("study", {})
        return {
            "state": e.state,
            "completion_code": e.completion_code if e.state == "completed" else None,
            "live": None if status is None else {"state": status["state"], "episode": study.get("episode"),
                                                 "episodes": study.get("episodes")},
        }  # fmt: skip

    # -- withdrawal ---------------------------------------------------------------------------------------
    def withdraw(self, study_name: str, participant_id: int) -> dict[str, int]:
        """Delete every row and file of the participant (lifecycle.erase); their live sessions are stopped first."""
        with self._lock:
            self._cancelled.update(k for k, (_, person) in self._opening.items() if person == participant_id)
            for enrollment_id in [k for k, v in self._live.items() if self._owner(v[0]) == participant_id]:
                self._live.pop(enrollment_id, None)
            for entry in self.registry.list():
                if self._owner(entry.id) == participant_id:
                    entry.live.stop()
                    self.registry.forget(entry.id)
            erased = lifecycle.erase(self.records, study_name, participant_id)
        log.info("participant %s of %s withdrawn: %d sessions, %d files deleted", erased.code, study_name,
                 erased.sessions, erased.files)  # fmt: skip
        return {"sessions": erased.sessions, "files": erased.files}

    def _owner(self, live_id: str) -> int | None:
        """The database participant of a live study session (None for free play or an unknown id)."""
        try:
            record = getattr(self.registry.get(live_id).live, "record", None)
        except KeyError:
            return None
        return None if record is None else record.participant_id

    def _stop_live(self, enrollment_id: int) -> None:
        held = self._live.pop(enrollment_id, None)
        if held is not None and self._alive_id(held[0]):
            entry = self.registry.get(held[0])
            threading.Thread(target=entry.live.stop, name=f"stop-{entry.id}", daemon=True).start()

    def _alive_id(self, live_id: str) -> bool:
        try:
            return self.registry.get(live_id).live.alive
        except KeyError:
            return False
