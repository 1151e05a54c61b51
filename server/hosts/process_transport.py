"""ProcessTransport: a session host as a spawned child process, reached over a multiprocessing pipe.

The default transport of `HostedSession`. Only the child holds its end of the pipe, so the child's death
(kill -9, a native crash) is the app's end's EOF at once.
"""

from __future__ import annotations

import multiprocessing
from typing import Any

from server.hosts.messages import HostSpec


class ProcessTransport:
    kind = "process"

    def __init__(self, context=None):
        self._context = context or multiprocessing.get_context("spawn")
        self.process = None
        self.pid: int | None = None

    def start(self, spec: HostSpec):
        """Start the host; the app's end of its connection (`send`, `recv`, `poll`, `close`)."""
        from server.hosts.host_process import host_main

        ours, theirs = self._context.Pipe(duplex=True)
        self.process = self._context.Process(
            target=host_main, args=(spec, theirs), name=f"host-{spec.name}", daemon=True
        )
        self.process.start()
        theirs.close()  # only the child holds its end: its death is our end's EOF
        self.pid = self.process.pid
        return ours

    @property
    def started(self) -> bool:
        return self.process is not None

    def kill(self) -> None:
        if self.process is not None and self.process.is_alive():
            self.process.kill()
            self.process.join(5)

    def join(self, timeout: float) -> None:
        if self.process is not None:
            self.process.join(timeout)

    @property
    def exitcode(self) -> int | None:
        return None if self.process is None else self.process.exitcode

    def death(self) -> str:
        """What the watcher says of a host whose connection ended without Closed (after `join`)."""
        return f"the session's host (pid {self.pid}) died, exit code {self.exitcode}"

    def info(self) -> dict[str, Any]:
        """The status's `host` entries beyond `snapshot_age_s`."""
        return {"kind": self.kind, "pid": self.pid, "exitcode": self.exitcode}
