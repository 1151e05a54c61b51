"""RayTransport: a session host as a Ray actor on any node of a cluster, running the same host loop.

The actor (`SessionHostActor`) runs `host_main` in a thread of its own over an in-actor connection (two
queues, `QueueConnection`) in place of the pipe; the app reaches it through `RayConnection`, which offers
the pipe's `send`/`recv`/`poll`/`close` to `HostedSession`, so the messages, the sender and the watcher are
those of a process host. The actor asks for `num_cpus` (a session's measured cost,
`Settings.session_cpus`) and is never restarted: a lost session is resumed by the participant's reload
from its checkpoint, not by Ray. A dead actor or node (`ray.exceptions.RayActorError`) is the pipe's EOF:
the watcher marks the session failed and salvages its recording. On its node the viewer listens on
0.0.0.0 and is reached at the node's IP (`ray.util.get_node_ip_address()`); the viewer key keeps it
closed to anyone but the app's relay. The spec's data folder and database URL must be reachable from
every node (docs/cluster.md "Live sessions on a cluster").
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import queue
import threading
import time
from typing import Any

from server.errors import ServerError
from server.hosts.messages import HostSpec

log = logging.getLogger(__name__)

PULL_S = 0.5  # [s] the longest one pull of the host's messages waits in the actor
_EOF = "__host_connection_closed__"  # put by a closing end: the other end's recv raises EOFError
_ACTOR_CLASS = None  # ray.remote(SessionHostActor), made once


class RayEngineError(ServerError):
    """The studio cannot reach the Ray cluster its settings name."""


def connect_ray(address: str | None) -> bool:
    """Join the Ray cluster at `address` (None: start a local Ray); True when this call initialised Ray (the
    caller then shuts it down). RayEngineError, naming what to give, when no cluster answers there."""
    from studies.errors import StudiesError
    from studies.run.sweep_ray import check_ray

    try:
        check_ray(address)
    except StudiesError as exc:
        raise RayEngineError(str(exc).replace("--address", "the Ray address", 1)) from None
    import ray

    if ray.is_initialized():
        return False
    options: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False}
    if address is None:
        options["include_dashboard"] = False
    try:
        ray.init(address=address, **options)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise RayEngineError(f"the Ray address {address}: cannot join the Ray cluster: {exc}") from None
    return True


class QueueConnection:
    """One end of an in-actor connection: what the host loop calls `conn`, over two queues."""

    def __init__(self, incoming: queue.Queue, outgoing: queue.Queue):
        self._in, self._out = incoming, outgoing
        self._pending: Any = None
        self._closed = False

    def send(self, message) -> None:
        if self._closed:
            raise OSError("the connection is closed")
        self._out.put(message)

    def poll(self, timeout: float = 0.0) -> bool:
        if self._pending is None:
            try:
                self._pending = self._in.get(timeout=timeout) if timeout > 0 else self._in.get_nowait()
            except queue.Empty:
                return False
        return True

    def recv(self):
        if self._pending is None:
            self._pending = self._in.get()
        message = self._pending
        if message == _EOF:  # kept: every later recv ends too, as a pipe's does
            raise EOFError("the other end closed")
        self._pending = None
        return message

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._out.put(_EOF)


class SessionHostActor:
    """A session host on a Ray node (made a Ray actor by `RayTransport`; several methods run at once)."""

    def __init__(self, spec: HostSpec):
        import ray

        from server.hosts.host_process import host_main

        self.where = {"node_id": ray.get_runtime_context().get_node_id(), "node_ip": ray.util.get_node_ip_address()}
        self.where["pid"] = os.getpid()
        spec = dataclasses.replace(spec, viewer_host=self.where["node_ip"], viewer_bind="0.0.0.0")
        to_host, from_host = queue.Queue(), queue.Queue()
        self._app = QueueConnection(from_host, to_host)
        host_end = QueueConnection(to_host, from_host)
        self._thread = threading.Thread(target=host_main, args=(spec, host_end), name=f"host-{spec.name}", daemon=True)
        self._thread.start()

    def node(self) -> dict[str, Any]:
        return dict(self.where)

    def push(self, messages: list) -> None:
        for message in messages:
            self._app.send(message)

    def pull(self, timeout: float) -> tuple[list, bool]:
        """The host's messages waiting now (or the first within `timeout` [s]), and whether its end closed."""
        out: list = []
        try:
            if self._app.poll(timeout):
                out.append(self._app.recv())
                while self._app.poll(0):
                    out.append(self._app.recv())
        except EOFError:
            return out, True
        return out, False

    def close(self) -> None:
        """The app's end closes: the host stops its session as it does when its app dies."""
        self._app.close()


class RayConnection:
    """The app's end of a Ray host's connection: the pipe's interface; a lost actor is its EOF."""

    def __init__(self, actor, transport: RayTransport):
        self._actor, self._transport = actor, transport
        self._buffer: list = []
        self._inflight = None  # the pull under way (kept across a poll that timed out: its messages are ours)
        self._ended = False

    def _lost(self, exc: BaseException) -> EOFError:
        # Any RayError, ActorUnavailableError too (the actor's socket closed): with no restarts it is not
        # coming back, and the watcher's `join` kills it should it still run, before its recording is salvaged.
        self._ended = True
        self._transport.lost = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        return EOFError(self._transport.lost)

    def send(self, message) -> None:
        import ray

        try:
            ray.get(self._actor.push.remote([message]))
        except ray.exceptions.RayError as exc:
            raise self._lost(exc) from exc

    def poll(self, timeout: float = 0.0) -> bool:
        """Whether a message (or the end) is there within `timeout` [s], pulling as long as that allows."""
        deadline = time.monotonic() + max(timeout, 0.0)
        while not self._pull_once(max(0.0, deadline - time.monotonic())):
            if time.monotonic() >= deadline:
                return False
        return True

    def _pull_once(self, timeout: float) -> bool:
        import ray

        if self._buffer or self._ended:
            return True
        if self._inflight is None:
            self._inflight = self._actor.pull.remote(min(PULL_S, timeout))
        ready, _ = ray.wait([self._inflight], timeout=timeout)
        if not ready:
            return False
        ref, self._inflight = self._inflight, None
        try:
            messages, closed = ray.get(ref)
        except ray.exceptions.RayError as exc:
            self._lost(exc)
            return True
        self._buffer.extend(messages)
        self._ended = self._ended or closed
        if self._transport.where is None and messages:
            self._transport.fetch_where()
        return bool(self._buffer) or self._ended

    def recv(self):
        while not self.poll(PULL_S):
            pass
        if self._buffer:
            return self._buffer.pop(0)
        raise EOFError(self._transport.lost or "the host's end closed")

    def close(self) -> None:
        with contextlib.suppress(Exception):  # Ray already shut down: nothing to tell
            self._actor.close.remote()


class RayTransport:
    """Starts a session host as a Ray actor asking for `num_cpus`; `options`: further actor options (a
    scheduling strategy, custom resources)."""

    kind = "ray"

    def __init__(self, num_cpus: float, options: dict[str, Any] | None = None):
        self.num_cpus = num_cpus
        self.options = dict(options or {})
        self.actor = None
        self.pid: int | None = None
        self.where: dict[str, Any] | None = None
        self.lost: str | None = None  # why the actor was lost

    def start(self, spec: HostSpec) -> RayConnection:
        import ray

        global _ACTOR_CLASS
        if _ACTOR_CLASS is None:
            _ACTOR_CLASS = ray.remote(SessionHostActor)
        actor_class = _ACTOR_CLASS
        options = dict(num_cpus=self.num_cpus, max_restarts=0, max_task_retries=0, max_concurrency=4)
        options.update(self.options)
        self.actor = actor_class.options(**options).remote(spec)
        return RayConnection(self.actor, self)

    def fetch_where(self) -> None:
        import ray

        try:
            self.where = ray.get(self.actor.node.remote(), timeout=10)
            self.pid = self.where["pid"]
        except ray.exceptions.RayError:
            pass

    @property
    def started(self) -> bool:
        return self.actor is not None

    def kill(self) -> None:
        """End the actor (its CPU back to the cluster); a lost one is left as it is."""
        if self.actor is None:
            return
        import ray

        with contextlib.suppress(Exception):  # already gone, or Ray shut down
            ray.kill(self.actor, no_restart=True)

    def join(self, timeout: float) -> None:
        """After the host's Closed (its session stopped and recorded) or its loss: the actor ended."""
        self.kill()

    @property
    def exitcode(self) -> int | None:
        return None

    def death(self) -> str:
        where = self.where or {}
        node = (where.get("node_id") or "?")[:12]
        return f"the session's host (Ray actor on node {node}, pid {where.get('pid')}) was lost: {self.lost}"

    def info(self) -> dict[str, Any]:
        where = self.where or {}
        return {"kind": self.kind, "exitcode": None, "node_id": where.get("node_id"), "node_ip": where.get("node_ip")}
