"""Run `run_protocol` for many (protocol, seed, folder) at once, `jobs` at a time, each in a spawned process
of the sweeps' standard-library pool (`studies.run.sweep_local`), each folder with its own database: what
the results scripts of the seeds' studies use to show a claim over several seeds in the folder layouts
their figures read. (`dyad run PROTOCOL --seeds A-B` is the sweep of one protocol into one folder.)"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path


def _run(protocol: str, seed: int, out: str) -> float:
    import time

    from studies.run.runner import run_protocol

    t0 = time.monotonic()
    run_protocol(protocol, seed, out, progress=False)
    return time.monotonic() - t0


def run_seeds(runs: Iterable[tuple[str, int, Path]], jobs: int = 2) -> dict[Path, float]:
    """Run each (protocol, seed, out); the wall time [s] of each run by its folder. A failed run is
    reported on stderr and left out of the result."""
    runs = list(runs)
    walls: dict[Path, float] = {}
    if not runs:
        return walls
    with ProcessPoolExecutor(max_workers=max(1, min(jobs, len(runs))), mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(_run, protocol, seed, str(out)): Path(out) for protocol, seed, out in runs}
        for future in as_completed(futures):
            out = futures[future]
            try:
                walls[out] = future.result()
            except Exception as exc:  # the run's own error, or its process died
                print(f"{out}: dyad run failed ({type(exc).__name__}: {exc})", file=sys.stderr)
    return walls
