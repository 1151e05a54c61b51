"""HostedSession: the app's side of a session host, offering the `LiveSession` interface the app uses.

It starts the host through a transport, a "spawn" child running `server.hosts.host_process.host_main`
over a pipe (`ProcessTransport`, the default) or a Ray actor running the same loop on a cluster node
(`server.hosts.ray_host.RayTransport`), then never waits on it: controls, inputs and notes go to a
sender thread (so a host that reads slowly cannot block the event loop or a request; inputs beyond
`queue_size` unsent are refused, as a full InputQueue refuses them), and a watcher thread takes in the
host's snapshots. Reads (`status()`, `state`, `body_positions()`, ...) return the latest snapshot; its
`status()` has, beyond an in-process session's, the participant's `panel` as shown and the `learner`'s
summary (`server.hosts.host_views`). A control is checked here against the state as last known and
applied locally at once (the state it asks for is shown until a snapshot that has seen it arrives), so
the API's answers are as immediate as in-process. When the host's connection ends without its `Closed`
(killed, crashed, its Ray actor or node lost), the watcher marks the session `failed` at once and then
calls `on_death`, which salvages the session's recording (`server.hosts.host_recovery`). For tests and
monitors, `viewer.scene`, `.instructions`, `.control_ids` and `world.config` come with the host's
`Opened` (`server.hosts.remote_views`; `viewer.panel` follows the snapshots), and `last_observation` is
asked of the host (`Observe`), waiting up to OBSERVE_TIMEOUT for its answer.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from server.errors import SessionStartError, SessionStateError
from server.hosts.messages import (
    Closed,
    Control,
    HostSpec,
    Note,
    Observe,
    Observed,
    Opened,
    OpenFailed,
    Snapshot,
    Submit,
)
from server.hosts.process_transport import ProcessTransport
from server.hosts.remote_views import RemoteInputs, RemoteViewer, RemoteWorld
from server.live.session import PUBLISHED_POSE_SLACK
from sim.inputs import HumanInput

log = logging.getLogger(__name__)

OBSERVE_TIMEOUT = 10.0  # [s] for the host's answer to `last_observation`
SNAPSHOT_EXTRAPOLATION_S = 0.5  # [s] a snapshot's age counted down at most in `seconds_left`

TRANSITIONS = {  # control -> (the states it is allowed from, the state it leads to), as LiveSession's
    "start": ({"ready", "paused", "running"}, "running"),
    "pause": ({"running", "paused"}, "paused"),
    "resume": ({"paused", "running"}, "running"),
}


class HostedSession:
    def __init__(
        self, spec: HostSpec, on_death: Callable[[HostedSession], None] | None = None, context=None, transport=None
    ):
        """`transport`: how the host is started and reached (default a spawned process, of `context`)."""
        self.spec = spec
        self.name = spec.name
        self.plan = spec.plan
        self._on_death = on_death
        self.transport = transport or ProcessTransport(context)
        self.pid: int | None = None
        self.exitcode: int | None = None
        self.viewer_host = spec.viewer_host
        self._viewer_port: int | None = None
        self.viewer_key = spec.viewer_key
        self.robot = ""
        self.rules = None
        self.record = None  # a study session's SessionRecord, its status following the snapshots
        self.viewer: RemoteViewer | None = None  # the host's viewer's scene (tests, monitors)
        self.world: RemoteWorld | None = None  # the host's world's configuration (tests, monitors)
        self.inputs = RemoteInputs(
            lambda: int((self._status.get("inputs") or {}).get("queued", 0)) + self._unsent_inputs
        )
        self.error: str | None = None
        self._state = "opening"
        self._status: dict[str, Any] = {}
        self._panel: dict[str, Any] | None = None  # the participant's panel as the latest snapshot had it
        self._learner: dict[str, Any] | None = None  # the learner's summary as the latest snapshot had it
        self._bodies: dict[str, list[float]] = {}
        self._waiting_cleared = False  # "ready" sent, not yet seen by a snapshot
        self._seq = 0  # controls sent
        self._acked = 0  # controls the latest snapshot has seen
        self._lock = threading.Lock()
        self._outbox: queue.Queue = queue.Queue()
        self._unsent_inputs = 0
        self._closed = threading.Event()  # the pipe ended (Closed or EOF)
        self._conn = None
        self._observes = 0  # Observe messages sent (numbered apart from the controls)
        self._observed: dict[int, Any] = {}  # Observe seq -> the host's answer
        self._observed_cv = threading.Condition(self._lock)
        self.last_snapshot_at = 0.0  # [s] time.monotonic() of the latest snapshot

    # -- the host -------------------------------------------------------------------------------------
    def open(self, timeout: float = 90.0) -> HostedSession:
        """Start the host; return once its world and viewer are up (SessionStartError if they are not)."""
        try:
            ours = self.transport.start(self.spec)
        except SessionStartError:
            raise
        except Exception as exc:  # the host could not be placed (no node has the CPU, the cluster is gone)
            raise SessionStartError(f"session {self.name}: its host could not start ({exc})") from exc
        self.pid, self._conn = self.transport.pid, ours
        try:
            if not ours.poll(timeout):
                raise SessionStartError(f"session {self.name}: its host did not open within {timeout} s")
            first = ours.recv()
        except (EOFError, OSError) as exc:
            self._kill()
            raise SessionStartError(f"session {self.name}: its host exited while opening ({exc!r})") from exc
        except SessionStartError:
            self._kill()
            raise
        if isinstance(first, OpenFailed):
            self._kill()
            self._state, self.error = "failed", first.error
            raise SessionStartError(f"session {self.name} could not start: {first.error}")
        assert isinstance(first, Opened), first
        self.pid = first.pid  # the process that runs it (a Ray actor's worker, on its node)
        self._viewer_port, self.viewer_host, self.viewer_key = first.viewer_port, first.viewer_host, first.viewer_key
        self.robot, self.rules, self.record = first.robot, first.rules, first.record
        if first.scene is not None:
            clients = lambda: int(self._status.get("viewer_clients", 0))  # noqa: E731
            panel = lambda: self._panel  # noqa: E731
            targets, ids = dict(first.drag_targets or {}), dict(first.control_ids or {})
            self.viewer = RemoteViewer(first.scene, clients, targets, first.instructions, ids, panel)
        if first.world_config is not None:
            self.world = RemoteWorld(first.world_config, first.robot)
        self._state = "ready"
        try:
            snap = ours.recv() if ours.poll(timeout) else None  # the host pushes its first at once
        except (EOFError, OSError):
            snap = None
        if isinstance(snap, Snapshot):
            self._take(snap)
        threading.Thread(target=self._watch, name=f"host-watch-{self.name}", daemon=True).start()
        threading.Thread(target=self._send_loop, name=f"host-send-{self.name}", daemon=True).start()
        return self

    def _kill(self) -> None:
        self.transport.kill()

    def _watch(self) -> None:
        """Take in the host's snapshots until its pipe ends; a pipe that ends without Closed is a death."""
        conn, closed = self._conn, False
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):
                break
            if isinstance(message, Snapshot):
                self._take(message)
            elif isinstance(message, Observed):
                with self._observed_cv:
                    self._observed[message.seq] = message.observation
                    self._observed_cv.notify_all()
            elif isinstance(message, Closed):
                closed = True
                break
        if closed:  # the host ended its session (a stop, or by itself): its last snapshot says how
            with self._lock:
                final = self._status.get("state")
                if self._state not in ("stopped", "failed"):
                    self._state = final if final in ("stopped", "failed") else "stopped"
            self._end()
            self.transport.join(2.0)  # the host has ended: a Ray actor gives its CPU back
            return
        self.transport.join(0.5)  # the pipe ends as the process does: its exit code is there at once
        self.exitcode = self.transport.exitcode
        with self._lock:
            if self._state not in ("stopped", "failed"):
                self._state = "failed"
                self.error = self.transport.death()
        self._end()
        log.error("session %s: %s", self.name, self.error)
        if self._on_death is not None:
            try:
                self._on_death(self)
            except Exception:  # the salvage must not kill the watcher silently
                log.exception("session %s: recovering after its host died failed", self.name)

    def _end(self) -> None:
        """The host's connection ended: nothing more comes (a `last_observation` waiting is told)."""
        with self._observed_cv:
            self._closed.set()
            self._observed_cv.notify_all()

    def _take(self, snap: Snapshot) -> None:
        with self._lock:
            self._status, self._bodies, self._acked = snap.status, snap.body_positions, snap.acked
            self._panel, self._learner = snap.panel, snap.learner
            self.last_snapshot_at = time.monotonic()
            if snap.acked >= self._seq:  # it has seen every control sent: its state is the state
                self._state = snap.status.get("state", self._state)
                self._waiting_cleared = False
                self.error = snap.status.get("error") or self.error
            if self.record is not None:
                db_status = (snap.status.get("study") or {}).get("db_status")
                if db_status:
                    self.record.status = db_status

    def _send_loop(self) -> None:
        conn = self._conn
        while True:
            message = self._outbox.get()
            if message is None:
                return
            if isinstance(message, Submit):
                with self._lock:
                    self._unsent_inputs -= 1
            try:
                conn.send(message)
            except (OSError, EOFError, ValueError):  # the host is gone: the watcher says so
                return

    def _control(self, action: str) -> None:
        with self._lock:
            self._seq += 1
            self._outbox.put(Control(self._seq, action))

    # -- control (any thread; none of them waits on the host but stop) ---------------------------------
    def start(self) -> None:
        self._transition("start")

    def pause(self) -> None:
        self._transition("pause")

    def resume(self) -> None:
        self._transition("resume")

    def _transition(self, action: str) -> None:
        allowed, to = TRANSITIONS[action]
        with self._lock:
            if self._state not in allowed:
                raise SessionStateError(
                    f"session {self.name} is {self._state}; it can become {to} only from {sorted(allowed)}"
                )
            self._state = to
            self._seq += 1
            self._outbox.put(Control(self._seq, action))

    def ready(self) -> bool:
        """The participant starts the round they are waiting at; False when no round is waiting."""
        with self._lock:
            study = self._status.get("study") or {}
            if self._waiting_cleared or not study.get("waiting_for_participant"):
                return False
            self._waiting_cleared = True
            self._seq += 1
            self._outbox.put(Control(self._seq, "ready"))
        return True

    def stop(self, timeout: float = 10.0) -> None:
        """Stop the session (its recording closed, its row marked) and end the host. Idempotent."""
        if not self.transport.started:
            self._state = "stopped"
            return
        with self._lock:
            if not self._closed.is_set():
                self._seq += 1
                self._outbox.put(Control(self._seq, "stop"))
        if not self._closed.wait(timeout):
            log.error("session %s: its host did not stop within %s s; killed", self.name, timeout)
            self._kill()
            self._closed.wait(2.0)
        self._outbox.put(None)
        self.transport.join(2.0)
        with self._lock:  # the final snapshot said stopped (or failed); a host killed here: stopped
            if self._state not in ("stopped", "failed"):
                self._state = "stopped"

    # -- inputs ---------------------------------------------------------------------------------------
    def check_input(self, event: HumanInput) -> None:
        """Raise InvalidInputError now for an input the world would refuse (its rules, the latest poses)."""
        if self.rules is None or not self.alive:
            raise SessionStateError(f"session {self.name} is {self._state}")
        bodies = self._bodies
        self.rules.check(event, bodies.get, slack=PUBLISHED_POSE_SLACK)

    def submit(self, event: HumanInput) -> bool:
        """Send an input to the host; False when `queue_size` inputs are still unsent or it has ended."""
        with self._lock:
            if self._closed.is_set() or self._unsent_inputs >= self.spec.queue_size:
                return False
            self._unsent_inputs += 1
            self._outbox.put(Submit(0, event))
        return True

    def note_telemetry(self, report: dict[str, Any]) -> None:
        self._outbox.put(Note(0, dict(report)))

    @property
    def last_observation(self):
        """The robot's senses after the host's latest step (images included), asked of the host: for tests
        and monitors (it waits for the answer). None before the first step or once the host has ended."""
        with self._observed_cv:
            if self._closed.is_set():
                return None
            self._observes += 1
            seq = self._observes
            self._outbox.put(Observe(seq))
            self._observed_cv.wait_for(lambda: seq in self._observed or self._closed.is_set(), OBSERVE_TIMEOUT)
            if self._closed.is_set() and seq not in self._observed:
                return None
            if seq not in self._observed:
                raise SessionStateError(f"session {self.name}: its host did not answer within {OBSERVE_TIMEOUT} s")
            return self._observed.pop(seq)

    # -- what the app reads ---------------------------------------------------------------------------
    @property
    def state(self) -> str:
        return self._state

    @property
    def viewer_port(self) -> int | None:
        return self._viewer_port if self.alive else None

    @property
    def alive(self) -> bool:
        return self._state in ("ready", "running", "paused", "finished")

    @property
    def stepping(self) -> bool:
        return self._state in ("opening", "ready", "running", "paused")

    @property
    def outcome(self) -> str | None:
        return (self._status.get("study") or {}).get("outcome")

    @property
    def learner_source(self) -> str:
        return (self._status.get("study") or {}).get("learner_state", "")

    @property
    def results(self) -> list[dict[str, Any]]:
        return list((self._status.get("study") or {}).get("results", []))

    def seconds_left(self) -> float | None:
        """The running round's seconds left, as the latest snapshot had them, less the time since it was
        taken (the session runs at real time; at most SNAPSHOT_EXTRAPOLATION_S, a stalled host is not
        counted down further): as current as in-process, not up to a snapshot period late."""
        left = (self._status.get("study") or {}).get("round_seconds_left")
        if left is None or self._state != "running" or not self.last_snapshot_at:
            return left
        age = min(time.monotonic() - self.last_snapshot_at, SNAPSHOT_EXTRAPOLATION_S)
        return max(0.0, left - age)

    def body_positions(self) -> dict[str, list[float]]:
        return {name: list(pos) for name, pos in self._bodies.items()}

    def status(self) -> dict[str, Any]:
        with self._lock:
            status = dict(self._status)
            state = self._state
            study = status.get("study")
            if isinstance(study, dict) and self._waiting_cleared:
                status["study"] = {**study, "waiting_for_participant": False}
        status.update(state=state, robot=self.robot, error=self.error if state == "failed" else status.get("error"))
        status.setdefault("steps", 0)
        if self._panel is not None:  # what the participant's panel shows (host_views.panel)
            status["panel"] = self._panel
        if self._learner is not None:  # what the learner has learned so far (host_views.learner_summary)
            status["learner"] = self._learner
        age = time.monotonic() - self.last_snapshot_at if self.last_snapshot_at else None
        status["host"] = {  # snapshot_age_s: how old this status is (a host that stalls shows it growing)
            **self.transport.info(), "pid": self.pid, "snapshot_age_s": None if age is None else round(age, 3),
        }  # fmt: skip
        return status
