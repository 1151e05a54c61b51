"""What a study writes to its database, written once for both paths: a headless run (`studies.run.runner`) and
a live study session (`studies.run.study_records`). A study's name, and an episode's row.
"""

from __future__ import annotations

from typing import Any

from studies.protocols.protocol import Protocol
from studies.run.session import EpisodeResult


def study_name(protocol: Protocol, seed: int, run: int | None = None) -> str:
    """The name of a study row: `<protocol>-seed<seed>-` and then what tells it from its neighbours.

    A live study is one study per protocol file and seed, however many participants join it over days:
    `-<the protocol's hash, 8 digits>` (a changed file is a new study). A headless run (`run`, the number
    of runs the output folder held before it) is a study of its own: `-run<run>`, which `dyad report`
    takes as the study's name."""
    if run is not None:
        return f"{protocol.name}-seed{seed}-run{run}"
    return f"{protocol.name}-seed{seed}-{protocol.hash[:8]}"


def episode_row(result: EpisodeResult, number: int) -> dict[str, Any]:
    """The row of an ended episode, as `Database.add_episode`'s keyword arguments.

    `number` is the episode's place in the participant's schedule (unique in the session, from 0; a
    session resumed at episode k numbers on from k); `phase_episode` in the data is its number within its
    phase, and `exploration` whether the phase explores: the report's columns of the same names."""
    return {
        "index": number,
        "phase": result.phase,
        "started_at_sim": result.started_at,
        "ended_at_sim": result.started_at + result.duration,
        "outcome": result.outcome,
        "reward": result.reward,
        "success": result.success,
        "data": {**result.data, "phase_episode": result.index, "exploration": result.exploration},
    }
