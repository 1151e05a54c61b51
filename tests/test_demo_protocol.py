"""The demo protocol (`dyad serve`'s default study) does what its instructions say: its scripted Katana
picks the red can up at the pick-up place, carries it and puts it in box 1, in a round long enough to
watch and within the phase's timeout. Run in the simulator with the protocol's own learner config."""

from __future__ import annotations

import numpy as np
import pytest

from learning.learner import EpisodeInfo
from sim.scenarios import BOX1_XY, CanDropped
from sim.world import World
from studies.protocols.protocol import load_named
from studies.protocols.schedule import compile_schedule
from studies.run.learners import LEARNERS
from studies.run.runner import world_config_for


@pytest.fixture(scope="module", params=["train", "test"])
def demo_round(request):
    protocol = load_named("demo")
    episodes = [e for p in compile_schedule(protocol, 0).participants for e in p.episodes]
    episode = next(e for e in episodes if e.phase == request.param)
    phase = next(p for p in protocol.phases if p.name == request.param)
    assert episode.params["placement_by"] == "world"  # the can stands at the pick-up place
    world = World(world_config_for(protocol))
    placement = {p.object: (p.x, p.y) for p in episode.placements}
    obs = world.reset(protocol.scenario, 0, placement, episode.person_present)
    learner = LEARNERS["scripted"](protocol, np.random.default_rng(0))
    learner.begin_episode(EpisodeInfo(episode.phase, episode.index, episode.exploration, dict(episode.params)), obs)
    judge = CanDropped("red_can")
    top, verdict, done = 0.0, None, None
    while done is None and obs.time < phase.timeout_s:
        step = learner.act(obs)
        obs = world.step(step.command)
        top = max(top, float(world.object_position("red_can")[2]))
        verdict = verdict or judge.get_termination(world)
        done = step.done
    return {"phase": phase, "top": top, "verdict": verdict, "done": done, "time": obs.time,
            "can": world.object_position("red_can")}  # fmt: skip


def test_the_katana_lifts_the_can_and_puts_it_in_box_1(demo_round):
    assert demo_round["top"] > CanDropped.LIFTED  # carried, not pushed: its centre well above the table
    assert demo_round["verdict"] == "box1"
    can = demo_round["can"]
    assert abs(can[0] - BOX1_XY[0]) < CanDropped.BOX_HALF and abs(can[1] - BOX1_XY[1]) < CanDropped.BOX_HALF


def test_a_round_lasts_long_enough_to_watch_and_ends_before_its_timeout(demo_round):
    assert demo_round["done"] is not None and demo_round["done"].outcome == "script_completed"
    assert 8.0 < demo_round["time"] < demo_round["phase"].timeout_s
