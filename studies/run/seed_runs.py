"""Run `dyad run PROTOCOL --seed S --out DIR` for many (protocol, seed, folder) at once, `jobs` at a time,
each in its own process (one core each): what the results scripts of the seeds' studies use to show a
claim over several seeds."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterable
from pathlib import Path


def run_seeds(runs: Iterable[tuple[str, int, Path]], jobs: int = 2) -> dict[Path, float]:
    """Run each (protocol, seed, out) with `dyad run ... --quiet`; the wall time [s] of each run by its
    folder. A failed run is reported on stderr and left out of the result."""
    pending, running, walls = list(runs), {}, {}
    while pending or running:
        while pending and len(running) < max(1, jobs):
            protocol, seed, out = pending.pop(0)
            cmd = [sys.executable, "-m", "server.cli", "run", protocol, "--seed", str(seed), "--out", str(out)]
            running[Path(out)] = (subprocess.Popen([*cmd, "--quiet"]), time.monotonic())
        for out, (proc, t0) in list(running.items()):
            if proc.poll() is not None:
                del running[out]
                if proc.returncode:
                    print(f"{out}: dyad run failed ({proc.returncode})", file=sys.stderr)
                else:
                    walls[out] = time.monotonic() - t0
        time.sleep(0.5)
    return walls
