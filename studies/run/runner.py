"""Headless runs: a protocol with simulated participants, as fast as the CPU allows, fully recorded.

`run_protocol` writes, under the output folder: one MCAP file per session, the SQLite database
(`dyad.db`), a checkpoint per session (`checkpoints/`), the protocol file (`protocols/<name>.toml`) and
`summary.json`. At start it salvages what an interrupted earlier run left behind (`studies.run.recovery`):
their MCAP files are repaired up to the last flush and the sessions marked `recovered`.

With `database` (a URL) the rows go to that database instead of the folder's own `dyad.db`: a sweep's
seeds share one (`studies.run.sweep`). Recovery and the run index then count only the sessions recorded in
the run's own folders (`scope`, default the output folder), so seeds running at once never salvage each
other's running sessions.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from sim.gl import check_rendering
from sim.world import World, WorldConfig
from studies.errors import StudiesError
from studies.participants.profiles import make_participant
from studies.protocols.protocol import Protocol, list_protocols, load_named, load_protocol
from studies.protocols.schedule import compile_schedule
from studies.recording.metadata import recording_metadata
from studies.recording.writer import SessionRecorder
from studies.results.summary import build_summary
from studies.run.checkpoint import Checkpoint
from studies.run.clock import FastClock
from studies.run.learners import make_learner
from studies.run.recovery import recover_interrupted
from studies.run.rows import episode_row, study_name
from studies.run.seeding import learner_rng, participant_rng
from studies.run.session import EpisodeResult, Session
from studies.run.session_log import LogRates, SessionLog
from studies.storage.database import open_database


def resolve_protocol(name_or_path: str) -> Protocol:
    """A protocol by name (`dyad protocols`), or from its file: a reference ending in .toml or holding a
    path separator is a file."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or "/" in name_or_path or os.sep in name_or_path:
        if not path.is_file():
            raise StudiesError(
                f"protocol file {name_or_path} does not exist; give an existing .toml file or a protocol name: "
                f"{', '.join(sorted(list_protocols()))}"
            )
        return load_protocol(path)
    if name_or_path not in list_protocols():
        raise StudiesError(f"unknown protocol {name_or_path!r}; protocols: {sorted(list_protocols())}")
    return load_named(name_or_path)


def check_seed(seed: object) -> None:
    """Refuse a seed numpy's SeedSequence cannot take, before anything is written."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise StudiesError(f"--seed must be an integer >= 0 (numpy SeedSequence entropy), not {seed!r}")


def run_protocol(
    protocol_ref: str,
    seed: int | None,
    out: str | Path,
    participants: int | None = None,
    progress: bool = True,
    world_config: WorldConfig | None = None,
    rates: LogRates | None = None,
    database: str | None = None,
    scope: Sequence[Path] | None = None,
) -> dict[str, Any]:
    protocol = resolve_protocol(protocol_ref)
    seed = protocol.seed if seed is None else seed
    check_seed(seed)  # the arguments, then rendering, before anything is written
    schedule = compile_schedule(protocol, seed)
    if participants is not None and not 1 <= participants <= len(schedule.participants):
        n = len(schedule.participants)
        raise StudiesError(f"--participants must be 1..{n} for protocol {protocol.name!r}, not {participants}")
    world_config = world_config or world_config_for(protocol)
    if world_config.render_cameras:
        check_rendering()  # no OpenGL backend
    out = Path(out)
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    keep_protocol(protocol, out)
    db = open_database(database or f"sqlite:///{(out / 'dyad.db').resolve()}")
    mine = None if database is None and scope is None else [Path(f).resolve() for f in (scope or [out])]
    try:
        for folder in mine or [None]:
            for r in recover_interrupted(db, folder):
                what = f"recovered interrupted session {r.session_id}: {r.messages} messages in {r.mcap}"
                print(what, file=sys.stderr)
        plan = schedule.participants
        if participants is not None:
            plan = plan[:participants]
        run_index = _finished_sessions(db, mine)
        study = db.create_study(study_name(protocol, seed, run_index), protocol.name, protocol.hash, protocol.version)
        world = World(world_config)
        model_hash = None
        results: dict[str, list[EpisodeResult]] = {}
        run: dict[str, Any] = {"world": world, "learners": {}, "participants": {}, "out": out}
        learner = None
        total = sum(len(p.episodes) for p in plan)
        bar = _progress(total, progress, protocol.name)
        for ps in plan:
            if learner is None or ps.reset_learner:
                learner = make_learner(protocol, learner_rng(seed, ps.index))
            rng = participant_rng(seed, ps.index)
            person = make_participant(ps.profile or "naive", ps.code, rng, world.config.control_dt)
            prow = db.add_participant(study.id, ps.code, ps.role, group=ps.group, profile=ps.profile, status="active")
            srow = db.create_session(prow.id, seed, protocol.hash)
            mcap = (out / f"{study.name}_{ps.code}_s{srow.id}.mcap").resolve()
            db.update_session_status(srow.id, "running", mcap_path=str(mcap))
            if model_hash is None:
                world.reset(protocol.scenario, 0)
                model_hash = world.model_hash
            metadata = recording_metadata(protocol, seed, ps, study=study.name, session_id=srow.id, model=model_hash)
            with SessionRecorder.open(mcap, metadata) as recorder:
                log = SessionLog(recorder, world, ps.code, protocol.learner.kind, rates or LogRates())

                def on_end(result: EpisodeResult, ckpt: Checkpoint, srow=srow, ps=ps) -> None:
                    db.add_episode(srow.id, **episode_row(result, ckpt.cursor - 1))
                    ckpt.save(out / "checkpoints" / f"{study.name}_{ps.code}.npz")
                    bar.update(1)

                session = Session(world, learner, person, ps, protocol.scenario, log, FastClock(), seed, on_end)
                results[ps.code] = session.run()
                run["learners"][ps.code], run["participants"][ps.code] = learner, person
            db.update_session_status(srow.id, "completed")
            db.set_participant_status(prow.id, "completed")
        bar.close()
        summary = build_summary(protocol, seed, results, run)
        world.close()
        (out / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
        return summary
    finally:
        db.close()


def _finished_sessions(db, folders: list[Path] | None) -> int:
    """Sessions that ended (completed or recovered): the run index. With `folders`, only those recorded there."""
    rows = db.sessions_with_status("completed") + db.sessions_with_status("recovered")
    if folders is None:
        return len(rows)
    return sum(1 for r in rows if r.mcap_path and Path(r.mcap_path).parent in folders)


def keep_protocol(protocol: Protocol, out: Path) -> None:
    """The protocol file beside its run, `protocols/<name>.toml`: the folder says what ran (the report
    reads its chance levels there, a protocol outside the registry included)."""
    if protocol.source is None or not protocol.source.is_file():
        return
    text = protocol.source.read_bytes()
    kept = out / "protocols" / f"{protocol.name}.toml"
    if not kept.is_file() or kept.read_bytes() != text:
        kept.parent.mkdir(exist_ok=True)
        kept.write_bytes(text)


def world_config_for(protocol: Protocol, base: WorldConfig | None = None) -> WorldConfig:
    """The WorldConfig a protocol's sessions run in: `base` (default `WorldConfig()`) with what the
    protocol's `[world]` section sets (camera image size, image rate). Headless runs and live study
    sessions both build their world from this."""
    return replace(base or WorldConfig(), **protocol.world.world_config_overrides())


def _progress(total: int, enabled: bool, name: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=name, unit="episode", disable=not enabled, file=sys.stderr)
