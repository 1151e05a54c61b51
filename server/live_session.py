"""LiveSession: one world stepped in its own thread, paced to real time, mirrored to a viser viewer.

The thread alone owns the world (its MjData and, with EGL, its camera renderer): it calls
`world_factory()` itself, builds the viewer, then loops: take the queued inputs, one control step
(`_tick`, the seam), publish poses at 30 Hz, sleep to the wall clock. Everything else talks to it through
the thread-safe `submit` (an InputQueue) and the control methods, which only set flags.

`step_fn(world, inputs) -> Observation` is the part the studies `Session` (world + learner + participant
+ recorder) replaces; by default a step is `world.step(None, inputs)`: the robot holds still and only
the person acts.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from server.errors import SessionStartError, SessionStateError
from server.input_queue import InputQueue
from server.input_rules import InputRules
from sim.errors import InvalidInputError
from sim.inputs import HumanInput
from sim.observation import Observation
from studies.clock import MAX_LAG  # behind the wall clock this far, the pacing gives up catching up

log = logging.getLogger(__name__)

StepFn = Callable[[Any, list[HumanInput]], Observation]
STATES = ("opening", "ready", "running", "paused", "finished", "stopped", "failed")
PUBLISH_HZ = 30.0
STATUS_HZ = 4.0
WARN_EVERY = 1.0  # [s] between warnings about rejected inputs
STATE_WORDS = {  # what the participant's panel says in each state (running: what the robot is doing)
    "opening": "Connecting to the robot…",
    "ready": "Waiting for the experimenter to start the session.",
    "paused": "The session is paused.",
    "finished": "All rounds are done. Thank you!",
    "failed": "The session stopped because of an error.",
    "stopped": "The session has ended. Thank you!",
}


def default_step(world, inputs: list[HumanInput]) -> Observation:
    return world.step(None, inputs)


class LiveSession:
    def __init__(
        self,
        world_factory: Callable[[], Any],
        step_fn: StepFn | None = None,
        *,
        name: str = "session",
        viewer_port: int = 8100,
        queue_size: int = 256,
        viewer_factory: Callable[..., Any] | None = None,
    ):
        self.name = name
        self._world_factory = world_factory
        self._step_fn = step_fn or default_step
        self._viewer_port = viewer_port
        self._viewer_factory = viewer_factory
        self.inputs = InputQueue(queue_size)
        self.world = None  # owned by the session thread once open
        self.viewer = None
        self.rules: InputRules | None = None
        self.robot = ""
        self.state = "opening"
        self.error: str | None = None
        self.robot_status = "The robot is waiting."  # a step_fn may set this (what the robot is doing)
        self.applied = self.rejected = self.steps = self.late = 0
        self.last_rejection: str | None = None
        self._last_obs: Observation | None = None
        self._snapshot: dict[str, Any] = {}
        self._body_pos: dict = {}
        self._lock = threading.Lock()
        self._wake = threading.Event()  # set when running or stopping
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._warned_at = 0.0
        self._step_ms = self._publish_ms = 0.0  # moving averages of the work per step and per publish
        self._thread = threading.Thread(target=self._run, name=f"live-{name}", daemon=True)

    # -- control (any thread) -------------------------------------------------------------------------
    def open(self, timeout: float = 60.0) -> LiveSession:
        """Start the thread; return once the world and its viewer are up (the world is not stepped yet)."""
        self._thread.start()
        if not self._ready.wait(timeout):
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
        if not self._thread.is_alive():
            with self._lock:
                if self.state not in ("failed", "stopped") and not self._ready.is_set():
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
        """Raise InvalidInputError now for an input the world would refuse (see InputRules)."""
        if self.rules is None:
            raise SessionStateError(f"session {self.name} is {self.state}")
        self.rules.check(event, self._body_pos)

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
            "inputs": {
                "queued": len(q),
                "applied": self.applied,
                "rejected": self.rejected,
                "dropped": q.dropped,
                "refused": q.refused,
                "coalesced": q.coalesced,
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
            self._ready.set()
            self._teardown()
            return
        with self._lock:
            if self.state == "opening":
                self.state = "ready"
        self._ready.set()
        try:
            self._loop()
        except Exception as exc:  # a crash must not take the server down
            log.exception("session %s stopped by an error", self.name)
            self.state, self.error = "failed", f"{type(exc).__name__}: {exc}"
            self._show_status()
        finally:
            self._teardown()

    def _setup(self) -> None:
        from server.viewer import SceneViewer, describe

        self.world = self._world_factory()
        self.rules = InputRules.of_world(self.world)
        self.robot = self.world.scenario.robot
        make_viewer = self._viewer_factory or SceneViewer
        self.viewer = make_viewer(describe(self.world), self.submit, port=self._viewer_port, **self._viewer_options())
        self._publish()

    def _viewer_options(self) -> dict[str, Any]:
        """Extra keyword arguments for the viewer (a subclass's: instructions, a round button)."""
        return {}

    def _loop(self) -> None:
        dt = float(self.world.config.control_dt)
        next_step = next_publish = next_status = time.perf_counter()
        while not self._stop.is_set():
            if self.state != "running":
                self._show_status()
                self._wake.wait(0.2)
                next_step = next_publish = time.perf_counter()
                continue
            t0 = time.perf_counter()
            self._tick()
            now = time.perf_counter()
            self._step_ms += 0.02 * ((now - t0) * 1e3 - self._step_ms)
            if now >= next_publish:
                next_publish = max(next_publish + 1.0 / PUBLISH_HZ, now)
                self._publish()
                self._publish_ms += 0.1 * ((time.perf_counter() - now) * 1e3 - self._publish_ms)
            if now >= next_status:
                self._show_status()
                next_status = now + 1.0 / STATUS_HZ
            next_step += dt
            ahead = next_step - time.perf_counter()
            if ahead > 0:
                time.sleep(ahead)
            elif ahead < -MAX_LAG:  # far behind (a stall): skip ahead rather than race to catch up
                self.late += 1
                next_step = time.perf_counter()

    def _tick(self) -> None:
        """One control step: the next input, one step of `step_fn`. Bad inputs are dropped, never fatal."""
        inputs = self.inputs.take()
        try:
            obs = self._step_fn(self.world, inputs)
            self.applied += len(inputs)
        except InvalidInputError as exc:  # the world refused before changing anything: step without it
            self.rejected += len(inputs)
            self.last_rejection = str(exc)
            now = time.monotonic()
            if now - self._warned_at > WARN_EVERY:
                log.warning("session %s: dropped input %s: %s", self.name, inputs, exc)
                self._warned_at = now
            obs = self._step_fn(self.world, [])
        self.steps += 1
        self._last_obs = obs

    def _publish(self) -> None:
        """At 30 Hz: poses to the viewer, and a snapshot for `status()` (read by other threads)."""
        world = self.world
        poses = world.poses()
        self._body_pos = {p.name: p.pos for p in poses}
        self.viewer.publish(poses)
        self.viewer.show_presence(bool(world.person.present))  # a phase may bring the person to the table
        d, grab = world.data, world.hand.grab
        self._snapshot = {
            "sim_time": round(float(d.time), 4),
            "joint_pos": {g.name: [round(float(v), 6) for v in d.qpos[g.qpos]] for g in world.index.groups.values()},
            "held": list(grab.groups) if grab is not None else [],  # the robot's groups a person holds
            "holding": grab.body if grab is not None else None,  # the body in the person's hand
            "card_shown": bool(world.person.card_shown),
            "present": bool(world.person.present),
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
