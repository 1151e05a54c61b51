"""Seed sweeps: one protocol over many seeds, on local processes or a Ray cluster, into one folder and one database.

`run_sweep` writes `DIR/seed-<S>/` per seed (its `summary.json`, recordings, checkpoints, protocol file) and
`DIR/sweep.json` (every seed's status and key results; for the seeds' protocols, on how many seeds each
claim of the paper holds, by the results scripts' own checks: `studies.run.sweep_claims`). Every seed's
rows go to one database (`--database`, default `DIR/dyad.db`). A seed whose folder holds a `summary.json`
of the same protocol hash is finished and skipped; a folder without one was interrupted and is run again
(`run_protocol` salvages what it left). Engines: `local` (`studies.run.sweep_local`), `ray`
(`studies.run.sweep_ray`).
"""

from __future__ import annotations

import json
import re
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sim.gl import check_rendering
from studies.errors import StudiesError
from studies.protocols.protocol import Protocol
from studies.protocols.schedule import compile_schedule
from studies.run.runner import check_seed, resolve_protocol, world_config_for
from studies.run.sweep_claims import count_claims, key_results
from studies.storage.database import open_database

SWEEP_VERSION = 1
ENGINES = ("local", "ray")
SEEDS_FORM = "seeds >= 0 as A-B (0-9) or a list of seeds and ranges (0,3,5-9)"


@dataclass
class SeedOutcome:
    """How one seed of a sweep went: `ran` now, `skipped` (finished before) or `failed` (with `error`)."""

    seed: int
    status: str
    summary: dict[str, Any] | None = None
    wall_s: float | None = None  # [s] the seed's run, where it ran
    error: str | None = None
    node: str | None = None  # the Ray node it ran on (ray engine)


def parse_seeds(text: str) -> list[int]:
    """`A-B` or a comma list of seeds and ranges (`0,3,5-9`) as the sorted seeds, each once."""
    seeds: set[int] = set()
    for part in str(text).split(","):
        m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if m is None:
            raise StudiesError(f"--seeds takes {SEEDS_FORM}, not {text!r}")
        first, last = int(m[1]), int(m[2] if m[2] is not None else m[1])
        if last < first:
            raise StudiesError(f"--seeds {part.strip()}: a range A-B needs A <= B; give {last}-{first}")
        seeds.update(range(first, last + 1))
    return sorted(seeds)


def seed_folder(out: Path, seed: int) -> Path:
    return Path(out) / f"seed-{seed}"


def default_database(out: str | Path) -> str:
    """The sweep's database unless `--database` says: `sqlite:///DIR/dyad.db`, absolute."""
    return f"sqlite:///{(Path(out) / 'dyad.db').resolve()}"


def absolute_database(url: str) -> str:
    """A relative SQLite file made absolute: the seeds' processes (Ray's workers) may not share our cwd."""
    from sqlalchemy import make_url
    from sqlalchemy.exc import ArgumentError

    try:
        parsed = make_url(url)
    except ArgumentError as exc:
        raise StudiesError(f"--database must be a URL (sqlite:///FILE, postgresql://...), not {url!r}") from exc
    name = parsed.database
    if parsed.get_backend_name() != "sqlite":
        return url
    if name in (None, "", ":memory:"):
        raise StudiesError("--database: an in-memory SQLite database cannot be shared by a sweep's processes")
    if Path(name).is_absolute():
        return url
    return parsed.set(database=str(Path(name).resolve())).render_as_string(hide_password=False)


def finished_summary(folder: Path, protocol: Protocol) -> dict[str, Any] | None:
    """The seed's summary.json when it finished this protocol (same hash), else None."""
    try:
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    return summary if summary.get("protocol_hash") == protocol.hash else None


def run_sweep(
    protocol_ref: str,
    seeds: list[int],
    out: str | Path,
    engine: str = "local",
    jobs: int | None = None,
    address: str | None = None,
    database: str | None = None,
    participants: int | None = None,
    progress: bool = True,
    max_retries: int = 3,
) -> dict[str, Any]:
    """Run `protocol_ref` for every seed not finished yet; write and return sweep.json's content."""
    protocol = resolve_protocol(protocol_ref)
    if engine not in ENGINES:
        raise StudiesError(f"--engine must be one of {', '.join(ENGINES)}, not {engine!r}")
    if not seeds:
        raise StudiesError(f"--seeds names no seed; give {SEEDS_FORM}")
    for seed in seeds:
        check_seed(seed)
    if jobs is not None and jobs < 1:
        raise StudiesError(f"--jobs must be an integer >= 1, not {jobs}")
    if engine != "ray" and address is not None:
        raise StudiesError("--address is a Ray head's address: give it with --engine ray")
    if participants is not None:
        n = len(compile_schedule(protocol, seeds[0]).participants)
        if not 1 <= participants <= n:
            raise StudiesError(f"--participants must be 1..{n} for protocol {protocol.name!r}, not {participants}")
    is_file = protocol.source is not None and Path(protocol_ref).is_file()
    ref = str(Path(protocol_ref).resolve()) if is_file else protocol_ref  # the same file from any process
    out = Path(out).resolve()
    url = absolute_database(database) if database else default_database(out)
    if engine == "ray":
        from studies.run.sweep_ray import check_ray

        check_ray(address)  # Ray installed, the head answering: before anything is written
    if address is None and world_config_for(protocol).render_cameras:
        check_rendering()  # the seeds run on this machine: no OpenGL backend is said once, before any is written
    out.mkdir(parents=True, exist_ok=True)
    db = open_database(url)  # made (tables, schema) once here, before the seeds open it at once
    try:
        outcomes: dict[int, SeedOutcome] = {}
        for seed in seeds:
            summary = finished_summary(seed_folder(out, seed), protocol)
            if summary is not None:
                outcomes[seed] = SeedOutcome(seed, "skipped", summary)
        todo = [s for s in seeds if s not in outcomes]
        bar = _SweepProgress(db, protocol, todo, participants, progress)
        t0 = time.monotonic()
        run = _engine(engine, ref, todo, out, url, db, jobs, address, participants, max_retries, bar.poll)
        for outcome in run:
            outcomes[outcome.seed] = outcome
            bar.seed_done(outcome)
        bar.close()
        wall = time.monotonic() - t0
    finally:
        db.close()
    result = sweep_record(protocol, engine, url, [outcomes[s] for s in seeds], wall)
    (out / "sweep.json").write_text(json.dumps(result, indent=2, sort_keys=True) + "\n")
    return result


def _engine(engine, ref, todo, out, url, db, jobs, address, participants, max_retries, poll) -> Iterator[SeedOutcome]:
    # The driver keeps the one connection `db` it opened: a second open_database of the same SQLite file
    # in this process would be a second set of POSIX locks to keep apart.
    if not todo:
        return iter(())
    if engine == "ray":
        from studies.run.sweep_ray import run_ray

        return run_ray(ref, todo, out, url, db, address, jobs, participants, max_retries, poll)
    from studies.run.sweep_local import run_local

    return run_local(ref, todo, out, url, jobs, participants, poll)


def sweep_record(
    protocol: Protocol, engine: str, url: str, outcomes: list[SeedOutcome], wall_s: float
) -> dict[str, Any]:
    """sweep.json: the sweep, every seed's status and key results, and the claims' counts."""
    from sqlalchemy import make_url

    return {
        "sweep_version": SWEEP_VERSION,
        "protocol": protocol.name,
        "protocol_version": protocol.version,
        "protocol_hash": protocol.hash,
        "engine": engine,
        "database": make_url(url).render_as_string(hide_password=True),
        "wall_s": round(wall_s, 3),
        "seeds": [
            {
                "seed": o.seed,
                "status": o.status,
                "folder": f"seed-{o.seed}",
                "wall_s": None if o.wall_s is None else round(o.wall_s, 3),
                "node": o.node,
                "error": o.error,
                "key_results": None if o.summary is None else key_results(o.summary),
            }
            for o in outcomes
        ],
        "claims": count_claims(protocol.name, [(o.seed, o.summary) for o in outcomes if o.summary is not None]),
    }


class _SweepProgress:
    """The terminal's bar (stderr): seeds done of those to run, and episodes, counted from the shared database."""

    def __init__(self, db, protocol: Protocol, seeds: list[int], participants: int | None, enabled: bool):
        from sqlalchemy import func, select
        from tqdm import tqdm

        from studies.storage.models import StudySession

        self.db, self.enabled = db, enabled and bool(seeds)
        with db.engine.connect() as conn:
            self.after = conn.execute(select(func.max(StudySession.id))).scalar() or 0  # sessions before the sweep
        plans = [compile_schedule(protocol, s).participants[:participants] for s in seeds]
        self.episodes = sum(len(p.episodes) for plan in plans for p in plan)
        self.bar = tqdm(total=len(seeds), desc=protocol.name, unit="seed", disable=not self.enabled, file=sys.stderr)
        self.last = 0.0

    def poll(self) -> None:
        if not self.enabled or time.monotonic() - self.last < 0.5:
            return
        from sqlalchemy import func, select

        from studies.storage.models import Episode

        self.last = time.monotonic()
        with self.db.engine.connect() as conn:
            n = conn.execute(select(func.count()).select_from(Episode).where(Episode.session_id > self.after)).scalar()
        self.bar.set_postfix_str(f"{min(n, self.episodes)}/{self.episodes} episodes", refresh=True)

    def seed_done(self, outcome: SeedOutcome) -> None:
        if outcome.status == "failed":
            print(f"seed {outcome.seed} failed: {outcome.error}", file=sys.stderr)
        self.last = 0.0
        self.poll()
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()
