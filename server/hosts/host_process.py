"""The session host's main: a child process that builds one live session from its spec and serves it.

It owns the session's world, learner, recorder and viewer (`LiveSession` or `StudyLiveSession`, the same
thread as in-process). Its main thread reads the app's messages and pushes a `Snapshot` every
1/`snapshot_hz` s and right after each control (with what `server.hosts.host_views` reads of the
participant's panel and the learner); it never waits on the app. When the app's end of the
pipe closes (the app died), it stops the session as a stop would, so the recording is closed and the
row marked; so does SIGTERM, and a session that ends by itself (a failure, the linger after its last
episode) ends its host. SIGINT is ignored: a Ctrl-C in the app's terminal reaches the whole process
group, and the app stops its hosts itself, in order. The same loop runs in a thread of a Ray actor
(`server.hosts.ray_host`) over an in-actor connection; signals are then Ray's, not the host's (Python
lets only a main thread install handlers).
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from typing import Any

from server.errors import SessionStateError
from server.hosts import host_views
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

log = logging.getLogger(__name__)

ENDED = ("stopped", "failed")  # the session's thread is done: the host has nothing left to serve


def build_session(spec: HostSpec):
    """The live session the spec describes, not yet opened."""
    options: dict[str, Any] = dict(name=spec.name, viewer_port=spec.viewer_port, queue_size=spec.queue_size)
    if spec.viewer_key is not None:
        options["viewer_key"] = spec.viewer_key
    if spec.viewer_bind != "127.0.0.1":  # a host on another node: its viewer listens there, the key guards it
        from functools import partial

        from server.viewer.scene_viewer import SceneViewer

        options["viewer_factory"] = partial(SceneViewer, host=spec.viewer_bind)
    if spec.kind == "study":
        from server.hosts.host_records import HostRecords
        from server.live.study_session import StudyLiveSession

        return StudyLiveSession(spec.plan, HostRecords(spec.data_dir, spec.database_url), **options)
    from server.live.registry import default_world_factory
    from server.live.session import LiveSession

    return LiveSession(default_world_factory(spec.scenario, spec.seed, spec.person_present), **options)


def host_main(spec: HostSpec, conn) -> None:
    """The child's entry point (multiprocessing target), or a Ray actor's host thread's."""
    terminated = threading.Event()
    if threading.current_thread() is threading.main_thread():  # a process of its own: its signals are ours
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, lambda signum, frame: terminated.set())  # the loop then stops the session
    logging.basicConfig(level=logging.WARNING, format=f"host {spec.name} %(levelname)s %(name)s: %(message)s")
    try:
        live = build_session(spec).open()
    except Exception as exc:
        conn.send(OpenFailed(f"{type(exc).__name__}: {exc}"))
        conn.close()
        return
    conn.send(
        Opened(
            os.getpid(), spec.viewer_host, live.viewer_port, getattr(live, "viewer_key", spec.viewer_key),
            live.robot, live.rules, getattr(live, "record", None), getattr(live.viewer, "scene", None),
            getattr(live.world, "config", None), getattr(live.viewer, "drag_targets", None),
            host_views.instructions(live.viewer), host_views.control_ids(live.viewer),
        )
    )  # fmt: skip
    loop = _HostLoop(live, spec, conn, terminated)
    try:
        loop.serve()
    finally:
        live.stop()
        try:
            conn.send(loop.snapshot())
            conn.send(Closed())
        except (OSError, EOFError):  # the app is gone: nobody to tell
            pass
        conn.close()


class _HostLoop:
    def __init__(self, live, spec: HostSpec, conn, terminated: threading.Event):
        self.live, self.conn, self.terminated = live, conn, terminated
        self.period = 1.0 / spec.snapshot_hz
        self.acked = 0  # the last control applied
        self.error: str | None = None  # the last control refused
        self.learner: dict[str, Any] | None = None  # the learner's summary as last read

    def serve(self) -> None:
        """Until the app says stop or goes away, SIGTERM, or the session ends by itself (a failure, the
        linger after its last episode): apply the app's messages, push snapshots."""
        live, conn = self.live, self.conn
        due = 0.0
        while not self.terminated.is_set() and live.state not in ENDED:
            if conn.poll(max(0.0, due - time.monotonic())):
                try:
                    message = conn.recv()
                except (EOFError, OSError):
                    return  # the app died: stop the session (host_main's finally)
                if isinstance(message, Control):
                    self.acked = message.seq
                    if message.action == "stop":
                        return
                    self.error = _apply(live, message.action)
                    due = 0.0  # tell the app at once
                elif isinstance(message, Submit):
                    live.submit(message.event)
                elif isinstance(message, Note):
                    getattr(live, "note_telemetry", lambda report: None)(message.report)
                elif isinstance(message, Observe):
                    try:
                        conn.send(Observed(message.seq, live.last_observation))
                    except (OSError, EOFError):
                        return
                if time.monotonic() < due:  # a flood of inputs still lets the snapshots out
                    continue
            try:
                conn.send(self.snapshot())
            except (OSError, EOFError):
                return
            due = time.monotonic() + self.period

    def snapshot(self) -> Snapshot:
        live = self.live
        try:  # read while the session's thread learns: a summary caught mid-change waits for the next one
            self.learner = host_views.learner_summary(live)
        except Exception:
            log.debug("session %s: the learner's summary could not be read this time", live.name, exc_info=True)
        panel = host_views.panel(live.viewer)
        return Snapshot(self.acked, time.time(), live.status(), live.body_positions(), self.error, panel, self.learner)


def _apply(live, action: str) -> str | None:
    try:
        if action == "ready":
            ready = getattr(live, "ready", None)
            if ready is not None:
                ready()
        else:
            getattr(live, action)()
    except SessionStateError as exc:
        return str(exc)
    return None
