"""LiveSession: one world run by the studies `Session` in its own thread, paced to real time, mirrored to a
viser viewer.

The thread alone owns the world (its MjData and, with EGL, its camera renderer): it calls
`world_factory()` itself, builds the viewer, and, once started, runs a `Session` (DESIGN §2: the one
loop, live and headless) with a paced clock (`PacedClock`, the `RealTimeClock` unless given another) and
a `LiveParticipant` fed by this session's one InputQueue (the viewer's and the API's inputs, typed
HumanInput messages). The viewer is published from the Session's `on_tick` in the step that applied a
participant's input, or in which a body moved far, and at least every third control step (~33 Hz)
otherwise, at most one frame a step, sending only what moved (`server.live.frames`). The status panel is
refreshed four times a second. Pause blocks inside `on_tick` and re-anchors the clock on
resume. Everything else talks to it through the thread-safe `submit` and the control methods, which only
set flags; what comes out is `status()` (plain values) and the viewer.

Free play is such a session too: the robot holds still (`learning.hold_still`), no judge, one episode
that goes on until stopped, nothing recorded (`studies.run.free_play`). A study session
(`server.live.study_session`) runs a protocol's participant in the same loop, with its learner, recording and
database rows. `learner_factory()` gives free play another robot (a test's crashing one).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from learning.hold_still import HoldStill
from server.errors import SessionStartError, SessionStateError
from server.live.frames import PUBLISH_EVERY, VIEWER_TOLERANCE, FrameSchedule
from server.live.input_queue import InputQueue
from server.live.pacing import LiveParticipant, PacedClock
from sim.input_rules import InputRules
from sim.inputs import HumanInput
from sim.observation import Observation
from studies.run.free_play import NullLog, free_play_schedule
from studies.run.session import Session

log = logging.getLogger(__name__)

PUBLISHED_POSE_SLACK = 0.15  # [m]: a body may have moved since its last published position

STATES = ("opening", "ready", "running", "paused", "finished", "stopped", "failed")
__all__ = ["PUBLISH_EVERY", "LiveSession"]  # PUBLISH_EVERY: server.live.frames's, where tests look for it
STATUS_EVERY = 25  # control steps per status-panel refresh: 4 Hz
STATE_WORDS = {  # what the participant's panel says in each state (running: what the robot is doing)
    "opening": "Connecting to the robot…",
    "ready": "Waiting for the experimenter to start the session.",
    "paused": "The session is paused.",
    "finished": "All rounds are done. Thank you!",
    "failed": "The session stopped because of an error.",
    "stopped": "The session has ended. Thank you!",
}


class LiveSession:
    def __init__(
        self,
        world_factory: Callable[[], Any],
        learner_factory: Callable[[], Any] | None = None,
        *,
        name: str = "session",
        viewer_port: int = 8100,
        queue_size: int = 256,
        viewer_factory: Callable[..., Any] | None = None,
        clock=None,
        feed=None,
        viewer_key: str | None = None,
    ):
        """`clock`: the session clock (default the real-time one; a test's FastClock); `feed`: a simulated
        participant whose inputs go into this session's InputQueue as a person's would (the conformance
        test's). `viewer_key`: the secret the viewer's server requires in every handshake, which only the
        app's relay sends (`server.viewer.viewer_key`; None: no key)."""
        self.name = name
        self.viewer_key = viewer_key
        self._world_factory = world_factory
        self._learner_factory = learner_factory or HoldStill
        self._base_clock, self._feed = clock, feed
        self._viewer_port = viewer_port
        self._viewer_factory = viewer_factory
        self.inputs = InputQueue(queue_size)
        self.world = None  # owned by the session thread once open
        self.viewer = None
        self.rules: InputRules | None = None
        self.robot = ""
        self.state = "opening"
        self.error: str | None = None
        self.robot_status = "The robot is waiting."  # what the robot is doing (its learner says)
        self.applied = self.rejected = self.steps = self.late = 0
        self.last_rejection: str | None = None
        self._last_obs: Observation | None = None
        self._snapshot: dict[str, Any] = {}
        self._body_pos: dict = {}
        self._lock = threading.Lock()
        self._wake = threading.Event()  # set when running or stopping
        self._stop = threading.Event()
        self._opened = threading.Event()  # the thread set the world and viewer up (or failed to)
        self._session: Session | None = None
        self._clock: PacedClock | None = None
        self._participant: LiveParticipant | None = None
        self._log: Any = None
        self._frames = FrameSchedule()
        self._step_ms = self._publish_ms = 0.0  # moving averages of the work per step and per publish
        self._thread = threading.Thread(target=self._run, name=f"live-{name}", daemon=True)

    # -- control (any thread) -------------------------------------------------------------------------
    def open(self, timeout: float = 60.0) -> LiveSession:
        """Start the thread; return once the world and its viewer are up (the world is not stepped yet)."""
        self._thread.start()
        if not self._opened.wait(timeout):
            self.stop()
            raise SessionStartError(f"session {self.name} did not start within {timeout} s")
        if self.state == "failed":
            raise SessionStartError(f"session {self.name} could not start: {self.error}")
        return self

    def start(self) -> None:
        """Begin (or resume) stepping."""
        self._transition({"ready", "paused", "running"}, "running")
        self._wake.set()

    def pause(self) -> None:
        self._transition({"running", "paused"}, "paused")
        self._wake.clear()

    def resume(self) -> None:
        self._transition({"paused", "running"}, "running")
        self._wake.set()

    def stop(self, timeout: float = 10.0) -> None:
        """Stop stepping, close the viewer and the world, end the thread. Idempotent."""
        self._stop.set()
        self._wake.set()
        session = self._session
        if session is not None:
            session.stop_requested.set()
        if not self._thread.is_alive():
            with self._lock:
                if self.state not in ("failed", "stopped") and not self._opened.is_set():
                    self.state = "stopped"  # never opened
            return
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def _transition(self, allowed: set[str], to: str) -> None:
        with self._lock:
            if self.state not in allowed:
                raise SessionStateError(
                    f"session {self.name} is {self.state}; it can become {to} only from {sorted(allowed)}"
                )
            self.state = to

    # -- inputs (any thread) --------------------------------------------------------------------------
    def check_input(self, event: HumanInput) -> None:
        """Raise InvalidInputError now for an input the world would refuse: its own rules (`World.rules`),
        a grab point checked against the last published positions. Whether a drag follows a grab is
        left to the session thread, which knows."""
        if self.rules is None:
            raise SessionStateError(f"session {self.name} is {self.state}")
        self.rules.check(event, self._body_pos.get, slack=PUBLISHED_POSE_SLACK)

    def submit(self, event: HumanInput) -> bool:
        """Queue an input for the session thread; False when the queue refused it."""
        return self.inputs.put(event)

    def set_robot_status(self, text: str) -> None:
        self.robot_status = text

    @property
    def last_observation(self) -> Observation | None:
        """The robot's senses after the latest step (images included): for tests and monitors."""
        return self._last_obs

    def body_positions(self) -> dict[str, list[float]]:
        """Every body's world position [m] as last published (30 Hz): for tests and monitors."""
        return {name: [float(v) for v in pos] for name, pos in self._body_pos.items()}

    @property
    def viewer_port(self) -> int | None:
        return self.viewer.port if self.viewer is not None else None

    @property
    def alive(self) -> bool:
        """Its viewer is up: the participant's link works."""
        return self.state in ("ready", "running", "paused", "finished")

    @property
    def stepping(self) -> bool:
        """It steps (or may step) a world in real time: what the limit on live sessions counts."""
        return self.state in ("opening", "ready", "running", "paused")

    @property
    def learner(self):
        """The learner of the session being run (None before the session thread has made it)."""
        session = self._session
        return None if session is None else session.learner

    def status(self) -> dict[str, Any]:
        q, viewer = self.inputs, self.viewer
        return {
            "state": self.state,
            "robot": self.robot,
            "error": self.error,
            "steps": self.steps,
            "late_steps": self.late,
            "viewer_clients": viewer.client_count if viewer is not None else 0,
            "timing_ms": {"step": round(self._step_ms, 3), "publish": round(self._publish_ms, 3)},
            "frames": dict(self._frames.counts),  # viewer frames, by what made them due; unchanged: none sent
            "inputs": {
                "queued": len(q),
                "applied": self.applied,
                "rejected": self.rejected,
                "dropped": q.dropped,
                "refused": q.refused,
                "coalesced": q.coalesced,
                "early_steps": self._clock.early if self._clock is not None else 0,  # begun at an input's arrival
                "last_rejection": self.last_rejection,
            },
            **self._snapshot,
            **self._extra_status(),
        }

    def _extra_status(self) -> dict[str, Any]:
        """More for `status()` (a subclass's): read by other threads, so plain values only."""
        return {}

    # -- the session thread ---------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            self._setup()
        except Exception as exc:  # reported through status and open()
            log.exception("session %s failed to start", self.name)
            self.state, self.error = "failed", f"{type(exc).__name__}: {exc}"
            self._opened.set()
            self._teardown()
            return
        with self._lock:
            if self.state == "opening":
                self.state = "ready"
        self._opened.set()
        try:
            self._loop()
        except Exception as exc:  # a crash must not take the server down
            log.exception("session %s stopped by an error", self.name)
            self.state, self.error = "failed", f"{type(exc).__name__}: {exc}"
            self._show_status()
        finally:
            self._teardown()

    def _setup(self) -> None:
        from server.viewer.scene_description import describe
        from server.viewer.scene_viewer import SceneViewer

        self.world = self._world_factory()
        self.rules = self.world.rules
        self.robot = self.world.robot
        make_viewer = self._viewer_factory or SceneViewer
        options = {"pose_tolerance": VIEWER_TOLERANCE, **self._viewer_options()}
        if self.viewer_key is not None:
            options["viewer_key"] = self.viewer_key
        self.viewer = make_viewer(describe(self.world), self.submit, port=self._viewer_port, **options)
        self._publish()

    def _viewer_options(self) -> dict[str, Any]:
        """Extra keyword arguments for the viewer (a subclass's: instructions, a round button)."""
        return {}

    def _loop(self) -> None:
        """Wait to be started, then run the session (free play: until stopped)."""
        while self.state == "ready" and not self._stop.is_set():
            self._show_status()
            self._wake.wait(0.2)
        if not self._stop.is_set():
            self._run_session()

    def _run_session(self) -> None:
        """Free play: the hold-still robot, one open-ended episode in the world as it opened, no record."""
        world = self.world
        schedule = free_play_schedule(bool(world.person_present))
        session = self._new_session(self._learner_factory(), schedule, NullLog(), seed=0)
        session.resume(0)  # the world as the factory made it: the episode continues it
        session.run()

    def _new_session(self, learner, schedule, log, seed: int, on_episode_end=None, wait=None) -> Session:
        """The `Session` of this live session: its world, `learner`, the person through the InputQueue
        (`wait(episode)` holds each episode until they start it), the paced clock, `log`."""
        self._participant = LiveParticipant(schedule.code, self.inputs, wait, self._feed)
        self._clock = PacedClock(self._base_clock, self.inputs.arrived, self.world.config.control_dt)
        self._log = log
        scenario = self.world.scenario.name
        session = Session(
            self.world, learner, self._participant, schedule, scenario, log, self._clock, seed, on_episode_end,
            self._on_tick,
        )  # fmt: skip
        self._session = session
        if self._stop.is_set():
            session.stop_requested.set()
        return session

    def _on_tick(self, world, status: str) -> None:
        """After every control step (the Session's thread): counters, pause, 30 Hz frames, the panel."""
        clock = self._clock
        self._step_ms += 0.02 * ((time.perf_counter() - clock.resumed_at) * 1e3 - self._step_ms)
        self.steps += 1
        self.robot_status = status
        session, participant = self._session, self._participant
        self._last_obs = session.last_observation
        self.rejected = session.dropped_inputs
        self.applied = participant.taken - session.dropped_inputs
        self.last_rejection = self._log.last_warning
        self.late = clock.late_ticks
        if self.state == "paused" and not self._stop.is_set():
            self._hold(world)
        frames = self._frames
        frames.ticks += 1
        t0 = time.perf_counter()
        poses = world.poses()
        pos = np.array([p.pos for p in poses])
        why = frames.due(pos, participant.taken)
        if why is not None:
            self._publish(poses, why, pos)
            clock.frame_pending = True  # an unchanged frame too: the picture is current, its lateness counts
            self._publish_ms += 0.1 * ((time.perf_counter() - t0) * 1e3 - self._publish_ms)
        if frames.ticks % STATUS_EVERY == 0:
            self._show_status()

    def _hold(self, world) -> None:
        """Paused: block here (the world is not stepped) until resumed or stopped; then re-anchor the clock."""
        self._on_pause("paused")
        self._publish()
        self._show_status()
        while self.state == "paused" and not self._stop.is_set():
            self._wake.wait(0.2)
        if not self._stop.is_set():
            self._on_pause("running")
        self._clock.start(world.time)

    def _on_pause(self, status: str) -> None:
        """Paused or running again (a study session marks its database row)."""

    def _publish(self, poses=None, why: str | None = None, pos=None) -> None:
        """A frame (`why` made it due; None: out of turn, a scene change): what moved to the viewer, and a
        snapshot for `status()` (read by other threads)."""
        world = self.world
        poses = world.poses() if poses is None else poses
        pos = np.array([p.pos for p in poses]) if pos is None else pos
        self._body_pos = {p.name: p.pos for p in poses}
        sent = self.viewer.publish(poses)
        taken = self._participant.taken if self._participant is not None else 0
        self._frames.shown(pos, taken, why, sent)
        self.viewer.show_presence(bool(world.person_present))  # a phase may bring the person to the table
        self._snapshot = {
            "sim_time": round(world.time, 4),
            "joint_pos": {g: [round(float(v), 6) for v in world.joint_positions(g)] for g in world.groups},
            "held": list(world.held_groups),  # the robot's groups a person holds
            "holding": world.holding,  # the body in the person's hand
            "card_shown": bool(world.card_shown),
            "present": bool(world.person_present),
        }

    def _show_status(self) -> None:
        if self.viewer is None:
            return
        self.viewer.set_status(self._status_text())

    def _status_text(self) -> str:
        """Markdown for the participant's status panel."""
        words = self.robot_status if self.state == "running" else STATE_WORDS.get(self.state, "")
        t = self._snapshot.get("sim_time", 0.0)
        return f"**{self.robot.capitalize()}** · {self.state} · {t:.1f} s\n\n{words}"

    def _teardown(self) -> None:
        with self._lock:
            if self.state != "failed":
                self.state = "stopped"
        try:
            self._show_status()  # the last word the participant sees before the viewer goes
        except Exception:
            log.exception("session %s: final status failed", self.name)
        viewer, world = self.viewer, self.world
        self.viewer = self.world = None  # status() and the relay see a closed session from here on
        for thing in (viewer, world):
            if thing is not None:
                try:
                    thing.close()
                except Exception:  # closing must go on
                    log.exception("session %s: closing %s failed", self.name, type(thing).__name__)
