"""Episode judges: the study's side of an episode's end. An explicit registry, chosen by the phase's
`judge` param; learners never see this. When the world says an episode is over is the scenario's
termination (sim/scenarios.py, read through the world's accessors); a judge turns it into an
`EpisodeOutcome` against what the phase expects.

A judge's verdict ends the episode `linger` seconds later, which leaves time for the person's reaction
(the white card after a drop).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from learning.learner import EpisodeOutcome
from sim.world import World
from studies.errors import StudiesError


class NoJudge:
    """The learner or the timeout ends the episode."""

    linger = 0.0

    def begin(self, world: World, params: Mapping[str, Any]) -> None:
        pass

    def verdict(self, world: World) -> EpisodeOutcome | None:
        return None


class CanDropJudge:
    """Pick-and-place: the scenario's `can_dropped` termination (sim/scenarios.py) for the episode's can,
    outcome `box1`, `box2` or `table`; success when it is the `box` the phase expects."""

    linger = 2.5  # [s]

    def begin(self, world: World, params: Mapping[str, Any]) -> None:
        self.can = params["can"]
        self.expected = params.get("box")
        self.termination = world.termination("can_dropped", can=self.can)

    def verdict(self, world: World) -> EpisodeOutcome | None:
        where = self.termination.get_termination(world)
        if where is None:
            return None
        success = None if self.expected is None else where == self.expected
        return EpisodeOutcome(where, 0.0, success, {"can": self.can, "expected": self.expected})


JUDGES: dict[str, Callable[[], object]] = {"none": NoJudge, "can_dropped": CanDropJudge}


def make_judge(params: Mapping[str, Any]):
    name = params.get("judge", "none")
    if name not in JUDGES:
        raise StudiesError(f"unknown episode judge {name!r}; judges: {sorted(JUDGES)}")
    return JUDGES[name]()
