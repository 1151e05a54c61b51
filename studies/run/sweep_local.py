"""The `local` engine of a sweep: each seed a `run_protocol` in a process of a standard-library pool.

The pool's processes are spawned, not forked: MuJoCo's EGL context and the driver's database connections
must not be copied into a child. `jobs` processes at once (default: the CPU count), each writing its seed's
folder and the sweep's one database.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from studies.run.sweep import SeedOutcome, seed_folder

POLL_S = 0.5  # [s] between progress updates while seeds run


def run_seed(protocol_ref: str, seed: int, folder: str, database: str, participants: int | None) -> dict[str, Any]:
    """One seed in its folder, rows to the sweep's database: its summary and wall time [s]."""
    from studies.run.runner import run_protocol

    t0 = time.monotonic()
    summary = run_protocol(protocol_ref, seed, folder, participants, progress=False, database=database)
    return {"summary": summary, "wall_s": time.monotonic() - t0}


def run_local(
    protocol_ref: str,
    seeds: list[int],
    out: Path,
    database: str,
    jobs: int | None,
    participants: int | None,
    poll: Callable[[], None],
) -> Iterator[SeedOutcome]:
    """Run the seeds `jobs` at a time; each seed's outcome as it ends (a failed one says why)."""
    workers = min(len(seeds), jobs or os.cpu_count() or 1)
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        running = {
            pool.submit(run_seed, protocol_ref, s, str(seed_folder(out, s)), database, participants): s for s in seeds
        }
        while running:
            done, _ = wait(running, timeout=POLL_S, return_when=FIRST_COMPLETED)
            poll()
            for future in done:
                seed = running.pop(future)
                try:
                    result = future.result()
                except Exception as exc:  # the seed's own error, or its process died (BrokenProcessPool)
                    yield SeedOutcome(seed, "failed", error=f"{type(exc).__name__}: {exc}")
                else:
                    yield SeedOutcome(seed, "ran", result["summary"], result["wall_s"])
