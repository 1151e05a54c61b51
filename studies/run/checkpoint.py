"""Checkpoints at episode boundaries: world state, learner state and the protocol cursor, versioned."""

from __future__ import annotations

import io
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim.world import WorldState
from studies.errors import StudiesError
from studies.storage.private_files import write_private

CHECKPOINT_VERSION = 1


@dataclass
class Checkpoint:
    world: WorldState
    learner: dict[str, Any]
    participant: str
    cursor: int  # index of the next episode in the participant's schedule

    def save(self, path: str | Path) -> None:
        meta = {
            "version": CHECKPOINT_VERSION,
            "learner": self.learner,
            "participant": self.participant,
            "cursor": self.cursor,
            "world": {k: v for k, v in asdict(self.world).items() if k != "physics"},
        }
        buf = io.BytesIO()
        np.savez(buf, physics=self.world.physics, meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
        tmp = Path(path).with_suffix(".tmp")
        write_private(tmp, buf.getvalue())  # 0600: a participant's state
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path) -> Checkpoint:
        with np.load(path) as z:
            meta = json.loads(z["meta"].tobytes())
            physics = z["physics"].copy()
        if meta.get("version") != CHECKPOINT_VERSION:
            raise StudiesError(f"{path}: checkpoint version {meta.get('version')} (this is {CHECKPOINT_VERSION})")
        world = WorldState(physics=physics, **meta["world"])
        return cls(world, meta["learner"], meta["participant"], meta["cursor"])
