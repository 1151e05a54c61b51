"""Seed 002 in the simulator: the Katana taught by a (simulated) person's hand, rewarded with the card.

Runs the pick_and_place protocol's teaching phases (demonstrations, rewarded reproductions, the test
series) headless, with the cognitive-map learner and the kinesthetic teacher acting only through
HumanInput, and checks what 002 reports for them.
"""

import numpy as np
import pytest

from sim.world import World, WorldConfig
from studies.clock import FastClock
from studies.learners import make_learner
from studies.protocol import load_named
from studies.results_pick_and_place import _state_density
from studies.schedule import compile_schedule
from studies.session import Session
from studies.session_log import LogRates, SessionLog
from studies.simulated import make_participant

TEACHING_EPISODES = 12  # demo + 2 reproductions per colour, then 3 red and 3 green test cans


class NullRecorder:
    def __getattr__(self, name):
        return lambda *args, **kwargs: None


@pytest.fixture(scope="module")
def taught():
    protocol = load_named("pick_and_place")
    schedule = compile_schedule(protocol, 0).participants[0]
    world = World(WorldConfig())
    world.reset(protocol.scenario, 0)
    learner = make_learner(protocol, np.random.default_rng(0))
    teacher = make_participant("kinesthetic_teacher", schedule.code, np.random.default_rng(0))
    log = SessionLog(NullRecorder(), world, schedule.code, learner.name, LogRates())
    session = Session(world, learner, teacher, schedule, protocol.scenario, log, FastClock(), 0)
    results = [session.run_episode() for _ in range(TEACHING_EPISODES)]
    yield world, learner, teacher, results
    world.close()


def test_one_demonstration_per_colour_is_reproduced(taught):
    _, _, teacher, results = taught
    by_phase = {}
    for r in results:
        by_phase.setdefault(r.phase, []).append(r)
    assert [r.outcome for r in by_phase["demo_red"]] == ["box1"]
    assert [r.outcome for r in by_phase["demo_green"]] == ["box2"]
    # the robot alone carries each presented can into its demonstrated box (002 §III: 2 rewarded
    # reproductions, then a series of red and green cans)
    series = by_phase["series_red"] + by_phase["series_green"]
    accuracy = sum(r.success for r in series) / len(series)
    print(f"reproduction accuracy {accuracy:.2f} over {len(series)} test cans")
    assert accuracy >= 0.9
    reproductions = by_phase["reproduce_red"] + by_phase["reproduce_green"]
    assert all(r.success for r in reproductions)
    assert teacher.rewards == 6 and teacher.corrections == 0  # 2 demos + 4 reproductions rewarded


def test_more_states_near_the_pick_up_place_than_between_the_boxes(taught):
    world, learner, _, _ = taught
    density = _state_density(learner, world)
    print(density)
    assert density["states_near_pickup"] > density["states_between_boxes"]  # 002 Fig. 6
