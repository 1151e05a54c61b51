"""Episode judges: how the session tells, from the world's ground truth, that an episode is over and
how it went. An explicit registry, chosen by the phase's `judge` param; learners never see this.

A judge's verdict ends the episode `linger` seconds later, which leaves time for the person's reaction
(the white card after a drop).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from learning.learner import EpisodeOutcome
from sim.scenarios import BOX1_XY, BOX2_XY, KATANA_TABLE_TOP
from sim.world import World
from studies.errors import StudiesError

BOXES = {"box1": BOX1_XY, "box2": BOX2_XY}


class NoJudge:
    """The learner or the timeout ends the episode."""

    linger = 0.0

    def begin(self, world: World, params: Mapping[str, Any]) -> None:
        pass

    def verdict(self, world: World) -> EpisodeOutcome | None:
        return None


class CanDropJudge:
    """Pick-and-place: over once the episode's can, having been lifted, comes to rest in a box or on
    the table. Outcome `box1`, `box2` or `table`; success when it is the `box` the phase expects."""

    linger = 2.5  # [s]

    def begin(self, world: World, params: Mapping[str, Any]) -> None:
        self.world = world
        self.can = params["can"]
        self.expected = params.get("box")
        self.lifted = False
        self.still_since: float | None = None

    def verdict(self, world: World) -> EpisodeOutcome | None:
        adr = world.index.free_qpos[self.can]
        pos = world.data.qpos[adr : adr + 3]
        speed = float(
            np.linalg.norm(world.data.qvel[world.model.jnt_dofadr[world.model.body(self.can).jntadr[0]] :][:3])
        )
        in_persons_hand = world.hand.grab is not None and world.hand.grab.body == self.can
        if in_persons_hand:
            return None  # a hand-over is not a pick: only the robot's lift counts
        if pos[2] > KATANA_TABLE_TOP + 0.05 + 0.06:
            self.lifted = True
        if not self.lifted:
            return None
        if speed > 0.02 or pos[2] > KATANA_TABLE_TOP + 0.09:
            self.still_since = None
            return None
        t = float(world.data.time)
        if self.still_since is None:
            self.still_since = t
        if t - self.still_since < 0.3:
            return None
        where = next(
            (name for name, (bx, by) in BOXES.items() if abs(pos[0] - bx) < 0.07 and abs(pos[1] - by) < 0.07),
            "table",
        )
        success = None if self.expected is None else where == self.expected
        return EpisodeOutcome(where, 0.0, success, {"can": self.can, "expected": self.expected})


JUDGES: dict[str, Callable[[], object]] = {"none": NoJudge, "can_dropped": CanDropJudge}


def make_judge(params: Mapping[str, Any]):
    name = params.get("judge", "none")
    if name not in JUDGES:
        raise StudiesError(f"unknown episode judge {name!r}; judges: {sorted(JUDGES)}")
    return JUDGES[name]()
