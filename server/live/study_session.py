"""StudyLiveSession: a live session that runs one participant of a protocol through the studies `Session`.

The session loop is the live session's (`server.live.session`: the paced clock, the participant through
the one InputQueue, publishing and pausing in `on_tick`); what a study adds is what a headless run builds
(DESIGN §2: live and headless share the loop; only the clock and the participant source differ): the
World in the protocol's `[world]`, the protocol's learner, a `SessionLog` over a `SessionRecorder` with
the recording's metadata (`studies.recording.metadata`), and the database rows (`StudyRecords`).

Stop sets the Session's `stop_requested`: the episode under way ends as `stopped`, the recording is
closed and the session row marked `aborted` (`completed` when every episode ran). A crash does the same
and fails only this session. After the last episode the viewer stays up (`finished`) with a thank-you
until stopped.

A `paced` session holds each episode, its world just reset, until the participant presses "Start the
round" (or `POST /api/sessions/{id}/ready`); the hold is in the participant source's `begin_episode`,
before the Session re-anchors its clock, so the loop itself is unchanged. While it waits the viewer
refuses inputs and says so on screen (`server.viewer.scene_viewer.EARLY_INPUT_NOTICE`).

The panel counts a round down: the seconds left before the phase's `timeout_s` (session time), shown in
the status panel once the round runs and refreshed with it (4 Hz, so the number changes once a second).
"""

from __future__ import annotations

import logging
import math
import threading
from typing import Any

from server.live.session import STATE_WORDS, LiveSession
from studies.run.session_log import SessionLog
from studies.run.study_records import FINAL, StudyPlan, StudyRecords

log = logging.getLogger(__name__)

FINISHED_LINGER = 600.0  # [s] the viewer stays up after the last episode, unless stopped earlier
TELEMETRY_PENDING = 64  # reports held for the recording at most


class _LiveLog(SessionLog):
    last_warning: str | None = None

    def warn(self, t: float, message: str) -> None:
        super().warn(t, message)
        self.last_warning = message


class StudyLiveSession(LiveSession):
    def __init__(
        self,
        plan: StudyPlan,
        records: StudyRecords,
        *,
        name: str,
        viewer_port: int = 8100,
        queue_size: int = 256,
        world_config=None,
        finished_linger: float = FINISHED_LINGER,
        clock=None,
        feed=None,
        viewer_factory=None,
        viewer_key: str | None = None,
    ):
        """`clock`: the session clock (default the real-time one); `feed`: a simulated participant whose
        inputs go into this session's InputQueue as a person's would (the conformance test's)."""
        super().__init__(
            self._make_world, name=name, viewer_port=viewer_port, queue_size=queue_size,
            viewer_factory=viewer_factory, clock=clock, feed=feed, viewer_key=viewer_key,
        )  # fmt: skip
        self.plan, self.records = plan, records
        self.finished_linger = finished_linger
        self._world_config = world_config
        self.record = records.open_session(plan)  # the rows exist (status created) before the thread runs
        self.outcome: str | None = None  # completed | aborted | failed
        self.learner_source = ""
        self.results: list[dict[str, Any]] = []
        self._round_started = threading.Event()  # a paced session: the participant started the waiting round
        self._waiting = False
        self._round_at: tuple[int, float] | None = None  # (schedule cursor, world time [s] its round began)
        self._telemetry: list[dict[str, Any]] = []  # the page's reports, for the session thread to record

    # -- control (any thread) -------------------------------------------------------------------------
    def ready(self) -> bool:
        """The participant starts the round they are waiting at; False when no round is waiting."""
        if not self._waiting:
            return False
        # What was done to the frozen scene goes now, not when the session thread next looks (up to a poll
        # later, longer on a busy host): a grab made just after pressing start belongs to the round.
        self.inputs.clear()
        self._round_started.set()
        return True

    def note_telemetry(self, report: dict[str, Any]) -> None:
        """A stored telemetry report of the participant's page (server/routes/telemetry.py): the session
        thread, which owns the recording, writes it to /study/events (`telemetry`) at its next step."""
        with self._lock:
            if len(self._telemetry) < TELEMETRY_PENDING:  # a stalled thread: the rows have them anyway
                self._telemetry.append(report)

    # -- the session thread ---------------------------------------------------------------------------
    def _make_world(self):
        from sim.world import World
        from studies.run.runner import world_config_for

        world = World(self._world_config or world_config_for(self.plan.protocol))  # the protocol's [world]
        first = self.plan.schedule.episodes[0]
        world.reset(self.plan.protocol.scenario, 0, person_present=first.person_present)
        return world

    def _viewer_options(self) -> dict[str, Any]:
        instructions = self.plan.protocol.instructions
        if self.plan.leave_url:  # a participant who joined through a study link can step out, or withdraw
            instructions += f"\n\n[Step out of the session, or withdraw from the study]({self.plan.leave_url})"
        return {"instructions": instructions, "on_ready": self.ready if self.plan.paced else None}

    def _loop(self) -> None:
        super()._loop()
        if self.outcome != "completed" or self._stop.is_set():
            return
        with self._lock:
            if self.state in ("running", "paused"):
                self.state = "finished"
        self._show_status()
        self._stop.wait(self.finished_linger)

    def _run_session(self) -> None:
        from studies.recording.writer import SessionRecorder
        from studies.run.session_log import LogRates

        world, plan, ps = self.world, self.plan, self.plan.schedule
        learner, self.learner_source = self.records.make_learner(plan)
        metadata = self.records.metadata(plan, self.record, world, self.name)
        try:
            self.records.mark(self.record, "running")
            with SessionRecorder.open(self.record.mcap_path, metadata) as recorder:
                log_ = _LiveLog(recorder, world, ps.code, plan.protocol.learner.kind, LogRates())
                wait = self._wait_for_participant if plan.paced else None
                session = self._new_session(learner, ps, log_, plan.seed, self._episode_ended, wait)
                if plan.resume_at is not None:
                    self._resume(session)
                session.run()
            cut_short = any(r.outcome == "stopped" for r in session.results)  # a stop in the last episode too
            self.outcome = "completed" if session.finished and not cut_short else "aborted"
        except BaseException:
            self.outcome = "failed"
            raise
        finally:
            self._mark("completed" if self.outcome == "completed" else "aborted")
            self._show_status()

    def _resume(self, session) -> None:
        """Pick up where a checkpoint left off (a participant back after their session ended): its world
        state, at the schedule's episode `resume_at`; the learner's state came with `make_learner`."""
        from studies.run.checkpoint import Checkpoint

        self.world.set_state(Checkpoint.load(self.plan.start_from).world)
        session.resume(self.plan.resume_at)
        self._publish()

    def _on_tick(self, world, status: str) -> None:
        session = self._session
        if session is not None and (self._round_at is None or self._round_at[0] != session.cursor):
            self._round_at = (session.cursor, world.time - world.config.control_dt)  # its first step's start
        if self._telemetry:
            with self._lock:
                reports, self._telemetry = self._telemetry, []
            for report in reports:
                self._log.event(world.time, "telemetry", **report)
        super()._on_tick(world, status)

    def seconds_left(self) -> float | None:
        """Seconds of session time before the running round's timeout; None when no round runs."""
        session, at = self._session, self._round_at
        if session is None or at is None or self._waiting or session.finished or at[0] != session.cursor:
            return None
        timeout = self.plan.schedule.episodes[session.cursor].timeout_s
        return max(0.0, timeout - (self._snapshot.get("sim_time", 0.0) - at[1]))

    def _on_pause(self, status: str) -> None:
        self._mark(status)
        # the session's thread, which owns the recording: the state change goes on /log too
        self._log.info(self.world.time, "session paused" if status == "paused" else "session resumed")

    def _wait_for_participant(self, episode) -> None:
        """A paced session: hold each episode, its world just reset, until the participant starts it."""
        self._round_started.clear()
        try:
            self._publish()  # the new round's scene
            self.viewer.show_ready(True)
            self._waiting = True
            self._show_status()
            while not self._stop.is_set() and not (self._round_started.is_set() and self.state == "running"):
                if self.state == "paused":
                    self._hold(self.world)
                self._stop.wait(0.05)
        finally:
            self._waiting = False
            self.viewer.show_ready(False)

    def _episode_ended(self, result, checkpoint) -> None:
        self.records.episode_ended(self.record, result, checkpoint)
        self.results.append(
            {
                "phase": result.phase,
                "index": result.index,
                "outcome": result.outcome,
                "reward": result.reward,
                "success": result.success,
                "duration": round(result.duration, 3),
            }
        )

    def _mark(self, status: str) -> None:
        try:
            self.records.mark(self.record, status)
        except Exception:  # the database going away must not stop the participant's session
            log.exception(
                "session %s: could not mark database session %s %s", self.name, self.record.session_id, status
            )

    def _teardown(self) -> None:
        if self.record.status not in FINAL:  # never started, or failed to start
            self._mark("aborted")
        super()._teardown()

    # -- what others see ------------------------------------------------------------------------------
    def _round(self) -> tuple[int, int, str]:
        episodes = self.plan.schedule.episodes
        session = self._session
        cursor = session.cursor if session is not None else 0
        phase = episodes[min(cursor, len(episodes) - 1)].phase
        return min(cursor + 1, len(episodes)), len(episodes), phase

    def _status_text(self) -> str:
        k, n, phase = self._round()
        t = self._snapshot.get("sim_time", 0.0)
        head = f"**{self.robot.capitalize()}** · {self.state} · {t:.1f} s\n\nRound {k} of {n} · {phase}"
        left = self.seconds_left()
        if self.state == "running" and self._waiting:
            timeout = self.plan.schedule.episodes[min(k, n) - 1].timeout_s
            words = f"Press **Start the round** when you are ready. The round lasts up to {timeout:.0f} s."
        elif self.state == "running":
            words = f"The robot: {self.robot_status}" if self.robot_status else ""
            if left is not None:
                words = f"**Time left in this round: {math.ceil(left)} s**\n\n{words}"
        elif self.state == "paused" and left is not None:
            words = f"{STATE_WORDS['paused']} Time left in this round: {math.ceil(left)} s."
        else:
            words = STATE_WORDS.get(self.state, "")
        if self.state == "finished" and self.plan.finish_url:  # a participant who joined through a study link
            words += f"\n\n**[Continue to the completion page]({self.plan.finish_url})**"
        return f"{head}\n\n{words}"

    def _extra_status(self) -> dict[str, Any]:
        plan, rec, clock = self.plan, self.record, self._clock
        k, n, phase = self._round()
        return {
            "study": {
                "protocol": plan.protocol.name,
                "protocol_hash": plan.protocol.hash,
                "seed": plan.seed,
                "study": plan.study_name,
                "participant": plan.schedule.code,
                "role": plan.schedule.role,
                "pilot": plan.pilot,  # the experimenter's own session: its own row, left out of reports
                "db_participant": rec.code,
                "episode": k,
                "episodes": n,
                "phase": phase,
                "paced": plan.paced,
                "waiting_for_participant": self._waiting,
                "round_seconds_left": None if (left := self.seconds_left()) is None else round(left, 2),
                "early_inputs": getattr(self.viewer, "early_inputs", 0),  # refused before "Start the round"
                "learner": plan.protocol.learner.kind,
                "learner_state": self.learner_source,
                "learner_status": self.robot_status,
                "db_session": rec.session_id,
                "db_status": rec.status,
                "outcome": self.outcome,
                "mcap": str(rec.mcap_path),
                "results": list(self.results),
                "ticks": clock.ticks if clock else 0,
                "late_ticks": clock.late_ticks if clock else 0,
                "frames": clock.frames if clock else 0,
                "late_frames": clock.late_frames if clock else 0,
                "clock_slips": clock.slips if clock else 0,  # stalls the clock gave up catching up on
                "clock_slipped_s": round(clock.slipped_s, 3) if clock else 0.0,
            }
        }
