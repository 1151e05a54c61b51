"""Seed 002 in the simulator: the Katana taught by a (simulated) person's hand, rewarded with the card.

Runs the whole pick_and_place session headless (demonstrations, rewarded reproductions, the test series,
the reversal taught by taking the arm mid-way, the test series after it) with the cognitive-map learner
and the kinesthetic teacher acting only through HumanInput, and checks what 002 reports.
"""

import numpy as np
import pytest

from sim.world import World, WorldConfig
from studies.participants.profiles import make_participant
from studies.protocols.protocol import load_named
from studies.protocols.schedule import compile_schedule
from studies.results.pick_and_place import key_results, rewards_to_switch
from studies.run.clock import FastClock
from studies.run.learners import make_learner
from studies.run.seeding import participant_rng
from studies.run.session import Session
from studies.run.session_log import LogRates, SessionLog


class NullRecorder:
    def __getattr__(self, name):
        return lambda *args, **kwargs: None


@pytest.fixture(scope="module")
def session():
    protocol = load_named("pick_and_place")
    schedule = compile_schedule(protocol, 0).participants[0]
    world = World(WorldConfig())
    world.reset(protocol.scenario, 0)
    learner = make_learner(protocol, np.random.default_rng(0))
    # the teacher's randomness as `dyad run pick_and_place --seed 0` draws it
    teacher = make_participant("kinesthetic_teacher", schedule.code, participant_rng(0, schedule.index))
    log = SessionLog(NullRecorder(), world, schedule.code, learner.name, LogRates())
    results = Session(world, learner, teacher, schedule, protocol.scenario, log, FastClock(), 0).run()
    run = {"world": world, "learners": {schedule.code: learner}, "participants": {schedule.code: teacher}}
    summary = key_results(protocol, {schedule.code: results}, run)
    yield world, learner, teacher, results, summary
    world.close()


def _by_phase(results):
    by = {}
    for r in results:
        by.setdefault(r.phase, []).append(r)
    return by


def test_one_demonstration_per_colour_is_reproduced(session):
    _, _, teacher, results, summary = session
    by = _by_phase(results)
    assert [r.outcome for r in by["demo_red"]] == ["box1"]
    assert [r.outcome for r in by["demo_green"]] == ["box2"]
    # rewarded for another two reproductions each, then the robot alone sorts a series of cans
    assert all(r.success for r in by["reproduce_red"] + by["reproduce_green"])
    print(summary["reproduction_accuracy"], "over", len(by["series_red"] + by["series_green"]), "test cans")
    assert summary["reproduction_accuracy"] >= 0.9
    before = [h for h, r in zip(teacher.history, results, strict=True) if not r.phase.startswith(("reversal", "post"))]
    assert not any(h["corrected"] for h in before)  # no correction before the reversal


def test_an_episodes_reward_is_the_white_card_time_the_robot_saw(session):
    """The judge ends these episodes, so their reward is the learner's own: r(t) = 1 while white fills its
    view, integrated; the card is up for 0.9-1.5 s after a rewarded drop, and never in a test series."""
    _, _, teacher, results, _ = session
    for h, r in zip(teacher.history, results, strict=True):
        if h["rewarded"]:
            assert 0.5 <= r.reward <= 2.0, (r.phase, r.index, r.reward)
        elif r.phase.startswith("series") or r.phase.startswith("post"):
            assert r.reward == 0.0, (r.phase, r.index, r.reward)


def test_the_reversal_is_taught_by_taking_the_arm_mid_way_and_rewarding_the_new_drop(session):
    _, _, teacher, results, summary = session
    by = _by_phase(results)
    history = dict(zip(map(id, results), teacher.history, strict=True))
    first = by["reversal_red"][0]
    assert history[id(first)]["corrected"] and history[id(first)]["rewarded"] and first.outcome == "box2"
    print("rewards to switch", summary["reversal_rewards_to_switch"], "corrections", summary["corrections"])
    assert 1 <= summary["reversal_rewards_to_switch"] <= 3
    # after the switch the robot drops the red can in box 2 by itself
    last = by["reversal_red"][-1]
    assert last.outcome == "box2" and not history[id(last)]["corrected"]
    assert summary["post_reversal_accuracy"] >= 0.9


def test_potentials_of_the_two_drops_cross_with_the_rewarded_corrections(session):
    _, learner, _, results, summary = session
    red = summary["box_potentials"]["red"]
    i_rev = next(i for i, r in enumerate(results) if r.phase == "reversal_red")
    assert red["box1"][i_rev - 1] > red["box2"][i_rev - 1]  # before the reversal box 1 wins for red
    assert red["box2"][-1] > red["box1"][-1]  # at the end box 2
    green = summary["box_potentials"]["green"]
    assert green["box2"][i_rev - 1] > green["box1"][i_rev - 1] and green["box1"][-1] > green["box2"][-1]
    # the last record is the map as it is now
    now = learner.potentials_after(len(results) - 1, "red")
    learner.map_.see_colour("red")
    assert now == pytest.approx(learner.transition_potentials())


def test_more_states_near_the_pick_up_place_than_between_the_boxes(session):
    summary = session[4]
    print({k: summary[k] for k in ("states", "states_near_pickup", "states_between_boxes")})
    assert summary["states_near_pickup"] > summary["states_between_boxes"]  # 002 Fig. 6


def test_rewards_to_switch_counts_rewarded_corrections_until_the_potentials_cross():
    eps = [{"phase": "series_red", "corrected": False, "rewarded": False}] + [
        {"phase": "reversal_red", "corrected": c, "rewarded": r}
        for c, r in ((True, True), (True, False), (True, True), (False, True))
    ]
    red = {"box1": [0.8, 0.6, 0.6, 0.4, 0.3], "box2": [0.1, 0.3, 0.3, 0.5, 0.6]}
    assert rewards_to_switch(eps, red) == 2  # the unrewarded correction does not count
    assert rewards_to_switch(eps, {"box1": [1.0] * 5, "box2": [0.0] * 5}) is None
